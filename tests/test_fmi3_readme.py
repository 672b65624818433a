"""The README's FMI 3.0 recipes ("Using the FMUs in other tools", "FMI 3.0 editions"), run as
written in their own processes: `eppo build` / `eppo export-ssp --fmi 3` as the sh block says
(into a temporary folder), fmpy's simulate_fmu on the FMI 3.0 plant (its numbers must be the FMI
2.0 edition's), ecospy on the FMI 3.0 SSP over a shortened flight (our master's flight on the
same FMUs). The only changes to a block: the stop time (``STOP = 380.0`` -> 10.0) and the paths
of the built FMUs."""
from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from readme_recipes import final_position, host_env, section_blocks

STOP = 10.0


def blocks(language: str) -> list[str]:
    return section_blocks(language, fmi3=True)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """The sh block run as written (both editions built, the FMI 3.0 SSP exported), in a folder
    of its own; the paper scenario shortened to STOP first."""
    folder = tmp_path_factory.mktemp("readme3")
    [sh] = [b for b in blocks("sh") if "--fmi 3" in b]
    scenario = Path("models/scenario_paper.toml").resolve()
    short = folder / "scenario_paper.toml"
    text = scenario.read_text()
    short.write_text(re.sub(r"(?m)^stop_time\s*=.*$", f"stop_time = {STOP!r}", text))
    assert short.read_text() != text, "the scenario's stop_time line changed: update this test"
    script = sh.replace("models/scenario_paper.toml", shlex.quote(str(short)))
    done = subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=folder, env=host_env(),
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, (done.stdout + done.stderr)[-2000:]
    assert (folder / "out" / "paper3.ssp").is_file() and (folder / "build/fmus/fmi3/HelicopterPlant.fmu").is_file()
    return folder


def test_fmpy_recipe_gives_the_fmi2_editions_numbers(workdir):
    [code] = [b for b in blocks("python") if "simulate_fmu" in b]
    done = subprocess.run([sys.executable, "-c", code], cwd=workdir, env=host_env(), capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    fmi3 = final_position(done.stdout)
    code2 = code.replace("build/fmus/fmi3/HelicopterPlant.fmu", "build/fmus/HelicopterPlant.fmu")
    assert code2 != code
    done2 = subprocess.run([sys.executable, "-c", code2], cwd=workdir, env=host_env(), capture_output=True,
                           text=True, timeout=300)
    assert done2.returncode == 0, done2.stderr[-2000:]
    assert fmi3 == final_position(done2.stdout)
    assert abs(fmi3[0]) > 1.0                                 # it moved north


def test_ecospy_recipe_gives_our_masters_flight(workdir):
    pytest.importorskip("ecospy")
    [code] = [b for b in blocks("python") if "import ecospy" in b]
    code, n = re.subn(r'(?m)^SSP, STOP = "out/paper3\.ssp", 380\.0$', f'SSP, STOP = "out/paper3.ssp", {STOP!r}', code)
    assert n == 1, "the recipe's SSP, STOP line changed: update this test"
    done = subprocess.run([sys.executable, "-c", code], cwd=workdir, env=host_env(), capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    import dataclasses
    from orchestrator.cosim.fmu_engine import simulate_fmus
    from orchestrator.cosim.ssp import read_ssp
    system, _ = read_ssp(workdir / "out" / "paper3.ssp", workdir / "extracted")
    ours = simulate_fmus(dataclasses.replace(system, method="jacobi", record_interval=None))
    assert final_position(done.stdout) == [float(ours[f"Plant.{v}"][-1]) for v in ("x", "y", "h")]
    assert ours.time[-1] == STOP and np.ptp(ours["Plant.x"]) > 2.0

"""The README's "Using the FMUs in other tools" recipes, run as written, and `eppo env` /
`eppo export-ssp`.

Each code block of that section runs in its own process (as a user would run it), in a
folder holding ``out/paper.ssp`` = the paper's system exported with ``eppo export-ssp`` on a
shortened flight (tests/test_interop_paper.py: from (200, 200) m, 40 s); the only change
to a block is the stop time (``STOP = 380.0`` -> 40.0, ``--stopTime 380.01`` -> 40.01).
Its final position must be our master's with that engine's initialisation: 1e-9 relative
(the engines agree to rounding; libcosim's nanosecond clock gives ~1e-15 here) and 5e-7 for
the 6 decimals of the ecos tool's CSV.
"""
from __future__ import annotations

import csv
import re
import shutil
import subprocess
import sys
import zipfile

import pytest

from orchestrator import interop
from orchestrator.cli import main

from readme_recipes import final_position, host_env, section_blocks
from test_interop import engine
from test_interop_paper import STOP, exported, ours, shortened_scenario  # noqa: F401  (module fixtures)

def python_recipe(marker: str) -> str:
    blocks = [b for b in section_blocks("python") if marker in b]
    assert len(blocks) == 1, f"one python block with {marker!r} in the README section"
    code, n = re.subn(r'(?m)^SSP, STOP = "out/paper\.ssp", 380\.0$', f'SSP, STOP = "out/paper.ssp", {STOP!r}',
                      blocks[0])
    assert n == 1, "the recipe's SSP, STOP line changed: update this test"
    return code


@pytest.fixture(scope="module")
def workdir(exported, tmp_path_factory):
    folder = tmp_path_factory.mktemp("readme")
    (folder / "out").mkdir()
    shutil.copy(exported[0], folder / "out" / "paper.ssp")
    return folder


def expected_position(ours, name: str) -> list[float]:       # noqa: F811
    run = ours[interop.ENGINE_INITIALISATION[name]]
    return [float(run[f"Plant.{v}"][-1]) for v in ("x", "y", "h")]


@pytest.mark.parametrize("name, marker", [("libcosim", "libcosimpy"), ("ecospy", "import ecospy"),
                                          ("fmpy_ssp", "simulate_ssp")])
def test_readme_python_recipe_runs_and_gives_our_result(name, marker, workdir, ours):  # noqa: F811
    engine(name)
    done = subprocess.run([sys.executable, "-c", python_recipe(marker)], cwd=workdir, env=host_env(),
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-1000:]
    got, expected = final_position(done.stdout), expected_position(ours, name)
    assert got == pytest.approx(expected, rel=1e-9, abs=0.0), (name, got, expected)


def test_readme_ecos_command_line_recipe_runs_and_gives_our_result(workdir, ours):  # noqa: F811
    engine("ecos_cli")
    blocks = [b for b in section_blocks("sh") if "simulate --path" in b]
    assert len(blocks) == 1
    script, n = re.subn(r"--stopTime 380\.01\b", f"--stopTime {STOP + 0.01!r}", blocks[0])
    assert n == 1
    done = subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=workdir, env=host_env(),
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, (done.stdout + done.stderr)[-1000:]
    with (workdir / "paper.csv").open(newline="") as handle:
        rows = list(csv.reader(handle, skipinitialspace=True))
    header, last = rows[0], rows[-1]
    column = {name.split("[")[0]: j for j, name in enumerate(header)}
    assert int(last[0]) == round(STOP / 0.02) and float(last[1]) == pytest.approx(STOP)
    got = [float(last[column[f"Plant::{v}"]]) for v in ("x", "y", "h")]
    assert got == pytest.approx(expected_position(ours, "ecos_cli"), rel=0.0, abs=5e-7 + 1e-12 * 300)


def test_eppo_env_prints_the_host_environment(capsys):
    assert main(["env"]) == 0
    lines = capsys.readouterr().out.splitlines()
    exports = [line for line in lines if not line.startswith("#")]
    assert exports == interop.environment_lines(interop.host_environment())
    assert exports[0].startswith("export LD_PRELOAD=") and "libpython3." in exports[0]
    assert exports[1].startswith("export PYTHONPATH=")


def test_export_ssp_applies_the_overrides_and_is_self_contained(built_fmus, tmp_path):
    out = tmp_path / "deep" / "traditional_16kg.ssp"
    assert main(["export-ssp", str(shortened_scenario(tmp_path)), "--apf", "traditional", "--payload", "16",
                 "--step", "0.04", "--fmus", str(built_fmus["HelicopterPlant"].parent), "--out", str(out)]) == 0
    with zipfile.ZipFile(out) as archive:
        names = set(archive.namelist())
        assert {"SystemStructure.ssd", "resources/HelicopterPlant.fmu", "resources/AvoidanceCommander.fmu",
                "resources/BacksteppingController.fmu", "resources/Plant.ssv", "resources/Commander.ssv"} <= names
        for fmu in ("HelicopterPlant", "AvoidanceCommander", "BacksteppingController"):
            assert archive.read(f"resources/{fmu}.fmu") == built_fmus[fmu].read_bytes()
        plant = archive.read("resources/Plant.ssv").decode()
        commander = archive.read("resources/Commander.ssv").decode()
        ssd = archive.read("SystemStructure.ssd").decode()
    assert 'name="initialValues"' in plant and 'name="initialValues"' in commander
    assert re.search(r'name="payload_mass">\s*<ssv:Real value="16.0"', plant)
    assert re.search(r'name="method">\s*<ssv:Integer value="1"', commander)     # traditional
    assert 'baseStepSize="0.04"' in ssd and 'method="gauss-seidel"' in ssd      # --master defaults to ours


def test_export_ssp_names_the_bad_scenario_key(tmp_path, capsys):
    bad = shortened_scenario(tmp_path)
    bad.write_text(bad.read_text().replace("cruise_speed = 3.0", "cruise_speed = -3.0"))
    assert main(["export-ssp", str(bad), "--fmus", str(tmp_path / "fmus"), "--out", str(tmp_path / "x.ssp")]) == 2
    err = capsys.readouterr().err
    assert bad.name in err and "cruise_speed" in err
    assert not (tmp_path / "x.ssp").exists() and not (tmp_path / "fmus").exists()   # nothing built or written

"""Compiled kernels (design.md section 11): the same flight as the Python source, the fallback
to the source when the compiled module is missing, stale or does not load, and FMUs that
carry them. Each check runs in a fresh interpreter: the kernels a process uses are fixed at
their first import. The kernels are compiled once (fmus/kernels.py caches by content)."""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from eppo_blocks.compiled import KERNELS, MANIFEST, extension_path

REPO = Path(__file__).resolve().parent.parent
SHORT_FLIGHT = 30.0          # s of the paper flight: take-off, cruise and the first avoidance manoeuvre

pytest.importorskip("Cython", reason="the compiled kernels need Cython (pip install -e '.[kernels]')")


@pytest.fixture(scope="module")
def kernel_dir():
    from fmus.kernels import build_kernels
    return build_kernels(log=lambda *_: None)


def _python(code: str, env: dict[str, str], cwd: Path = REPO) -> subprocess.CompletedProcess:
    full = {k: v for k, v in os.environ.items() if k not in ("EPPO_KERNELS", "EPPO_KERNEL_DIR")}
    full.update(env)
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=full, capture_output=True, text=True, timeout=600)


FLIGHT = r"""
import json, sys
import numpy as np
from orchestrator.bench import Setup, engine_call
from eppo_blocks import compiled
result = engine_call("a", Setup(sys.argv[1], "", float(sys.argv[2])))()
np.save(sys.argv[3], result.data)
print(json.dumps({"status": compiled.status(), "messages": compiled.MESSAGES}))
"""


def _flight(mode: str, fmu_dir: Path, out: Path) -> dict:
    done = subprocess.run([sys.executable, "-c", FLIGHT, str(fmu_dir), str(SHORT_FLIGHT), str(out)], cwd=REPO,
                          env={**os.environ, "EPPO_KERNELS": mode}, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_compiled_flight_equals_interpreted(kernel_dir, built_fmus, tmp_path):
    fmu_dir = next(iter(built_fmus.values())).parent
    compiled = _flight("compiled", fmu_dir, tmp_path / "compiled.npy")
    interpreted = _flight("interpreted", fmu_dir, tmp_path / "interpreted.npy")
    stepped = ("eppo_blocks.plant.dynamics", "eppo_blocks.controller.law", "eppo_blocks.commander.avoidance",
               "eppo_blocks.commander.potential")
    assert all(compiled["status"][k] == "compiled" for k in stepped), compiled["status"]
    assert all(interpreted["status"][k] == "interpreted" for k in stepped), interpreted["status"]
    a, b = np.load(tmp_path / "compiled.npy"), np.load(tmp_path / "interpreted.npy")
    assert a.shape == b.shape and a.shape[0] > 250
    assert np.all(np.isfinite(a))
    assert np.max(np.abs(a - b)) <= 1e-9
    assert np.ptp(a, axis=0).max() > 10.0          # the flight moves (not a trivially equal hover)


FALLBACK = r"""
import json
import math
from eppo_blocks import compiled
import eppo_blocks.plant.dynamics as d
print(json.dumps({"file": d.__file__, "status": compiled.LOADED.get("eppo_blocks.plant.dynamics"),
                  "messages": compiled.MESSAGES, "rates": d.rate_function.__module__}))
"""


def _fake_kernels(kernel_dir: Path, target: Path, corrupt: bool = False, stale: bool = False) -> Path:
    shutil.copytree(kernel_dir, target, ignore=shutil.ignore_patterns(".cache"))
    name = "eppo_blocks.plant.dynamics"
    if corrupt:
        extension_path(target, name).write_bytes(b"\x7fELF but not a shared library")
    if stale:
        manifest = json.loads((target / MANIFEST).read_text())
        manifest[name] = "0" * 64
        (target / MANIFEST).write_text(json.dumps(manifest))
    return target


def test_compiled_kernel_is_used_when_built(kernel_dir):
    done = _python(FALLBACK, {"EPPO_KERNEL_DIR": str(kernel_dir)})
    got = json.loads(done.stdout)
    assert got["status"] == "compiled" and got["file"].endswith(extension_path(Path("."), "m").name[1:])
    assert got["messages"] == []


@pytest.mark.parametrize("case, expected", [("absent", "no compiled module for this interpreter"),
                                            ("corrupt", "does not load"),
                                            ("stale", "was built from other sources")])
def test_fallback_to_python_source_with_a_log_line(kernel_dir, tmp_path, case, expected):
    folder = tmp_path / "empty" if case == "absent" else _fake_kernels(kernel_dir, tmp_path / "k", corrupt=case == "corrupt",
                                                                       stale=case == "stale")
    folder.mkdir(exist_ok=True)
    done = _python(FALLBACK, {"EPPO_KERNEL_DIR": str(folder)})
    assert done.returncode == 0, done.stderr
    got = json.loads(done.stdout)
    assert got["status"] == "interpreted" and got["file"].endswith("dynamics.py")
    line = [m for m in got["messages"] if "eppo_blocks.plant.dynamics" in m]
    assert len(line) == 1 and expected in line[0], got["messages"]
    assert expected in done.stderr                          # the logger's line
    strict = _python(FALLBACK, {"EPPO_KERNEL_DIR": str(folder), "EPPO_KERNELS": "compiled"})
    assert strict.returncode != 0 and "KernelLoadError" in strict.stderr and expected in strict.stderr


def test_interpreted_mode_never_loads_a_compiled_kernel(kernel_dir):
    done = _python(FALLBACK, {"EPPO_KERNEL_DIR": str(kernel_dir), "EPPO_KERNELS": "interpreted"})
    got = json.loads(done.stdout)
    assert got["status"] == "interpreted" and got["messages"] == [] and got["file"].endswith("dynamics.py")


def test_unknown_mode_is_named():
    done = _python(FALLBACK, {"EPPO_KERNELS": "fast"})
    assert done.returncode != 0 and "EPPO_KERNELS='fast'" in done.stderr


PLANT_FMU = r"""
import json, sys
import fmpy
from fmpy.validation import validate_fmu
problems = validate_fmu(sys.argv[1])
lines = []
result = fmpy.simulate_fmu(sys.argv[1], stop_time=0.2, step_size=0.02, output_interval=0.02,
                           start_values={"Tm": 250.0, "h0": 5.0}, debug_logging=True,
                           logger=lambda *a: lines.append(a[-1].decode() if isinstance(a[-1], bytes) else str(a[-1])))
mods = {k: getattr(v, "__file__", "") for k, v in sys.modules.items() if k.startswith("eppo_blocks.")}
print(json.dumps({"problems": problems, "h": float(result["h"][-1]), "dynamics": mods.get("eppo_blocks.plant.dynamics"),
                  "log": lines}))
"""


def _assert_carries_kernels(fmu) -> str:
    """Every kernel's C build is in the FMU's resources/kernels/; returns the extension suffix."""
    with zipfile.ZipFile(fmu) as archive:
        names = set(archive.namelist())
    suffix = extension_path(Path("."), "m").name[1:]
    for name in KERNELS:
        assert f"resources/kernels/{name.replace('.', '/')}{suffix}" in names, name
    assert f"resources/kernels/{MANIFEST}" in names
    return suffix


def test_plant_fmu_carries_and_uses_its_compiled_kernels(built_fmus, tmp_path):
    fmu = built_fmus["HelicopterPlant"]
    suffix = _assert_carries_kernels(fmu)
    # a host that has not imported eppo_blocks: the FMU's own resources decide
    done = _python(PLANT_FMU.replace("sys.argv[1]", repr(str(fmu))), {"EPPO_KERNELS": "compiled"}, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    got = json.loads(done.stdout.strip().splitlines()[-1])
    assert got["problems"] == []
    assert "/resources/kernels/eppo_blocks/plant/dynamics" in got["dynamics"] and got["dynamics"].endswith(suffix)
    assert math.isfinite(got["h"]) and got["h"] != 5.0     # it flew (250 N is not the hover thrust)
    # ... and without them (a folder with none), it runs the source and says so in its log
    done = _python(PLANT_FMU.replace("sys.argv[1]", repr(str(fmu))), {"EPPO_KERNEL_DIR": str(tmp_path / "none")},
                   cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    got = json.loads(done.stdout.strip().splitlines()[-1])
    assert got["dynamics"].endswith("/resources/eppo_blocks/plant/dynamics.py")
    assert any("eppo_blocks.plant.dynamics: interpreted" in line for line in got["log"]), got["log"][:5]


def test_fmi3_plant_edition_carries_and_uses_its_compiled_kernels(built_fmus3, tmp_path):
    """The FMI 3.0 edition carries the same kernels (a host without eppo_blocks uses them;
    before, it ran the Python source, and ecos' FMI 3.0 flight differed in the last bit)."""
    fmu = built_fmus3["HelicopterPlant"]
    suffix = _assert_carries_kernels(fmu)
    done = _python(PLANT_FMU.replace("sys.argv[1]", repr(str(fmu))), {"EPPO_KERNELS": "compiled"}, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    got = json.loads(done.stdout.strip().splitlines()[-1])
    assert "/resources/kernels/eppo_blocks/plant/dynamics" in got["dynamics"] and got["dynamics"].endswith(suffix)
    assert math.isfinite(got["h"]) and got["h"] != 5.0


TWICE = r"""
import json, sys
import fmpy
runs = []
for _ in range(2):               # fmpy extracts, runs and deletes the FMU each time
    result = fmpy.simulate_fmu(sys.argv[1], stop_time=0.1, step_size=0.02, start_values={"Tm": 250.0, "h0": 5.0})
    runs.append([float(result["h"][-1]), sys.modules["eppo_blocks.plant.dynamics"].__file__])
print(json.dumps(runs))
"""


def test_fmu_run_twice_in_one_host_reloads_its_compiled_kernels(built_fmus, tmp_path):
    done = subprocess.run([sys.executable, "-c", TWICE, str(built_fmus["HelicopterPlant"])], cwd=tmp_path,
                          env={**os.environ, "EPPO_KERNELS": "compiled"}, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    (h1, f1), (h2, f2) = json.loads(done.stdout.strip().splitlines()[-1])
    assert h1 == h2 and math.isfinite(h1)
    assert f1 != f2 and "/resources/kernels/" in f1 and "/resources/kernels/" in f2    # the second run's own copy

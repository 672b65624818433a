"""The FMU engine's per-run set-up (design.md section 11): each FMU file extracted and its model
description read once per process while unchanged; the FMU scripts' text, which pythonfmu 0.7
executes again at every fmi2Instantiate, holds one class and no repeated parameter-file reads."""
from __future__ import annotations

import importlib
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from fmus.build import FMU_SCRIPTS
from orchestrator.cosim import extraction
from orchestrator.cosim.fmu_engine import simulate_fmus
from orchestrator.cosim.system import Component, System


def _plant_system(path: Path) -> System:
    return System(name="plant", components=(Component("Plant", str(path), {"h0": 5.0, "vx0": 1.5}),), connections=(),
                  step=0.02, stop_time=0.2)


def test_a_second_run_reuses_the_extraction_and_flies_the_same(built_fmus, monkeypatch):
    import fmpy
    calls = []
    original = fmpy.extract
    monkeypatch.setattr(fmpy, "extract", lambda *a, **k: calls.append(a[0]) or original(*a, **k))
    extraction.release()
    path = built_fmus["HelicopterPlant"]
    system = _plant_system(path)
    first = simulate_fmus(system)
    folder = extraction.extracted(path, "Plant").folder
    second = simulate_fmus(system)
    assert calls == [str(path)]                     # one extraction for both runs
    assert folder.is_dir() and extraction.extracted(path, "Plant").folder == folder
    assert np.array_equal(first.data, second.data) and first.data.shape[0] == 11
    assert first.data[-1, first.columns.index("Plant.x")] > 0.2
    extraction.release()
    assert not folder.exists()


def test_a_changed_fmu_file_is_extracted_again_and_its_old_folder_removed(built_fmus, tmp_path):
    extraction.release()
    path = tmp_path / "HelicopterPlant.fmu"
    shutil.copyfile(built_fmus["HelicopterPlant"], path)
    old = extraction.extracted(path, "Plant").folder
    md_old = extraction.description(path, "Plant")[0]
    assert extraction.extracted(path, "Plant").folder == old
    stat = os.stat(path)
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000_000))      # "rebuilt"
    new = extraction.extracted(path, "Plant").folder
    assert new != old and new.is_dir() and not old.exists()
    assert extraction.description(path, "Plant")[0] is not md_old             # read again too
    result = simulate_fmus(_plant_system(path))
    assert result.data.shape[0] == 11
    extraction.release()
    assert not new.exists()


def test_a_file_that_is_not_an_fmu_is_an_error_naming_the_component(tmp_path):
    from orchestrator.cosim.fmu_instance import FmuLoadError
    bad = tmp_path / "broken.fmu"
    bad.write_bytes(b"not a zip archive")
    with pytest.raises(FmuLoadError, match=r"component 'Plant'.*broken\.fmu"):
        extraction.extracted(bad, "Plant")


def test_once_computes_once_per_key_with_the_arguments_given():
    from fmus import support
    seen = []

    def compute(a, b):
        seen.append((a, b))
        return [a, b]

    key = f"test once {id(seen)}"
    first = support.once(key, compute, 2, 3)
    assert support.once(key, compute, 5, 7) is first and first == [2, 3] and seen == [(2, 3)]
    assert support.once(key + " other", compute, 5, 7) == [5, 7] and seen == [(2, 3), (5, 7)]


@pytest.mark.parametrize("name", sorted(FMU_SCRIPTS))
def test_the_scripts_text_run_again_binds_one_class_and_reads_no_parameter_file(name, monkeypatch):
    """What fmi2Instantiate does with the script (pythonfmu 0.7, PySlaveInstance.cpp findClass):
    execute its text in the imported module's namespace with fresh locals, then compile a
    regular expression for every class among those locals."""
    module = importlib.import_module(f"fmus.{Path(FMU_SCRIPTS[name]).stem}")
    text = Path(module.__file__).read_text()
    from eppo_blocks import paramfile
    reads = []
    original = paramfile.read_toml
    monkeypatch.setattr(paramfile, "read_toml", lambda *a, **k: reads.append(a) or original(*a, **k))
    local: dict = {}
    exec(compile(text, module.__name__, "exec"), module.__dict__, local)
    classes = sorted(k for k, v in local.items() if isinstance(v, type))
    assert classes == [name]
    assert reads == []
    assert [v.name for v in local["TABLE"]] == [v.name for v in module.TABLE]
    assert sys.modules[module.__name__] is module

"""The fast paths of the step (README "Performance"): they must keep the slow paths' rules."""
from __future__ import annotations

import ctypes
import gc
import math

import numpy as np

from orchestrator.cosim import master
from orchestrator.cosim.fmu_engine import fmu_interfaces, fmu_runtimes
from orchestrator.cosim.runtime import hot_path_functions, is_python_fmu
from orchestrator.cosim.system import Component, System


def _controller():
    from fmus.eppo_controller_fmu import BacksteppingController
    slave = BacksteppingController(instance_name="c", resources=None)
    return slave, {v.name: vr for vr, v in slave.vars.items()}


def test_cached_reference_lists_keep_the_fmi_rules_when_the_mode_changes():
    slave, vr = _controller()
    params = [vr["K1_phi"], vr["h"]]                    # a parameter and an input, in one list
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    slave.set_real(params, [2.5, 7.0])                  # allowed before exitInitializationMode: cached
    slave.set_real(params, [2.75, 7.5])                 # the cached list
    assert slave.values["K1_phi"] == 2.75 and slave.values["h"] == 7.5
    slave.exit_initialization_mode()
    assert slave.mode == "stepping", [m.msg for m in slave.log_queue]
    before = len(slave.log_queue)
    slave.set_real(params, [9.0, 8.0])                  # the same list again: the parameter is fixed now
    assert slave.values["K1_phi"] == 2.75               # refused ...
    assert slave.values["h"] == 8.0                     # ... the input is still set (the slow path's rule)
    refused = [m.msg for m in slave.log_queue[before:] if int(m.status) == 3]
    assert len(refused) == 1 and "'K1_phi'" in refused[0] and "9.0" in refused[0]
    slave.set_real([vr["h"], vr["vx"]], [3.0, -1.5])    # inputs only: the fast path, cached
    slave.set_real([vr["h"], vr["vx"]], [4.0, -2.5])
    assert (slave.values["h"], slave.values["vx"]) == (4.0, -2.5)
    got = slave.get_real([vr["vx"], vr["h"], vr["K1_phi"]])
    assert got == [-2.5, 4.0, 2.75] and all(type(v) is float for v in got)
    assert slave.get_real([vr["vx"], vr["h"], vr["K1_phi"]]) == got            # cached: the same answer
    slave.values["h"] = 6                                # an int in the table is still given as a float
    assert type(slave.get_real([vr["vx"], vr["h"], vr["K1_phi"]])[1]) is float
    # a list with an invalid reference is never cached: each get logs it again
    for _ in range(2):
        n = len(slave.log_queue)
        values = slave.get_real([vr["h"], 10**6])
        assert values[0] == 6.0 and math.isnan(values[1])
        assert any("10000" in m.msg for m in slave.log_queue[n:])


def test_reference_caches_stay_bounded():
    slave, vr = _controller()
    reals = sorted(v for v, var in slave.vars.items() if type(var).__name__ == "Real")
    for i in range(len(reals) - 1):
        slave.get_real(reals[i:i + 2])
        slave.set_real(reals[i:i + 2], [0.5, 0.25])
    assert 0 < len(slave._get_cache) <= slave._CACHE_LIMIT
    assert 0 < len(slave._set_cache) <= slave._CACHE_LIMIT
    assert slave.values[slave.vars[reals[-1]].name] == 0.25


def test_the_loop_freezes_old_objects_and_gives_the_collector_back():
    assert gc.get_freeze_count() == 0
    with master._old_objects_frozen():
        assert gc.get_freeze_count() > 0
        junk = [[i] for i in range(1000)]               # new objects are still tracked and collectable
        assert gc.is_tracked(junk[0])
    assert gc.get_freeze_count() == 0
    # someone else's freeze is theirs: neither undone nor extended
    gc.freeze()
    try:
        frozen = gc.get_freeze_count()
        with master._old_objects_frozen():
            assert gc.get_freeze_count() == frozen
        assert gc.get_freeze_count() == frozen
    finally:
        gc.unfreeze()
    assert gc.get_freeze_count() == 0


def test_fmu_hot_path_calls_pythonfmu_without_argument_conversion_and_with_the_gil(built_fmus, tmp_path):
    system = System(name="plant", components=(Component("Plant", str(built_fmus["HelicopterPlant"])),),
                    connections=(), step=0.02, stop_time=0.1)
    with fmu_runtimes(system, None, fmu_interfaces(system)) as (runtimes, _):
        rt = runtimes["Plant"]
        assert is_python_fmu(rt.instance.unzip_dir)
        assert not is_python_fmu(tmp_path)
        assert rt._do_step.argtypes is None and rt._do_step.restype is ctypes.c_int
        assert rt._do_step._flags_ & ctypes._FUNCFLAG_PYTHONAPI           # ctypes.PyDLL: the GIL is kept
        other = hot_path_functions(rt.instance.slave, ["fmi2GetReal"], keep_gil=False)["fmi2GetReal"]
        assert not other._flags_ & ctypes._FUNCFLAG_PYTHONAPI             # ctypes.CDLL: released
        rt.wire({}, {"x": 0, "h": 1})
        rt.enter_initialization(0.0, 0.1, {"x0": 12.5, "h0": 3.25})
        rt.exit_initialization(0.0)
        signals = np.zeros(2)
        rt.read_outputs(signals, 0.0)
        assert signals.tolist() == [12.5, 3.25]
        rt.step(0.0, 0.02)                                                   # the hot doStep
        rt.read_outputs(signals, 0.02)
        assert signals[0] != 0.0 and math.isfinite(signals[1])

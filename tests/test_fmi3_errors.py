"""FMI 3.0 error behaviour of the FMI 3.0 editions as a plain host sees it (fmpy's FMU3Slave,
debug logging OFF): a recoverable problem is fmi3Error with its message at the host's logger,
and the instance is then safe to free (fmus/fmi3_guard.c in front of pythonfmu3, the FMI 2.0
slave's checks through fmus/fmi3_edition.py). The same cases as tests/test_fmi_errors.py for
FMI 2.0, plus what pythonfmu3 itself gets wrong (unimplemented functions, unwritten doStep
outputs, the start time).

Every host runs in a subprocess, so that a crash is a failing test, not a dead pytest.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap

import pytest

from fmi_host import BAD_PARAMETERS, FMI_ERROR, FMI_OK, FMI_WARNING, errors, run_host

# `s` (the FMU3Slave), `vr` (name -> value reference), `call` (status of a call, never raising),
# `log` (what the host's logger received: [status, category, message]), `out` (the results).
HOST = r'''
import ctypes, json, sys, math
from fmpy import read_model_description, extract
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave
path, cycles = sys.argv[1], int(sys.argv[2])
md = read_model_description(path)
unzip = extract(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
log = []
def logger(env, status, category, message):
    log.append([status, (category or b"").decode(), message.decode()])
def call(fn, *args, **kwargs):
    try:
        fn(*args, **kwargs)
        return 0
    except FMICallException as exc:
        return exc.status
results = []
for cycle in range(cycles):
    s = FMU3Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=f"host{cycle}")
    s.instantiate(loggingOn=False, logMessage=logger)
    del log[:]
    out = {}
%s
    out["log"] = list(log)
    results.append(out)
    s.freeInstance()
print("RESULT " + json.dumps(results))
'''


def host(fmu, scenario: str, cycles: int = 1) -> list[dict]:
    """Run ``scenario`` in a fresh process on ``fmu`` (tests/fmi_host.py); it must exit cleanly."""
    return run_host(HOST, fmu, scenario, cycles)

@pytest.mark.parametrize("fmu_name, parameter, value, words", BAD_PARAMETERS)
def test_bad_parameter_is_fmi3_error_logged_with_logging_off_and_free_does_not_crash(
        built_fmus3, fmu_name, parameter, value, words):
    """Not fmi3Fatal: pythonfmu3 turns a Python exception into fmi3Fatal; our slave logs and
    returns, the front library returns the logged fmi3Error, and 50 free/instantiate cycles live."""
    cycles = 30 if fmu_name == "HelicopterPlant" else 3
    results = host(built_fmus3[fmu_name], f'''
        out["enter"] = call(s.enterInitializationMode, startTime=0.0)
        out["set"] = call(s.setFloat64, [vr["{parameter}"]], [{value!r}])
        out["exit"] = call(s.exitInitializationMode)
        out["step"] = call(s.doStep, 0.0, 0.02)
    ''', cycles=cycles)
    assert len(results) == cycles
    for out in results:
        assert (out["enter"], out["set"]) == (FMI_OK, FMI_OK)
        assert out["exit"] == FMI_ERROR
        assert out["step"] == FMI_ERROR                     # not initialised: refused, not a crash
        messages = errors(out)
        assert any(parameter in m and words in m for m in messages), out["log"]
        assert any("initialisation failed" in m and parameter in m and "fmi3DoStep" in m for m in messages), \
            out["log"]
        assert all(category == "logStatusError" for status, category, _ in out["log"] if status == FMI_ERROR)


def test_fixed_parameter_set_after_initialisation_is_refused(built_fmus3):
    [out] = host(built_fmus3["HelicopterPlant"], '''
        s.enterInitializationMode(startTime=0.0)
        s.setFloat64([vr["h0"]], [10.0])                           # in the air: no ground contact
        s.exitInitializationMode()
        before = s.getFloat64([vr["mass_empty"]])[0]
        out["set"] = call(s.setFloat64, [vr["mass_empty"]], [before + 5.0])
        out["same"] = s.getFloat64([vr["mass_empty"]])[0] == before
        out["input"] = call(s.setFloat64, [vr["Tm"]], [321.0])
        out["step"] = call(s.doStep, 0.0, 0.02)
    ''')
    assert out["set"] == FMI_ERROR and out["same"]
    assert (out["input"], out["step"]) == (FMI_OK, FMI_OK)
    assert any("mass_empty" in m and "cannot be set" in m for m in errors(out))


def test_non_positive_or_nan_step_is_refused_by_the_commander(built_fmus3):
    [out] = host(built_fmus3["AvoidanceCommander"], '''
        s.enterInitializationMode(startTime=0.0); s.exitInitializationMode()
        out["bad"] = [call(s.doStep, 0.0, step) for step in (0.0, -0.02, float("nan"))]
        out["good"] = call(s.doStep, 0.0, 0.02)
    ''')
    assert out["bad"] == [FMI_ERROR] * 3 and out["good"] == FMI_OK
    assert sum("communication step" in m and "fmi3DoStep" in m for m in errors(out)) == 3


@pytest.mark.parametrize("fmu_name", ["HelicopterPlant", "AvoidanceCommander", "BacksteppingController",
                                      "WindSource"])
def test_do_step_before_initialisation_is_a_clear_error(built_fmus3, fmu_name):
    [out] = host(built_fmus3[fmu_name], '''
        out["step"] = call(s.doStep, 0.0, 0.02)
    ''')
    assert out["step"] == FMI_ERROR
    assert errors(out), out["log"]
    assert all("NoneType" not in m for m in errors(out))


def test_non_finite_input_is_an_error_not_a_terminate_request(built_fmus3):
    [out] = host(built_fmus3["HelicopterPlant"], '''
        s.enterInitializationMode(startTime=0.0); s.exitInitializationMode()
        s.setFloat64([vr["Tm"]], [float("nan")])
        terminate = ctypes.c_bool(True)
        event, early, last = ctypes.c_bool(True), ctypes.c_bool(True), ctypes.c_double(-1.0)
        out["step"] = s._functions["fmi3DoStep"](s.component, 0.0, 0.02, True, ctypes.byref(event),
                                                 ctypes.byref(terminate), ctypes.byref(early), ctypes.byref(last))
        out["flags"] = [event.value, terminate.value, early.value, last.value]
    ''')
    assert out["step"] == FMI_ERROR
    assert out["flags"] == [False, False, False, 0.0]       # every output written (step not done: t)
    assert any("Tm" in message for message in errors(out))


def test_wrong_type_value_reference_is_an_error_naming_fmi3_types(built_fmus3):
    [out] = host(built_fmus3["AvoidanceCommander"], '''
        s.enterInitializationMode(startTime=0.0)
        out["get"] = call(s.getInt32, [vr["x"]])                   # x is a Float64
        out["int64"] = call(s.getInt64, [vr["n_obstacles"]])       # an Int32, not an Int64
        out["exit"] = call(s.exitInitializationMode)
    ''')
    assert out["get"] == FMI_ERROR and out["int64"] == FMI_ERROR and out["exit"] == FMI_OK
    assert any("as Int32" in m and "the Float64 'x'" in m for m in errors(out)), out["log"]
    assert any("as Int64" in m and "the Int32 'n_obstacles'" in m for m in errors(out)), out["log"]


UNIMPLEMENTED = {
    "fmi3GetFloat32": "(ctypes.c_uint * 1)(0), 1, (ctypes.c_float * 1)(), 1",
    "fmi3SetUInt32": "(ctypes.c_uint * 1)(0), 1, (ctypes.c_uint32 * 1)(7), 1",
    "fmi3GetClock": "(ctypes.c_uint * 1)(0), 1, (ctypes.c_bool * 1)()",
    "fmi3UpdateDiscreteStates": "*(ctypes.byref(ctypes.c_bool()) for _ in range(5)), ctypes.byref(ctypes.c_double())",
    "fmi3GetNumberOfContinuousStates": "ctypes.byref(ctypes.c_size_t())",
}


def test_functions_pythonfmu3_leaves_unimplemented_are_fmi3_error_not_an_abort(built_fmus3):
    """pythonfmu3 0.3.4 throws a C++ exception out of these extern "C" functions (the host
    aborts); the front library answers fmi3Error with a message naming the function, and the
    instance steps on."""
    calls = "\n".join(f'out["{name}"] = s._functions["{name}"](s.component, {arguments})'
                      for name, arguments in UNIMPLEMENTED.items())
    [out] = host(built_fmus3["HelicopterPlant"], f'''
        s.enterInitializationMode(startTime=0.0); s.exitInitializationMode()
''' + textwrap.indent(calls, "        ") + '''
        out["step"] = call(s.doStep, 0.0, 0.02)
    ''')
    assert [out[name] for name in UNIMPLEMENTED] == [FMI_ERROR] * len(UNIMPLEMENTED) and out["step"] == FMI_OK
    for name in UNIMPLEMENTED:
        assert any(name in m and "not supported" in m for m in errors(out)), name


def test_debug_logging_switch_still_filters_non_error_messages(built_fmus3):
    [out] = host(built_fmus3["HelicopterPlant"], '''
        s.enterInitializationMode(startTime=0.0)
        s.setFloat64([vr["h0"]], [10.0])
        s.exitInitializationMode()
        for t in range(3):
            s.doStep(t * 0.02, 0.02)
    ''')
    assert out["log"] == []


def test_ground_contact_is_terminate_simulation_with_a_warning(built_fmus3):
    """FMI 3.0's way: the step is done (lastSuccessfulTime = t + h), terminateSimulation is set,
    the status is the warning the plant logged (the FMI 2.0 edition: fmi2Discard + fmi2Terminated)."""
    [out] = host(built_fmus3["HelicopterPlant"], '''
        s.enterInitializationMode(startTime=0.0)
        s.setFloat64([vr["h0"]], [0.01])
        s.exitInitializationMode()
        terminate, event, early, last = ctypes.c_bool(), ctypes.c_bool(True), ctypes.c_bool(True), ctypes.c_double()
        out["step"] = s._functions["fmi3DoStep"](s.component, 0.0, 0.1, True, ctypes.byref(event),
                                                 ctypes.byref(terminate), ctypes.byref(early), ctypes.byref(last))
        out["flags"] = [event.value, terminate.value, early.value, last.value]
        out["h"] = s.getFloat64([vr["h"]])[0]
    ''')
    assert out["step"] == FMI_WARNING
    assert out["flags"] == [False, True, False, 0.1]
    assert out["h"] < 0.0
    assert any(status == FMI_WARNING and "ground contact" in message for status, _, message in out["log"])


def test_the_start_time_reaches_the_slave(built_fmus3, built_fmus):
    """pythonfmu3 drops fmi3EnterInitializationMode's start time; the front library keeps it for
    the call and the slave reads it (fmus/fmi3_edition.py host_start_time). The wind source
    publishes the wind at the start time: a 1-cosine gust from 5 s lasting 4 s is at its peak,
    the full amplitude, at 7 s (MIL-F-8785C: A/2 (1 - cos(2 pi (t - start)/duration)), cos(pi) = -1).
    A start read as 0 s would give no gust at all."""
    gust = {"gust1_start": 5.0, "gust1_duration": 4.0, "gust1_north": 3.0, "gust1_east": -2.0}
    [fmi3] = host(built_fmus3["WindSource"], f'''
        s.enterInitializationMode(startTime=7.0)
        for name, value in {gust!r}.items():
            s.setFloat64([vr[name]], [value])
        s.exitInitializationMode()
        out["wind"] = s.getFloat64([vr["wind_x"], vr["wind_y"]])
    ''')
    assert fmi3["wind"] == [3.0, -2.0], fmi3["log"]
    from orchestrator.cosim.fmu_instance import FmuInstance
    fmi2 = FmuInstance.load(built_fmus["WindSource"], "wind_start_fmi2")
    try:
        fmi2.setup(7.0, None, gust)
        assert fmi2.get_reals(["wind_x", "wind_y"]) == fmi3["wind"]
    finally:
        fmi2.close()


EXIT_SCRIPT = r'''
import sys
from orchestrator.cosim.fmu_instance import FmuInstance
for i, path in enumerate(sys.argv[1:] * 2):
    f = FmuInstance.load(path, f"p{i}")
    f.setup(0.0, 1.0, {"h0": 5.0})
    f.step(0.0, 0.02)
    f.close()
'''


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind (not counted as a pass)")
def test_process_exit_does_not_release_pythonfmu3s_state_twice(built_fmus3, built_fmus, tmp_path):
    """pythonfmu3 0.3.4 has pythonfmu 0.7's double release of its static PyState at exit;
    fmi3_guard.c releases it first. valgrind would see an invalid read in finalizePythonInterpreter.
    Both editions in one process, so that both libraries' exit paths run."""
    log = tmp_path / "valgrind.log"
    done = subprocess.run(["valgrind", f"--log-file={log}", sys.executable, "-c", EXIT_SCRIPT,
                           str(built_fmus3["HelicopterPlant"]), str(built_fmus["HelicopterPlant"])],
                          capture_output=True, text=True, timeout=900, env={**os.environ, "PYTHONMALLOC": "malloc"})
    assert done.returncode == 0, done.stderr[-2000:]
    assert "finalizePythonInterpreter" not in log.read_text()

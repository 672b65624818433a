"""FMI 2.0 error behaviour of our three FMUs as a plain host sees it (fmpy's FMU2Slave, debug
logging OFF): a recoverable problem is fmi2Error (fmi2Discard for a step), its message reaches
the host's logger, and the instance is then safe to free (fmus/fmi2_guard.c, fmus/support.py).

Every host here runs in a subprocess, so that a crash (the old fmi2Fatal + fmi2FreeInstance
double release) is a failing test, not a dead pytest.
"""
from __future__ import annotations

import os
import shutil
import math
import subprocess
import sys

import pytest

from fmi_host import BAD_PARAMETERS, FMI_DISCARD, FMI_ERROR, FMI_OK, FMI_WARNING, errors, fmi2_host_program, run_host

HOST = fmi2_host_program()     # a minimal FMI 2.0 host (tests/fmi_host.py says what scenarios see)


def host(fmu, scenario: str, cycles: int = 1) -> list[dict]:
    """Run ``scenario`` in a fresh process on ``fmu`` (tests/fmi_host.py); it must exit cleanly."""
    return run_host(HOST, fmu, scenario, cycles)

@pytest.mark.parametrize("fmu_name, parameter, value, words", BAD_PARAMETERS)
def test_bad_parameter_is_fmi2_error_logged_with_logging_off_and_free_does_not_crash(
        built_fmus, fmu_name, parameter, value, words):
    cycles = 50 if fmu_name == "HelicopterPlant" else 5
    results = host(built_fmus[fmu_name], f'''
        out["setup"] = call(s.setupExperiment, None, 0.0)
        out["enter"] = call(s.enterInitializationMode)
        out["set"] = call(s.setReal, [vr["{parameter}"]], [{value!r}])
        out["exit"] = call(s.exitInitializationMode)
        out["step"] = call(s.doStep, 0.0, 0.02)
    ''', cycles=cycles)
    assert len(results) == cycles
    for out in results:
        assert (out["setup"], out["enter"], out["set"]) == (FMI_OK, FMI_OK, FMI_OK)
        assert out["exit"] == FMI_ERROR
        assert out["step"] == FMI_ERROR                     # not initialised: refused, not a crash
        messages = errors(out)
        assert any(parameter in m and words in m for m in messages), out["log"]
        assert any("initialisation failed" in m and parameter in m for m in messages), out["log"]
        assert all(category == "logStatusError" for status, category, _ in out["log"] if status == FMI_ERROR)


def test_fixed_parameter_set_after_initialisation_is_refused(built_fmus):
    [out] = host(built_fmus["HelicopterPlant"], '''
        s.setupExperiment(startTime=0.0); s.enterInitializationMode()
        s.setReal([vr["h0"]], [10.0])                              # in the air: no ground contact
        s.exitInitializationMode()
        before = s.getReal([vr["mass_empty"]])[0]
        out["set"] = call(s.setReal, [vr["mass_empty"]], [before + 5.0])
        out["same"] = s.getReal([vr["mass_empty"]])[0] == before
        out["input"] = call(s.setReal, [vr["Tm"]], [321.0])
        out["step"] = call(s.doStep, 0.0, 0.02)
    ''')
    assert out["set"] == FMI_ERROR and out["same"]
    assert (out["input"], out["step"]) == (FMI_OK, FMI_OK)      # inputs still set, the instance goes on
    assert any("mass_empty" in m and "cannot be set" in m for m in errors(out))


@pytest.mark.parametrize("step", [0.0, -0.02, math.nan])
def test_non_positive_or_nan_step_is_refused_by_the_commander(built_fmus, step):
    [out] = host(built_fmus["AvoidanceCommander"], f'''
        s.setupExperiment(startTime=0.0); s.enterInitializationMode(); s.exitInitializationMode()
        out["bad"] = call(s.doStep, 0.0, float({str(step)!r}))
        out["good"] = call(s.doStep, 0.0, 0.02)
    ''')
    assert out["bad"] == FMI_ERROR and out["good"] == FMI_OK
    assert any("communication step" in m for m in errors(out))


@pytest.mark.parametrize("fmu_name", ["HelicopterPlant", "AvoidanceCommander", "BacksteppingController",
                                      "WindSource"])
def test_do_step_before_initialisation_is_a_clear_error(built_fmus, fmu_name):
    [out] = host(built_fmus[fmu_name], '''
        out["step"] = call(s.doStep, 0.0, 0.02)
    ''')
    assert out["step"] == FMI_ERROR
    [message] = errors(out)
    assert "not initialised" in message and "NoneType" not in message


def test_non_finite_input_fails_the_step_with_its_name_logged(built_fmus):
    """fmi2Error, not fmi2Discard: pythonfmu sets fmi2Terminated with every discard, and
    discard + terminated is a normal end of the simulation, which a NaN input is not."""
    [out] = host(built_fmus["HelicopterPlant"], '''
        s.setupExperiment(startTime=0.0); s.enterInitializationMode(); s.exitInitializationMode()
        s.setReal([vr["Tm"]], [float("nan")])
        out["step"] = call(s.doStep, 0.0, 0.02)
        out["terminated"] = bool(s.getBooleanStatus(3))          # fmi2Terminated
    ''')
    assert out["step"] == FMI_ERROR
    assert any("Tm" in message for message in errors(out))


def test_wrong_type_value_reference_is_an_error_not_a_fatal(built_fmus):
    [out] = host(built_fmus["AvoidanceCommander"], '''
        s.setupExperiment(startTime=0.0); s.enterInitializationMode()
        out["get"] = call(s.getInteger, [vr["x"]])                 # x is a Real
        out["exit"] = call(s.exitInitializationMode)
    ''')
    assert out["get"] == FMI_ERROR and out["exit"] == FMI_OK
    assert any("value reference" in m and "'x'" in m for m in errors(out))


def test_debug_logging_switch_still_filters_non_error_messages(built_fmus):
    """Only status >= warning bypasses the switch: the guard does not turn debug logging on
    (and a flight without problems logs nothing)."""
    [out] = host(built_fmus["HelicopterPlant"], '''
        s.setupExperiment(startTime=0.0); s.enterInitializationMode()
        s.setReal([vr["h0"]], [10.0])                              # in the air: no ground contact
        s.exitInitializationMode()
        for t in range(3):
            s.doStep(t * 0.02, 0.02)
    ''')
    assert out["log"] == []


def _used_parameters(cls):
    """The Real parameters of an FMU class that its defaults actually use (the commander's
    waypoint and obstacle slots beyond n_waypoints / n_obstacles are ignored by design)."""
    slave = cls(instance_name="probe")
    n_wp, n_ob = slave.values.get("n_waypoints"), slave.values.get("n_obstacles")
    names = []
    for var in cls.TABLE:
        if var.causality != "parameter" or var.fmi_type != "Real":
            continue
        if var.name.startswith("waypoint[") and int(var.name[9:var.name.index("]")]) >= n_wp:
            continue
        if var.name.startswith("obstacle[") and int(var.name[9:var.name.index("]")]) >= n_ob:
            continue
        names.append(var.name)
    return names


@pytest.mark.parametrize("fmu_name", ["HelicopterPlant", "AvoidanceCommander", "BacksteppingController"])
def test_every_parameter_has_a_finite_admissible_range(fmu_name):
    """1e300 and -1e300 are refused for every used Real parameter, by name, with fmi2Error
    (a logged error, no exception out of the callback)."""
    from fmus.build import slave_classes
    cls = slave_classes()[fmu_name]
    accepted = []
    for name in _used_parameters(cls):
        for value in (1e300, -1e300):
            slave = cls(instance_name="range")
            slave.enter_initialization_mode()
            slave.values[name] = value
            slave.exit_initialization_mode()
            logged = [m.msg for m in slave.log_queue if int(m.status) == FMI_ERROR]
            named = name.split(".")[0] if name.startswith("waypoint[") else name   # a waypoint is named whole
            if slave.mode != "failed" or not any(repr(named) in m for m in logged):
                accepted.append((name, value, logged[-1:] or slave.mode))
    assert accepted == []


def test_ground_contact_is_a_terminate_request_with_a_warning(built_fmus):
    """The plant below ground (no ground model): fmi2Discard with fmi2Terminated, FMI's request
    to end the simulation, and a warning line that reaches the host with logging off."""
    [out] = host(built_fmus["HelicopterPlant"], '''
        s.setupExperiment(startTime=0.0); s.enterInitializationMode()
        s.setReal([vr["h0"]], [0.01])
        s.exitInitializationMode()
        out["step"] = call(s.doStep, 0.0, 0.1)
        out["terminated"] = bool(s.getBooleanStatus(3))
    ''')
    assert out["step"] == FMI_DISCARD and out["terminated"]
    assert any(status == FMI_WARNING and "ground contact" in message for status, _, message in out["log"])


EXIT_SCRIPT = r'''
import sys
from orchestrator.cosim.fmu_instance import FmuInstance
for i in range(2):
    f = FmuInstance.load(sys.argv[1], f"p{i}")
    f.setup(0.0, 1.0, {"h0": 5.0})
    f.step(0.0, 0.02)
    f.close()
'''


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind (not counted as a pass)")
def test_process_exit_does_not_release_pythonfmus_state_twice(built_fmus, tmp_path):
    """pythonfmu 0.7 resets its static shared_ptr<PyState> in its library destructor after the
    static has been destroyed (a heap corruption at exit now and then); fmi2_guard.c releases
    it first at exit. valgrind sees the invalid read in finalizePythonInterpreter without it."""
    log = tmp_path / "valgrind.log"
    done = subprocess.run(["valgrind", f"--log-file={log}", sys.executable, "-c", EXIT_SCRIPT,
                           str(built_fmus["HelicopterPlant"])], capture_output=True, text=True, timeout=600,
                          env={**os.environ, "PYTHONMALLOC": "malloc"})
    assert done.returncode == 0, done.stderr[-2000:]
    assert "finalizePythonInterpreter" not in log.read_text()

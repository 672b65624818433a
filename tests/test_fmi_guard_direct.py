"""fmi2GetReal/fmi2SetReal/fmi2GetInteger through the guard's direct path to the Python slave (fmus/guard_python.h,
design.md section 11 "The FMI path") give what pythonfmu's own path gives: the same values, the
same statuses, the same log lines; across many different lists of value references (the guard
remembers four), after fmi2Reset (a new Python slave) and for refused references.

Each host runs in a fresh process (tests/fmi_host.py), once with the direct path and once with
``EPPO_GUARD_DIRECT=0`` (every call through pythonfmu), and the two results must be equal.
"""
from __future__ import annotations

import math

import pytest

from fmi_host import FMI_ERROR, FMI_OK, errors, fmi2_host_program, run_host

HOST = fmi2_host_program('    out["claimed"] = sys.modules["fmus.support"].CLAIMED\n')

# The controller: 16 inputs set in varied lists, stepped, 16 outputs read in varied lists (six
# different lists, so the guard's four remembered ones are replaced and found again).
CONTROLLER = '''
    ins = ["psi_cmd", "vh_cmd", "speed_cmd", "spray_on", "x", "y", "h", "vx", "vy", "vh",
           "phi", "theta", "psi", "p", "q", "r"]
    outs = ["Tm", "Tt", "delta_lon", "delta_lat", "Ixx_hat", "m_hat", "e_phi", "e_theta", "e_psi", "e_z",
            "e_vh", "e_speed", "e_heading"]
    s.setupExperiment(startTime=0.0); s.enterInitializationMode()
    out["init"] = s.getReal([vr[n] for n in outs])                 # outputs valid in initialisation mode
    s.exitInitializationMode()
    rows, ints = [], []
    for k in range(12):
        values = [0.3 + 0.01 * k, 0.2, 1.5 + 0.1 * k, 1.0, 5.0, -3.0, 10.0 + 0.01 * k, 1.2, -0.4, 0.05,
                  0.01, -0.02, 0.3, 0.001 * k, -0.002, 0.003]
        if k % 3 == 0:
            s.setReal([vr[n] for n in ins], values)
        elif k % 3 == 1:
            s.setReal([vr[n] for n in reversed(ins)], list(reversed(values)))
        else:
            s.setReal([vr[n] for n in ins[:8]], values[:8]); s.setReal([vr[n] for n in ins[8:]], values[8:])
        s.doStep(k * 0.02, 0.02)
        rows.append(s.getReal([vr[n] for n in outs]))
        rows.append(s.getReal([vr[outs[k % len(outs)]]]))
        rows.append(s.getReal([vr[n] for n in outs[::-1][:k + 1]]))
        ints.append(s.getInteger([vr["saturated"]] * (1 + k % 2)))  # fmi2GetInteger: direct path too
    out["rows"] = rows
    out["ints"] = ints
    out["bad_get_integer"] = call(s.getInteger, [vr["saturated"], vr["Tm"]])   # Tm is a Real
    out["inputs_back"] = s.getReal([vr[n] for n in ins])
    out["bad_get"] = call(s.getReal, [vr["Tm"], vr["saturated"]])    # saturated is an Integer
    out["bad_set"] = call(s.setReal, [vr["hm"]], [0.3])              # a fixed parameter, initialised
    out["good_after"] = s.getReal([vr["Tm"]])
'''

RESET = '''
    s.setupExperiment(startTime=0.0); s.enterInitializationMode()
    s.setReal([vr["h0"], vr["vx0"]], [12.0, 1.5])
    s.exitInitializationMode()
    out["before"] = s.getReal([vr["h"], vr["vx"]])
    s.doStep(0.0, 0.02)
    out["stepped"] = s.getReal([vr["h"], vr["vx"]])
    out["reset"] = call(s.reset)
    out["after_reset"] = s.getReal([vr["h0"], vr["vx0"]])         # the new slave's start values
    s.setupExperiment(startTime=0.0); s.enterInitializationMode()
    s.setReal([vr["h0"], vr["vx0"]], [7.0, -0.5])
    s.exitInitializationMode()
    out["again"] = s.getReal([vr["h"], vr["vx"]])
'''


def both(fmu, scenario, monkeypatch, cycles=1):
    """The host's results with the direct path and with every call through pythonfmu."""
    monkeypatch.delenv("EPPO_GUARD_DIRECT", raising=False)
    direct = run_host(HOST, fmu, scenario, cycles)
    monkeypatch.setenv("EPPO_GUARD_DIRECT", "0")
    plain = run_host(HOST, fmu, scenario, cycles)
    return direct, plain


def test_direct_path_gives_pythonfmus_values_statuses_and_log(built_fmus, monkeypatch):
    direct, plain = both(built_fmus["BacksteppingController"], CONTROLLER, monkeypatch, cycles=2)
    assert [d["claimed"] for d in direct] == [1, 2]                  # both instances went direct
    assert [p["claimed"] for p in plain] == [0, 0]
    for d, p in zip(direct, plain):
        assert {k: v for k, v in d.items() if k != "claimed"} == {k: v for k, v in p.items() if k != "claimed"}
        assert len(d["rows"]) == 36 and all(math.isfinite(v) for row in d["rows"] for v in row)
        assert len({tuple(row) for row in d["rows"][0::3]}) == 12    # the outputs move with the inputs
        assert d["rows"][0][0] > 10.0                                 # Tm carries the weight: not a default 0
        assert d["inputs_back"][2] == pytest.approx(1.5 + 0.1 * 11) and d["inputs_back"][5] == -3.0
        assert d["bad_get"] == FMI_ERROR and d["bad_set"] == FMI_ERROR and d["good_after"][0] > 10.0
        messages = errors(d)
        assert any("'saturated'" in m and "value reference" in m for m in messages), d["log"]
        assert any("hm" in m and "cannot be set" in m for m in messages), d["log"]
        assert [len(i) for i in d["ints"]] == [1, 2] * 6 and all(v in (0, 1) for i in d["ints"] for v in i)
        assert d["bad_get_integer"] == FMI_ERROR
        assert any("'Tm'" in m and "as Integer" in m for m in messages), d["log"]


def test_direct_path_follows_reset_to_the_new_slave(built_fmus, monkeypatch):
    direct, plain = both(built_fmus["HelicopterPlant"], RESET, monkeypatch)
    [d], [p] = direct, plain
    assert d["claimed"] == 2 and p["claimed"] == 0                   # claimed again after fmi2Reset
    assert {k: v for k, v in d.items() if k != "claimed"} == {k: v for k, v in p.items() if k != "claimed"}
    assert d["before"] == [12.0, 1.5] and d["stepped"] != d["before"]
    assert d["reset"] == FMI_OK and d["after_reset"] == [0.0, 0.0]
    assert d["again"] == [7.0, -0.5]
    assert d["log"] == []


def test_flight_through_the_fmus_is_the_same_bit_for_bit_either_path(built_fmus, tmp_path, monkeypatch):
    """A short paper flight on engine (b), in fresh processes, direct path and pythonfmu's."""
    import subprocess
    import sys
    code = ("import sys, numpy as np\n"
            "from orchestrator.bench import Setup, engine_call\n"
            "from fmus import support\n"
            f"r = engine_call('b', Setup({str(built_fmus['HelicopterPlant'].parent)!r}, '', 3.0))()\n"
            "np.save(sys.argv[1], r.data)\n"
            "print('CLAIMED', support.CLAIMED)\n")
    outputs = {}
    for mode in ("1", "0"):
        monkeypatch.setenv("EPPO_GUARD_DIRECT", mode)
        target = tmp_path / f"flight{mode}.npy"
        done = subprocess.run([sys.executable, "-c", code, str(target)], capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr[-3000:]
        claimed = int(done.stdout.split("CLAIMED")[-1])
        assert claimed == (3 if mode == "1" else 0)
        import numpy as np
        outputs[mode] = np.load(target)
    assert outputs["1"].shape == outputs["0"].shape and outputs["1"].shape[0] > 20
    assert (outputs["1"] == outputs["0"]).all()


# doStep's aftermath as pythonfmu 0.7 reports it: fmi2LastSuccessfulTime (NaN before a step, t + h
# after one done, t after one discarded) and fmi2Terminated (from the first discarded step on,
# also after fmi2Reset); the guard keeps them itself for its direct doStep.
STEP_STATUS = '''
    from ctypes import c_int, c_double, byref
    def status():
        flag, last = c_int(-1), c_double(-1.0)
        return [s.fmi2GetBooleanStatus(s.component, 3, byref(flag)), flag.value,
                s.fmi2GetRealStatus(s.component, 2, byref(last)), last.value]
    s.setupExperiment(startTime=0.0); s.enterInitializationMode(); s.exitInitializationMode()
    out["s0"] = status()
    out["good1"] = call(s.doStep, 0.0, 0.02); out["s1"] = status()
    out["bad"] = call(s.doStep, 0.02, 0.0); out["s2"] = status()
    out["good2"] = call(s.doStep, 0.02, 0.02); out["s3"] = status()
    out["reset"] = call(s.reset); out["s4"] = status()
'''

GROUND = '''
    from ctypes import c_int, c_double, byref
    def status():
        flag, last = c_int(-1), c_double(-1.0)
        return [s.fmi2GetBooleanStatus(s.component, 3, byref(flag)), flag.value,
                s.fmi2GetRealStatus(s.component, 2, byref(last)), last.value]
    s.setupExperiment(startTime=0.0); s.enterInitializationMode()
    s.setReal([vr["h0"], vr["vh0"]], [0.001, -1.0])            # touches the ground in the first step
    s.exitInitializationMode()
    out["step"] = call(s.doStep, 0.0, 0.02); out["s1"] = status()
    out["h"] = s.getReal([vr["h"]])
'''


def test_direct_do_step_keeps_pythonfmus_step_status(built_fmus, monkeypatch):
    direct, plain = both(built_fmus["AvoidanceCommander"], STEP_STATUS, monkeypatch)
    [d], [p] = direct, plain
    assert d["claimed"] == 2 and p["claimed"] == 0
    assert {k: v for k, v in d.items() if k != "claimed"} == {k: v for k, v in p.items() if k != "claimed"}
    assert math.isnan(d["s0"][3]) and d["s0"][:2] == [FMI_OK, 0]
    assert (d["good1"], d["bad"], d["good2"], d["reset"]) == (FMI_OK, FMI_ERROR, FMI_OK, FMI_OK)
    assert d["s1"] == [FMI_OK, 0, FMI_OK, 0.02]
    assert d["s2"] == [FMI_OK, 1, FMI_OK, 0.02]                    # the refused step: t, terminated
    assert d["s3"] == [FMI_OK, 1, FMI_OK, 0.04] and d["s4"] == d["s3"]
    assert any("communication step" in m for m in errors(d))


def test_direct_do_step_ground_contact_is_a_terminate_request(built_fmus, monkeypatch):
    direct, plain = both(built_fmus["HelicopterPlant"], GROUND, monkeypatch)
    [d], [p] = direct, plain
    assert d["claimed"] == 1
    assert {k: v for k, v in d.items() if k != "claimed"} == {k: v for k, v in p.items() if k != "claimed"}
    assert d["step"] == 2 and d["s1"] == [FMI_OK, 1, FMI_OK, 0.0] and d["h"][0] < 0.0   # fmi2Discard
    assert [status for status, _, _ in d["log"]] == [1] and "ground contact" in d["log"][0][2]

"""FmuInstance.set: start values in one fmi2SetXXX call per FMI type (design.md section 11), on a
plain pythonfmu FMU (no guard of ours: any tool's FMU), and its errors, which name the FMU, the
time and the variable."""
from pathlib import Path

import pytest
from fmpy.fmi1 import FMICallException
from pythonfmu import FmuBuilder

from orchestrator.cosim.fmu_instance import FAILED, FmuError, FmuInstance

FIXTURES = Path(__file__).resolve().parent / "fixture_fmus"


@pytest.fixture(scope="module")
def types_fmu(tmp_path_factory):
    out = tmp_path_factory.mktemp("types_fmu_set")
    return Path(FmuBuilder.build_FMU(FIXTURES / "eppo_test_types.py", dest=out))


def counted(inst):
    """Wrap the slave's setters; returns {kind: [list of value-reference lists]}."""
    calls = {}
    for kind in ("Real", "Integer", "Boolean", "String"):
        original = getattr(inst.slave, f"set{kind}")

        def wrapper(vrs, values, _kind=kind, _original=original):
            calls.setdefault(_kind, []).append(list(vrs))
            return _original(vrs, values)
        setattr(inst.slave, f"set{kind}", wrapper)
    return calls


def test_start_values_take_one_call_per_type_and_reach_the_fmu(types_fmu):
    inst = FmuInstance.load(types_fmu, "T")
    try:
        calls = counted(inst)
        inst.enter(0.0, 1.0)
        inst.set({"ru": 0.5, "iu": 2, "bu": True, "su": "q", "stop_at": 3.25, "mode_in": 4, "label": "L"}, 0.0)
        assert {k: len(v) for k, v in calls.items()} == {"Real": 1, "Integer": 1, "Boolean": 1, "String": 1}
        assert calls["Real"][0] == [inst.vr("ru"), inst.vr("stop_at")]          # in the given order
        assert calls["Integer"][0] == [inst.vr("iu"), inst.vr("mode_in")]
        inst.exit(0.0)
        assert inst.get_reals(["ru", "stop_at"]) == [0.5, 3.25]
        inst.step(0.0, 0.1)
        assert inst.get_reals(["r"]) == [pytest.approx(0.05, rel=1e-15)]
        assert inst.slave.getInteger([inst.vr("i"), inst.vr("mode")]) == [2, 4]
        assert inst.slave.getBoolean([inst.vr("b")]) == [True]
        assert inst.slave.getString([inst.vr("s")]) == [b"Lq"]
    finally:
        inst.close()


def test_an_unknown_name_is_refused_before_any_call(types_fmu):
    inst = FmuInstance.load(types_fmu, "T")
    try:
        calls = counted(inst)
        inst.enter(0.0, 1.0)
        with pytest.raises(KeyError, match=r"FMU 'T' .* has no variable 'nope'"):
            inst.set({"ru": 0.5, "nope": 1.0}, 0.0)
        assert calls == {}
    finally:
        inst.close()


@pytest.mark.parametrize("logged, named", [
    ("[logStatusError] TestTypes: stop_at must not be negative", "set stop_at (in one setReal call of 2 values)"),
    ("[logStatusError] TestTypes: a value is refused", "setReal of 2 values (ru, stop_at; the FMU's log names none"),
])
def test_a_failing_batch_names_the_fmu_the_time_and_the_variable_its_log_names(types_fmu, logged, named):
    """An FMU that refuses a value of a batch with fmi2Error (as one that checks its inputs in
    fmi2SetReal does: the refusal and its log line stand in for such an FMU's): the error names
    what the FMU's log of that call names; the call is not repeated (FMI 2.0: after fmi2Error
    only reset or free), and the instance is freed without fmi2Terminate."""
    inst = FmuInstance.load(types_fmu, "T")
    calls = []

    def refusing(vrs, values):
        calls.append(list(vrs))
        inst.log_lines.append(logged)
        raise FMICallException(function="fmi2SetReal", status=3)
    inst.slave.setReal = refusing
    try:
        inst.enter(0.0, 1.0)
        with pytest.raises(FmuError) as info:
            inst.set({"ru": 0.5, "stop_at": -1.0}, 0.25)
        text = str(info.value)
        assert text.startswith(f"FMU 'T': {named}") and "at t=0.25 s" in text and logged in text
        assert info.value.status == 3 and inst.state == FAILED
        assert len(calls) == 1                                    # not repeated variable by variable
    finally:
        inst.close()

"""The built BacksteppingController FMU: validation, agreement with the block, rollback, bad input."""
import math

import pytest
from fmpy.model_description import read_model_description
from fmpy.validation import validate_fmu

from eppo_blocks.controller.law import UC_NAMES, YC_NAMES, ControllerBlock, inputs_from
from eppo_blocks.controller.params import load_controller_params
from eppo_blocks.plant.dynamics import OUTPUT_NAMES, advance, plant_output
from eppo_blocks.plant.params import load_plant_params
from eppo_blocks.plant.trim import trim
from fmus.build import build_all
from fmus.eppo_controller_fmu import TABLE
from orchestrator.cosim.fmu_instance import FmuError, FmuInstance

STEP = 0.02
REAL_OUTPUTS = [n for n in YC_NAMES if n != "saturated"]


@pytest.fixture
def ctrl_fmu(built_fmus):
    return built_fmus["BacksteppingController"]


def commands_at(n: int) -> dict:
    t = n * STEP
    return dict(psi_cmd=0.5 if t >= 0.4 else 0.0, vh_cmd=0.8 if t >= 1.0 else 0.0,
                speed_cmd=2.0 if t >= 0.2 else 0.0, spray_on=1.0)


def measured(x, plant, cmd) -> dict:
    y = dict(zip(OUTPUT_NAMES, plant_output(0, x, None, plant)))
    return dict(zip(UC_NAMES, inputs_from(cmd, y)))


def get_outputs(inst, t):
    values = dict(zip(REAL_OUTPUTS, inst.get_reals(REAL_OUTPUTS, t)))
    values["saturated"] = inst.slave.getInteger([inst.vr("saturated")])[0]
    return values


def test_validates_clean_with_units_descriptions_and_the_contract_ports(ctrl_fmu):
    assert validate_fmu(str(ctrl_fmu)) == []
    md = read_model_description(str(ctrl_fmu))
    assert md.coSimulation.canGetAndSetFMUstate
    reals = [v for v in md.modelVariables if v.type == "Real"]
    assert all(v.unit for v in reals) and all(v.description for v in md.modelVariables)
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    assert inputs == ["psi_cmd", "vh_cmd", "speed_cmd", "spray_on", "x", "y", "h", "vx", "vy", "vh",
                      "phi", "theta", "psi", "p", "q", "r", "side_speed_cmd"]
    side = next(v for v in md.modelVariables if v.name == "side_speed_cmd")
    assert (side.type, side.unit, float(side.start)) == ("Real", "m/s", 0.0)   # start 0: the law as without it
    assert [u.variable.name for u in md.outputs] == ["Tm", "Tt", "delta_lon", "delta_lat", "Ixx_hat", "Iyy_hat",
                                                     "Izz_hat", "Ixz_hat", "m_hat", "e_phi", "e_theta", "e_psi",
                                                     "e_z", "e_vh", "e_speed", "e_heading", "saturated"]
    assert all(u.dependencies == [] for u in md.outputs)
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["saturated"].type == "Integer"
    assert by_name["Theta_55"].unit == "kg.s2/m2" and by_name["K2_p"].unit == "N.m.s/rad"
    assert by_name["hm"].causality == "parameter" and float(by_name["hm"].start) == 0.4377457
    assert {u.name for u in md.unitDefinitions} >= {"kg.m2.s2", "kg.s2", "kg.s2/m2", "N.s/m", "N.m.s/rad"}


def test_fmu_in_the_loop_reproduces_the_block_bit_for_bit(ctrl_fmu):
    plant, cp = load_plant_params("payload_10kg"), load_controller_params()
    start = trim(plant, h=3.0).x
    block = ControllerBlock(cp)
    fmu = FmuInstance.load(ctrl_fmu, "ctrl_vs_block")
    try:
        fmu.setup(0.0, 10.0, measured(start, plant, commands_at(0)))
        first = get_outputs(fmu, 0.0)
        assert first == block.outputs(measured(start, plant, commands_at(0)))   # published at initialisation
        x_block, x_fmu = start.copy(), start.copy()
        for n in range(150):
            t = n * STEP
            out_b = block.step(measured(x_block, plant, commands_at(n)), STEP)
            fmu.set(measured(x_fmu, plant, commands_at(n)), t)
            fmu.step(t, STEP)
            out_f = get_outputs(fmu, t)
            assert out_f == out_b, f"step {n}"
            u = lambda o: [o["Tm"], o["Tt"], o["delta_lon"], o["delta_lat"], 1.0, 0.0, 0.0, 0.0]
            x_block, x_fmu = advance(x_block, u(out_b), STEP, plant), advance(x_fmu, u(out_f), STEP, plant)
        assert out_b["m_hat"] != cp.gains.m_hat0 and out_b["e_psi"] != 0.0   # the run did exercise the law
    finally:
        fmu.close()


def test_rollback_with_fmu_state_is_bit_exact_including_the_estimates(ctrl_fmu):
    plant = load_plant_params("payload_10kg")
    x = trim(plant, h=3.0).x
    fmu = FmuInstance.load(ctrl_fmu, "rollback")
    try:
        fmu.setup(0.0, 10.0, measured(x, plant, commands_at(0)))
        for n in range(30):
            fmu.set(measured(x, plant, commands_at(n)), n * STEP)
            fmu.step(n * STEP, STEP)
        saved = fmu.slave.getFMUState()
        first = []
        for n in range(30, 60):
            fmu.set(measured(x, plant, commands_at(n)), n * STEP)
            fmu.step(n * STEP, STEP)
            first.append(get_outputs(fmu, n * STEP))
        fmu.slave.setFMUState(saved)
        again = []
        for n in range(30, 60):
            fmu.set(measured(x, plant, commands_at(n)), n * STEP)
            fmu.step(n * STEP, STEP)
            again.append(get_outputs(fmu, n * STEP))
        assert again == first
        # the internal state moved in between (a table-only state would not reproduce this)
        assert first[0]["m_hat"] != first[-1]["m_hat"] and first[0]["e_z"] != first[-1]["e_z"]
        fmu.slave.freeFMUState(saved)
    finally:
        fmu.close()


@pytest.mark.parametrize("start_values, named", [
    ({"K1_phi": 0.0}, "'K1_phi'"),
    ({"K2_vh": -250.0}, "'K2_vh'"),
    ({"Theta_12": 0.1}, "'Theta_12'"),
    ({"Theta_55": -2.0}, "'Theta'"),
    ({"m_hat0": 100.0}, "'m_hat0'"),
])
def test_bad_gains_fail_initialisation_naming_them(ctrl_fmu, start_values, named):
    fmu = FmuInstance.load(ctrl_fmu, "bad_gains")
    try:
        with pytest.raises(FmuError, match="exitInitializationMode") as info:
            fmu.setup(0.0, 10.0, start_values)
        assert any(named in line and "BacksteppingController" in line for line in info.value.log), info.value.log
        assert info.value.status == 3          # fmi2Error (fmus/fmi2_guard.c)
    finally:
        fmu.close()


def test_nan_input_fails_the_step_with_a_message(ctrl_fmu):
    plant = load_plant_params("payload_10kg")
    x = trim(plant, h=3.0).x
    fmu = FmuInstance.load(ctrl_fmu, "nan_input")
    try:
        fmu.setup(0.0, 10.0, measured(x, plant, commands_at(0)))
        fmu.step(0.0, STEP)
        fmu.set({"psi_cmd": math.nan}, STEP)
        with pytest.raises(FmuError, match=r"doStep failed at t=0.02 s") as info:
            fmu.step(STEP, STEP)
        assert any("'psi_cmd' is not finite" in line and "t=0.02" in line for line in info.value.log)
    finally:
        fmu.close()


def test_build_is_reproducible(tmp_path, ctrl_fmu):
    again = build_all(tmp_path, ["BacksteppingController"], log=lambda *_: None)[0]
    assert again.read_bytes() == ctrl_fmu.read_bytes()


def test_every_parameter_of_the_sets_is_an_fmu_parameter():
    params = {v.name for v in TABLE if v.causality == "parameter"}
    assert params == set(load_controller_params().flat())
    assert {"Theta_11", "Theta_15", "Theta_51", "Ixx_min", "m_max", "hm", "Cma", "CQ", "tau_flap"} <= params

"""Linear model against the nonlinear co-simulation of the HelicopterPlant and BacksteppingController
FMUs at the same operating point, within the stated tolerance."""
import numpy as np
import pytest

from eppo_blocks.controller.params import load_controller_params
from eppo_blocks.analysis.linear import OperatingPoint, bumpless_start, linear_response, linearize_loop, \
    plant_for, response_errors
from eppo_blocks.analysis.params import load_margin_settings
from orchestrator.cosim.fmu_engine import simulate_fmus
from orchestrator.studies.margins.analysis import crosscheck_commands, crosscheck_system, run_crosscheck

SETTINGS = load_margin_settings()
CP = load_controller_params()


@pytest.fixture(scope="module")
def fmu_dir(built_fmus):
    return built_fmus["HelicopterPlant"].parent


@pytest.fixture(scope="module")
def hover_check(fmu_dir):
    point = OperatingPoint(10.0, 0.0)
    loop = linearize_loop(None, CP, point)
    return loop, run_crosscheck(fmu_dir, point, SETTINGS, CP, loop)



def test_hover_step_matches_within_tolerance(hover_check):
    _, cc = hover_check
    assert cc.max_error_sampled <= SETTINGS.crosscheck_tolerance
    # the run really moves: the heading and climb offsets are followed, the roll reacts
    assert cc.nonlinear["psi"][-1] == pytest.approx(SETTINGS.crosscheck_psi_step, rel=0.02)
    assert cc.nonlinear["vh"][-1] == pytest.approx(SETTINGS.crosscheck_vh_step, rel=0.02)
    # the horizontal velocity moves, a little (seen: 2.9 mm/s; 32 mm/s while the inversion took the
    # empty airframe's hub heights, whose roll-moment bias the roll integral took up after the start;
    # 0.22 m/s before the cyclic was retuned to keep part of the rotor's rate damping)
    assert cc.errors_sampled["vy"]["excursion"] > 0.001
    # and the linear model follows it to a fraction of a mm/s (seen: 0.11 mm/s; 1.09 mm/s with the
    # empty airframe's hub heights in the inversion: design.md section 4.4)
    assert cc.errors_sampled["vx"]["max_abs_error"] < 3e-4



def test_level_flight_step_matches_within_tolerance(fmu_dir):
    point = OperatingPoint(10.0, SETTINGS.cruise_speed)
    cc = run_crosscheck(fmu_dir, point, SETTINGS, CP)
    # The linear model drops the second-order kinematic term of vy = V sin(psi) about (V0, 0):
    # vy - V0 psi ~ dV psi, here speed step x heading step = 0.2 x 0.05 = 0.01 m/s, which is 5 % of
    # a clean 0.2 m/s speed excursion -- the tolerance itself. Every other signal meets the
    # tolerance as is; vy meets it once dV psi (from the nonlinear run) is taken off.
    others = [e["relative_error"] for name, e in cc.errors_sampled.items() if name != "vy"]
    assert max(others) <= SETTINGS.crosscheck_tolerance
    nl, lin = cc.nonlinear, cc.sampled
    second_order = (nl["vx"] - nl["vx"][0]) * (nl["psi"] - nl["psi"][0])
    vy_error = np.max(np.abs(lin["vy"] - (nl["vy"] - second_order)))
    assert vy_error <= SETTINGS.crosscheck_tolerance * cc.errors_sampled["vy"]["excursion"]
    raw = cc.errors_sampled["vy"]["max_abs_error"]
    assert raw == pytest.approx(SETTINGS.crosscheck_speed_step * SETTINGS.crosscheck_psi_step, rel=0.15)
    speed = np.hypot(cc.nonlinear["vx"][-1], cc.nonlinear["vy"][-1])
    assert speed == pytest.approx(SETTINGS.cruise_speed + SETTINGS.crosscheck_speed_step, abs=0.02)


def test_the_check_can_fail_a_wrong_linear_model(hover_check):
    """The same comparison against the linear model of a master with a one-step delay on the
    commands (Jacobi) instead of the Gauss-Seidel one that ran: well outside the tolerance."""
    loop, cc = hover_check
    point = loop.point
    x_plant0, _, xc0 = bumpless_start(plant_for(point), CP, point)
    lr = linear_response(loop, cc.commands, x_plant0, xc0, SETTINGS.crosscheck_duration, SETTINGS.sample_period,
                         delay=SETTINGS.sample_period)
    n = len(cc.t)
    wrong = {k: v[:n] for k, v in {**lr.plant, **lr.actuators}.items()}
    errors = response_errors(cc.nonlinear, wrong)
    assert max(e["relative_error"] for e in errors.values()) > 2 * SETTINGS.crosscheck_tolerance


def test_crosscheck_system_is_plant_and_controller_with_frozen_estimates(fmu_dir):
    point = OperatingPoint(16.0, 0.0, mass_error=-0.2, inertia_error=0.3)
    commands = crosscheck_commands(point, SETTINGS)
    system = crosscheck_system(fmu_dir, point, SETTINGS, CP, commands)
    assert [c.name for c in system.components] == ["Plant", "Controller"]
    assert system.order == ("Controller", "Plant") and system.method == "gauss-seidel"
    ctrl = system.component("Controller").parameters
    assert ctrl["adapt"] == 0.0 and ctrl["psi_cmd"] == commands[0] and ctrl["vh_cmd"] == commands[1]
    lam = point.estimates(plant_for(point))
    assert ctrl["m_hat0"] == pytest.approx(lam[4]) and ctrl["Ixx_hat0"] == pytest.approx(lam[0])
    res = simulate_fmus(system.__class__(**{**system.__dict__, "stop_time": 1.0}))
    assert np.all(res["Controller.m_hat"] == lam[4])           # frozen: adaptation off
    assert np.all(res["Controller.Ixx_hat"] == pytest.approx(lam[0]))

"""V2 along the closed loop of the design model (constant true parameters): non-increasing, and
V2' = -(delta1' K1 delta1 + delta2' K2 delta2) while the projection is idle (backstepping docstring).

The design model (rigid body driven by tau, eppo_blocks.controller.closed_loop.design_model_rates)
is written with numpy's cross product, not with the regressor: a wrong regressor, Omega_d', cross
term or adaptive law breaks the identity. The full plant adds what the argument leaves out
(flapping lag, hub-height mismatch, drag, sampling): there V2 only has to fall overall.
"""
import numpy as np
import pytest

from eppo_blocks.controller.backstepping import adaptation_rate, lyapunov_V2
from eppo_blocks.controller.law import IXC, control_law, inputs_from
from eppo_blocks.controller.closed_loop import (DESIGN_COMMANDS, DESIGN_S0, DESIGN_STATE_NAMES, simulate,
                                                simulate_design_model, step_commands, true_lambda)
from eppo_blocks.controller.params import ControllerParams, load_controller_params
from eppo_blocks.plant.params import load_plant_params

DT = 0.002
LAMBDA_TRUE = np.array([2.64, 4.61, 3.56, 0.02, 47.0])
CLIMB = dict(DESIGN_COMMANDS, vh_cmd=1.5)


def with_gains(cp, **changes):
    flat = cp.flat()
    flat.update(changes)
    return ControllerParams.from_flat(flat, "test")


@pytest.fixture(scope="module")
def coupled_theta():
    # A full symmetric positive-definite Theta (inertia-mass cross terms) and estimates off truth.
    cp = load_controller_params()
    return with_gains(cp, Theta_15=0.2, Theta_51=0.2, Theta_12=0.1, Theta_21=0.1, Theta_34=0.05, Theta_43=0.05,
                      Ixx_hat0=3.2, Iyy_hat0=4.0, Izz_hat0=3.0, Ixz_hat0=-0.1, m_hat0=52.0)


@pytest.fixture(scope="module")
def design_run(coupled_theta):
    return simulate_design_model(coupled_theta, LAMBDA_TRUE, DESIGN_COMMANDS, DESIGN_S0, 6.0, dt=DT)


def test_v2_is_non_increasing_on_the_design_model(design_run, coupled_theta):
    V = design_run.V2
    steps = np.diff(V)
    assert np.all(steps <= 1e-12 * V[0]), f"largest increase {steps.max():.3e}"
    # The tracking part goes to zero; the parameter part need not (no persistent excitation).
    tilde = design_run.xc[-1, IXC["Ixx_hat"]:] - LAMBDA_TRUE
    tracking_end = V[-1] - 0.5 * tilde @ coupled_theta.Theta_inv @ tilde
    assert tracking_end < 1e-3 * V[0]


def test_v2_rate_equals_minus_the_dissipation(design_run, coupled_theta):
    V, D = design_run.V2, design_run.dissipation
    rate = (V[2:] - V[:-2]) / (2 * DT)                 # central differences, O(DT^2)
    # Seen here: 7.7e-5 x max(D); without the -Gamma^T delta1 term 1.4e-3, with a sign error in
    # the Ixz column of the N row 5.5e-4.
    assert np.max(np.abs(rate + D[1:-1])) <= 1.5e-4 * np.max(D)
    # ... and the projection was idle (the estimates stayed inside their box).
    lam = design_run.xc[:, IXC["Ixx_hat"]:]
    assert np.all(lam > coupled_theta.lambda_min) and np.all(lam < coupled_theta.lambda_max)


def test_the_estimates_move_the_mass_toward_the_truth(design_run):
    m_hat = design_run.xc[:, IXC["m_hat"]]
    assert abs(m_hat[-1] - 47.0) < 0.1 * abs(m_hat[0] - 47.0)


def test_v2_non_increasing_while_the_projection_acts(coupled_theta):
    # m_hat starts on its upper bound, just above the truth; the climb command makes the vertical
    # speed lag (delta2_z < 0), so the law pushes m_hat further up, out of the box.
    cp = with_gains(coupled_theta, m_max=47.01, m_hat0=47.01)
    run = simulate_design_model(cp, LAMBDA_TRUE, CLIMB, DESIGN_S0, 3.0, dt=DT)
    steps = np.diff(run.V2)
    assert np.all(steps <= 1e-12 * run.V2[0]), f"largest increase {steps.max():.3e}"
    # the projection did act: unprojected m_hat' < 0 on the bound at some sample
    pushed = 0
    for s, xc in zip(run.states[::5], run.xc[::5]):
        law = control_law(xc, _uc(s), cp)
        raw = -cp.Theta @ (law.terms.Y.T @ law.terms.delta2)
        if xc[IXC["m_hat"]] >= cp.gains.m_max and raw[4] > 0:
            pushed += 1
            assert adaptation_rate(law.terms, xc[IXC["Ixx_hat"]:], cp.lambda_min, cp.lambda_max, cp.Theta)[4] <= 0
    assert pushed > 0


def _uc(s):
    meas = dict(zip(DESIGN_STATE_NAMES, s), x=0.0, y=0.0)
    return inputs_from(CLIMB, meas)


def test_v2_falls_overall_on_the_full_plant():
    # Not monotone there (flapping lag etc.), but the closed loop still dissipates.
    plant = load_plant_params("payload_10kg")
    cp = load_controller_params()
    run = simulate(plant, cp, step_commands("psi_cmd", 0.5, 1.0, vh_cmd=0.5, speed_cmd=1.0), 8.0)
    V = np.array([lyapunov_V2(r.terms.delta1, r.terms.delta2, xc[IXC["xi_phi"]:IXC["xi_z"] + 1],
                              xc[IXC["Ixx_hat"]:], lam, cp.Ki, cp.Theta_inv)
                  for xc, uc, lam in zip(run.xc, run.uc, run.true_lambda) for r in [control_law(xc, uc, cp)]])
    assert np.all(run.true_lambda == true_lambda(plant))       # no spraying: constant parameters
    assert V[-1] < 0.1 * V[0]


def kept_rotor_damping(cp, m):
    """D = (1 - c) te diag(k_b, k_a, 0, 0), k = hm Tm + C at the hover thrust Tm = m g: the rate
    damping step 3 leaves to the rotor (eppo_blocks.controller.rotor_inversion; rate_cancellation c)."""
    n = cp.nominal
    Tm = m * n.gravity
    kept = (1.0 - cp.gains.rate_cancellation) * n.tau_flap
    return np.array([kept * (n.hm * Tm + n.Cmb), kept * (n.hm * Tm + n.Cma), 0.0, 0.0])


def test_kept_rotor_damping_only_adds_dissipation(coupled_theta, monkeypatch):
    """The design model's rotor delivers tau_d - D delta2 (quasi-steady flapping with the cyclic of
    step 3, first order): V2' = -(delta1' K1 delta1 + delta2' (K2 + D) delta2) (backstepping docstring)."""
    import dataclasses
    import eppo_blocks.controller.law as controller
    D = kept_rotor_damping(coupled_theta, LAMBDA_TRUE[4])
    assert D[0] > 100.0 and D[1] > 100.0          # ~150 N m s/rad: most of the rotor's k te is kept
    law = controller.control_law

    def damped_law(xc, uc, params):
        out = law(xc, uc, params)
        terms = dataclasses.replace(out.terms, tau_d=out.terms.tau_d - D * out.terms.delta2)
        return dataclasses.replace(out, terms=terms)

    monkeypatch.setattr(controller, "control_law", damped_law)
    # D / Ixx ~ 55 1/s: a fast mode, hence a finer step and a fourth-order difference for V2'
    dt = DT / 4
    run = simulate_design_model(coupled_theta, LAMBDA_TRUE, DESIGN_COMMANDS, DESIGN_S0, 1.0, dt=dt)
    monkeypatch.undo()
    V = run.V2
    assert np.all(np.diff(V) <= 1e-12 * V[0])
    d1d2 = [(r.terms.delta1, r.terms.delta2) for s, xc in zip(run.states, run.xc)
            for r in [control_law(xc, _uc_design(s), coupled_theta)]]
    dissipation = np.array([d1 @ (coupled_theta.K1 * d1) + d2 @ ((coupled_theta.K2 + D) * d2) for d1, d2 in d1d2])
    rate = (V[:-4] - 8 * V[1:-3] + 8 * V[3:-1] - V[4:]) / (12 * dt)      # O(dt^4)
    assert np.max(np.abs(rate + dissipation[2:-2])) <= 1.5e-4 * np.max(dissipation)
    # ... and the D term is a real part of it (the identity with K2 alone is far off)
    without = np.array([d1 @ (coupled_theta.K1 * d1) + d2 @ (coupled_theta.K2 * d2) for d1, d2 in d1d2])
    assert np.max(np.abs(rate + without[2:-2])) > 10 * 1.5e-4 * np.max(dissipation)


def _uc_design(s):
    meas = dict(zip(DESIGN_STATE_NAMES, s), x=0.0, y=0.0)
    return inputs_from(DESIGN_COMMANDS, meas)

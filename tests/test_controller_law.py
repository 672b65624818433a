"""Pieces of the control law checked against independent computations (plant model, numpy, QP)."""
import dataclasses
import math

import numpy as np
import pytest
from scipy.optimize import minimize

from eppo_blocks.controller.backstepping import (gamma_inverse, gamma_inverse_rate, gamma_matrix, mass_matrix,
                                      project_to_tangent_cone, regressor)
from eppo_blocks.controller.law import (IUC, IXC, UC_NAMES, XC_NAMES, YC_NAMES, ControllerBlock, inputs_from,
                                    ControllerInputError, control_law, controller_output, controller_update,
                                    initial_controller_state)
from eppo_blocks.controller.params import ControllerParams, load_controller_params, nominal_from_plant_sets
from eppo_blocks.controller.outer_loop import hover_tilt_feedforward, loaded_hub_heights
from eppo_blocks.plant.dynamics import initial_state, plant_output
from eppo_blocks.plant.params import load_plant_params
from eppo_blocks.controller.rotor_inversion import cyclic_from_flapping, inversion_rates, invert_forces_moments, rotor_commands
from eppo_blocks.plant.trim import trim

from plant_reference import forces_moments, rotation


@pytest.fixture(scope="module")
def cp():
    return load_controller_params()


def test_regressor_reproduces_the_rigid_body_equations():
    rng = np.random.default_rng(20160202)
    for _ in range(50):
        Ixx, Iyy, Izz = rng.uniform(1.0, 6.0, 3)
        Ixz = rng.uniform(-0.5, 0.5)
        m = rng.uniform(30.0, 70.0)
        w, a = rng.normal(size=3), rng.normal(size=3)
        vh, av = rng.normal(), rng.normal()
        J = np.array([[Ixx, 0, -Ixz], [0, Iyy, 0], [-Ixz, 0, Izz]])
        expected = np.concatenate((J @ a + np.cross(w, J @ w), [m * (av + 9.80665)]))
        Y = regressor(np.array([*w, vh]), np.array([*a, av]), 9.80665)
        np.testing.assert_allclose(Y @ np.array([Ixx, Iyy, Izz, Ixz, m]), expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(mass_matrix(np.array([Ixx, Iyy, Izz, Ixz, m]))[:3, :3], J)


def test_gamma_is_the_euler_rate_matrix_and_its_inverse_and_rate_are_right():
    rng = np.random.default_rng(7)
    for _ in range(20):
        phi, theta = rng.uniform(-0.6, 0.6, 2)
        G, Gi = gamma_matrix(phi, theta), gamma_inverse(phi, theta)
        np.testing.assert_allclose(Gi @ G, np.eye(4), atol=1e-12)
        # Euler rates of ZYX angles, hand-written: phi' = p + (q s + r c) tan(theta), ...
        p, q, r = rng.normal(size=3)
        sf, cf = math.sin(phi), math.cos(phi)
        rates = G @ np.array([p, q, r, 0.7])
        np.testing.assert_allclose(rates, [p + (q * sf + r * cf) * math.tan(theta), q * cf - r * sf,
                                           (q * sf + r * cf) / math.cos(theta), 0.7], atol=1e-12)
        dphi, dtheta, eps = rng.normal(), rng.normal(), 1e-6
        numeric = (gamma_inverse(phi + eps * dphi, theta + eps * dtheta)
                   - gamma_inverse(phi - eps * dphi, theta - eps * dtheta)) / (2 * eps)
        np.testing.assert_allclose(gamma_inverse_rate(phi, theta, dphi, dtheta), numeric, atol=1e-8)


def _empty_plant_without_drag():
    p = load_plant_params(0.0)                      # no payload: the plant's hub heights are the nominal ones
    air = dataclasses.replace(p.airframe, S_fus_x=0.0, S_fus_y=0.0, S_fus_z=0.0)
    return dataclasses.replace(p, airframe=air)


@pytest.mark.parametrize("phi, theta, tau", [
    (0.0, 0.0, (0.0, 0.0, 0.0, 400.0)),
    (-0.07, 0.02, (3.0, -5.0, 2.0, 520.0)),
    (0.3, -0.25, (-20.0, 30.0, -15.0, 450.0)),
])
def test_inversion_produces_tau_d_in_the_plant_model(cp, phi, theta, tau):
    plant = _empty_plant_without_drag()
    Tm, Tt, a, b = invert_forces_moments(np.array(tau), phi, theta, cp.nominal, int(cp.gains.inversion_iterations))
    assert abs(a) < 0.1 and abs(b) < 0.1
    x = initial_state(plant, phi=phi, theta=theta, a_flap=a, b_flap=b)
    (X, Y, Z), (L, M, N) = forces_moments(x, [Tm, Tt, 0, 0, 0, 0, 0, 0], plant)
    R = rotation(phi, theta, 0.0)
    Fz_up = -(R @ np.array([X, Y, Z]))[2]
    scale = max(abs(v) for v in tau)
    np.testing.assert_allclose([L, M, N, Fz_up], tau, rtol=0, atol=1e-6 * scale)


@pytest.mark.parametrize("airframe_set, payload, changes, phi, theta, tau", [
    ("x-cell", 10.0, {}, -0.07, 0.02, (3.0, -5.0, 2.0, 520.0)),
    ("x-cell", 13.0, {"xm": 0.03, "ym": -0.02, "tank_offset": 0.35}, 0.12, -0.08, (-9.0, 7.0, -4.0, 610.0)),
    ("r50", 16.0, {"xm": -0.02, "ym": 0.015}, -0.05, 0.04, (12.0, -6.0, 5.0, 850.0)),
])
def test_inversion_with_the_loaded_hub_heights_produces_tau_d_in_the_loaded_plant(airframe_set, payload, changes,
                                                                                  phi, theta, tau):
    """With a payload the plant's hubs sit above the loaded CG (design.md section 2.4); the inversion
    at the hub heights of loaded_hub_heights(m) gives the plant's moments, the empty airframe's miss."""
    plant, cp = _airframe_and_controller(airframe_set, payload, **changes)
    plant = dataclasses.replace(plant, airframe=dataclasses.replace(plant.airframe, S_fus_x=0.0, S_fus_y=0.0,
                                                                    S_fus_z=0.0))
    m = plant.airframe.mass_empty + payload
    iterations = int(cp.gains.inversion_iterations)
    R = rotation(phi, theta, 0.0)
    scale = max(abs(v) for v in tau)

    def produced(hub_heights):
        Tm, Tt, a, b = invert_forces_moments(np.array(tau), phi, theta, cp.nominal, iterations,
                                             hub_heights=hub_heights)
        x = initial_state(plant, phi=phi, theta=theta, a_flap=a, b_flap=b)
        (X, Y, Z), (L, M, N) = forces_moments(x, [Tm, Tt, 0, 0, 0, 0, 0, 0], plant)
        return np.array([L, M, N, -(R @ np.array([X, Y, Z]))[2]])

    np.testing.assert_allclose(produced(loaded_hub_heights(m, cp.nominal)), tau, rtol=0, atol=1e-6 * scale)
    assert np.max(np.abs(produced(None) - np.array(tau))) > 0.1        # the empty airframe's heights: N m off


def test_cyclic_solves_the_steady_flapping_equations(cp):
    nominal = dataclasses.replace(cp.nominal, A_lat=0.3, B_lon=-0.4)    # with cross terms
    inv = np.linalg.inv([[nominal.A_lon, nominal.A_lat], [nominal.B_lon, nominal.B_lat]])
    a_d, b_d, p, q = 0.05, -0.03, 0.2, -0.4
    lon, lat = cyclic_from_flapping(a_d, b_d, p, q, nominal, inv)
    te = nominal.tau_flap
    # te a' = -a - te q + A_lon dlon + A_lat dlat = 0 at a = a_d (design.md section 2), same for b.
    assert -a_d - te * q + nominal.A_lon * lon + nominal.A_lat * lat == pytest.approx(0.0, abs=1e-15)
    assert -b_d - te * p + nominal.B_lon * lon + nominal.B_lat * lat == pytest.approx(0.0, abs=1e-15)


def test_inversion_rates_blend_the_measured_and_desired_rates():
    # c = 1: the paper's eq. 34 (measured rates); c = 0: the desired rates; between, the blend.
    assert inversion_rates(0.2, -0.4, 0.05, 0.1, 1.0) == (0.2, -0.4)
    assert inversion_rates(0.2, -0.4, 0.05, 0.1, 0.0) == (0.05, 0.1)
    p, q = inversion_rates(0.2, -0.4, 0.05, 0.1, 0.25)
    assert p == pytest.approx(0.25 * 0.2 + 0.75 * 0.05, abs=1e-15)
    assert q == pytest.approx(0.25 * -0.4 + 0.75 * 0.1, abs=1e-15)


def test_steady_flap_keeps_the_uncancelled_rate_damping(cp):
    """With the cyclic of step 3 at rate_cancellation c, the steady flap of the plant's model
    (te a' = -a - te q + A delta = 0) is a_d - (1 - c) te (q - q_d): the rotor damps the rate error."""
    nominal = dataclasses.replace(cp.nominal, A_lat=0.3, B_lon=-0.4)
    inv = np.linalg.inv([[nominal.A_lon, nominal.A_lat], [nominal.B_lon, nominal.B_lat]])
    a_d, b_d, p, q, p_d, q_d, c = 0.05, -0.03, 0.2, -0.4, 0.05, 0.1, 0.15
    lon, lat = cyclic_from_flapping(a_d, b_d, *inversion_rates(p, q, p_d, q_d, c), nominal, inv)
    te = nominal.tau_flap
    a_ss = -te * q + nominal.A_lon * lon + nominal.A_lat * lat
    b_ss = -te * p + nominal.B_lon * lon + nominal.B_lat * lat
    assert a_ss == pytest.approx(a_d - 0.85 * te * (q - q_d), abs=1e-15)
    assert b_ss == pytest.approx(b_d - 0.85 * te * (p - p_d), abs=1e-15)


def test_saturation_is_reported(cp):
    big = rotor_commands(np.array([0.0, 0.0, 0.0, 5000.0]), 0.0, 0.0, 0.0, 0.0, cp.nominal, cp.flap_matrix_inv, 4)
    assert big.Tm == cp.nominal.Tm_max and big.saturated
    tilt = rotor_commands(np.array([900.0, 0.0, 0.0, 460.0]), 0.0, 0.0, 0.0, 0.0, cp.nominal, cp.flap_matrix_inv, 4)
    assert abs(tilt.b_d) == cp.nominal.flap_max and tilt.saturated
    calm = rotor_commands(np.array([0.0, 0.0, 0.0, 460.0]), 0.0, 0.0, 0.0, 0.0, cp.nominal, cp.flap_matrix_inv, 4)
    assert not calm.saturated


def _airframe_and_controller(airframe_set: str, payload: float, **airframe_changes):
    """Plant parameters and the controller's parameters (nominal model from the same, possibly changed, airframe)."""
    sfx = "" if airframe_set == "x-cell" else "_" + airframe_set
    files = dict(airframe="airframe" + sfx, aero="aero" + sfx, limits="limits" + sfx)
    plant = load_plant_params(payload, **files)
    if airframe_changes:
        plant = dataclasses.replace(plant, airframe=dataclasses.replace(plant.airframe, **airframe_changes))
    gains = load_controller_params("controller_gains" + sfx, **files).gains
    return plant, ControllerParams(nominal_from_plant_sets(plant.airframe, plant.limits, plant.spray, plant.aero), gains)


@pytest.mark.parametrize("airframe_set, payload, changes", [
    ("x-cell", 10.0, {}), ("x-cell", 16.0, {}), ("x-cell", 0.0, {}), ("r50", 10.0, {}), ("r50", 16.0, {}),
    # hub off the CG vertical and a lower tank: the hover trim then pitches and banks further
    ("x-cell", 13.0, {"xm": 0.03, "ym": -0.02, "tank_offset": 0.35}),
    ("r50", 4.0, {"xm": -0.02, "ym": 0.015}),
])
def test_hover_tilt_feedforward_is_the_plants_hover_trim(airframe_set, payload, changes):
    """The feed-forward is the hover trim of the nominal model with the loaded hub heights, so at the
    true mass it is the plant's trim (solved independently by Newton, eppo_blocks.plant.trim) to
    the fixed-point sweeps' precision: the velocity integral holds nothing at hover."""
    plant, cp = _airframe_and_controller(airframe_set, payload, **changes)
    point = trim(plant, h=3.0)
    m = plant.airframe.mass_empty + payload
    phi_ff, theta_ff = hover_tilt_feedforward(m, cp.nominal)
    assert phi_ff == pytest.approx(point.x[6], abs=1e-9)
    assert theta_ff == pytest.approx(point.x[7], abs=1e-9)
    assert point.x[6] < -0.05                # a real bias (about -4 deg) that the feed-forward removes
    if changes.get("xm"):
        assert abs(point.x[7]) > 1e-3        # the hub offset pitches the trim: theta_ff is exercised
    # the empty airframe's hub heights (the nominal model before the loaded CG) miss the trim with a payload
    hm, ht = loaded_hub_heights(m, cp.nominal)
    assert hm - cp.nominal.hm == pytest.approx(payload * plant.airframe.tank_offset / m, rel=1e-12)
    assert ht - cp.nominal.ht == pytest.approx(hm - cp.nominal.hm, rel=1e-12)
    if payload > 0.0:
        empty_cg = dataclasses.replace(cp.nominal, tank_offset=0.0)
        assert abs(hover_tilt_feedforward(m, empty_cg)[0] - point.x[6]) > 1e-3


@pytest.mark.parametrize("airframe_set, payload, changes", [
    ("x-cell", 13.0, {"xm": 0.03, "ym": -0.02}),
    ("r50", 4.0, {"xm": -0.02, "ym": 0.015}),
])
def test_law_demands_the_plants_trim_tilt_at_its_hover_trim(airframe_set, payload, changes):
    """With the hub off the CG vertical the trim pitches (theta != 0): the control law at the plant's
    own hover trim state, eta = 0 and no velocity error demands exactly that trim's bank and pitch,
    so the sign with which theta_ff enters theta_c (design.md section 4.1) is checked in the law."""
    plant, cp = _airframe_and_controller(airframe_set, payload, **changes)
    point = trim(plant, h=3.0)
    assert abs(point.x[7]) > 1e-3 and abs(point.x[6]) > 0.05      # both tilts are real biases
    uc = _uc_at(point, plant, psi_cmd=float(point.x[8]))
    assert uc[IUC["vx"]] == uc[IUC["vy"]] == 0.0                   # zero velocity error at speed_cmd = 0
    xc = initial_controller_state(uc, cp)
    xc[IXC["m_hat"]] = plant.airframe.mass_empty + payload
    assert xc[IXC["eta_x"]] == xc[IXC["eta_y"]] == 0.0
    res = control_law(xc, uc, cp)
    assert res.theta_c == pytest.approx(point.x[7], abs=1e-9)
    assert res.phi_c == pytest.approx(point.x[6], abs=1e-9)


def _uc_at(point, plant, **commands):
    y = dict(zip(("x", "y", "h", "vx", "vy", "vh", "phi", "theta", "psi", "p", "q", "r"),
                 plant_output(0, point.x, point.u, plant)))
    base = dict(psi_cmd=0.0, vh_cmd=0.0, speed_cmd=0.0, spray_on=0.0)
    base.update(commands)
    return inputs_from(base, y)


def test_law_at_hover_trim_with_true_estimates_gives_the_trim_thrusts(cp):
    plant = load_plant_params("payload_10kg")
    point = trim(plant, h=3.0)
    uc = _uc_at(point, plant)
    xc = initial_controller_state(uc, cp)
    xc[IXC["m_hat"]] = 47.0
    out = dict(zip(YC_NAMES, controller_output(0.0, xc, uc, cp)))
    assert out["Tm"] == pytest.approx(point.u[0], rel=2e-3)
    assert out["Tt"] == pytest.approx(point.u[1], rel=2e-3)
    assert out["delta_lon"] == pytest.approx(0.0, abs=1e-4)
    assert all(out[e] == 0.0 for e in ("e_phi", "e_theta", "e_psi", "e_z", "e_vh", "e_speed", "e_heading"))
    assert out["saturated"] == 0.0


def test_heading_error_is_wrapped_and_psi_integrated(cp):
    plant = load_plant_params("payload_10kg")
    point = trim(plant, h=3.0)
    uc = _uc_at(point, plant, psi_cmd=0.1)
    uc[IUC["psi"]] = 2 * math.pi + 0.1              # two full turns later, same heading
    xc = initial_controller_state(uc, cp)
    out = dict(zip(YC_NAMES, controller_output(0, xc, uc, cp)))
    assert out["e_heading"] == pytest.approx(0.0, abs=1e-12) and out["e_psi"] == 0.0
    # From psi = +3.1 to psi_cmd = -3.1: the short way is through +pi (psi_d'' > 0).
    uc = _uc_at(point, plant, psi_cmd=-3.1)
    uc[IUC["psi"]] = 3.1
    rate = controller_update(0, initial_controller_state(uc, cp), uc, cp)
    assert rate[IXC["psi_d_rate"]] > 0
    out = dict(zip(YC_NAMES, controller_output(0, initial_controller_state(uc, cp), uc, cp)))
    assert out["e_heading"] == pytest.approx(6.2 - 2 * math.pi, abs=1e-12)     # wrap(3.1 - (-3.1))


def test_projection_with_diagonal_theta_zeroes_the_outward_components():
    lo, hi = np.zeros(5), np.ones(5)
    lam = np.array([0.5, 1.0, 0.0, 0.5, 1.0])       # Iyy and m at upper bounds, Izz at its lower bound
    theta = np.diag([1.0, 2.0, 3.0, 4.0, 5.0])
    u = np.array([0.3, 0.7, -0.2, -0.1, -0.4])      # Iyy pushes out, Izz pushes out, m pushes back in
    np.testing.assert_array_equal(project_to_tangent_cone(u, lam, lo, hi, theta), [0.3, 0.0, 0.0, -0.1, -0.4])
    inside = np.array([0.5] * 5)
    np.testing.assert_array_equal(project_to_tangent_cone(u, inside, lo, hi, theta), u)


def test_projection_is_the_theta_inverse_metric_projection_onto_the_tangent_cone():
    rng = np.random.default_rng(4)
    lo, hi = np.zeros(5), np.ones(5)
    for _ in range(60):
        A = rng.normal(size=(5, 5))
        theta = A @ A.T + 0.2 * np.eye(5)
        P = np.linalg.inv(theta)
        lam = rng.uniform(0.1, 0.9, 5)
        lam[rng.random(5) < 0.4] = 1.0
        lam[rng.random(5) < 0.3] = 0.0
        side = np.where(lam >= 1.0, 1.0, np.where(lam <= 0.0, -1.0, 0.0))
        u = rng.normal(size=5)
        v = project_to_tangent_cone(u, lam, lo, hi, theta)
        assert np.all(side * v <= 1e-12)                          # v lies in the tangent cone
        assert abs((u - v) @ P @ v) <= 1e-9 * (1 + u @ P @ u)     # orthogonality of a cone projection
        cons = [{"type": "ineq", "fun": (lambda z, i=i: -side[i] * z[i])} for i in range(5) if side[i]]
        best = minimize(lambda z: (z - u) @ P @ (z - u), u * 0, constraints=cons, method="SLSQP",
                        options=dict(ftol=1e-14, maxiter=500))
        assert (v - u) @ P @ (v - u) <= best.fun + 1e-8           # no feasible point is closer
        for _ in range(5):                                        # the Lyapunov inequality of the docstring
            w = rng.normal(size=5)
            w = np.where(side * w > 0, -w, w)
            assert (u - v) @ P @ (w - v) <= 1e-9


def test_adaptation_switch_and_spray_feedforward(cp):
    plant = load_plant_params("payload_10kg")
    point = trim(plant, h=3.0)
    uc = _uc_at(point, plant, vh_cmd=0.5, spray_on=1.0)
    uc[IUC["q"]] = 0.3
    xc = initial_controller_state(uc, cp)
    lam = slice(IXC["Ixx_hat"], IXC["m_hat"] + 1)
    on = controller_update(0, xc, uc, {"controller": cp})[lam]
    off = controller_update(0, xc, uc, {"controller": cp, "adapt": 0})[lam]
    assert np.any(on[:4] != 0.0)
    assert list(off[:4]) == [0.0, 0.0, 0.0, 0.0]
    assert off[4] == pytest.approx(-0.8 / 60.0, rel=1e-12)        # 800 mL/min at 1 kg/L
    no_ff = cp.replace_gains(spray_feedforward=0.0)
    assert controller_update(0, xc, uc, {"controller": no_ff, "adapt": 0})[IXC["m_hat"]] == 0.0
    at_floor = xc.copy()
    at_floor[IXC["m_hat"]] = cp.gains.m_min
    assert controller_update(0, at_floor, uc, {"controller": cp, "adapt": 0})[IXC["m_hat"]] == 0.0


def test_block_step_is_euler_of_the_update_and_clips_the_estimates(cp):
    plant = load_plant_params("payload_10kg")
    point = trim(plant, h=3.0)
    uc = _uc_at(point, plant, vh_cmd=1.0, psi_cmd=0.3)
    block = ControllerBlock(cp)
    first = block.outputs(uc)
    assert block.state is None                                    # outputs() changes nothing
    out = block.step(uc, 0.02)
    assert out == first and isinstance(out["saturated"], int)
    xc0 = initial_controller_state(uc, cp)
    np.testing.assert_array_equal(block.state, xc0 + 0.02 * controller_update(0, xc0, uc, cp))
    near = xc0.copy()
    near[IXC["m_hat"]] = cp.gains.m_max
    pushed = ControllerBlock(cp, near)
    heavy = list(uc)
    heavy[IUC["vh"]] = -3.0                                      # sinking: m_hat' > 0 at its upper bound
    pushed.step(heavy, 0.02)
    assert pushed.state[IXC["m_hat"]] == cp.gains.m_max


def test_bad_inputs_are_named(cp):
    block = ControllerBlock(cp)
    uc = dict.fromkeys(UC_NAMES, 0.0)
    uc["vh"] = math.nan
    with pytest.raises(ControllerInputError, match="'vh' is not finite"):
        block.step(uc, 0.02)
    del uc["vh"]
    with pytest.raises(ControllerInputError, match="'vh' is missing"):
        block.step(uc, 0.02)
    with pytest.raises(ValueError, match="step must be positive"):
        block.step([0.0] * len(UC_NAMES), 0.0)


def test_names_match_the_vectors(cp):
    assert len(XC_NAMES) == 19 and len(UC_NAMES) == 17 and len(YC_NAMES) == 17
    uc = [0.0] * len(UC_NAMES)
    uc[IUC["h"]] = 3.0
    xc = initial_controller_state(uc, cp)
    assert len(controller_update(0, xc, uc, cp)) == 19 and len(controller_output(0, xc, uc, cp)) == 17
    assert control_law(xc, uc, cp).terms.Y.shape == (4, 5)

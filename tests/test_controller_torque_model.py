"""The controller's nominal torque at airspeed (design.md sections 4.4 and 8.2): the plant's torque,
from the same data, at the measured velocity; the bumpless start at a forward trim commands the
trim's tail thrust."""
import dataclasses
import math

import numpy as np
import pytest

from eppo_blocks.controller.law import MEASURED_NAMES, control_law, initial_controller_state
from eppo_blocks.controller.params import load_controller_params
from eppo_blocks.controller.rotor_inversion import body_velocity, nominal_torque
from eppo_blocks.plant.dynamics import plant_output, rotor_state
from eppo_blocks.plant.params import load_plant_params, mass_properties
from models import model_path
from eppo_blocks.plant.trim import trim


@pytest.fixture(scope="module")
def cp():
    return load_controller_params()


@pytest.fixture(scope="module")
def plant():
    return load_plant_params("payload_16kg")


def _state(vn, ve, vd, phi, theta, psi, payload=16.0):
    return [0.0, 0.0, -3.0, vn, ve, vd, phi, theta, psi, 0.0, 0.0, 0.0, 0.0, 0.0, payload]


@pytest.mark.parametrize("vn, ve, vd, phi, theta, psi", [
    (3.0, 0.0, 0.0, 0.0, -0.02, 0.0),          # forward at spraying speed
    (7.0, 1.5, 0.0, -0.06, -0.04, 0.3),        # forward, some sideslip, banked, another heading
    (-2.0, 9.0, 0.0, 0.05, 0.01, 1.2),         # fast, mostly sideways
    (0.0, 0.0, -1.5, -0.07, 0.0, 0.0),         # climb in hover (climb power, inflow falls)
    (0.0, 0.0, 0.8, -0.07, 0.0, 0.0),          # slow descent through the disc
    (5.0, 0.0, 0.7, 0.0, -0.03, 0.0),          # descending forward
])
@pytest.mark.parametrize("Tm", [420.0, 560.0])
def test_nominal_torque_is_the_plants(cp, plant, Tm, vn, ve, vd, phi, theta, psi):
    x = _state(vn, ve, vd, phi, theta, psi)
    u = [Tm, 35.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]          # calm air: ground velocity = airspeed
    truth = rotor_state(plant, x, u)
    ub, vb, wb = body_velocity(vn, ve, -vd, phi, theta, psi)
    Qm, vi = nominal_torque(Tm, ub * ub + vb * vb, wb, cp.nominal)
    assert vi == pytest.approx(truth["v_i"], rel=1e-12)
    assert Qm == pytest.approx(truth["Qm"], rel=1e-12)
    hover_Q = cp.nominal.CQ * Tm ** 1.5 + cp.nominal.DQ
    assert abs(Qm - hover_Q) > 0.01 * hover_Q       # the point really differs from section 2's torque


def test_body_velocity_is_the_plants_rotation():
    phi, theta, psi = 0.1, -0.2, 2.5
    cf, sf, ct, st, cp_, sp = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                               math.cos(psi), math.sin(psi))
    Rz = np.array([[cp_, -sp, 0], [sp, cp_, 0], [0, 0, 1]])
    Ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
    Rx = np.array([[1, 0, 0], [0, cf, -sf], [0, sf, cf]])
    v_ned = np.array([4.0, -3.0, 0.5])
    expected = (Rz @ Ry @ Rx).T @ v_ned
    assert np.allclose(body_velocity(4.0, -3.0, -0.5, phi, theta, psi), expected, rtol=0, atol=1e-14)


def test_hover_and_switch_off_give_section_2_torque(cp):
    n = cp.nominal
    for Tm in (300.0, 500.0):
        hover = n.CQ * Tm ** 1.5 + n.DQ
        assert nominal_torque(Tm, 0.0, 0.0, n)[0] == hover            # v_i = v_h is the exact root
        off = dataclasses.replace(n, airspeed_terms=0.0)
        assert nominal_torque(Tm, 49.0, -0.5, off)[0] == hover        # the switch has the plant's name


def test_controller_switch_follows_the_aero_file(tmp_path, cp):
    text = model_path("aero").read_text().replace("airspeed_terms        = { value = 1,",
                                                  "airspeed_terms        = { value = 0,")
    assert "value = 0," in text
    path = tmp_path / "aero_off.toml"
    path.write_text(text)
    assert load_controller_params(aero=path).nominal.airspeed_terms == 0.0
    assert cp.nominal.airspeed_terms == 1.0


@pytest.mark.parametrize("speed", [3.0, 7.0, 10.0])
def test_bumpless_start_at_forward_trim_commands_the_trim_tail_thrust(cp, plant, speed):
    """With the estimates exact, the first command at a forward trim is the trim's tail thrust
    (the yaw balance N = 0 of the plant); with section 2's torque it is newtons off."""
    point = trim(plant, speed=speed, h=3.0)
    y = dict(zip(MEASURED_NAMES, plant_output(0.0, point.x, point.u, plant)))
    uc = [y["psi"], 0.0, speed, 0.0] + [y[k] for k in MEASURED_NAMES] + [0.0]      # side_speed_cmd 0
    m = plant.airframe.mass_empty + plant.payload.payload_mass
    _, Ixx, Iyy, Izz, _, _ = mass_properties(plant.airframe, plant.payload.payload_mass)
    exact = cp.replace_gains(Ixx_hat0=Ixx, Iyy_hat0=Iyy, Izz_hat0=Izz, m_hat0=m)
    xc = initial_controller_state(uc, exact)
    Tt_trim = point.u[1]
    Tt_new = control_law(xc, uc, exact).commands.Tt
    old = dataclasses.replace(exact, nominal=dataclasses.replace(exact.nominal, airspeed_terms=0.0))
    Tt_old = control_law(xc, uc, old).commands.Tt
    # seen: 0.02, 0.06, 0.13 N off at 3, 7, 10 m/s (the empty airframe's hub heights, no fuselage
    # or fin in the nominal model), against 1.3, 5.5, 7.8 N with section 2's torque
    assert Tt_new == pytest.approx(Tt_trim, rel=0.005)
    assert abs(Tt_old - Tt_trim) > 0.03 * Tt_trim

"""The velocity loop's integral is held in the earth frame (design.md section 4).

The same stored integral eta = (eta_x, eta_y) gives the same earth-frame acceleration demand
whatever the yaw (a heading change does not turn the wind compensation), and the integral's
rate is the (limited) velocity error resolved into the earth frame. Expected values from the
written-out relations of design.md section 4 (small-angle point mass), not from the code.
"""
import math

import pytest

from eppo_blocks.controller.law import IUC, IXC, UC_NAMES, control_law, initial_controller_state
from eppo_blocks.controller.outer_loop import hover_tilt_feedforward
from eppo_blocks.controller.params import load_controller_params

CP = load_controller_params()
G = CP.nominal.gravity


def law_at(psi, eta_x, eta_y, vx=0.0, vy=0.0):
    uc = [0.0] * len(UC_NAMES)
    uc[IUC["h"]] = 3.0
    uc[IUC["psi"]] = psi
    uc[IUC["vx"]], uc[IUC["vy"]] = vx, vy
    xc = initial_controller_state(uc, CP)
    xc[IXC["eta_x"]], xc[IXC["eta_y"]] = eta_x, eta_y
    return control_law(xc, uc, CP)


@pytest.mark.parametrize("psi_deg", [0.0, 90.0, -135.0])
def test_stored_integral_demands_the_same_earth_frame_acceleration_at_any_yaw(psi_deg):
    psi = math.radians(psi_deg)
    eta_x, eta_y = 1.3, -0.7                          # m/s s, north and east
    res = law_at(psi, eta_x, eta_y)
    phi_ff, theta_ff = hover_tilt_feedforward(CP.lambda0[4], CP.nominal)
    a_f = -G * math.tan(res.theta_c - theta_ff)       # theta_c = -atan(a_f / g) + theta_ff
    a_r = G * math.tan(res.phi_c - phi_ff)            # phi_c = atan(a_r / g) + phi_ff
    ax = math.cos(psi) * a_f - math.sin(psi) * a_r    # back to north, east
    ay = math.sin(psi) * a_f + math.cos(psi) * a_r
    k_vi = CP.gains.k_vi
    assert ax == pytest.approx(k_vi * eta_x, rel=1e-9)
    assert ay == pytest.approx(k_vi * eta_y, rel=1e-9)


def test_integral_rate_is_the_earth_frame_velocity_error():
    e_lim = CP.gains.e_int_max
    ex, ey = -0.2, 0.1                                # v_d = 0, v = (0.2, -0.1): error (-0.2, 0.1), inside the limit
    assert max(abs(ex), abs(ey)) < e_lim
    for psi in (0.0, 1.0, -2.5):
        res = law_at(psi, 0.0, 0.0, vx=-ex, vy=-ey)
        assert res.xc_rate[IXC["eta_x"]] == pytest.approx(ex, abs=1e-12)
        assert res.xc_rate[IXC["eta_y"]] == pytest.approx(ey, abs=1e-12)

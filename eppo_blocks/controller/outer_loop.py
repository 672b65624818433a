"""Outer loop of the flight controller: commands to Pi_d = [phi_d, theta_d, psi_d, z_d] (design.md section 4).

Inputs are the avoidance layer's heading ``psi_cmd`` (wrapped to [-pi, pi)), vertical speed
``vh_cmd`` (up-positive) and the cruise speed ``speed_cmd``. The inner loop needs Pi_d and its
first two derivatives, so every reference is the state of a small filter whose derivatives
are known exactly (command-filtered backstepping; the filters are ours, [beyond the paper]):

* heading: psi_d'' = omega_psi^2 wrap(psi_cmd - psi_d) - 2 zeta_psi omega_psi psi_d'
  (psi_d is continuous and not wrapped; the error is, so the turn takes the short way);
* vertical: vh_d' = (sat(vh_cmd, vh_max) - vh_d) / tau_vh and z_d' = vh_d, so z_d integrates
  the (filtered) vertical-speed command as design.md section 4 asks;
* roll and pitch: phi_d'' = omega_att^2 (phi_c - phi_d) - 2 zeta_att omega_att phi_d' (same
  for theta) driven by the saturated tilt demands phi_c, theta_c below.

Tilt demands from the horizontal-velocity error (design.md section 4). The desired velocity is
the cruise speed along the heading reference, v_d = speed_cmd [cos psi_d, sin psi_d], so the
velocity turns with the nose, plus the side speed across it, side_speed_cmd [-sin psi_d, cos psi_d]
(right-positive; the commander's position hold at the goal, design.md section 3c; 0 by default). Its error e = v_d - v is resolved in the heading frame
(forward, right) of the measured yaw psi. The integral eta = (eta_x, eta_y) is kept in the
earth frame (north, east) and resolved into the heading frame at every step,
(eta_f, eta_r) = R(psi)^T eta: the bias it holds is mostly the tilt against the wind's drag,
which is fixed to the earth, so a heading change (a turn in hover at the goal) leaves the
compensation pointing into the wind instead of turning it with the nose (design.md section 4)::

    a_f = k_v e_f + k_vi eta_f,          a_r = k_v e_r + k_vi eta_r
    (eta_x', eta_y') = R(psi) (sat(e_f, e_int_max), sat(e_r, e_int_max))
    theta_c = sat(-atan(a_f / g), tilt_max),   phi_c = sat(atan(a_r / g) + phi_ff, tilt_max)

At a constant heading this is the heading-frame PI loop exactly (R constant).

(small-angle point-mass relation: nose down accelerates forward, right roll accelerates to
the right). Two anti-windup measures: the integrand is the error limited to e_int_max, so a
large speed change does not charge eta (it is there for the small trim biases), and eta stops
integrating in an axis whose demand is saturated and whose error pushes further. ``phi_ff`` is the hover bank that balances the tail rotor's
side force, from the nominal model of design.md section 2 at hover (our feed-forward):
N = 0 gives Tt = Qm(Tm)/lt with Tm = m_hat g; L = 0 gives the lateral flapping
b = -sigma ht Tt / (hm Tm + Cmb); the body-y force balance m g sin(phi) + Tm sin(b) + sigma Tt = 0
then gives phi_ff = -asin((sigma Tt + Tm sin b) / (m_hat g)).
"""
from __future__ import annotations

import math

from eppo_blocks.frames import wrap_angle


def clip(value: float, limit: float) -> float:
    """``value`` limited to [-limit, limit]."""
    return min(max(value, -limit), limit)


def hover_bank_feedforward(m_hat: float, nominal) -> float:
    """Roll angle that balances the tail rotor's side force at hover (module docstring)."""
    n = nominal
    g = n.gravity
    Tm = m_hat * g
    Qm = n.CQ * Tm ** 1.5 + n.DQ
    Tt = Qm / n.lt
    b = -n.rotor_direction * n.ht * Tt / (n.hm * Tm + n.Cmb)
    ratio = (n.rotor_direction * Tt + Tm * math.sin(b)) / (m_hat * g)
    return -math.asin(clip(ratio, 1.0))


def heading_frame_velocity_error(psi_d: float, speed_cmd: float, vx: float, vy: float,
                                 psi: float, side_speed_cmd: float = 0.0) -> tuple[float, float]:
    """(e_f, e_r): error of v_d minus v, in the heading frame of psi, with
    v_d = speed_cmd [cos psi_d, sin psi_d] + side_speed_cmd [-sin psi_d, cos psi_d] (design.md section 4:
    the side speed is right-positive across the heading reference; 0 leaves the law as it was, bit for bit)."""
    ex = speed_cmd * math.cos(psi_d) - vx
    ey = speed_cmd * math.sin(psi_d) - vy
    if side_speed_cmd != 0.0:            # skipped at 0: not even the sign of a zero changes
        ex -= side_speed_cmd * math.sin(psi_d)
        ey += side_speed_cmd * math.cos(psi_d)
    c, s = math.cos(psi), math.sin(psi)
    return c * ex + s * ey, -s * ex + c * ey


def earth_to_heading(x: float, y: float, psi: float) -> tuple[float, float]:
    """(forward, right) components of the earth-frame vector (x north, y east) at heading psi: R(psi)^T v."""
    c, s = math.cos(psi), math.sin(psi)
    return c * x + s * y, -s * x + c * y


def heading_to_earth(f: float, r: float, psi: float) -> tuple[float, float]:
    """(north, east) components of the heading-frame vector (forward f, right r): R(psi) v."""
    c, s = math.cos(psi), math.sin(psi)
    return c * f - s * r, s * f + c * r


def tilt_demands(e_f: float, e_r: float, eta_f: float, eta_r: float, m_hat: float, gains, nominal):
    """Saturated tilt demands and anti-windup rates (module docstring).

    Returns ``(phi_c, theta_c, eta_f_rate, eta_r_rate, limited)``; ``limited`` tells whether a
    demand hit ``tilt_max``."""
    g = nominal.gravity
    a_f = gains.k_v * e_f + gains.k_vi * eta_f
    a_r = gains.k_v * e_r + gains.k_vi * eta_r
    theta_raw = -math.atan(a_f / g)
    phi_raw = math.atan(a_r / g) + hover_bank_feedforward(m_hat, nominal)
    limit = gains.tilt_max
    theta_c, phi_c = clip(theta_raw, limit), clip(phi_raw, limit)
    # Anti-windup: a saturated axis integrates only errors that bring it back (theta falls as e_f grows).
    eta_f_rate = 0.0 if (theta_c != theta_raw and (theta_raw < 0.0) == (e_f > 0.0)) else clip(e_f, gains.e_int_max)
    eta_r_rate = 0.0 if (phi_c != phi_raw and (phi_raw > 0.0) == (e_r > 0.0)) else clip(e_r, gains.e_int_max)
    return phi_c, theta_c, eta_f_rate, eta_r_rate, (theta_c != theta_raw or phi_c != phi_raw)


def second_order_filter_acceleration(target_error: float, rate: float, omega: float, zeta: float) -> float:
    """x'' = omega^2 (target - x) - 2 zeta omega x' of a reference filter, given target - x."""
    return omega * omega * target_error - 2.0 * zeta * omega * rate


def heading_filter_acceleration(psi_cmd: float, psi_d: float, psi_d_rate: float, gains) -> float:
    """psi_d'' of the heading filter, with the wrapped error (the short way round)."""
    return second_order_filter_acceleration(wrap_angle(psi_cmd - psi_d), psi_d_rate, gains.omega_psi, gains.zeta_psi)


def vertical_filter_acceleration(vh_cmd: float, vh_d: float, gains) -> float:
    """vh_d' = (sat(vh_cmd, vh_max) - vh_d) / tau_vh; z_d' = vh_d."""
    return (clip(vh_cmd, gains.vh_max) - vh_d) / gains.tau_vh

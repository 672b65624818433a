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
    theta_c = sat(-atan(a_f / g) + theta_ff, tilt_max),   phi_c = sat(atan(a_r / g) + phi_ff, tilt_max)

At a constant heading this is the heading-frame PI loop exactly (R constant).

(small-angle point-mass relation: nose down accelerates forward, right roll accelerates to
the right). Two anti-windup measures: the integrand is the error limited to e_int_max, so a
large speed change does not charge eta (it is there for the small trim biases), and eta stops
integrating in an axis whose demand is saturated and whose error pushes further.

``phi_ff`` and ``theta_ff`` (our feed-forward, design.md section 4.1) are the bank and pitch of the
hover trim of the nominal model (design.md section 2.2 at zero airspeed, rates and flapping at
rest) for the estimated mass, with the hub heights above the *loaded* centre of gravity (the
tank's CG shift of design.md section 2.4, z_c = (m_hat - m_e) d / m_hat): they hold the part of
the trim bias that is fixed to the airframe, so that the earth-frame integral above carries
only what is fixed to the earth (the wind's drag). The trim is solved by a fixed number of
sweeps (``HOVER_TRIM_SWEEPS``, a smooth static function) from Tm = m_hat g, a = b = 0::

    Qm = CQ Tm^1.5 + DQ,   Tt = Qm cos a cos b / lt                              (N = 0)
    a <- -(xm Tm cos a cos b + hm Tm (sin a - a)) / (hm Tm + Cma)               (M = 0)
    b <- -(sigma ht Tt - ym Tm cos a cos b + hm Tm (sin b - b)) / (hm Tm + Cmb) (L = 0)
    f = (-Tm sin a, Tm sin b + sigma Tt, -Tm cos a cos b),   Tm <- Tm m_hat g / |f|

and the body force balances gravity, f = -m_hat g R^T e3:
phi_ff = atan2(-f_y, -f_z), theta_ff = atan2(f_x, sqrt(f_y^2 + f_z^2)).
"""
from __future__ import annotations

import math

from eppo_blocks.frames import wrap_angle


def clip(value: float, limit: float) -> float:
    """``value`` limited to [-limit, limit]."""
    return min(max(value, -limit), limit)


#: Fixed-point sweeps of the hover trim (module docstring): from Tm = m_hat g, after 4 the bank and
#: pitch are within 4e-12 rad of the plant's trim (solved apart, residual <= 1e-10) in the cases of
#: tests/test_controller_law.py, which asserts 1e-9 (design.md section 4.1).
HOVER_TRIM_SWEEPS = 4


def loaded_hub_heights(m_hat: float, nominal) -> tuple[float, float]:
    """(hm, ht) above the loaded CG at the estimated mass: the empty airframe's plus the tank's
    CG shift z_c = m_p d / m_hat, m_p = max(m_hat - m_e, 0) (design.md section 2.4)."""
    n = nominal
    z_c = max(m_hat - n.mass_empty, 0.0) * n.tank_offset / m_hat
    return n.hm + z_c, n.ht + z_c


def hover_tilt_feedforward(m_hat: float, nominal) -> tuple[float, float]:
    """(phi_ff, theta_ff): bank and pitch of the nominal model's hover trim at m_hat (module docstring)."""
    # The model's constants as annotated floats: compiled, the sweeps then run on C doubles
    # (design.md section 11); the arithmetic and its order are the interpreted module's.
    n = nominal
    CQ: float = n.CQ
    DQ: float = n.DQ
    lt: float = n.lt
    xm: float = n.xm
    ym: float = n.ym
    Cma: float = n.Cma
    Cmb: float = n.Cmb
    sigma: float = n.rotor_direction
    weight: float = m_hat * n.gravity
    hm: float
    ht: float
    hm, ht = loaded_hub_heights(m_hat, n)
    Tm: float = weight
    a: float = 0.0
    b: float = 0.0
    fx: float = 0.0
    fy: float = 0.0
    fz: float = -weight
    cacb: float
    Tt: float
    hm_Tm: float
    for _ in range(HOVER_TRIM_SWEEPS):
        cacb = math.cos(a) * math.cos(b)
        Tt = (CQ * Tm ** 1.5 + DQ) * cacb / lt
        hm_Tm = hm * Tm
        a = -(xm * Tm * cacb + hm_Tm * (math.sin(a) - a)) / (hm_Tm + Cma)
        b = -(sigma * ht * Tt - ym * Tm * cacb + hm_Tm * (math.sin(b) - b)) / (hm_Tm + Cmb)
        fx, fy, fz = -Tm * math.sin(a), Tm * math.sin(b) + sigma * Tt, -Tm * math.cos(a) * math.cos(b)
        Tm = Tm * weight / math.sqrt(fx * fx + fy * fy + fz * fz)
    return math.atan2(-fy, -fz), math.atan2(fx, math.sqrt(fy * fy + fz * fz))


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
    phi_ff, theta_ff = hover_tilt_feedforward(m_hat, nominal)
    theta_raw = -math.atan(a_f / g) + theta_ff
    phi_raw = math.atan(a_r / g) + phi_ff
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

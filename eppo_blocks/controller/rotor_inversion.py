"""Step 3 of the flight controller: tau_d = [L, M, N, Fz] to (Tm, Tt, a_d, b_d) to (delta_lon, delta_lat).

The force/moment model is the plant's (design.md section 2) with the controller's nominal values
(no fuselage drag) and the hub heights hm, ht above the *loaded* centre of gravity at the
estimated mass (:func:`eppo_blocks.controller.outer_loop.loaded_hub_heights`, design.md section 4.4). With sigma the rotor direction and
Fz the upward component of the rotor force in the world frame::

    Fz = Tm (cos phi cos theta cos a cos b - sin theta sin a - sin phi cos theta sin b) - sigma sin phi cos theta Tt
    L  = hm Tm sin b - ym Tm cos a cos b + sigma ht Tt + Cmb b
    M  = hm Tm sin a + xm Tm cos a cos b + Cma a
    N  = sigma Qm cos a cos b - sigma lt Tt,          Qm = Qm(Tm, v_B)   (:func:`nominal_torque`)

are solved for (Tm, Tt, a, b) by a fixed number of fixed-point sweeps from a = b = 0
(the paper's inversion, eq. 33; our iteration)::

    Tm <- (Fz + sigma sin phi cos theta Tt) / (cos phi cos theta cos a cos b - sin theta sin a - sin phi cos theta sin b)
    Tt <- (Qm(Tm) cos a cos b - sigma N) / lt
    a  <- (M - xm Tm cos a cos b - hm Tm (sin a - a)) / (hm Tm + Cma)
    b  <- (L + ym Tm cos a cos b - sigma ht Tt - hm Tm (sin b - b)) / (hm Tm + Cmb)

The sweep is a contraction for the small flapping angles of interest (the only nonlinear
remainders are sin(a) - a = O(a^3) and the cosines), so a few sweeps reach machine precision.
A fixed count keeps the law a smooth, static function (python-control can linearise it).

The cyclic follows from the steady flapping model (te a' = 0, te b' = 0 of design.md section 2,
the paper's eq. 34), inverted at the rates (p*, q*) (:func:`inversion_rates`)::

    [delta_lon, delta_lat] = [[A_lon, A_lat], [B_lon, B_lat]]^-1 [a_d + te q*, b_d + te p*]
    (p*, q*) = c (p, q) + (1 - c) (p_d, q_d),        c = rate_cancellation in [0, 1]

(p_d, q_d) are the first two components of step 1's Omega_d. c = 1 is the paper's eq. 34 as
written: the te q, te p terms cancel the rotor's own rate damping. In steady flapping the rotor
then sits at a = a_d + te (q* - q) = a_d - (1 - c) te (q - q_d), so with k = hm Tm + C (the
moment per rad of flap) the moments are, to first order in the flap offset,

    [L, M] = [L_d, M_d] - (1 - c) te [k_b delta2_p, k_a delta2_q]      (delta2 = Omega - Omega_d)

i.e. the rotor keeps the fraction 1 - c of its rate damping k te, acting on the rate error
only (the part -k te Omega_d is fed forward through te (p_d, q_d)); the backstepping argument
keeps holding with K2 replaced by K2 + (1 - c) diag(k_b, k_a, 0, 0) te (eppo_blocks.controller.backstepping).
Why not c = 1 [ours, docs/design.md section 4a]: k te ~ 180 N m s/rad at hover against K2_p = 13,
so c = 1 is a positive rate feedback nearly as large as the rotor damping it cancels, and a few
percent of cyclic gain error removes the net damping (gain margin 0.3-0.8 dB); c = 0 leaves the
body-flapping mode lightly damped. The value is in controller_gains.toml.

The torque Qm is the plant's of design.md section 8.2, from the same data (``aero.toml`` keys
in the nominal model), at the body velocity v_B = (u, v, w) = R^T v of the *measured* ground
velocity: the controller has no wind input, so it takes the air as still [ours]::

    v_i sqrt(u^2 + v^2 + (v_i - w)^2) = v_h^2 = Tm / (2 rho A)           (momentum theory, section 8.1)
    Qm = CQ Tm^1.5 v_i / v_h - Tm w / Omega + DQ (1 + k mu^2),   mu^2 = (u^2 + v^2) / (Omega R)^2

with ``airspeed_terms`` = 1, and section 2's Qm = CQ Tm^1.5 + DQ with 0 (the switch has the plant's
name, so one parameter set sets both). v_i comes from a fixed number of Newton steps on
g(v) = v S - v_h^2, S = sqrt(u^2 + v^2 + (v - w)^2), g' = S + v (v - w)/S: ``inflow_iterations``
from v_h in the first sweep, two from the previous sweep's v_i in each later one (the thrust
changes little between sweeps). From v_h six steps reach machine precision up to 15 m/s; in
hover v_i = v_h is the exact root and Qm is section 2's bit for bit. Fixed counts keep the law
smooth (no tolerance test), as the sweeps themselves.

Saturations (limits.toml): |a_d|, |b_d| <= flap_max, Tm in [Tm_min, Tm_max], |Tt| <= Tt_max,
|delta_lon|, |delta_lat| <= cyclic_max; the flag reports whether any of them acted.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np



class RotorCommands(NamedTuple):
    """Actuator commands of step 3 and whether a limit acted."""
    Tm: float
    Tt: float
    delta_lon: float
    delta_lat: float
    a_d: float
    b_d: float
    saturated: bool


def body_velocity(vx: float, vy: float, vh: float, phi: float, theta: float, psi: float) -> tuple[float, float, float]:
    """(u, v, w) = R^T (vx, vy, -vh): the measured velocity (north, east, up) in body axes
    (forward, right, down), R = Rz(psi) Ry(theta) Rx(phi) as the plant's (design.md section 2.3)."""
    vd = -vh
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), math.cos(psi), math.sin(psi)
    horizontal_fwd = cp * vx + sp * vy                  # along the heading
    horizontal_right = -sp * vx + cp * vy
    u = ct * horizontal_fwd - st * vd
    v = sf * st * horizontal_fwd + cf * horizontal_right + sf * ct * vd
    w = cf * st * horizontal_fwd - sf * horizontal_right + cf * ct * vd
    return u, v, w


def _newton_inflow(vi: float, uh2: float, w: float, vh2: float, steps) -> float:
    """``steps`` Newton steps on v S - v_h^2 = 0 from ``vi`` (module docstring; the plant's form)."""
    dw: float; S2: float; den: float; S: float              # C doubles when compiled (design.md 11)
    sqrt = math.sqrt
    for _ in range(steps):
        dw = vi - w
        S2 = uh2 + dw * dw
        den = S2 + vi * dw
        if den <= 0.0:                                  # not reached from v_h at flight states; no step
            break
        S = sqrt(S2)
        vi -= (vi * S - vh2) * S / den
    return vi


_TORQUE_CONSTANTS: dict[int, tuple] = {}


def _torque_constants(n) -> tuple:
    """(airspeed, CQ, DQ, 1/(2 rho A), 1/Omega, k/(Omega R)^2, inflow_iterations) of a nominal
    model, cached per object (its identity; the entry keeps the object alive)."""
    found = _TORQUE_CONSTANTS.get(id(n))
    if found is not None and found[0] is n:
        return found[1]
    if len(_TORQUE_CONSTANTS) > 16:
        _TORQUE_CONSTANTS.clear()
    values = (n.airspeed_terms > 0.5, n.CQ, n.DQ, 1.0 / (2.0 * n.rho_air * math.pi * n.rotor_radius ** 2),
              1.0 / n.rotor_speed, n.profile_torque_mu2 / (n.rotor_speed * n.rotor_radius) ** 2,
              int(n.inflow_iterations))
    _TORQUE_CONSTANTS[id(n)] = (n, values)
    return values


def _torque(Tm: float, uh2: float, w: float, constants: tuple, vi, steps):
    """:func:`nominal_torque` on the constants of :func:`_torque_constants`."""
    CQ: float; DQ: float; vh2_per_T: float; inv_omega: float; k_mu2: float     # C doubles when compiled
    Tp: float; Qi_hover: float; Q_climb_profile: float; vh2: float; vh: float
    airspeed, CQ, DQ, vh2_per_T, inv_omega, k_mu2, iterations = constants
    Tp = Tm if Tm > 0.0 else 0.0
    Qi_hover = CQ * Tp ** 1.5
    if not airspeed:
        return Qi_hover + DQ, 0.0
    Q_climb_profile = -Tm * w * inv_omega + DQ * (1.0 + k_mu2 * uh2)
    vh2 = Tp * vh2_per_T
    if vh2 == 0.0:                                      # no thrust: no induced torque
        return Q_climb_profile, 0.0
    vh = math.sqrt(vh2)
    vi = _newton_inflow(vi if vi else vh, uh2, w, vh2, iterations if steps is None else steps)
    return Qi_hover * vi / vh + Q_climb_profile, vi


def nominal_torque(Tm: float, uh2: float, w: float, nominal, vi: float | None = None,
                   steps: int | None = None) -> tuple[float, float]:
    """(Qm, v_i): the nominal main-rotor torque at thrust ``Tm`` and body velocity with
    u^2 + v^2 = ``uh2`` and down component ``w`` (module docstring; design.md section 8.2).

    ``vi`` is the Newton start (None or 0: v_h) and ``steps`` the number of steps (None:
    ``inflow_iterations``). With ``airspeed_terms`` = 0, Qm = CQ Tm^1.5 + DQ and v_i = 0 (unused)."""
    return _torque(Tm, uh2, w, _torque_constants(nominal), vi, steps)


def invert_forces_moments(tau_d, phi: float, theta: float, nominal, iterations: int,
                          air_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0),
                          hub_heights: tuple[float, float] | None = None) -> tuple[float, float, float, float]:
    """(Tm, Tt, a, b) that produce tau_d = [L, M, N, Fz] in the nominal model (module docstring);
    ``air_velocity`` is (u, v, w) in body axes for the torque (:func:`nominal_torque`),
    ``hub_heights`` (hm, ht) above the CG (None: the empty airframe's, the nominal model's own)."""
    # C doubles when compiled (design.md section 11); Python ignores these annotations.
    L: float; M: float; N: float; Fz: float; sigma: float; lt: float; xm: float; ym: float; hm: float
    Cma: float; Cmb: float; sigma_ht: float; sigma_N: float; cfct: float; sfct: float; sigma_sfct: float
    u_b: float; v_b: float; w_b: float; uh2: float; a: float; b: float; Tt: float; Tm: float
    sa: float; ca: float; sb: float; cb: float; Tm_pos: float; Qm: float; hm_Tm: float
    L, M, N, Fz = map(float, tau_d)
    n = nominal
    sigma, lt, xm, ym, Cma, Cmb = n.rotor_direction, n.lt, n.xm, n.ym, n.Cma, n.Cmb
    ht: float
    hm, ht = (n.hm, n.ht) if hub_heights is None else hub_heights
    sigma_ht, sigma_N = sigma * ht, sigma * N
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    sin, cos = math.sin, math.cos
    cfct, sfct, sigma_sfct = cf * ct, sf * ct, sigma * sf * ct
    u_b, v_b, w_b = air_velocity
    uh2 = u_b * u_b + v_b * v_b
    a = b = 0.0
    Tt = 0.0
    Tm = Fz / cfct
    torque_constants = _torque_constants(n)
    vi, steps = None, None                              # first sweep: inflow_iterations from v_h
    for _ in range(iterations):
        sa, ca, sb, cb = sin(a), cos(a), sin(b), cos(b)
        Tm = (Fz + sigma_sfct * Tt) / (cfct * ca * cb - st * sa - sfct * sb)
        Tm_pos = max(Tm, 0.0)
        Qm, vi = _torque(Tm, uh2, w_b, torque_constants, vi, steps)
        steps = 2                                       # later sweeps: two from the previous v_i
        Tt = (Qm * ca * cb - sigma_N) / lt
        hm_Tm = hm * Tm
        a = (M - xm * Tm * ca * cb - hm_Tm * (sa - a)) / (hm * Tm_pos + Cma)
        b = (L + ym * Tm * ca * cb - sigma_ht * Tt - hm_Tm * (sb - b)) / (hm * Tm_pos + Cmb)
    return Tm, Tt, a, b


def cyclic_from_flapping(a_d: float, b_d: float, p: float, q: float, nominal, flap_matrix_inv: np.ndarray):
    """Steady flapping model solved for the cyclic (the paper's eq. 34; module docstring).

    ``p``, ``q`` are the rates the model is inverted at (:func:`inversion_rates`)."""
    te = nominal.tau_flap
    rhs_a, rhs_b = a_d + te * q, b_d + te * p
    (i00, i01), (i10, i11) = flap_matrix_inv           # a 2 x 2 array or nested pairs
    return i00 * rhs_a + i01 * rhs_b, i10 * rhs_a + i11 * rhs_b


def inversion_rates(p: float, q: float, p_d: float, q_d: float, cancellation: float) -> tuple[float, float]:
    """Rates at which the steady flapping model is inverted: c Omega + (1 - c) Omega_d (module docstring)."""
    c = cancellation
    return c * p + (1.0 - c) * p_d, c * q + (1.0 - c) * q_d


def rotor_commands(tau_d, phi: float, theta: float, p: float, q: float, nominal, flap_matrix_inv: np.ndarray,
                   iterations: int, air_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0),
                   hub_heights: tuple[float, float] | None = None) -> RotorCommands:
    """Step 3 with the saturations of limits.toml (module docstring); ``p``, ``q`` are the rates
    the flapping model is inverted at (:func:`inversion_rates`), ``air_velocity`` the body
    velocity (u, v, w) of the torque model (:func:`body_velocity`), ``hub_heights`` those of
    :func:`invert_forces_moments`."""
    Tm_raw: float; Tt_raw: float; a_raw: float; b_raw: float; flap_max: float; Tt_max: float   # C doubles
    cyclic_max: float; a_d: float; b_d: float; Tm: float; Tt: float; lon_raw: float; lat_raw: float
    lon: float; lat: float
    n = nominal
    Tm_raw, Tt_raw, a_raw, b_raw = invert_forces_moments(tau_d, phi, theta, n, iterations, air_velocity,
                                                               hub_heights)
    flap_max, Tt_max, cyclic_max = n.flap_max, n.Tt_max, n.cyclic_max
    a_d, b_d = min(max(a_raw, -flap_max), flap_max), min(max(b_raw, -flap_max), flap_max)
    Tm = min(max(Tm_raw, n.Tm_min), n.Tm_max)
    Tt = min(max(Tt_raw, -Tt_max), Tt_max)
    lon_raw, lat_raw = cyclic_from_flapping(a_d, b_d, p, q, n, flap_matrix_inv)
    lon, lat = min(max(lon_raw, -cyclic_max), cyclic_max), min(max(lat_raw, -cyclic_max), cyclic_max)
    saturated = (a_d != a_raw or b_d != b_raw or Tm != Tm_raw or Tt != Tt_raw or lon != lon_raw or lat != lat_raw)
    return RotorCommands(Tm, Tt, lon, lat, a_d, b_d, saturated)

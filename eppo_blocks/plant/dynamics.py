"""Helicopter plant: rigid body, first-order rotor flapping, spraying payload (design.md section 2).

State ``x`` (NED dynamics, SI, rad)::

    [n, e, d, vn, ve, vd, phi, theta, psi, p, q, r, a, b, payload]

``a``/``b`` are the longitudinal/lateral flapping angles of the main rotor, ``payload`` the
liquid left in the tank. Input ``u``::

    [Tm, Tt, delta_lon, delta_lat, spray_on, wind_x, wind_y, wind_h]

(wind north, east and up, m/s; ``spray_on`` is the nozzle's flow as a fraction of its nominal
flow, clipped to [0, 1]: 0 closed, 1 open; a mission's flow proportional to speed gives values between).

Forces in the body frame (sigma = +1 for a counter-clockwise main rotor seen from above)::

    X = -Tm sin a,   Y = Tm sin b + sigma Tt,   Z = -Tm cos a cos b      (+ fuselage drag)

Moments::

    L = hm Tm sin b - ym Tm cos a cos b + sigma ht Tt + Cmb b
    M = hm Tm sin a + xm Tm cos a cos b + Cma a
    N = sigma Qm cos a cos b - sigma lt Tt,     Qm = CQ Tm^1.5 + DQ

Rigid body ``J w' + w x J w = tau`` with ``J = [[Ixx,0,-Ixz],[0,Iyy,0],[-Ixz,0,Izz]]`` and
``m v' = R f_B + m g e3``; the spray leaves with the vehicle's velocity, so mass loss gives
no thrust. Flapping ``te a' = -a - te q + A_lon dlon + A_lat dlat`` and
``te b' = -b - te p + B_lon dlon + B_lat dlat``. Payload ``m_p' = -rho_l Q`` while spraying
and ``m_p > 0``. Mass, inertias and hub heights follow the payload
(:func:`eppo_blocks.plant.params.mass_properties`).

Fuselage drag (beyond the paper, from the X-Cell model of Gavrilets et al. 2001):
``F_i = -rho/2 S_i |v_ai| v_ai`` per body axis on the air-relative velocity
``v_a = R^T (v - wind)``. No other term of design.md section 2 is dropped.

Aerodynamics at airspeed (design.md section 8, ``aero.airspeed_terms = 1``, the default)::

    v_i sqrt(u^2 + v^2 + (v_i - w)^2) = v_h^2 = Tm / (2 rho A)          (momentum-theory inflow)
    Qm = CQ Tm^1.5 v_i / v_h - Tm w / Omega + DQ (1 + k mu^2)          (induced, climb, profile)
    te a' += da/dmu u/(Omega R),  te b' -= da/dmu v/(Omega R),
    da/dmu = 2 K_mu (8 C_T/(a sigma_s) + (v_i - w)/(Omega R))           (flap-back)
    F_fus = -rho/2 S_i V (u, v, w - v_i) - (0, 0, rho/2 S_z v_h^2),  V = |(u, v, w - v_i)|
    Z_ht, Y_vf = -rho/2 S (C_La U n + |n| n), |.| <= rho/2 S (U^2 + n^2)   (stabiliser, fin)

with M += l_ht Z_ht, L += ht Y_vf, N -= lt Y_vf; at zero airspeed every added term is zero
and the hover trim is that of section 2.

:func:`plant_update` and :func:`plant_output` follow python-control's ``f(t, x, u, params)``
convention and do not saturate, so that ``control.nlsys``/``control.linearize`` take them
as they are. :func:`advance` is the co-simulation step: inputs saturated and held over the
step, fixed-step RK4 with the internal substep, flapping and payload kept in range.
"""
from __future__ import annotations

import math
from threading import get_ident
from typing import Any, Mapping, Sequence

import numpy as np

from eppo_blocks.frames import down_from_up, up_from_down
from eppo_blocks.plant.mass import airframe_mass_constants, loaded_mass_properties
from eppo_blocks.plant.params import PlantParams

STATE_NAMES = ("n", "e", "d", "vn", "ve", "vd", "phi", "theta", "psi", "p", "q", "r",
               "a_flap", "b_flap", "payload")
INPUT_NAMES = ("Tm", "Tt", "delta_lon", "delta_lat", "spray_on", "wind_x", "wind_y", "wind_h")
OUTPUT_NAMES = ("x", "y", "h", "vx", "vy", "vh", "phi", "theta", "psi", "p", "q", "r",
                "a_flap", "b_flap", "mass", "payload")
IX = {name: i for i, name in enumerate(STATE_NAMES)}
IU = {name: i for i, name in enumerate(INPUT_NAMES)}
#: The plant FMU's initial-state parameters, in the order of :func:`initial_state`'s arguments.
INITIAL_STATE_NAMES = ("x0", "y0", "h0", "vx0", "vy0", "vh0", "phi0", "theta0", "psi0", "p0", "q0", "r0",
                       "a_flap0", "b_flap0")


class PlantInputError(ValueError):
    """An input of the plant is not a finite number."""


def _plant_params(params: Any) -> PlantParams:
    # python-control passes a dict of parameters; accept {"plant": PlantParams} or the object.
    if isinstance(params, PlantParams):
        return params
    if isinstance(params, Mapping) and isinstance(params.get("plant"), PlantParams):
        return params["plant"]
    raise TypeError("params must be a PlantParams or a mapping with key 'plant' holding one")


def plant_update(t: float, x: Sequence[float], u: Sequence[float], params: Any) -> np.ndarray:
    """State derivative dx/dt of the plant (no saturation; see the module docstring)."""
    return np.array(_derivatives(x, u, _plant_params(params)))


def plant_output(t: float, x: Sequence[float], u: Sequence[float], params: Any) -> np.ndarray:
    """Outputs in user frame: OUTPUT_NAMES (x north, y east, h and vh up-positive)."""
    return np.array(output_values(x, _plant_params(params)))


def output_values(x: Sequence[float], p: PlantParams) -> list[float]:
    """:func:`plant_output` as a list of floats (OUTPUT_NAMES order)."""
    x = [float(v) for v in x]
    return [x[0], x[1], up_from_down(x[2]), x[3], x[4], up_from_down(x[5]), x[6], x[7], x[8],
            x[9], x[10], x[11], x[12], x[13], p.airframe.mass_empty + max(x[14], 0.0), x[14]]


def _derivatives(x: Sequence[float], u: Sequence[float], p: PlantParams) -> list[float]:
    """dx/dt as a list (no saturation): the kernel of :func:`rate_function` at ``x``."""
    return list(rate_function(p, u)(*[float(v) for v in x]))


_CONSTANTS: dict[int, tuple] = {}


def _constants(p: PlantParams) -> tuple:
    """The parameters the derivative reads, as one flat tuple (cached per parameter object)."""
    cached = _CONSTANTS.get(id(p))
    if cached is not None and cached[0] is p:
        return cached[1]
    af, ae = p.airframe, p.aero
    half_rho = 0.5 * af.rho_air
    disc = math.pi * ae.rotor_radius ** 2
    tip = ae.rotor_speed * ae.rotor_radius
    values = (af.Ixz_empty, af.rotor_direction, af.CQ, af.DQ, af.xm, af.ym, af.lt, af.Cma,
              af.Cmb, -half_rho * af.S_fus_x, -half_rho * af.S_fus_y,
              -half_rho * af.S_fus_z, af.gravity, af.tau_flap, af.A_lon, af.A_lat, af.B_lon,
              af.B_lat, p.spray_mass_rate,
              # design.md section 8 (models/aero.toml)
              ae.airspeed_terms > 0.5, 1.0 / (2.0 * af.rho_air * disc), 1.0 / tip,
              1.0 / ae.rotor_speed, 8.0 / (af.rho_air * disc * tip * tip * ae.blade_lift_slope * ae.rotor_solidity),
              2.0 * ae.flap_speed_scaling, ae.profile_torque_mu2, half_rho * ae.S_ht, ae.CLa_ht, ae.l_ht,
              half_rho * ae.S_vf, ae.CLa_vf, int(ae.inflow_iterations), ae.inflow_tolerance)
    if len(_CONSTANTS) > 16:                     # parameter objects come and go (tests, studies)
        _CONSTANTS.clear()
    _CONSTANTS[id(p)] = (p, values)
    return values


def rate_function(p: PlantParams, u: Sequence[float]) -> "PlantRates":
    """``f(n, e, d, vn, ve, vd, phi, theta, psi, p, q, r, a, b, payload) -> dx/dt`` (a 15-tuple)
    for inputs ``u`` held constant: a :class:`PlantRates` called with the state's 15 floats."""
    return PlantRates(p, u)


class PlantRates:
    """The plant's derivative for inputs held over a step: the equations of the module
    docstring on plain floats, and the RK4 integrator on them (:meth:`integrate`).

    Everything that depends only on the parameters or on the held inputs (torque Qm, the
    tail-rotor terms, the drag factors -rho/2 S_i, the spray flow, the hover induced velocity)
    is computed once by :meth:`hold`, so that one evaluation is scalar arithmetic without
    allocation; the integrator evaluates it four times per RK4 substep. This is the plant's one
    implementation of its equations; the mass model is
    :func:`~eppo_blocks.plant.params.mass_properties`. The plant's tests check it against the
    same equations written with numpy matrices (rotation product Rz Ry Rx, inertia solve, cross
    product, the inflow by bracketing: ``tests/plant_reference.py``).

    :meth:`evaluate` reads a state and writes its derivative into the object's own buffers
    (``x``, ``y``, ``k``): Python lists here; in the compiled kernel (``dynamics.pxd``, design.md
    section 11) C arrays of doubles, and :meth:`evaluate` a C function, so that an RK4 stage
    boxes no float and calls no Python function (the arithmetic and its order are the same).

    With ``airspeed_terms`` on (design.md section 8) the first evaluation after :meth:`hold`
    solves the main-rotor inflow by Newton's method from hover (v_i = v_h) until the correction
    is below ``inflow_tolerance`` v_h or after ``inflow_iterations`` steps; every later
    evaluation takes two Newton steps from the previous evaluation's solution. The states of
    successive RK4 stages are close and Newton converges quadratically: with two steps a 0.02 s
    step equals RK4 on the fully converged oracle to 1e-11 even from strongly perturbed states
    (one step left 3e-9 there, and costs ~8 us less per communication step). The last solution
    is the warm start and what :func:`rotor_state` reports (:attr:`memo`,
    ``[v_i, Qm, mu^2, first]``).
    """

    __slots__ = ('Ixz', 'sigma', 'CQ', 'DQ', 'xm', 'ym', 'lt', 'Cma', 'Cmb', 'kx', 'ky', 'kz', 'gravity', 'te', 'A_lon', 'A_lat', 'B_lon', 'B_lat', 'spray_rate', 'vh2_per_T', 'inv_tip', 'inv_omega', 'ct_term_per_T', 'two_kmu', 'k_mu2', 'qs_ht', 'CLa_ht', 'l_ht', 'qs_vf', 'CLa_vf', 'tolerance', 'airspeed', 'iterations', 'mass_constants', 'mass_model', 'Tm', 'Tt', 'wn', 'we', 'wd', 'Qm', 'vh2', 'T_over_omega', 'stop', 'Qi_per_vi', 'DQ_k', 'inv_tip2', 'flap_0', 'flap_1', 'qsCL_ht', 'qsCL_vf', 'sigma_Tt', 'tail_yaw', 'ym_Tm', 'xm_Tm', 'a_lon', 'a_lat', 'b_lon', 'b_lat', 'dpayload_on', 'spraying', 'vi', 'Qm_a', 'mu2', 'first', 'mass_payload', 'mass_m', 'mass_Ixx', 'mass_Iyy', 'mass_Izz', 'mass_hm', 'mass_ht', 'x', 'y', 'k')

    def __init__(self, p: PlantParams, u: Sequence[float] | None = None):
        (self.Ixz, self.sigma, self.CQ, self.DQ, self.xm, self.ym, self.lt, self.Cma, self.Cmb, self.kx, self.ky,
         self.kz, self.gravity, self.te, self.A_lon, self.A_lat, self.B_lon, self.B_lat, self.spray_rate,
         self.airspeed, self.vh2_per_T, self.inv_tip, self.inv_omega, self.ct_term_per_T, self.two_kmu, self.k_mu2,
         self.qs_ht, self.CLa_ht, self.l_ht, self.qs_vf, self.CLa_vf, self.iterations, self.tolerance) = _constants(p)
        self.mass_constants, self.mass_model = airframe_mass_constants(p.airframe), loaded_mass_properties
        self.y = [0.0] * 15                     # the state of an evaluation
        self.k = [[0.0] * 15 for _ in range(4)]     # the derivatives of the four RK4 stages
        self.x = [0.0] * 15                     # the integrator's state
        self.hold(u if u is not None else (0.0,) * 8)

    def hold(self, u):
        """Take the inputs ``u`` (held until the next call) and restart the inflow's warm start."""
        Tm: float; Tt: float; dlon: float; dlat: float; spray_fraction: float; Tp: float; vh: float; vh2: float
        inv_vh: float; ct_term: float; Qi_hover: float; two_kmu: float; inv_tip: float; sigma: float
        sigma = self.sigma
        Tm, Tt, dlon, dlat = float(u[0]), float(u[1]), float(u[2]), float(u[3])
        spray_fraction = min(max(float(u[4]), 0.0), 1.0)           # design.md sections 2.4 and 9
        self.spraying = spray_fraction > 0.0
        self.wn, self.we, self.wd = float(u[5]), float(u[6]), -float(u[7])          # wind given north, east, up
        self.Tm, self.Tt = Tm, Tt
        Tp = max(Tm, 0.0)
        Qi_hover = self.CQ * Tp ** 1.5                              # induced torque in hover
        self.Qm = Qi_hover + self.DQ                                # Qm = CQ Tm^1.5 + DQ
        # Section 8: hover induced velocity v_h^2 = T / (2 rho A); 8 C_T / (a sigma_s) of the flap-back.
        vh2 = Tp * self.vh2_per_T
        self.vh2 = vh2
        vh = math.sqrt(vh2)
        inv_vh = 1.0 / vh if vh > 0.0 else 0.0
        ct_term = Tp * self.ct_term_per_T
        self.T_over_omega = Tm * self.inv_omega
        self.stop = self.tolerance * vh
        self.Qi_per_vi = Qi_hover * inv_vh                          # CQ T^1.5 / v_h
        self.DQ_k = self.DQ * self.k_mu2
        inv_tip, two_kmu = self.inv_tip, self.two_kmu
        self.inv_tip2 = inv_tip * inv_tip
        self.flap_0, self.flap_1 = two_kmu * ct_term * inv_tip, two_kmu * inv_tip * inv_tip    # da/dmu / (Omega R)
        self.qsCL_ht, self.qsCL_vf = self.qs_ht * self.CLa_ht, self.qs_vf * self.CLa_vf
        self.vi, self.Qm_a, self.mu2, self.first = vh, self.Qm, 0.0, True          # the inflow's warm start
        self.mass_payload = math.nan             # last payload and its mass properties (exact reuse)
        self.sigma_Tt = sigma * Tt
        self.tail_yaw = sigma * self.lt * Tt
        self.ym_Tm, self.xm_Tm = self.ym * Tm, self.xm * Tm
        self.a_lon, self.a_lat = self.A_lon * dlon, self.A_lat * dlat
        self.b_lon, self.b_lat = self.B_lon * dlon, self.B_lat * dlat
        self.dpayload_on = -self.spray_rate * spray_fraction

    @property
    def memo(self) -> list:
        """``[v_i, Qm, mu^2, first]`` of the last evaluation (``first``: none since :meth:`hold`)."""
        return [self.vi, self.Qm_a, self.mu2, self.first]

    def __call__(self, *x: float) -> tuple:
        """dx/dt at the state ``x`` (15 floats) as a tuple."""
        if len(x) != 15:
            raise TypeError(f"the plant's rate function takes the 15 states, got {len(x)}")
        y: cython.p_double = self.y
        out: cython.p_double = self.k[0]
        for i in range(15):
            y[i] = float(x[i])
        self.evaluate(y, out)
        return tuple([out[i] for i in range(15)])

    def evaluate(self, y, out):
        """dx/dt at the state ``y`` into ``out`` (15 values each; the equations of the module docstring)."""
        m: float; Ixx: float; Iyy: float; Izz: float; hm: float; ht: float; vi: float
        Z_ht: float; Y_vf: float; N: float; L: float; M: float; fy: float; fz: float   # (not inferred:
        an: float; ae: float; ad: float; Lr: float; Mr: float; Nr: float              # conditional values)
        Tm: float; Tt: float; sigma: float; lt: float; l_ht: float; qs_ht: float; qs_vf: float
        Tm, Tt, sigma, lt, l_ht, qs_ht, qs_vf = self.Tm, self.Tt, self.sigma, self.lt, self.l_ht, self.qs_ht, self.qs_vf
        Ixz = self.Ixz
        sin, cos, tan, sqrt = math.sin, math.cos, math.tan, math.sqrt
        n, e, d, vn, ve, vd, phi, theta, psi = y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], y[8]
        pr, qr, rr, a, b, payload = y[9], y[10], y[11], y[12], y[13], y[14]
        if payload != self.mass_payload:         # the payload repeats across RK stages (k2, k3) and
            # through every stage when not spraying: the loaded airframe's mass properties
            (self.mass_m, self.mass_Ixx, self.mass_Iyy, self.mass_Izz, self.mass_hm,
             self.mass_ht) = self.mass_model(self.mass_constants, payload)
            self.mass_payload = payload
        m, Ixx, Iyy, Izz, hm, ht = self.mass_m, self.mass_Ixx, self.mass_Iyy, self.mass_Izz, self.mass_hm, self.mass_ht
        hm_Tm = hm * Tm
        # Rotor forces and moments in B (design.md section 2).
        sa, ca, sb, cb = sin(a), cos(a), sin(b), cos(b)
        cacb = ca * cb
        # R = Rz(psi) Ry(theta) Rx(phi), body -> NED (ZYX Euler angles), written out.
        cf, sf, ct, st, cp, sp = cos(phi), sin(phi), cos(theta), sin(theta), cos(psi), sin(psi)
        sfst, cfst = sf * st, cf * st
        R00, R01, R02 = ct * cp, sfst * cp - cf * sp, cfst * cp + sf * sp
        R10, R11, R12 = ct * sp, sfst * sp + cf * cp, cfst * sp - sf * cp
        R20, R21, R22 = -st, sf * ct, cf * ct
        # Air-relative velocity in body axes, v_a = R^T (v - wind).
        van, vae, vad = vn - self.wn, ve - self.we, vd - self.wd
        vbx = R00 * van + R10 * vae + R20 * vad
        vby = R01 * van + R11 * vae + R21 * vad
        vbz = R02 * van + R12 * vae + R22 * vad
        if self.airspeed:
            # Section 8. Inflow: v_i sqrt(u_h^2 + (v_i - w)^2) = v_h^2 (momentum theory), Newton
            # on g = v S - v_h^2, g' = S + v (v - w)/S, written as (v S - v_h^2) S / (S^2 + v (v - w)).
            vh2 = self.vh2
            uh2 = vbx * vbx + vby * vby
            vi = self.vi
            dw = vi - vbz                           # two Newton steps from the warm start ...
            S2 = uh2 + dw * dw
            S = sqrt(S2)
            den = S2 + vi * dw
            if den:
                vi -= (vi * S - vh2) * S / den
            dw = vi - vbz
            S2 = uh2 + dw * dw
            S = sqrt(S2)
            den = S2 + vi * dw
            step = (vi * S - vh2) * S / den if den else 0.0
            vi -= step
            if self.first:                          # ... and at the first evaluation on to the tolerance
                self.first = False
                stop = self.stop
                for _ in range(self.iterations - 2):
                    if -stop <= step <= stop:
                        break
                    dw = vi - vbz
                    S2 = uh2 + dw * dw
                    S = sqrt(S2)
                    den = S2 + vi * dw
                    step = (vi * S - vh2) * S / den if den else 0.0
                    vi -= step
            mu2 = uh2 * self.inv_tip2
            # Torque: induced CQ T^1.5 v_i/v_h, climb T (-w)/Omega, profile DQ (1 + k mu^2).
            Qm_a = self.Qi_per_vi * vi - self.T_over_omega * vbz + self.DQ + self.DQ_k * mu2
            self.vi = vi
            self.Qm_a = Qm_a
            self.mu2 = mu2
            # Fuselage in the downwash (Gavrilets): V = |(u, v, w - v_i)|; the hover download
            # (rho/2) S_z v_h^2 at the same thrust is part of Tm (section 8), so it is taken out.
            wf = vbz - vi
            Vf = sqrt(uh2 + wf * wf)
            fus_x, fus_y, fus_z = self.kx * vbx * Vf, self.ky * vby * Vf, self.kz * (wf * Vf + vh2)
            # Horizontal stabiliser (at l_ht behind the CG) and vertical fin (at the tail hub):
            # lift C_La |U| w plus flat-plate |w| w, capped at the flat plate (rho/2) S |V|^2.
            w_ht = vbz + l_ht * qr
            Z_ht = -(self.qsCL_ht * abs(vbx) + qs_ht * abs(w_ht)) * w_ht
            cap = qs_ht * (vbx * vbx + w_ht * w_ht)
            Z_ht = cap if Z_ht > cap else (-cap if Z_ht < -cap else Z_ht)
            u_vf, v_vf, w_vf = vbx - ht * qr, vby - lt * rr + ht * pr, vbz + lt * qr    # v_a + w x r
            U2 = u_vf * u_vf + w_vf * w_vf
            Y_vf = -(self.qsCL_vf * sqrt(U2) + qs_vf * abs(v_vf)) * v_vf
            cap = qs_vf * (U2 + v_vf * v_vf)
            Y_vf = cap if Y_vf > cap else (-cap if Y_vf < -cap else Y_vf)
            # Flap-back: steady a += da/dmu u/(Omega R), b -= da/dmu v/(Omega R),
            # da/dmu = 2 K_mu (4/3 theta_0 - lambda) = 2 K_mu (8 C_T/(a sigma_s) + lambda).
            flap_mu = self.flap_0 + self.flap_1 * (vi - vbz)
            a_mu, b_mu = flap_mu * vbx, -flap_mu * vby
            N = sigma * Qm_a * cacb - self.tail_yaw - lt * Y_vf
            L = hm_Tm * sb - self.ym_Tm * cacb + sigma * ht * Tt + self.Cmb * b + ht * Y_vf
            M = hm_Tm * sa + self.xm_Tm * cacb + self.Cma * a + l_ht * Z_ht
        else:
            # Section 2: per-axis fuselage drag F_i = -rho/2 S_i |v_i| v_i, nothing else.
            fus_x, fus_y, fus_z = self.kx * abs(vbx) * vbx, self.ky * abs(vby) * vby, self.kz * abs(vbz) * vbz
            Y_vf = Z_ht = a_mu = b_mu = 0.0
            N = sigma * self.Qm * cacb - self.tail_yaw
            L = hm_Tm * sb - self.ym_Tm * cacb + sigma * ht * Tt + self.Cmb * b
            M = hm_Tm * sa + self.xm_Tm * cacb + self.Cma * a
        fx = -Tm * sa + fus_x
        fy = Tm * sb + self.sigma_Tt + fus_y + Y_vf
        fz = -Tm * cacb + fus_z + Z_ht
        # Translational: m v' = R f_B + m g e3 (NED).
        an = (R00 * fx + R01 * fy + R02 * fz) / m
        ae = (R10 * fx + R11 * fy + R12 * fz) / m
        ad = (R20 * fx + R21 * fy + R22 * fz) / m + self.gravity
        # ZYX Euler kinematics.
        qs_rc = qr * sf + rr * cf
        dphi = pr + qs_rc * tan(theta)
        dtheta = qr * cf - rr * sf
        dpsi = qs_rc / ct
        # Rotational: J w' = tau - w x J w, J with the Ixz product.
        hx, hy, hz = Ixx * pr - Ixz * rr, Iyy * qr, -Ixz * pr + Izz * rr
        Lr = L - (qr * hz - rr * hy)
        Mr = M - (rr * hx - pr * hz)
        Nr = N - (pr * hy - qr * hx)
        det = Ixx * Izz - Ixz * Ixz
        te = self.te
        out[0], out[1], out[2], out[3], out[4], out[5] = vn, ve, vd, an, ae, ad
        out[6], out[7], out[8] = dphi, dtheta, dpsi
        out[9], out[10], out[11] = (Izz * Lr + Ixz * Nr) / det, Mr / Iyy, (Ixz * Lr + Ixx * Nr) / det
        # First-order flapping: te a' = -a - te q + A_lon dlon + A_lat dlat (+ a_mu, section 8).
        out[12] = (-a - te * qr + self.a_lon + self.a_lat + a_mu) / te
        out[13] = (-b - te * pr + self.b_lon + self.b_lat + b_mu) / te
        out[14] = self.dpayload_on if (self.spraying and payload > 0.0) else 0.0
        return 0

    def integrate(self, s, n, h, flap):             # (C types: dynamics.pxd)
        """``n`` RK4 substeps of length ``h`` from the state ``s`` (15 floats; a new list back),
        the flapping angles kept within ``flap`` and the payload at or above zero after each::

            k1 = f(x),  k2 = f(x + h/2 k1),  k3 = f(x + h/2 k2),  k4 = f(x + h k3)
            x <- x + h/6 (k1 + 2 k2 + 2 k3 + k4)

        element by element, in the operation order of the array form."""
        i: cython.int
        x: cython.p_double = self.x
        y: cython.p_double = self.y
        k1: cython.p_double = self.k[0]
        k2: cython.p_double = self.k[1]
        k3: cython.p_double = self.k[2]
        k4: cython.p_double = self.k[3]
        half: float; sixth: float
        half, sixth = 0.5 * h, h / 6.0
        if len(s) != 15:
            raise ValueError(f"the plant's state has 15 values, got {len(s)}")
        for i in range(15):
            x[i] = s[i]
        for _ in range(n):
            self.evaluate(x, k1)
            for i in range(15):
                y[i] = x[i] + half * k1[i]
            self.evaluate(y, k2)
            for i in range(15):
                y[i] = x[i] + half * k2[i]
            self.evaluate(y, k3)
            for i in range(15):
                y[i] = x[i] + h * k3[i]
            self.evaluate(y, k4)
            for i in range(15):
                x[i] = x[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            x[12] = min(max(x[12], -flap), flap)
            x[13] = min(max(x[13], -flap), flap)
            if x[14] < 0.0:
                x[14] = 0.0
        return [x[i] for i in range(15)]


def rotor_state(p: PlantParams, x: Sequence[float], u: Sequence[float]) -> dict[str, float]:
    """Main-rotor induced velocity v_i (m/s), torque Qm (N m) and advance ratio mu at (x, u),
    from one evaluation of :func:`rate_function` (no second implementation of the torque)."""
    f = rate_function(p, u)
    f(*[float(v) for v in x])
    vi, Qm, mu2 = f.vi, f.Qm_a, f.mu2
    return {"v_i": float(vi), "Qm": float(Qm), "mu": math.sqrt(mu2)}


def saturate_inputs(u: Sequence[float], p: PlantParams) -> tuple[list[float], bool]:
    """Inputs clipped to the actuator limits; the flag tells whether any was clipped."""
    lim = p.limits
    out = list(u)
    out[0] = min(max(u[0], lim.Tm_min), lim.Tm_max)
    out[1] = min(max(u[1], -lim.Tt_max), lim.Tt_max)
    out[2] = min(max(u[2], -lim.cyclic_max), lim.cyclic_max)
    out[3] = min(max(u[3], -lim.cyclic_max), lim.cyclic_max)
    return out, out[0] != u[0] or out[1] != u[1] or out[2] != u[2] or out[3] != u[3]


def check_inputs(u: Sequence[float]) -> None:
    """Raise :class:`PlantInputError` naming the first input that is not finite."""
    for name, value in zip(INPUT_NAMES, u):
        if not math.isfinite(value):
            raise PlantInputError(f"plant input {name!r} is not finite ({value!r})")


def substeps_for(step: float, substep: float) -> int:
    """Number of equal substeps of at most ``substep`` covering a communication step."""
    return max(1, math.ceil(step / substep - 1e-9))


def advance(x: Sequence[float], u: Sequence[float], step: float, p: PlantParams) -> np.ndarray:
    """State after one communication step of length ``step`` with inputs held (zero-order hold).

    Inputs are checked and saturated once; the step is cut into ``n`` equal RK4 substeps of
    at most ``p.numerics.substep``, so that the trajectory does not depend on the master's
    step when that step is a multiple of the substep. After each substep the flapping angles
    are kept within ``flap_max`` and the payload at or above zero (the tank runs dry exactly).
    See :func:`advance_floats` for the arithmetic.
    """
    return np.array(advance_floats([float(v) for v in x], u, step, p))


def advance_floats(x: list[float], u: Sequence[float], step: float, p: PlantParams) -> list[float]:
    """:func:`advance` on a list of floats, returning a new list (what the FMU wrapper calls).

    Classical RK4 with substep h on f = :func:`rate_function` (inputs held),
    :meth:`PlantRates.integrate`: a 15-state system is far too small for numpy to pay off (an
    array operation costs about a microsecond, the scalar arithmetic of a whole stage less), so
    the stages are scalar loops and the derivative is plain scalar code (in the compiled kernel
    on C arrays). The operation order is that of the array form, so the results are the same
    bit for bit.
    """
    check_inputs(u)
    if not step > 0.0:
        raise ValueError(f"communication step must be positive, got {step!r}")
    u_sat, _ = saturate_inputs(u, p)
    n = substeps_for(step, p.numerics.substep)
    rates = _rates_for(p)
    rates.hold(u_sat)
    return rates.integrate(x, n, step / n, p.limits.flap_max)


_RATES: dict[tuple[int, int], tuple] = {}


def _rates_for(p: PlantParams) -> PlantRates:
    """The integrator's :class:`PlantRates` of ``p``, made once per parameter object and thread
    (:meth:`PlantRates.hold` restarts it at every step: nothing of a step is kept for the next)."""
    key = (id(p), get_ident())
    cached = _RATES.get(key)
    if cached is not None and cached[0] is p:
        return cached[1]
    if len(_RATES) > 16:                         # parameter objects come and go (tests, studies)
        _RATES.clear()
    rates = PlantRates(p)
    _RATES[key] = (p, rates)
    return rates


def initial_state(p: PlantParams, *, x: float = 0.0, y: float = 0.0, h: float = 0.0, vx: float = 0.0,
                  vy: float = 0.0, vh: float = 0.0, phi: float = 0.0, theta: float = 0.0, psi: float = 0.0,
                  p_rate: float = 0.0, q_rate: float = 0.0, r_rate: float = 0.0, a_flap: float = 0.0,
                  b_flap: float = 0.0, payload: float | None = None) -> np.ndarray:
    """State vector from user-frame values; the payload defaults to the configuration's."""
    m_p = p.payload.payload_mass if payload is None else payload
    return np.array([x, y, down_from_up(h), vx, vy, down_from_up(vh), phi, theta, psi, p_rate, q_rate, r_rate, a_flap, b_flap, m_p],
                    dtype=float)


def initial_values(x: Sequence[float]) -> dict[str, float]:
    """``{initial-state parameter: value}`` that makes :func:`initial_state` give back ``x``
    (its inverse, user frame: h and vh up-positive; the payload is a parameter of its own)."""
    ix = IX
    values = (x[ix["n"]], x[ix["e"]], up_from_down(x[ix["d"]]), x[ix["vn"]], x[ix["ve"]], up_from_down(x[ix["vd"]]),
              x[ix["phi"]], x[ix["theta"]], x[ix["psi"]], x[ix["p"]], x[ix["q"]], x[ix["r"]],
              x[ix["a_flap"]], x[ix["b_flap"]])
    return {name: float(v) for name, v in zip(INITIAL_STATE_NAMES, values)}

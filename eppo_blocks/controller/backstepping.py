r"""Adaptive backstepping inner loop on Pi = [phi, theta, psi, z], Omega = [p, q, r, Vz] (design.md section 4).

Here z = h (altitude, up-positive) and Vz = vh, the user-frame quantities of design.md section 1;
all four channels then share one form Pi' = Gamma(Pi) Omega with
Gamma = blockdiag(W(phi, theta), 1) and W the ZYX Euler-rate matrix
(phi' = p + (q sin phi + r cos phi) tan theta, theta' = q cos phi - r sin phi,
psi' = (q sin phi + r cos phi) / cos theta).

Design model (design.md section 2 rigid body; rotor forces and moments taken as the inputs)::

    J w' + w x J w = [L, M, N]       m vh' = Fz - m g       Fz = upward rotor force

with J = [[Ixx, 0, -Ixz], [0, Iyy, 0], [-Ixz, 0, Izz]]. Both are linear in
Lambda = [Ixx, Iyy, Izz, Ixz, m]: for any a = [a_p, a_q, a_r, a_v],
M a + c(Omega) = Y(Omega, a) Lambda with M = blockdiag(J, m) and the regressor::

          Ixx      Iyy     Izz     Ixz            m
    L  [  a_p     -q r     q r    -a_r - p q      0       ]
    M  [  p r      a_q    -p r     p^2 - r^2      0       ]
    N  [ -p q      p q     a_r     q r - a_p      0       ]
    Fz [  0        0       0       0              a_v + g ]

(expand J a + w x J w: e.g. L = Ixx a_p - Ixz (a_r + p q) + (Izz - Iyy) q r), so that the
true dynamics are  M Omega' = tau - c(Omega),  tau = [L, M, N, Fz].

Step 1 (design.md section 4; the integral term is allowed there)::

    delta1 = Pi - Pi_d (heading error wrapped),   xi' = delta1
    Omega_d = Gamma^-1 (Pi_d' - K1 delta1 - Ki xi)
    V1 = 1/2 delta1^T delta1 + 1/2 xi^T Ki xi

Step 2::

    delta2 = Omega - Omega_d
    tau_d = Y(Omega, Omega_d') Lambda_hat - Gamma^T delta1 - K2 delta2
    Lambda_hat' = Proj(-Theta Y^T delta2)            (Theta = Theta^T > 0)
    V2 = V1 + 1/2 delta2^T M delta2 + 1/2 Lambda_tilde^T Theta^-1 Lambda_tilde,
    Lambda_tilde = Lambda_hat - Lambda

Lyapunov argument (constant true Lambda, tau = tau_d, Pi_d and its derivatives known). From
Pi' = Gamma Omega = Gamma (Omega_d + delta2):  delta1' = -K1 delta1 - Ki xi + Gamma delta2, so
V1' = delta1^T delta1' + xi^T Ki delta1 = -delta1^T K1 delta1 + delta1^T Gamma delta2.
From the dynamics, M delta2' = tau - c - M Omega_d' = tau_d - Y(Omega, Omega_d') Lambda
= Y Lambda_tilde - Gamma^T delta1 - K2 delta2, and M' = 0, Lambda_tilde' = Lambda_hat'. Hence::

    V2' = -delta1^T K1 delta1 + delta1^T Gamma delta2
          + delta2^T (Y Lambda_tilde - Gamma^T delta1 - K2 delta2) + Lambda_tilde^T Theta^-1 Lambda_hat'
        = -delta1^T K1 delta1 - delta2^T K2 delta2
          + Lambda_tilde^T Theta^-1 (Lambda_hat' + Theta Y^T delta2)
        = -delta1^T K1 delta1 - delta2^T K2 delta2 + Lambda_tilde^T Theta^-1 (Proj(u) - u),  u = -Theta Y^T delta2.

The cross terms delta1^T Gamma delta2 cancel (that is what -Gamma^T delta1 is for) and so do
the parameter terms when Proj(u) = u. Proj is the projection of u onto the tangent cone T of
the box B = [lambda_min, lambda_max] at Lambda_hat in the metric of Theta^-1
(:func:`project_to_tangent_cone`): for a projection onto a convex cone,
(u - Proj u)^T Theta^-1 (w - Proj u) <= 0 for every w in T and (u - Proj u)^T Theta^-1 Proj u = 0;
the true Lambda lies in B, so w = Lambda - Lambda_hat is in T and the last term is <= 0.
So V2' <= -delta1^T K1 delta1 - delta2^T K2 delta2 <= 0 with K1, K2 > 0 diagonal and Ki >= 0;
V2 is non-increasing, delta1, delta2, Lambda_tilde stay bounded and (Barbalat) delta1, delta2 -> 0.
With a diagonal Theta the projection just zeroes the components that push out of the box.
The units of the terms of V2 are mixed (rad^2, J, ...); V1 has weight 1 as in design.md section 4.

Step 3 keeps part of the rotor's own rate damping (eppo_blocks.controller.rotor_inversion, rate_cancellation
c < 1): with quasi-steady flapping the rotor delivers tau = tau_d - D delta2 instead of tau_d,
D = (1 - c) te diag(k_b, k_a, 0, 0) >= 0 (k = hm Tm + C, to first order in the flap offset). Then
M delta2' = Y Lambda_tilde - Gamma^T delta1 - (K2 + D) delta2 and the same steps give::

    V2' = -delta1^T K1 delta1 - delta2^T (K2 + D) delta2 + Lambda_tilde^T Theta^-1 (Proj(u) - u)
        <= -delta1^T K1 delta1 - delta2^T K2 delta2

so the kept damping only adds dissipation (tests/test_controller_lyapunov.py drives the design
model with it). The adaptive law is unchanged: D is known and not estimated.

What the argument leaves out (the plant has it): the rotor flapping lag between the flap
demand and the moment, the hub-height change with payload, fuselage drag and the actuator
limits; and, while spraying, Lambda' != 0 (the known mass flow is fed into m_hat, so
m_tilde' stays the adaptive term alone, but the inertias change unmodelled).
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np


def gamma_matrix(phi: float, theta: float) -> np.ndarray:
    """Gamma = blockdiag(W, 1): Pi' = Gamma Omega (ZYX Euler rates; z' = Vz)."""
    sf, cf, tt, ct = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
    return np.array([[1.0, sf * tt, cf * tt, 0.0],
                     [0.0, cf, -sf, 0.0],
                     [0.0, sf / ct, cf / ct, 0.0],
                     [0.0, 0.0, 0.0, 1.0]])


def gamma_inverse(phi: float, theta: float) -> np.ndarray:
    """Gamma^-1 = blockdiag(W^-1, 1), W^-1 = [[1, 0, -s_th], [0, c_ph, s_ph c_th], [0, -s_ph, c_ph c_th]]."""
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    return np.array([[1.0, 0.0, -st, 0.0],
                     [0.0, cf, sf * ct, 0.0],
                     [0.0, -sf, cf * ct, 0.0],
                     [0.0, 0.0, 0.0, 1.0]])


def gamma_inverse_rate(phi: float, theta: float, dphi: float, dtheta: float) -> np.ndarray:
    """d/dt Gamma^-1 = dGamma^-1/dphi phi' + dGamma^-1/dtheta theta'."""
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    return np.array([[0.0, 0.0, -ct * dtheta, 0.0],
                     [0.0, -sf * dphi, cf * ct * dphi - sf * st * dtheta, 0.0],
                     [0.0, -cf * dphi, -sf * ct * dphi - cf * st * dtheta, 0.0],
                     [0.0, 0.0, 0.0, 0.0]])


def regressor(omega: np.ndarray, accel: np.ndarray, gravity: float) -> np.ndarray:
    """Y(Omega, a), 4 x 5, with Y Lambda = M a + c(Omega) (module docstring)."""
    p, q, r, _ = omega
    ap, aq, ar, av = accel
    return np.array([[ap, -q * r, q * r, -ar - p * q, 0.0],
                     [p * r, aq, -p * r, p * p - r * r, 0.0],
                     [-p * q, p * q, ar, q * r - ap, 0.0],
                     [0.0, 0.0, 0.0, 0.0, av + gravity]])


def mass_matrix(lam: np.ndarray) -> np.ndarray:
    """M = blockdiag(J, m) of Lambda = [Ixx, Iyy, Izz, Ixz, m]."""
    Ixx, Iyy, Izz, Ixz, m = lam
    return np.array([[Ixx, 0.0, -Ixz, 0.0], [0.0, Iyy, 0.0, 0.0], [-Ixz, 0.0, Izz, 0.0], [0.0, 0.0, 0.0, m]])


@dataclass(frozen=True)
class BacksteppingTerms:
    """Everything steps 1 and 2 compute at one instant (module docstring for the symbols)."""
    delta1: np.ndarray
    delta2: np.ndarray
    omega_d: np.ndarray
    omega_d_rate: np.ndarray
    Y: np.ndarray
    tau_d: np.ndarray


def backstepping_terms(Pi: np.ndarray, Omega: np.ndarray, delta1: np.ndarray, Pi_d_rate: np.ndarray,
                       Pi_d_acc: np.ndarray, xi: np.ndarray, lam_hat: np.ndarray, K1: np.ndarray,
                       Ki: np.ndarray, K2: np.ndarray, gravity: float) -> BacksteppingTerms:
    """Steps 1 and 2: virtual control Omega_d, its exact derivative, and the demand tau_d.

    ``delta1`` = Pi - Pi_d is passed in (the caller wraps its heading component).
    Omega_d' = Gamma^-1 rho' + (Gamma^-1)' rho with rho = Pi_d' - K1 delta1 - Ki xi,
    rho' = Pi_d'' - K1 delta1' - Ki delta1, delta1' = Gamma Omega - Pi_d' and
    (phi', theta') = rows 1-2 of Gamma Omega: all from measurements and reference states.
    The arithmetic is :func:`backstepping_values`; this packs it into arrays."""
    delta2, omega_d, omega_d_rate, Y, tau_d = backstepping_values(
        float(Pi[0]), float(Pi[1]), [float(v) for v in Omega], [float(v) for v in delta1],
        [float(v) for v in Pi_d_rate], [float(v) for v in Pi_d_acc], [float(v) for v in xi],
        [float(v) for v in lam_hat], [float(v) for v in K1], [float(v) for v in Ki], [float(v) for v in K2],
        float(gravity))
    return BacksteppingTerms(np.array(delta1, dtype=float), np.array(delta2), np.array(omega_d),
                             np.array(omega_d_rate), np.array(Y), np.array(tau_d))


def backstepping_values(phi: float, theta: float, omega, delta1, pi_d_rate, pi_d_acc, xi, lam_hat,
                        K1, Ki, K2, gravity: float):
    """:func:`backstepping_terms` on plain floats (sequences of 4, ``lam_hat`` of 5).

    Returns ``(delta2, omega_d, omega_d_rate, Y, tau_d)`` as tuples (``Y`` a 4-tuple of rows).
    The products with Gamma = :func:`gamma_matrix`, Gamma^-1 = :func:`gamma_inverse`,
    (Gamma^-1)' = :func:`gamma_inverse_rate` and Y = :func:`regressor` are written out term by
    term (their zero entries dropped): at 4 x 4 a numpy product costs more than the arithmetic.
    The results equal the matrix form up to rounding (a test compares them)."""
    # C doubles when compiled (design.md section 11); Python ignores these annotations.
    p: float; q: float; r: float; vh: float; d1p: float; d1t: float; d1s: float; d1z: float
    sf: float; cf: float; st: float; ct: float; tt: float; sf_tt: float; cf_tt: float; sf_ct: float
    cf_ct: float; sfct: float; cfct: float; dphi: float; dtheta: float; dpsi: float
    rho0: float; rho1: float; rho2: float; rho3: float; rr0: float; rr1: float; rr2: float; rr3: float
    ap: float; aq: float; ar: float; av: float; qr: float; pr: float; pq: float
    Ixx: float; Iyy: float; Izz: float; Ixz: float; m: float
    p, q, r, vh = omega
    d1p, d1t, d1s, d1z = delta1
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    tt = math.tan(theta)
    sf_tt, cf_tt, sf_ct, cf_ct = sf * tt, cf * tt, sf / ct, cf / ct     # Gamma's entries
    sfct, cfct = sf * ct, cf * ct                                       # Gamma^-1's entries
    # Pi' = Gamma Omega
    dphi = p + sf_tt * q + cf_tt * r
    dtheta = cf * q - sf * r
    dpsi = sf_ct * q + cf_ct * r
    # rho = Pi_d' - K1 delta1 - Ki xi;  Omega_d = Gamma^-1 rho
    rho0 = pi_d_rate[0] - K1[0] * delta1[0] - Ki[0] * xi[0]           # (written out: a generator
    rho1 = pi_d_rate[1] - K1[1] * delta1[1] - Ki[1] * xi[1]           # costs more than its arithmetic)
    rho2 = pi_d_rate[2] - K1[2] * delta1[2] - Ki[2] * xi[2]
    rho3 = pi_d_rate[3] - K1[3] * delta1[3] - Ki[3] * xi[3]
    omega_d = (rho0 - st * rho2, cf * rho1 + sfct * rho2, -sf * rho1 + cfct * rho2, rho3)
    # rho' = Pi_d'' - K1 (Pi' - Pi_d') - Ki delta1
    rr0 = pi_d_acc[0] - K1[0] * (dphi - pi_d_rate[0]) - Ki[0] * delta1[0]
    rr1 = pi_d_acc[1] - K1[1] * (dtheta - pi_d_rate[1]) - Ki[1] * delta1[1]
    rr2 = pi_d_acc[2] - K1[2] * (dpsi - pi_d_rate[2]) - Ki[2] * delta1[2]
    rr3 = pi_d_acc[3] - K1[3] * (vh - pi_d_rate[3]) - Ki[3] * delta1[3]
    # Omega_d' = Gamma^-1 rho' + (Gamma^-1)' rho, (Gamma^-1)' from phi' = dphi, theta' = dtheta
    ap = (rr0 - st * rr2) + (-ct * dtheta) * rho2
    aq = (cf * rr1 + sfct * rr2) + ((-sf * dphi) * rho1 + (cfct * dphi - sf * st * dtheta) * rho2)
    ar = (-sf * rr1 + cfct * rr2) + ((-cf * dphi) * rho1 + (-sfct * dphi - cf * st * dtheta) * rho2)
    av = rr3
    omega_d_rate = (ap, aq, ar, av)
    delta2 = (p - omega_d[0], q - omega_d[1], r - omega_d[2], vh - omega_d[3])
    # Y(Omega, Omega_d') (regressor) and tau_d = Y Lambda_hat - Gamma^T delta1 - K2 delta2
    qr, pr, pq = q * r, p * r, p * q
    Y = ((ap, -qr, qr, -ar - pq, 0.0),
         (pr, aq, -pr, p * p - r * r, 0.0),
         (-pq, pq, ar, qr - ap, 0.0),
         (0.0, 0.0, 0.0, 0.0, av + gravity))
    Ixx, Iyy, Izz, Ixz, m = lam_hat
    tau_d = (ap * Ixx - qr * Iyy + qr * Izz + (-ar - pq) * Ixz - d1p - K2[0] * delta2[0],
             pr * Ixx + aq * Iyy - pr * Izz + (p * p - r * r) * Ixz
             - (sf_tt * d1p + cf * d1t + sf_ct * d1s) - K2[1] * delta2[1],
             -pq * Ixx + pq * Iyy + ar * Izz + (qr - ap) * Ixz
             - (cf_tt * d1p - sf * d1t + cf_ct * d1s) - K2[2] * delta2[2],
             (av + gravity) * m - d1z - K2[3] * delta2[3])
    return delta2, omega_d, omega_d_rate, Y, tau_d


def project_to_tangent_cone(u: np.ndarray, lam_hat: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                            theta: np.ndarray) -> np.ndarray:
    """Proj(u): u projected onto the box's tangent cone at ``lam_hat`` in the Theta^-1 metric.

    Active constraints are the components at a bound (lam_hat_i >= hi_i: v_i <= 0 required;
    lam_hat_i <= lo_i: v_i >= 0). The projection solves min (v - u)^T Theta^-1 (v - u) over the
    cone. For a set S of constraints held at v_S = 0 the minimiser is
    v = u - Theta E (E^T Theta E)^-1 E^T u (E = columns of I in S), with multipliers
    lam = (E^T Theta E)^-1 E^T u; the KKT conditions are s_i v_i <= 0 off S and s_i lam_i >= 0 on S
    (s_i = +1 at an upper, -1 at a lower bound). The sets are tried by size, then index: the
    first one meeting KKT is the (unique) projection. Without an active constraint Proj(u) = u.
    """
    side = np.where(lam_hat >= hi, 1.0, np.where(lam_hat <= lo, -1.0, 0.0))
    active = [i for i in range(len(u)) if side[i] != 0.0]
    if not active or all(side[i] * u[i] <= 0.0 for i in active):
        return u
    scale = 1e-12 * (float(np.max(np.abs(u))) + 1e-300)
    for size in range(1, len(active) + 1):
        for held in itertools.combinations(active, size):
            idx = list(held)
            sub = theta[np.ix_(idx, idx)]
            lam = np.linalg.solve(sub, u[idx])
            v = u - theta[:, idx] @ lam
            v[idx] = 0.0
            if all(side[i] * lam[k] >= -scale for k, i in enumerate(idx)) and \
                    all(side[i] * v[i] <= scale for i in active if i not in held):
                return v
    raise AssertionError("no KKT point found for the box projection (cannot happen for Theta > 0)")


def adaptation_rate(terms: BacksteppingTerms, lam_hat: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                    theta: np.ndarray) -> np.ndarray:
    """Lambda_hat' = Proj(-Theta Y^T delta2) (module docstring); arithmetic of :func:`adaptation_rate_values`."""
    return np.array(adaptation_rate_values(terms.Y.tolist(), terms.delta2.tolist(), lam_hat.tolist(),
                                           lo.tolist(), hi.tolist(), theta))


def adaptation_rate_values(Y, delta2, lam_hat, lo, hi, theta) -> list[float]:
    """:func:`adaptation_rate` on plain floats (``Y`` 4 rows of 5, ``theta`` 5 x 5, nested sequences).

    u = -Theta Y^T delta2, written out; inside the box (the usual case) Proj(u) = u at once,
    otherwise :func:`project_to_tangent_cone` solves the projection."""
    # C doubles when compiled (design.md section 11); the sums in the same order as the matrix form's.
    d0: float; d1: float; d2: float; d3: float; t0: float; t1: float; t2: float; t3: float; t4: float
    y00: float; y01: float; y02: float; y03: float; y04: float; y10: float; y11: float; y12: float
    y13: float; y14: float; y20: float; y21: float; y22: float; y23: float; y24: float; y30: float
    y31: float; y32: float; y33: float; y34: float
    w0: float; w1: float; w2: float; w3: float; w4: float
    d0, d1, d2, d3 = delta2
    y0, y1, y2, y3 = Y
    y00, y01, y02, y03, y04 = y0
    y10, y11, y12, y13, y14 = y1
    y20, y21, y22, y23, y24 = y2
    y30, y31, y32, y33, y34 = y3
    w0 = y00 * d0 + y10 * d1 + y20 * d2 + y30 * d3           # Y^T delta2
    w1 = y01 * d0 + y11 * d1 + y21 * d2 + y31 * d3
    w2 = y02 * d0 + y12 * d1 + y22 * d2 + y32 * d3
    w3 = y03 * d0 + y13 * d1 + y23 * d2 + y33 * d3
    w4 = y04 * d0 + y14 * d1 + y24 * d2 + y34 * d3
    u = []
    for row in theta:
        t0, t1, t2, t3, t4 = row
        u.append(-(t0 * w0 + t1 * w1 + t2 * w2 + t3 * w3 + t4 * w4))
    for value, low, high in zip(lam_hat, lo, hi):
        if value >= high or value <= low:
            return project_to_tangent_cone(np.array(u), np.array(lam_hat, dtype=float), np.array(lo, dtype=float),
                                           np.array(hi, dtype=float), np.asarray(theta, dtype=float)).tolist()
    return u


def lyapunov_V2(delta1: np.ndarray, delta2: np.ndarray, xi: np.ndarray, lam_hat: np.ndarray,
                lam_true: np.ndarray, Ki: np.ndarray, theta_inv: np.ndarray) -> float:
    """V2 = 1/2 delta1^T delta1 + 1/2 xi^T Ki xi + 1/2 delta2^T M delta2 + 1/2 tilde^T Theta^-1 tilde.

    M is the *true* mass matrix (of ``lam_true``), tilde = lam_hat - lam_true."""
    tilde = lam_hat - lam_true
    return float(0.5 * delta1 @ delta1 + 0.5 * xi @ (Ki * xi) + 0.5 * delta2 @ mass_matrix(lam_true) @ delta2
                 + 0.5 * tilde @ theta_inv @ tilde)

"""Barrier (control-barrier-function) filter of the safety layer ([S1], design.md section 3b); argument in docs/design.md section 3c.

For every obstacle i, c_i(p) is the signed Euclidean clearance to its minimum safety area
(:func:`eppo_blocks.commander.obstacles.signed_clearance`) and grad c_i = (g_x, g_y, g_z) its gradient
(:func:`clearance_gradient`, |grad c_i| = 1 outside the area). With the closed loop modelled as
a first-order velocity lag v' = (u - v) / tau (u the commanded horizontal velocity), the barrier
with lag allowance (an exponential / high-order CBF: Nguyen & Sreenath 2016, Xiao & Belta 2019)::

    psi_i = c_i - margin + tau * dc_i/dt,    dc_i/dt = g_h . v_h + g_z v_h_up   (measured v)

has d psi_i/dt = g_h . u + g_z vh + tau * (v . Hess c_i . v) >= g_h . u + g_z vh + tau kappa_i for convex
areas, kappa_i (:func:`clearance_curvature`) the curvature term where it is known exactly (beside a round
side or a vertical edge: |v_t|^2 / r, v_t the horizontal velocity across the gradient, r the distance from
the axis or edge, times sin(alpha) on a cone's side) and 0 elsewhere (Hess c_i >= 0 outside a convex set,
so 0 is a lower bound). The term is what lets a helicopter pass an area tangentially at speed: without it
the barrier treats the closing speed of a passing flight as if it went on, and crawls through gaps whose
straight line keeps metres of clearance (design.md section 3c). Keeping d psi_i/dt >= -alpha psi_i
therefore asks for the half-plane condition on u::

    g_h,i . u >= b_i = -alpha psi_i - g_z,i vh - tau kappa_i

and {psi_i >= 0} is forward invariant; psi_i >= 0 gives dc_i/dt >= -(c_i - margin)/tau, hence
c_i - margin >= (c_i(0) - margin) exp(-t / tau) > 0: the margin is never crossed.

:func:`filter_velocity` is the minimal change of the nominal command u_nom that meets every
half-plane (a 2-D quadratic programme, solved exactly by enumerating active sets of at most
two constraints). In the safe set (all psi_i >= 0, b_i <= 0) u = 0 is feasible, so the
programme always has a solution there; outside it, the least-violation candidate is taken.

**Model-state form** (``barrier_model`` = 1, models/safety.toml; docs/design.md section 3c). The
lag allowance above feeds the *measured* velocity back: between two barriers of normals +-theta the
vertex's lateral part is ``u_lat = ... - alpha tau v_lat``, a gain alpha tau (1.2 shipped) round a loop
that also holds the nose's lag, which the first-order model leaves out. The model-state form writes the
barrier on the commander's own state of the lag model instead, driven by the filter's output u (a
reference-model barrier, robust to the model's mismatch: Ames et al. 2019, robust CBFs; Kolathaya &
Ames 2019, input-to-state safety)::

    v_hat' = (u - v_hat) / tau + d_hat     (d_hat the disturbance estimate)
    psi_i  = c_i - margin + tau (g_h . v_hat + g_z vh)

so that, with e = v - v_hat, ``d psi_i/dt = g_h . u + g_z vh + tau g_h . d_hat + tau v . Hess c . v_hat + g_h . e``.
The half-plane is the same formula with v_hat in psi and the cross curvature term ``kappa = v . Hess c . v_hat``
(:func:`clearance_curvature` with w = v_hat: exact where the Hessian is known, else >= -|e|^2 / (4 c)).
{psi_i >= 0} is invariant up to e (input-to-state safe, ``psi_i >= -sup(-g . e) / alpha``); in the lag
model driven by the realised command u_r, ``e' = (u_r - u - e) / tau + (d - d_hat)``.

The helicopter flies ``speed_cmd`` along its *heading*, which lags the yaw command.
:func:`heading_speed_limit` therefore also caps the speed so that every direction between the
measured yaw and the yaw command (the arc the heading sweeps) meets the half-planes:
s <= (alpha psi_i + g_z vh) / max(0, -min over the arc of g_h,i . e).
"""
from __future__ import annotations

import math
from typing import Sequence

from eppo_blocks.commander.obstacles import SHAPE_CONE, SHAPE_CUBOID, SHAPE_CYLINDER, Obstacle, cuboid_local, signed_clearance

Constraint = tuple[float, float, float]   # (g_x, g_y, b): g_x u_x + g_y u_y >= b


def clearance_gradient(ob: Obstacle, x: float, y: float, h: float) -> tuple[float, float, float, float]:
    """(c, g_x, g_y, g_z): the signed clearance of :func:`~eppo_blocks.commander.obstacles.signed_clearance`
    and its gradient (unit vector from the area's nearest point outside; the normal of the
    nearest face inside)."""
    dx, dy = x - ob.x, y - ob.y
    dz = h - ob.height
    if ob.shape == SHAPE_CONE:
        r = math.hypot(dx, dy)
        ex, ey = (dx / r, dy / r) if r > 0.0 else (1.0, 0.0)
        ca, sa = math.cos(ob.alpha), math.sin(ob.alpha)
        if r * ca - dz * sa >= 0.0:
            return r * sa + dz * ca, sa * ex, sa * ey, ca
        d = math.hypot(r, dz)
        if d == 0.0:
            return 0.0, 0.0, 0.0, 1.0
        return d, r / d * ex, r / d * ey, dz / d
    if ob.shape == SHAPE_CYLINDER:
        r = math.hypot(dx, dy)
        ex, ey = (dx / r, dy / r) if r > 0.0 else (1.0, 0.0)
        qr = r - ob.radius
        if qr > 0.0 or dz > 0.0:
            pr, pz = max(qr, 0.0), max(dz, 0.0)
            d = math.hypot(pr, pz)
            return d, pr / d * ex, pr / d * ey, pz / d
        return (qr, ex, ey, 0.0) if qr >= dz else (dz, 0.0, 0.0, 1.0)
    u, w = cuboid_local(ob, dx, dy)
    qu, qw = abs(u) - 0.5 * ob.width, abs(w) - 0.5 * ob.length
    su, sw = math.copysign(1.0, u), math.copysign(1.0, w)
    if qu > 0.0 or qw > 0.0 or dz > 0.0:
        pu, pw, pz = max(qu, 0.0) * su, max(qw, 0.0) * sw, max(dz, 0.0)
        d = math.sqrt(pu * pu + pw * pw + pz * pz)
        gu, gw, gz = pu / d, pw / d, pz / d
        c = d
    else:
        c = max(qu, qw, dz)
        gu, gw, gz = (su, 0.0, 0.0) if c == qu else ((0.0, sw, 0.0) if c == qw else (0.0, 0.0, 1.0))
    ch, sh = math.cos(ob.heading), math.sin(ob.heading)
    return c, ch * gu - sh * gw, sh * gu + ch * gw, gz


def clearance_curvature(ob: Obstacle, x: float, y: float, h: float, vx: float, vy: float,
                        wx: float = math.nan, wy: float = math.nan) -> float:
    """kappa = v . Hess c . v (horizontal v) where the clearance's Hessian is known exactly, 0 elsewhere (module docstring).

    Beside a cylinder's side (below its top, outside its radius): c = r - R, Hess c = (I - e e^T) / r,
    so kappa = |v_t|^2 / r with v_t the horizontal velocity across e (r the distance from the axis).
    Beside a cone's side: c = r sin(alpha) + dz cos(alpha), kappa = sin(alpha) |v_t|^2 / r. Beside a
    cuboid's vertical edge (outside both faces, below the top): c = the horizontal distance d to the
    edge, kappa = |v_t|^2 / d. Elsewhere (flat faces: kappa = 0; above the top: a lower bound 0).

    With a second velocity w (the barrier on the model state, :func:`model_barrier_constraint`) the
    cross term v . Hess c . w: gain v_t w_t / r where the Hessian is known, else its lower bound
    -|v - w|^2 / (4 c) (module docstring of the model form; 0 on flat faces, where Hess c = 0)."""
    cross = not math.isnan(wx)
    if not cross:
        wx, wy = vx, vy
    dx, dy = x - ob.x, y - ob.y
    dz = h - ob.height
    if dz > 0.0:
        return _unknown_hessian_bound(ob, x, y, h, vx - wx, vy - wy) if cross else 0.0
    if ob.shape == SHAPE_CUBOID:
        u, w = cuboid_local(ob, dx, dy)
        qu, qw = abs(u) - 0.5 * ob.width, abs(w) - 0.5 * ob.length
        if qu <= 0.0 or qw <= 0.0:
            return 0.0                               # beside a flat face: Hess c = 0 exactly
        d = math.hypot(qu, qw)
        ch, sh = math.cos(ob.heading), math.sin(ob.heading)
        gu, gw = math.copysign(qu, u) / d, math.copysign(qw, w) / d
        ex, ey = ch * gu - sh * gw, sh * gu + ch * gw
        gain = 1.0
    else:
        d = math.hypot(dx, dy)
        if d <= 0.0:
            return 0.0
        ex, ey = dx / d, dy / d
        if ob.shape == SHAPE_CONE:
            ca, sa = math.cos(ob.alpha), math.sin(ob.alpha)
            if d * ca - dz * sa < 0.0:               # nearest point the apex: not the side's formula
                return _unknown_hessian_bound(ob, x, y, h, vx - wx, vy - wy) if cross else 0.0
            gain = sa
        else:                                        # cylinder
            if d <= ob.radius:
                return 0.0                           # below the top inside the radius: inside the area
            gain = 1.0
    vt = -ey * vx + ex * vy                          # horizontal velocity across the gradient
    wt = -ey * wx + ex * wy
    return gain * vt * wt / d


def _unknown_hessian_bound(ob: Obstacle, x: float, y: float, h: float, ex: float, ey: float) -> float:
    """Lower bound of v . Hess c . w where Hess c is not computed, e = v - w horizontal: for the
    Euclidean distance c to a convex set 0 <= Hess c <= I / c (the distance's level sets curve at most
    as a sphere of radius c round the nearest point), so v . H w = ((v+w) H (v+w) - e H e) / 4
    >= -|e|^2 / (4 c). 0 inside an area (no bound needed there: the barrier is already violated)."""
    c = signed_clearance(ob, x, y, h)
    return -(ex * ex + ey * ey) / (4.0 * c) if c > 0.0 else 0.0


def barrier_constraint(c: float, gx: float, gy: float, gz: float, vx: float, vy: float, vh: float,
                       margin: float, tau: float, alpha: float, kappa: float = 0.0) -> tuple[float, Constraint]:
    """(psi, (g_x, g_y, b)) of one obstacle: psi = c - margin + tau (g . v), b = -alpha psi - g_z vh - tau kappa
    (kappa: :func:`clearance_curvature`, or 0, the former bound). The model-state form passes v = v_hat
    and the cross term kappa = v . Hess c . v_hat (module docstring)."""
    psi = c - margin + tau * (gx * vx + gy * vy + gz * vh)
    return psi, (gx, gy, -alpha * psi - gz * vh - tau * kappa)


def _violation(u: tuple[float, float], constraints: Sequence[Constraint]) -> float:
    return max((b - gx * u[0] - gy * u[1] for gx, gy, b in constraints), default=0.0)


def filter_velocity(ux: float, uy: float, constraints: Sequence[Constraint], tol: float = 1e-9
                    ) -> tuple[float, float, bool]:
    """Minimal change of (ux, uy) meeting every half-plane g . u >= b (module docstring).

    Returns (ux', uy', feasible). Candidates: the nominal command, its projection on each
    constraint's line, the intersection of each pair of lines; the feasible one nearest the
    nominal wins (ties: the first in that order); if none is feasible, the one of least
    violation."""
    active = [cst for cst in constraints if cst[2] - cst[0] * ux - cst[1] * uy > 0.0]
    if not active:
        return ux, uy, True
    candidates = []
    for gx, gy, b in constraints:
        g2 = gx * gx + gy * gy
        if g2 > 0.0:
            k = (b - gx * ux - gy * uy) / g2
            if k > 0.0:
                candidates.append((ux + k * gx, uy + k * gy))
    n = len(constraints)
    for i in range(n):
        ax, ay, ab = constraints[i]
        for j in range(i + 1, n):
            bx, by, bb = constraints[j]
            det = ax * by - ay * bx
            if abs(det) > 1e-12:
                candidates.append(((ab * by - bb * ay) / det, (ax * bb - bx * ab) / det))
    best, best_cost = None, math.inf
    for cand in candidates:
        if _violation(cand, constraints) <= tol:
            cost = (cand[0] - ux) ** 2 + (cand[1] - uy) ** 2
            if cost < best_cost:
                best, best_cost = cand, cost
    if best is not None:
        return best[0], best[1], True
    fallback = min(candidates or [(0.0, 0.0)], key=lambda cand: (_violation(cand, constraints),
                                                                  (cand[0] - ux) ** 2 + (cand[1] - uy) ** 2))
    return fallback[0], fallback[1], False


def arc_min_cos(theta_n: float, psi_a: float, psi_b: float) -> float:
    """min over headings e on the short arc from psi_a to psi_b of cos(angle(e) - theta_n)."""
    span = math.remainder(psi_b - psi_a, 2.0 * math.pi)
    lo = min(math.cos(psi_a - theta_n), math.cos(psi_b - theta_n))
    back = math.remainder(theta_n + math.pi - psi_a, 2.0 * math.pi)   # where cos = -1, from psi_a
    if (span >= 0.0 and 0.0 <= back <= span) or (span < 0.0 and span <= back <= 0.0):
        return -1.0
    return lo


def heading_speed_limit(constraints: Sequence[Constraint], psi_a: float, psi_b: float) -> float:
    """Largest speed s >= 0 with g . (s e) >= b for every e on the arc psi_a -> psi_b (module docstring).

    A constraint the heading arc points away from (min g . e >= 0) limits nothing; one it points
    into allows s <= -b / (-min g . e) when b <= 0, and only s = 0 when b > 0."""
    limit = math.inf
    for gx, gy, b in constraints:
        gn = math.hypot(gx, gy)
        if gn == 0.0:
            continue
        towards = -gn * arc_min_cos(math.atan2(gy, gx), psi_a, psi_b)
        if towards > 0.0:
            limit = min(limit, max(0.0, -b) / towards)
    return limit

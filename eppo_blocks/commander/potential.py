"""Repulsive potential fields: the improved field and the paper's traditional baseline (design.md section 3).

Both are repulsive-only (no attractive field: the nominal guidance plays that role) and
use the generalized Morse function of the paper. For one obstacle, with gap = d - d_min
(distance beyond the minimum safety distance) and within the field's reach
gap <= rho0 (the paper's ||rho_HT||max = d_min + rho0):

* [R5] Jr = g (1 + f(V)) exp(-gap / n),  force magnitude F = (g / n)(1 + f(V)) exp(-gap / n),
  directed from the obstacle to the helicopter; 0 beyond the reach. We subtract the value
  at the reach, F = (g/n)(1 + f)[exp(-gap/n) - exp(-rho0/n)], so that F is continuous
  (see :func:`morse_force`).
* [R3] V = -dd/dt, the closing speed (positive while approaching), from the measured velocity.
* [R4] f(V) = 1 - exp(-V / V_ref) for V > 0, else 0: increasing, below 1.

F falls with distance, grows with the closing speed, and for fixed d and V a smaller d_min
gives a smaller F (design.md section 0). Inside the minimum safety area (gap < 0, a collision)
the force is held at its boundary value (gap taken as 0): it keeps pushing out, it stays
finite however deep the point, and the violation flag reports the collision.

The improved field (the paper's) uses the horizontal distance d to the obstacle's axis and
the shape's d_min (:mod:`eppo_blocks.commander.obstacles`); a *tall* obstacle acts horizontally while
the helicopter is below its top, a *low* one acts vertically (upwards), scaled by [R1b].

[R1b] (our refinement of [R1]/[R5], beyond the specification) the climb over a low obstacle stops once
the helicopter clears its top z0 (a cone's apex) by the margin Delta = ``apex_margin``::

    F_h = w(h) F,   w(h) = min(1, max(0, (z0 + Delta - h) / Delta))

w = 1 up to the top, falls linearly to 0 at Delta above it. Without it, the [R1]/[R5] force
depends on the horizontal gap d - gamma_l(h) only, which is smallest right over the apex
(gamma_l = 0, d -> 0): the climb command stays saturated until the helicopter has passed
the axis, however high it already is (4-12 m over the paper's 6 m cone in the closed loop,
where the paper passes 0.6 m over it). With [R1b] the altitude hold and the scaled force
balance at about (z0 + Delta) - Delta k_h (h - zd) / F over the top, a little below
z0 + Delta. The approach is unchanged (w = 1 below the top), so the climb still starts
where [R1]/[R5] start it. A very large Delta (1e3 m) practically gives back the literal
form (w = 1 - (h - z0)/Delta above the top).
Its horizontal direction, and the closing speed V = -(u . v) along it, use
:func:`~eppo_blocks.commander.obstacles.outward_direction`: from T to H for round cross-sections, the
rectangle's outward normal for a cuboid (a deviation from the specification's "from T to H", explained
there).
[R8] The traditional field replaces every obstacle by a sphere, f = 0, and its full 3-D
force acts on both commands.

Forces are velocity changes (m/s), as in the paper's Vd = V + F, so g is in m^2/s.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from eppo_blocks.commander.obstacles import CLASS_LOW, Obstacle, min_safety_distance, outward_direction, traditional_sphere


class ObstacleForce(NamedTuple):
    """The field of one obstacle at one point. ``fx, fy, fh``: north, east, up (m/s).

    A named tuple, not a frozen dataclass: made for every obstacle at every step, and a
    frozen dataclass sets each field through ``object.__setattr__`` (design.md section 11)."""
    acting: bool
    fx: float
    fy: float
    fh: float
    magnitude: float
    ux: float          # horizontal unit vector obstacle -> helicopter (for [R7])
    uy: float
    horizontal: float  # magnitude of the horizontal part


NO_FORCE = ObstacleForce(False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def closing_speed(ux: float, uy: float, vx: float, vy: float) -> float:
    """[R3] V = -dd/dt = -(u . v) for the horizontal unit vector u from obstacle to helicopter."""
    return -(ux * vx + uy * vy)


def speed_factor(V: float, V_ref: float) -> float:
    """[R4] f(V) = 1 - exp(-V / V_ref) for V > 0, else 0 (increasing, f < 1)."""
    return 1.0 - math.exp(-V / V_ref) if V > 0.0 else 0.0


def morse_force(gap: float, f: float, g: float, n: float, rho0: float) -> float:
    """[R5] F = (g / n)(1 + f) [exp(-max(gap, 0) / n) - exp(-rho0 / n)], the Morse force magnitude.

    The paper's force (g/n)(1 + f) exp(-gap/n) minus its value at the reach gap = rho0, so
    that the field falls continuously to 0 where it ends (the paper's form jumps there by
    exp(-rho0/n) of its peak; a jump in the command is what makes a vehicle chatter along the
    reach boundary). Valid for gap <= rho0; the callers return no force beyond."""
    return (g / n) * (1.0 + f) * (math.exp(-max(gap, 0.0) / n) - math.exp(-rho0 / n))


def _horizontal_unit(dx: float, dy: float, d: float, fallback: tuple[float, float]) -> tuple[float, float]:
    # On the axis (d = 0) the direction is undefined: use the given fallback (see improved_force).
    return (dx / d, dy / d) if d > 0.0 else fallback


def apex_weight(ob: Obstacle, h: float, apex_margin: float) -> float:
    """[R1b] w(h) = min(1, max(0, (z0 + Delta - h) / Delta)), Delta = ``apex_margin`` > 0.

    The share of a low obstacle's force that still pushes up at altitude h: 1 up to its top
    z0, 0 from Delta above it (see the module docstring)."""
    return min(1.0, max(0.0, (ob.height + apex_margin - h) / apex_margin))


def improved_force(ob: Obstacle, obstacle_class: int, x: float, y: float, h: float, vx: float, vy: float,
                   g: float, n: float, rho0: float, V_ref: float,
                   fallback: tuple[float, float], *, apex_margin: float) -> ObstacleForce:
    """The improved field of one obstacle ([R1]-[R5], [R1b]) at H = (x, y, h) moving at (vx, vy).

    ``fallback`` is the horizontal unit vector used on the obstacle's axis, where T -> H has
    no direction (the caller passes minus the nominal direction of flight: push back).
    ``apex_margin`` is [R1b]'s Delta (m): a low obstacle's upward force is scaled by
    :func:`apex_weight`. A low obstacle within reach counts as acting even where w = 0 (its
    field reaches the helicopter, which is already high enough)."""
    dx, dy = x - ob.x, y - ob.y
    d = math.hypot(dx, dy)
    low = obstacle_class == CLASS_LOW
    if not low and h >= ob.height:           # a tall obstacle's area ends at its top z0
        return NO_FORCE
    gap = d - min_safety_distance(ob, h, dx, dy)
    if gap > rho0:
        return NO_FORCE
    ux, uy = outward_direction(ob, h, dx, dy) or fallback
    F = morse_force(gap, speed_factor(closing_speed(ux, uy, vx, vy), V_ref), g, n, rho0)
    if low:
        F *= apex_weight(ob, h, apex_margin)
        return ObstacleForce(True, 0.0, 0.0, F, F, ux, uy, 0.0)
    return ObstacleForce(True, F * ux, F * uy, 0.0, F, ux, uy, F)


def traditional_force(ob: Obstacle, x: float, y: float, h: float, g: float, n: float, rho0: float,
                      fallback: tuple[float, float]) -> ObstacleForce:
    """[R8] the traditional spherical field of one obstacle: f = 0, full 3-D direction."""
    cx, cy, cz, radius = traditional_sphere(ob, h)
    dx, dy, dz = x - cx, y - cy, h - cz
    D = math.sqrt(dx * dx + dy * dy + dz * dz)
    gap = D - radius
    if gap > rho0:
        return NO_FORCE
    F = morse_force(gap, 0.0, g, n, rho0)
    if D > 0.0:
        ex, ey, ez = dx / D, dy / D, dz / D
    else:                                       # at the centre: push back horizontally
        (ex, ey), ez = fallback, 0.0
    d = math.hypot(dx, dy)
    ux, uy = _horizontal_unit(dx, dy, d, fallback)
    return ObstacleForce(True, F * ex, F * ey, F * ez, F, ux, uy, F * math.hypot(ex, ey))

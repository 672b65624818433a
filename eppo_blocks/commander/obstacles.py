"""Obstacles and their minimum safety areas (design.md sections 0 and 3).

An obstacle stands on the ground at its base centre T = (x, y) and reaches up to its
height z0. Its *shape* is one of three codes (the same codes are FMU parameters)::

    0  cone      half-angle given as alpha, the angle between the cone side and the ground
    1  cylinder  radius R (trees, poles)
    2  cuboid    rectangle D1 x D2 (width along ``heading``, length across), houses

Its *class* is decided by its height alone (design.md section 0): with zL = kL * zd
(zd = spraying height), z0 <= zL is *low* (the helicopter climbs over it) and z0 > zL is
*tall* (it goes round sideways). The paper pairs low obstacles with cones and tall ones
with cylinders and cuboids; we allow any pairing, and the shape then only gives the
minimum safety area's cross-section.

Positions are x north, y east, h altitude above ground (up), metres (design.md section 1).
All functions are scalar and pure (``math`` only) so that a co-simulation step is cheap.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from eppo_blocks.paramfile import ParameterError

SHAPE_CONE, SHAPE_CYLINDER, SHAPE_CUBOID = 0, 1, 2
SHAPE_NAMES = {SHAPE_CONE: "cone", SHAPE_CYLINDER: "cylinder", SHAPE_CUBOID: "cuboid"}
SHAPE_CODES = {name: code for code, name in SHAPE_NAMES.items()}
CLASS_NONE, CLASS_LOW, CLASS_TALL = 0, 1, 2
CLASS_NAMES = {CLASS_NONE: "none", CLASS_LOW: "low", CLASS_TALL: "tall"}

#: The dimensions each shape uses (the others are ignored and not validated).
SHAPE_FIELDS = {SHAPE_CONE: ("height", "alpha"), SHAPE_CYLINDER: ("height", "radius"),
                SHAPE_CUBOID: ("height", "width", "length")}
#: Every per-obstacle field, in the order of the FMU's indexed parameters.
OBSTACLE_FIELDS = ("shape", "x", "y", "height", "radius", "alpha", "width", "length", "heading")
OBSTACLE_UNITS = {"shape": "", "x": "m", "y": "m", "height": "m", "radius": "m", "alpha": "rad",
                  "width": "m", "length": "m", "heading": "rad"}
OBSTACLE_DESCRIPTIONS = {
    "shape": "shape code: 0 cone, 1 cylinder, 2 cuboid",
    "x": "base centre, north",
    "y": "base centre, east",
    "height": "height z0 above ground (classifies it: low if z0 <= kL*spray_height, else tall)",
    "radius": "cylinder radius R (cylinder only)",
    "alpha": "cone: angle between the cone side and the ground, in (0, pi/2) (cone only)",
    "width": "cuboid side D1, along heading (cuboid only)",
    "length": "cuboid side D2, across heading (cuboid only)",
    "heading": "cuboid: direction of side D1 from north towards east (cuboid only; 0 = D1 along north)",
}


@dataclass(frozen=True)
class Obstacle:
    """One obstacle; only the dimensions of its shape matter (see ``SHAPE_FIELDS``)."""
    shape: int
    x: float
    y: float
    height: float
    radius: float = 0.0
    alpha: float = 0.0
    width: float = 0.0
    length: float = 0.0
    heading: float = 0.0

    @property
    def shape_name(self) -> str:
        return SHAPE_NAMES.get(self.shape, f"unknown shape {self.shape!r}")


# Finite admissible ranges (every FMU parameter has one): a field 2000 km across, obstacles up to
# 10 km, headings within +-100 rad; far beyond any sprayed field, small enough to refuse 1e300.
MAX_COORDINATE = 1e6
MAX_SIZE = 1e4
MAX_HEADING = 100.0


def validate_obstacle(ob: Obstacle, origin: str, prefix: str) -> None:
    """Raise :class:`ParameterError` naming ``{prefix}.{field}`` for the first bad value.

    Checks: a known shape code; finite position and heading; for the shape's own
    dimensions a positive size (and 0 < alpha < pi/2 for a cone)."""
    if isinstance(ob.shape, bool) or ob.shape not in SHAPE_NAMES:
        raise ParameterError(origin, f"{prefix}.shape", f"unknown shape code {ob.shape!r} "
                             f"(known: {', '.join(f'{c} {n}' for c, n in SHAPE_NAMES.items())})")
    for field, bound in (("x", MAX_COORDINATE), ("y", MAX_COORDINATE), ("heading", MAX_HEADING)):
        value = getattr(ob, field)
        if not (math.isfinite(value) and abs(value) <= bound):
            raise ParameterError(origin, f"{prefix}.{field}", f"must be finite, within +-{bound:g} "
                                 f"{OBSTACLE_UNITS[field]}, got {value!r}")
    for field in SHAPE_FIELDS[ob.shape]:
        value = getattr(ob, field)
        if not (math.isfinite(value) and 0.0 < value <= MAX_SIZE):
            raise ParameterError(origin, f"{prefix}.{field}", f"{ob.shape_name} {field} must be a "
                                 f"positive finite size up to {MAX_SIZE:g}, got {value!r} {OBSTACLE_UNITS[field]}")
    for field in [f for f in OBSTACLE_FIELDS[3:8] if f not in SHAPE_FIELDS[ob.shape]]:
        value = getattr(ob, field)         # not used by this shape, but still a bounded parameter
        if not (math.isfinite(value) and abs(value) <= MAX_SIZE):
            raise ParameterError(origin, f"{prefix}.{field}", f"must be finite, within +-{MAX_SIZE:g} "
                                 f"{OBSTACLE_UNITS[field]} (unused by a {ob.shape_name}), got {value!r}")
    if ob.shape == SHAPE_CONE and not ob.alpha < 0.5 * math.pi:
        raise ParameterError(origin, f"{prefix}.alpha", f"cone angle must be below pi/2 rad, got {ob.alpha!r}")


def classify(ob: Obstacle, kL: float, spray_height: float) -> int:
    """CLASS_LOW if z0 <= zL = kL * zd, else CLASS_TALL (design.md section 0, the paper's rule)."""
    return CLASS_LOW if ob.height <= kL * spray_height else CLASS_TALL


def cone_radius(ob: Obstacle, h: float) -> float:
    """[R1] gamma_l(h) = max(0, (z0 - h) / tan(alpha)): the cone's radius at altitude h.

    Reconstruction of the paper's integral of Vz: it shrinks while the helicopter climbs,
    grows on descent and is 0 at and above the apex. Above the apex the horizontal gap
    d - gamma_l = d is smallest right over the axis, so the climb force alone would not stop
    there; [R1b] (:func:`eppo_blocks.commander.potential.apex_weight`) stops it ``apex_margin`` above."""
    return max(0.0, (ob.height - h) / math.tan(ob.alpha))


def cuboid_local(ob: Obstacle, dx: float, dy: float) -> tuple[float, float]:
    """Offset (dx north, dy east) in the rectangle frame: (u along D1, w along D2).

    Side D1 points along ``heading`` (from north towards east), side D2 90 deg to its right."""
    c, s = math.cos(ob.heading), math.sin(ob.heading)
    return c * dx + s * dy, -s * dx + c * dy


def cuboid_radius(ob: Obstacle, dx: float, dy: float) -> float:
    """[R2] gamma_r: distance from T to the rectangle's boundary along the ray T -> H.

    gamma_r = min((D1/2)/|cos(beta)|, (D2/2)/|sin(beta)|), beta the bearing of H in the
    rectangle frame; from min(D1, D2)/2 (on an axis) to sqrt(D1^2 + D2^2)/2 (at a corner).
    At T itself (no bearing) it returns the smallest value, min(D1, D2)/2."""
    u: float; w: float; half1: float; half2: float; radius: float     # C doubles when compiled (design.md 11)
    u, w = cuboid_local(ob, dx, dy)
    d = math.hypot(u, w)
    half1, half2 = 0.5 * ob.width, 0.5 * ob.length
    if d == 0.0:
        return min(half1, half2)
    radius = math.inf
    if u != 0.0:
        radius = half1 * d / abs(u)
    if w != 0.0:
        radius = min(radius, half2 * d / abs(w))
    return radius


def outward_direction(ob: Obstacle, h: float, dx: float, dy: float) -> tuple[float, float] | None:
    """Horizontal unit vector along which the field of ``ob`` pushes H (None if undefined).

    For circular cross-sections (cone, cylinder, and anything above its top) it is the unit
    vector from T to H, as in design.md [R5] (None on the axis). For a cuboid below its top it is
    the rectangle's outward normal: the unit vector from the rectangle's nearest point to H
    outside it, the normal of the nearest side inside it. (Deviation from the specification's "from T to
    H", which near a corner of a long side points back into that side, so that the [R7]
    tangential term perpendicular to it would steer the helicopter into the house.)"""
    if ob.shape != SHAPE_CUBOID or h >= ob.height:
        d = math.hypot(dx, dy)
        return (dx / d, dy / d) if d > 0.0 else None
    u, w = cuboid_local(ob, dx, dy)
    qu, qw = abs(u) - 0.5 * ob.width, abs(w) - 0.5 * ob.length
    su, sw = math.copysign(1.0, u), math.copysign(1.0, w)
    if qu > 0.0 or qw > 0.0:
        nu, nw = max(qu, 0.0) * su, max(qw, 0.0) * sw
        norm = math.hypot(nu, nw)
        nu, nw = nu / norm, nw / norm
    elif qu >= qw:
        nu, nw = su, 0.0
    else:
        nu, nw = 0.0, sw
    c, s = math.cos(ob.heading), math.sin(ob.heading)
    return c * nu - s * nw, s * nu + c * nw


def min_safety_distance(ob: Obstacle, h: float, dx: float, dy: float) -> float:
    """d_min: horizontal extent of the minimum safety area at altitude h along T -> H.

    Cone [R1] gamma_l(h); cylinder gamma_c = R; cuboid [R2] gamma_r. The area of a
    cylinder or cuboid ends at its top z0 (design.md section 3): above it d_min = 0, as for a
    cone above its apex."""
    if ob.shape == SHAPE_CONE:
        return cone_radius(ob, h)
    if h >= ob.height:
        return 0.0
    if ob.shape == SHAPE_CYLINDER:
        return ob.radius
    return cuboid_radius(ob, dx, dy)


def signed_clearance(ob: Obstacle, x: float, y: float, h: float) -> float:
    """Signed Euclidean distance from H to the minimum safety area (negative inside).

    The areas are solids that end at their top (apex) and, since the helicopter cannot go
    below the ground, extend downwards: cylinder {r <= R, z <= z0}; cuboid {|u| <= D1/2,
    |w| <= D2/2, z <= z0}; cone {z <= z0 - r tan(alpha)}. For the cone, with r the
    horizontal distance to the axis and s = r cos(alpha) - (h - z0) sin(alpha): if s >= 0
    the nearest point is on the side and the distance is r sin(alpha) + (h - z0) cos(alpha)
    (= sin(alpha) (r - gamma_l(h)) below the apex), else it is the apex, at
    hypot(r, h - z0). Directly above the apex the clearance is the height above it."""
    dx: float; dy: float; dz: float; u: float; w: float                # C doubles when compiled (design.md 11)
    # The distances beyond the faces stay Python floats when compiled: their squares are then
    # the C library's pow, as Python's ** is (C compilers turn pow(x, 2) into x * x, which can
    # differ from it in the last bit).
    q1: object; q2: object; qz: object
    dx, dy = x - ob.x, y - ob.y
    dz = h - ob.height
    if ob.shape == SHAPE_CONE:
        r = math.hypot(dx, dy)
        ca, sa = math.cos(ob.alpha), math.sin(ob.alpha)
        if r * ca - dz * sa >= 0.0:
            return r * sa + dz * ca
        return math.hypot(r, dz)
    # q = (q1, dz) or (q1, q2, dz): the distances beyond the area's faces (positive outside);
    # outside = |max(q, 0)|, summed left to right as sum() does; inside = max(q), the first of equals.
    qz = dz
    if ob.shape == SHAPE_CYLINDER:
        q1 = math.hypot(dx, dy) - ob.radius
        outside = math.sqrt(max(q1, 0.0) ** 2 + max(qz, 0.0) ** 2)
        inside = qz if qz > q1 else q1
    else:
        u, w = cuboid_local(ob, dx, dy)
        q1, q2 = abs(u) - 0.5 * ob.width, abs(w) - 0.5 * ob.length
        outside = math.sqrt(max(q1, 0.0) ** 2 + max(q2, 0.0) ** 2 + max(qz, 0.0) ** 2)
        inside = q2 if q2 > q1 else q1
        inside = qz if qz > inside else inside
    return outside if outside > 0.0 else inside


def traditional_sphere(ob: Obstacle, h: float) -> tuple[float, float, float, float]:
    """[R8] the sphere (cx, cy, cz, radius) the traditional field puts round an obstacle.

    Table 1 of the paper is lost; reconstruction: cylinder, sphere centred at the
    helicopter's altitude with radius R (the paper: both fields behave the same there);
    cone, centred at the base, radius max(z0, z0/tan(alpha)); cuboid, centred at the
    helicopter's altitude, radius sqrt(D1^2 + D2^2)/2. "At the helicopter's altitude" is
    clamped to [0, z0], so that above its top the obstacle looks like a dome."""
    if ob.shape == SHAPE_CONE:
        return ob.x, ob.y, 0.0, max(ob.height, ob.height / math.tan(ob.alpha))
    cz = min(max(h, 0.0), ob.height)
    if ob.shape == SHAPE_CYLINDER:
        return ob.x, ob.y, cz, ob.radius
    return ob.x, ob.y, cz, 0.5 * math.hypot(ob.width, ob.length)

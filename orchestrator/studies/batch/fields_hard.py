"""Harder random fields for Monte-Carlo studies: routes with turns, walls, clusters,
obstacles near the start, the goal and the turns, cruise speeds 1-7 m/s.

One sample draws a whole mission from one ``numpy.random.Generator`` (the study's
``SeedSequence(seed, spawn_key=(sample, PART_OBSTACLES))``; the wind is drawn by the study's
``[random.wind]`` from its own stream, as for every batch study):

1. *route*: its kind by the weights ``weight_straight`` / ``weight_turn`` / ``weight_serpentine``
   (a straight line; two legs with a turn of ``turn_deg_*``; a spraying-like back-and-forth
   route of ``passes_*`` passes ``pass_length_*`` long, ``pass_spacing_*`` apart), its first
   bearing uniform in [0, 360) deg, from the origin;
2. *cruise speed* uniform in [``speed_min``, ``speed_max``]; the stop time is
   ``stop_time_factor`` x the obstacle-free time (route length / speed) + ``stop_time_pad``,
   rounded up to whole seconds, and once the obstacles are placed :func:`hard_stop_time` adds
   ``stop_time_factor`` x the detour the field asks for (the shipped commander's planned route
   round the tall obstacles, less the route, at cruise speed): a mission round long walls is not
   cut off while it still flies;
3. *obstacles* by feature, each count drawn with ``Generator.integers`` (both ends included):
   walls (thin long cuboids across the route at an angle to it: square to oblique), clusters
   (groups of cylinders round a point near the route), single obstacles (any shape) on or near
   the route, and with probabilities ``p_near_start`` / ``p_near_goal`` / ``p_near_turn`` one
   obstacle close to the start / the goal / each turn;
4. each obstacle is accepted when every route point keeps the scenario rules' waypoint margin
   (models/scenario_rules.toml) from it and its footprint keeps ``min_gap`` (``cluster_gap``
   inside a cluster) from every footprint placed before (eppo_blocks/commander/footprints.py): the fields
   are valid scenarios, never overlapping; a position is drawn again up to
   ``placement_attempts`` times, after which that obstacle is left out (the field keeps the
   others: a sample is still a pure function of its seed).

The ranges are data in ``models/batch_hard_ranges.toml`` (schema :class:`HardRanges`). The
geometry is not tuned to any commander: it is a test set.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from eppo_blocks import paramfile
from eppo_blocks.commander.footprints import footprint_gap
from eppo_blocks.commander.obstacles import SHAPE_CONE, SHAPE_CUBOID, SHAPE_CYLINDER, SHAPE_NAMES, Obstacle, signed_clearance
from eppo_blocks.paramfile import ParameterError, param
from eppo_blocks.scenario import load_scenario_rules
from models import model_path

from orchestrator.studies.batch.fields import point_on_route, route_length

ROUTE_KINDS = ("straight", "turn", "serpentine")
FEATURES = ("wall", "cluster", "single", "near_start", "near_goal", "near_turn")
MAX_OBSTACLES = 32              # eppo_blocks/commander/params.py: MAX_OBSTACLES


def _p(unit: str, text: str, **kw):
    return param(unit, text, **kw)


@dataclass(frozen=True)
class HardRanges:
    """Ranges of the hard random missions (see the module docstring)."""
    weight_straight: float = _p("1", "relative frequency of straight routes", min=0.0)
    weight_turn: float = _p("1", "relative frequency of two-leg routes with one turn", min=0.0)
    weight_serpentine: float = _p("1", "relative frequency of back-and-forth spraying routes", min=0.0)
    straight_length_min: float = _p("m", "shortest straight route", min=1.0)
    straight_length_max: float = _p("m", "longest straight route", min=1.0)
    leg_length_min: float = _p("m", "shortest leg of a route with a turn", min=1.0)
    leg_length_max: float = _p("m", "longest leg of a route with a turn", min=1.0)
    turn_deg_min: float = _p("deg", "smallest turn (change of bearing) of a two-leg route", min=0.0, max=180.0)
    turn_deg_max: float = _p("deg", "largest turn of a two-leg route", min=0.0, max=180.0)
    passes_min: float = _p("1", "fewest passes of a serpentine route", min=2.0, integer=True)
    passes_max: float = _p("1", "most passes of a serpentine route", min=2.0, max=8.0, integer=True)
    pass_length_min: float = _p("m", "shortest pass", min=1.0)
    pass_length_max: float = _p("m", "longest pass", min=1.0)
    pass_spacing_min: float = _p("m", "smallest distance between passes", min=1.0)
    pass_spacing_max: float = _p("m", "largest distance between passes", min=1.0)
    speed_min: float = _p("m/s", "lowest cruise speed", min=0.1)
    speed_max: float = _p("m/s", "highest cruise speed", min=0.1, max=50.0)
    stop_time_factor: float = _p("1", "stop time / obstacle-free time", min=1.0)
    stop_time_pad: float = _p("s", "added to the stop time", min=0.0)
    walls_min: float = _p("1", "fewest walls", min=0.0, integer=True)
    walls_max: float = _p("1", "most walls", min=0.0, integer=True)
    wall_thickness_min: float = _p("m", "thinnest wall", min=0.1)
    wall_thickness_max: float = _p("m", "thickest wall", min=0.1)
    wall_length_min: float = _p("m", "shortest wall", min=1.0)
    wall_length_max: float = _p("m", "longest wall", min=1.0)
    wall_height_min: float = _p("m", "lowest wall", min=0.1)
    wall_height_max: float = _p("m", "highest wall", min=0.1)
    wall_oblique_deg_max: float = _p("deg", "largest angle between a wall and the square to the route", min=0.0,
                                     max=90.0)
    clusters_min: float = _p("1", "fewest clusters", min=0.0, integer=True)
    clusters_max: float = _p("1", "most clusters", min=0.0, integer=True)
    cluster_size_min: float = _p("1", "fewest cylinders in a cluster", min=1.0, integer=True)
    cluster_size_max: float = _p("1", "most cylinders in a cluster", min=1.0, integer=True)
    cluster_radius_min: float = _p("m", "smallest radius of a cluster's disc", min=1.0)
    cluster_radius_max: float = _p("m", "largest radius of a cluster's disc", min=1.0)
    cluster_gap: float = _p("m", "smallest gap between footprints inside a cluster", min=0.0)
    singles_min: float = _p("1", "fewest single obstacles", min=0.0, integer=True)
    singles_max: float = _p("1", "most single obstacles", min=0.0, integer=True)
    p_near_start: float = _p("1", "probability of an obstacle near the start", min=0.0, max=1.0)
    p_near_goal: float = _p("1", "probability of an obstacle near the goal", min=0.0, max=1.0)
    p_near_turn: float = _p("1", "probability of an obstacle near each turn", min=0.0, max=1.0)
    near_distance_max: float = _p("m", "largest distance of a near obstacle's centre from its point, beyond the "
                                  "margin and its own extent", min=0.0)
    lateral_offset_max: float = _p("m", "largest offset of a wall, cluster or single from the route", min=0.0)
    cylinder_radius_min: float = _p("m", "smallest cylinder radius", min=0.1)
    cylinder_radius_max: float = _p("m", "largest cylinder radius", min=0.1)
    cylinder_height_min: float = _p("m", "lowest cylinder", min=0.1)
    cylinder_height_max: float = _p("m", "highest cylinder", min=0.1)
    cone_height_min: float = _p("m", "lowest cone", min=0.1)
    cone_height_max: float = _p("m", "highest cone", min=0.1)
    cone_alpha_deg_min: float = _p("deg", "smallest cone angle", min=1.0, max=89.0)
    cone_alpha_deg_max: float = _p("deg", "largest cone angle", min=1.0, max=89.0)
    cuboid_side_min: float = _p("m", "shortest side of a single cuboid", min=0.5)
    cuboid_side_max: float = _p("m", "longest side of a single cuboid", min=0.5)
    cuboid_height_min: float = _p("m", "lowest single cuboid", min=0.1)
    cuboid_height_max: float = _p("m", "highest single cuboid", min=0.1)
    end_keep: float = _p("m", "walls, clusters and singles are centred at least this far along the route from "
                         "its start and its end", min=0.0)
    min_gap: float = _p("m", "smallest gap between footprints of different groups", min=0.0)
    placement_attempts: float = _p("1", "position draws per obstacle before it is left out", min=1.0, integer=True)


PAIRS = ("straight_length", "leg_length", "turn_deg", "passes", "pass_length", "pass_spacing", "speed", "walls",
         "wall_thickness", "wall_length", "wall_height", "clusters", "cluster_size", "cluster_radius", "singles",
         "cylinder_radius", "cylinder_height", "cone_height", "cone_alpha_deg", "cuboid_side", "cuboid_height")


@functools.lru_cache(maxsize=4)
def load_hard_ranges(name: str = "batch_hard_ranges") -> HardRanges:
    """Load and check a ranges file (a models/ name or a path): each ``*_min <= *_max``."""
    path = model_path(name) if "/" not in name else name
    ranges = paramfile.load(HardRanges, path)
    paramfile.check_min_max(ranges, str(path), PAIRS)
    if ranges.weight_straight + ranges.weight_turn + ranges.weight_serpentine <= 0.0:
        raise ParameterError(str(path), "weight_straight", "the three route weights must not all be 0")
    return ranges


@dataclass(frozen=True)
class HardMission:
    """One drawn mission: what replaces the base scenario's route, speed, stop time and obstacles."""
    route_kind: str
    route: tuple[tuple[float, float], ...]
    cruise_speed: float
    stop_time: float
    obstacles: tuple[Obstacle, ...]
    obstacle_names: tuple[str, ...]
    features: tuple[str, ...]            # the features actually placed (FEATURES)
    left_out: int                        # obstacles that found no valid position
    stop_time_factor: float = 1.0        # HardRanges.stop_time_factor, applied to the detour too


def planned_detour_length(scenario) -> float:
    """Length of the shipped commander's planned route round the scenario's tall obstacles less the
    route's own length, m (eppo_blocks/commander/route_planner.py; the same for every method)."""
    from eppo_blocks.commander.avoidance import AvoidanceCommanderBlock
    s = scenario.with_changes(method="shipped")
    waypoints = AvoidanceCommanderBlock(s.commander_params()).safety_layer.plan.waypoints
    return max(0.0, route_length(tuple(waypoints)) - route_length(s.route))


def hard_stop_time(mission: HardMission, scenario) -> float:
    """The mission's stop time with its detour: stop_time + ceil(stop_time_factor x detour / cruise), s."""
    detour = planned_detour_length(scenario)
    return mission.stop_time + float(math.ceil(mission.stop_time_factor * detour / mission.cruise_speed))


def _u(rng, r: HardRanges, stem: str) -> float:
    return float(rng.uniform(getattr(r, f"{stem}_min"), getattr(r, f"{stem}_max")))


def _n(rng, r: HardRanges, stem: str) -> int:
    return int(rng.integers(int(getattr(r, f"{stem}_min")), int(getattr(r, f"{stem}_max")), endpoint=True))


def _heading_point(x: float, y: float, bearing: float, distance: float) -> tuple[float, float]:
    return x + distance * math.cos(bearing), y + distance * math.sin(bearing)


def draw_route(rng: np.random.Generator, r: HardRanges) -> tuple[str, tuple[tuple[float, float], ...]]:
    """A route from the origin (see the module docstring, step 1)."""
    weights = np.array([r.weight_straight, r.weight_turn, r.weight_serpentine])
    kind = ROUTE_KINDS[int(rng.choice(3, p=weights / weights.sum()))]
    bearing = float(rng.uniform(0.0, 2.0 * math.pi))
    points = [(0.0, 0.0)]
    if kind == "straight":
        points.append(_heading_point(0.0, 0.0, bearing, _u(rng, r, "straight_length")))
    elif kind == "turn":
        points.append(_heading_point(0.0, 0.0, bearing, _u(rng, r, "leg_length")))
        turn = math.radians(_u(rng, r, "turn_deg")) * (1.0 if rng.random() < 0.5 else -1.0)
        points.append(_heading_point(*points[-1], bearing + turn, _u(rng, r, "leg_length")))
    else:
        passes, length, spacing = _n(rng, r, "passes"), _u(rng, r, "pass_length"), _u(rng, r, "pass_spacing")
        side = 1.0 if rng.random() < 0.5 else -1.0                 # the side the next pass lies on
        across = bearing + side * 0.5 * math.pi
        for k in range(passes):
            direction = bearing if k % 2 == 0 else bearing + math.pi
            points.append(_heading_point(*points[-1], direction, length))
            if k < passes - 1:
                points.append(_heading_point(*points[-1], across, spacing))
    return kind, tuple((float(x), float(y)) for x, y in points)


def _bearing_at(route, s: float) -> float:
    """Bearing (rad, from north to east) of the route segment at distance s along it."""
    pts = np.asarray(route, dtype=float)
    remaining = s
    for i in range(len(pts) - 1):
        d = pts[i + 1] - pts[i]
        length = float(np.hypot(*d))
        if remaining <= length or i == len(pts) - 2:
            return math.atan2(d[1], d[0])
        remaining -= length
    raise ValueError("a route needs two waypoints")


class _Placer:
    """Accepts obstacles that keep the margins (module docstring, step 4)."""

    def __init__(self, route, spray_height: float, r: HardRanges):
        self.route, self.spray_height, self.r = route, spray_height, r
        self.margin = load_scenario_rules().waypoint_margin
        self.placed: list[tuple[Obstacle, str, int]] = []         # (obstacle, feature, group)
        self.left_out = 0

    def fits(self, ob: Obstacle, group: int) -> bool:
        for x, y in self.route:
            if signed_clearance(ob, x, y, self.spray_height) < self.margin:
                return False
        for other, _, other_group in self.placed:
            gap = self.r.cluster_gap if group == other_group else self.r.min_gap
            if footprint_gap(ob, other) < gap:
                return False
        return True

    def place(self, rng, make, feature: str, group: int) -> bool:
        """Draw ``make(rng)`` until it fits (then keep it) or the attempts run out."""
        if len(self.placed) >= MAX_OBSTACLES:
            self.left_out += 1
            return False
        for _ in range(int(self.r.placement_attempts)):
            ob = make(rng)
            if self.fits(ob, group):
                self.placed.append((ob, feature, group))
                return True
        self.left_out += 1
        return False


def _shape(rng, r: HardRanges, x: float, y: float) -> Obstacle:
    """A single obstacle of a random shape (equal frequencies) centred at (x, y)."""
    kind = int(rng.integers(0, 3))
    if kind == 0:
        return Obstacle(SHAPE_CYLINDER, x, y, _u(rng, r, "cylinder_height"), radius=_u(rng, r, "cylinder_radius"))
    if kind == 1:
        return Obstacle(SHAPE_CONE, x, y, _u(rng, r, "cone_height"), alpha=math.radians(_u(rng, r, "cone_alpha_deg")))
    return Obstacle(SHAPE_CUBOID, x, y, _u(rng, r, "cuboid_height"), width=_u(rng, r, "cuboid_side"),
                    length=_u(rng, r, "cuboid_side"), heading=float(rng.uniform(0.0, math.pi)))


def _along(rng, r: HardRanges, route, length: float) -> tuple[float, float, float]:
    """A point near the route: (x, y, bearing of the route there)."""
    s = float(rng.uniform(min(r.end_keep, 0.5 * length), max(length - r.end_keep, 0.5 * length)))
    offset = float(rng.uniform(-r.lateral_offset_max, r.lateral_offset_max))
    x, y = point_on_route(route, s, offset)
    return x, y, _bearing_at(route, s)


def _near(rng, r: HardRanges, px: float, py: float, margin: float) -> Obstacle:
    """An obstacle whose centre lies within margin + its extent + near_distance_max of (px, py)."""
    ob = _shape(rng, r, 0.0, 0.0)
    extent = {SHAPE_CYLINDER: ob.radius, SHAPE_CONE: ob.height / math.tan(ob.alpha) if ob.alpha else 0.0,
              SHAPE_CUBOID: 0.5 * max(ob.width, ob.length)}[ob.shape]
    distance = margin + extent + float(rng.uniform(0.0, r.near_distance_max))
    x, y = _heading_point(px, py, float(rng.uniform(0.0, 2.0 * math.pi)), distance)
    return Obstacle(ob.shape, x, y, ob.height, ob.radius, ob.alpha, ob.width, ob.length, ob.heading)


def draw_mission(rng: np.random.Generator, r: HardRanges, spray_height: float) -> HardMission:
    """One hard mission (the module docstring); a pure function of the generator's state."""
    kind, route = draw_route(rng, r)
    length = route_length(route)
    speed = _u(rng, r, "speed")
    stop_time = float(math.ceil(r.stop_time_factor * length / speed + r.stop_time_pad))
    placer = _Placer(route, spray_height, r)
    group = 0

    for _ in range(_n(rng, r, "walls")):
        thickness, wall_length, height = _u(rng, r, "wall_thickness"), _u(rng, r, "wall_length"), _u(rng, r,
                                                                                                      "wall_height")
        oblique = math.radians(float(rng.uniform(-r.wall_oblique_deg_max, r.wall_oblique_deg_max)))

        def wall(g, thickness=thickness, wall_length=wall_length, height=height, oblique=oblique):
            x, y, bearing = _along(g, r, route, length)
            # D1 (width) along ``heading``: the thin side along the route (turned by ``oblique``), the
            # long side D2 across it
            return Obstacle(SHAPE_CUBOID, x, y, height, width=thickness, length=wall_length,
                            heading=(bearing + oblique) % math.pi)
        group += 1
        placer.place(rng, wall, "wall", group)

    for _ in range(_n(rng, r, "clusters")):
        group += 1
        cx, cy, _ = _along(rng, r, route, length)
        radius = _u(rng, r, "cluster_radius")
        for _ in range(_n(rng, r, "cluster_size")):
            def member(g, cx=cx, cy=cy, radius=radius):
                a, d = float(g.uniform(0.0, 2.0 * math.pi)), radius * math.sqrt(float(g.random()))
                x, y = _heading_point(cx, cy, a, d)
                return Obstacle(SHAPE_CYLINDER, x, y, _u(g, r, "cylinder_height"), radius=_u(g, r, "cylinder_radius"))
            placer.place(rng, member, "cluster", group)

    for _ in range(_n(rng, r, "singles")):
        group += 1
        placer.place(rng, lambda g: _shape(g, r, *_along(g, r, route, length)[:2]), "single", group)

    near = [("near_start", route[0], r.p_near_start), ("near_goal", route[-1], r.p_near_goal)]
    near += [("near_turn", point, r.p_near_turn) for point in route[1:-1]]
    for feature, (px, py), probability in near:
        if rng.random() < probability:
            group += 1
            placer.place(rng, lambda g, px=px, py=py: _near(g, r, px, py, placer.margin), feature, group)

    obstacles = tuple(ob for ob, _, _ in placer.placed)
    names = tuple(f"obstacle {i + 1} ({feature}, {SHAPE_NAMES[ob.shape]})"
                  for i, (ob, feature, _) in enumerate(placer.placed))
    features = tuple(f for f in FEATURES if any(feature == f for _, feature, _ in placer.placed))
    return HardMission(kind, route, speed, stop_time, obstacles, names, features, placer.left_out,
                       r.stop_time_factor)

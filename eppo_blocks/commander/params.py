"""Parameters of the avoidance-command generator (design.md sections 3, 5) and their validation.

* :class:`FieldConstants`: every constant of the fields and of the guidance, a parameter
  schema whose documented defaults live in ``models/avoidance.toml``.
* :class:`CommanderParams`: method, route, cruise speed, spraying height, the constants
  and the obstacles, validated together (:func:`validate_commander`): the FMU and the
  scenario loader share this code, and only the names in the messages differ
  (:class:`Naming`).
* The FMU's flat, indexed scalar parameters (``waypoint[i].x``, ``obstacle[i].shape``, ...)
  and the conversions :func:`to_flat` / :func:`from_flat`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from models import model_path

from eppo_blocks import paramfile
from eppo_blocks.commander.obstacles import (MAX_COORDINATE, OBSTACLE_DESCRIPTIONS, OBSTACLE_FIELDS, OBSTACLE_UNITS, Obstacle, signed_clearance,
                        validate_obstacle)
from eppo_blocks.paramfile import ParameterError, param
from eppo_blocks.commander.spray_logic import SprayLogicParams, check_spray_ranges, spray_range_text, validate_spray_logic
from eppo_blocks.commander.safety_params import (SAFETY_INTEGER, SAFETY_NAMES, SafetyConstants, flat_name, load_safety_constants,
                            safety_from_mapping)

METHOD_IMPROVED, METHOD_TRADITIONAL = 0, 1
METHOD_NAMES = {METHOD_IMPROVED: "improved", METHOD_TRADITIONAL: "traditional"}
METHOD_CODES = {name: code for code, name in METHOD_NAMES.items()}
#: Scenario methods: (field method code, safety layer on). "shipped" is the default commander:
#: the improved field plus the safety layer (design.md section 3b, eppo_blocks/commander/safety_layer.py); "improved"
#: and "traditional" are the paper's fields as published (layer off).
METHOD_SHIPPED = "shipped"
SCENARIO_METHODS = {METHOD_SHIPPED: (METHOD_IMPROVED, True), "improved": (METHOD_IMPROVED, False),
                    "traditional": (METHOD_TRADITIONAL, False)}
DEFAULT_SCENARIO_METHOD = METHOD_SHIPPED
#: Documented maxima of the FMU's indexed parameters.
MAX_WAYPOINTS = 256       # a field's coverage route (design.md section 9) needs more than a scenario's
MAX_OBSTACLES = 32


@dataclass(frozen=True)
class FieldConstants:
    """Constants of the improved and traditional fields and of the nominal guidance."""
    g: float = param("m2/s", "[R5] Morse gain g: the force at the minimum safety boundary is "
                     "(g/n)(1+f(V))(1-exp(-rho0/n))",
                     min=0.0, min_open=True, max=1e4)
    n: float = param("m", "[R5] Morse decay length n of exp(-(d - d_min)/n)", min=0.0, min_open=True, max=1e3)
    rho0: float = param("m", "[R5] reach of a field beyond the minimum safety distance (acts while d - d_min <= rho0)",
                        min=0.0, min_open=True, max=1e3)
    V_ref: float = param("m/s", "[R4] closing-speed scale of f(V) = 1 - exp(-V/V_ref)", min=0.0, min_open=True,
                         max=100.0)
    V_source: float = param("1", "[R3] velocity of the closing speed V = -(u . v): 0 the nominal guidance velocity "
                            "v_b, 1 the measured velocity (the specification's literal [R3], the default)", min=0.0, max=1.0,
                            integer=True)
    apex_margin: float = param("m", "[R1b] a low obstacle's upward force is scaled by w = clip((z0 + apex_margin "
                               "- h) / apex_margin, 0, 1): the climb stops about apex_margin above its top",
                               min=0.0, min_open=True, max=1e3)
    kL: float = param("1", "classification factor: low if height <= kL * spray_height (paper: kL in [2, 3])",
                      min=2.0, max=3.0)
    k_h: float = param("1/s", "[R6] altitude-hold gain of vh_nom = k_h (spray_height - h)", min=0.0, min_open=True,
                       max=10.0)
    lookahead: float = param("m", "[R6] line-of-sight look-ahead distance of the path following", min=0.0,
                             min_open=True, max=1e4)
    vh_up_max: float = param("m/s", "largest commanded climb speed", min=0.0, min_open=True, max=20.0)
    vh_down_max: float = param("m/s", "largest commanded descent speed (a positive number)", min=0.0,
                               min_open=True, max=20.0)
    goal_radius: float = param("m", "goal reached when the horizontal distance to the goal is at most this",
                               min=0.0, min_open=True, max=1e3)
    approach_distance: float = param("m", "on the last segment speed_cmd = cruise * min(1, goal_distance / "
                                     "approach_distance)", min=0.0, min_open=True, max=1e4)
    k_t: float = param("1", "[R7] tangential gain: |T| = k_t * W * |F_xy|, W = max(0, -b.N) (1 head-on)",
                       min=0.0, max=10.0)
    progress_speed: float = param("m/s", "[R7] least speed W * min(progress_speed, |F_xy|) along the tangent while "
                                  "a horizontal field acts (no stall)", min=0.0, min_open=True, max=50.0)
    tie_band: float = param("m", "[R7] lateral offsets from the line of flight through the acting obstacles "
                            "below this count as head-on",
                            min=0.0, max=100.0)
    default_side: float = param("1", "[R7] side of a head-on pass without a next waypoint: +1 right, -1 left",
                                min=-1.0, max=1.0, integer=True)


FIELD_NAMES = tuple(f.name for f in paramfile.fields_of(FieldConstants))
INTEGER_FIELDS = frozenset(f.name for f in paramfile.fields_of(FieldConstants) if f.metadata["integer"])


def load_field_constants(path: str | Path = "avoidance") -> FieldConstants:
    """The field constants from a parameter file (default: models/avoidance.toml)."""
    path = Path(path) if isinstance(path, Path) or "/" in str(path) else model_path(str(path))
    constants = paramfile.load(FieldConstants, path)
    check_field_constants(constants, str(path), Naming())
    return constants


@dataclass(frozen=True)
class Naming:
    """How a key is called in messages: FMU parameter names by default, file keys otherwise."""
    waypoint: str = "waypoint[{i}]"
    obstacle: str = "obstacle[{i}]"
    field: str = "{name}"
    top: str = "{name}"
    n_waypoints: str = "n_waypoints"
    n_obstacles: str = "n_obstacles"


FMU_NAMING = Naming()


@dataclass(frozen=True)
class CommanderParams:
    """Everything the avoidance-command generator needs (validate with :func:`validate_commander`)."""
    method: int
    route: tuple[tuple[float, float], ...]
    cruise_speed: float
    spray_height: float
    field: FieldConstants
    obstacles: tuple[Obstacle, ...] = ()
    safety_layer: bool = False
    safety: SafetyConstants | None = None     # None: models/safety.toml
    spray_logic: SprayLogicParams | None = None   # None: spray_cmd 1 on the route (design.md section 9 when given)

    def safety_constants(self) -> SafetyConstants:
        """The safety layer's constants (models/safety.toml unless given)."""
        return self.safety if self.safety is not None else default_safety_constants()


_DEFAULT_SAFETY: list[SafetyConstants] = []


def default_safety_constants() -> SafetyConstants:
    """models/safety.toml, loaded once."""
    if not _DEFAULT_SAFETY:
        _DEFAULT_SAFETY.append(load_safety_constants())
    return _DEFAULT_SAFETY[0]


def check_field_constants(c: FieldConstants, origin: str, naming: Naming) -> None:
    """Checks on the constants that involve more than one value or a code."""
    if c.default_side not in (-1.0, 1.0):
        raise ParameterError(origin, naming.field.format(name="default_side"),
                             f"must be +1 (right) or -1 (left), got {c.default_side!r}")
    if c.approach_distance < c.goal_radius:
        raise ParameterError(origin, naming.field.format(name="approach_distance"),
                             f"must be at least goal_radius ({c.approach_distance!r} < {c.goal_radius!r} m)")


def validate_commander(p: CommanderParams, origin: str, naming: Naming = FMU_NAMING) -> None:
    """Raise :class:`ParameterError` naming the first bad parameter.

    Method code; 2..MAX_WAYPOINTS finite waypoints, consecutive ones distinct; positive
    cruise speed and spraying height; the constants; at most MAX_OBSTACLES obstacles, each
    valid (:func:`eppo_blocks.commander.obstacles.validate_obstacle`); neither the start nor the goal
    may lie inside a minimum safety area at spraying height."""
    top = naming.top.format
    if not isinstance(p.safety_layer, bool):
        raise ParameterError(origin, "safety_layer", f"must be 0 (off) or 1 (on), got {p.safety_layer!r}")
    if isinstance(p.method, bool) or p.method not in METHOD_NAMES:
        raise ParameterError(origin, top(name="method"), f"unknown method {p.method!r} "
                             f"(known: {', '.join(f'{c} {n}' for c, n in METHOD_NAMES.items())})")
    if not 2 <= len(p.route) <= MAX_WAYPOINTS:
        raise ParameterError(origin, naming.n_waypoints, f"a route needs 2 to {MAX_WAYPOINTS} waypoints "
                             f"(start ... goal), got {len(p.route)}")
    for i, point in enumerate(p.route):
        if not all(math.isfinite(v) and abs(v) <= MAX_COORDINATE for v in point):
            raise ParameterError(origin, naming.waypoint.format(i=i),
                                 f"must be finite, within +-{MAX_COORDINATE:g} m, got {point!r}")
        if i and math.hypot(point[0] - p.route[i - 1][0], point[1] - p.route[i - 1][1]) == 0.0:
            raise ParameterError(origin, naming.waypoint.format(i=i),
                                 f"repeats waypoint {i - 1} {point!r}: a segment needs two distinct points")
    for name, value, hi in (("cruise_speed", p.cruise_speed, 50.0), ("spray_height", p.spray_height, 500.0)):
        if not (math.isfinite(value) and 0.0 < value <= hi):
            raise ParameterError(origin, top(name=name), f"must be in (0, {hi}], got {value!r}")
    check_field_constants(p.field, origin, naming)
    if len(p.obstacles) > MAX_OBSTACLES:
        raise ParameterError(origin, naming.n_obstacles,
                             f"at most {MAX_OBSTACLES} obstacles, got {len(p.obstacles)}")
    for i, ob in enumerate(p.obstacles):
        validate_obstacle(ob, origin, naming.obstacle.format(i=i))
    if p.spray_logic is not None:
        validate_spray_logic(p.spray_logic, len(p.route) - 1, origin)
    ends = ((0, "start"), (len(p.route) - 1, "goal"))
    for i, ob in enumerate(p.obstacles):
        for j, what in ends:
            x, y = p.route[j]
            clearance = signed_clearance(ob, x, y, p.spray_height)
            if clearance < 0.0:
                raise ParameterError(origin, naming.obstacle.format(i=i),
                                     f"the {what} {naming.waypoint.format(i=j)} = ({x:g}, {y:g}) m at spraying "
                                     f"height {p.spray_height:g} m lies inside this {ob.shape_name}'s minimum "
                                     f"safety area (clearance {clearance:.3g} m)")


# -- the FMU's flat parameters ------------------------------------------------------------------

def waypoint_names(i: int) -> tuple[str, str]:
    return f"waypoint[{i}].x", f"waypoint[{i}].y"


def obstacle_name(i: int, attribute: str) -> str:
    return f"obstacle[{i}].{attribute}"


TOP_NAMES = ("method", "safety_layer", "cruise_speed", "spray_height", "n_waypoints", "n_obstacles")
INTEGER_TOP = frozenset({"method", "safety_layer", "n_waypoints", "n_obstacles"})


def to_flat(p: CommanderParams) -> dict[str, float | int]:
    """``{FMU parameter name: value}`` for every parameter, all slots included.

    Unused waypoint and obstacle slots are written as zeros, so that applying the mapping
    to an FMU that held another scenario leaves nothing of it behind. Codes and counts
    are ints (FMI Integer), the rest floats."""
    out: dict[str, float | int] = {"method": int(p.method), "safety_layer": int(p.safety_layer),
                                   "cruise_speed": float(p.cruise_speed),
                                   "spray_height": float(p.spray_height), "n_waypoints": len(p.route),
                                   "n_obstacles": len(p.obstacles)}
    for name in FIELD_NAMES:
        value = getattr(p.field, name)
        out[name] = int(value) if name in INTEGER_FIELDS else float(value)
    safety = p.safety_constants()
    for name in SAFETY_NAMES:
        value = getattr(safety, name)
        out[flat_name(name)] = int(value) if name in SAFETY_INTEGER else float(value)
    for i in range(MAX_WAYPOINTS):
        point = p.route[i] if i < len(p.route) else (0.0, 0.0)
        for key, value in zip(waypoint_names(i), point):
            out[key] = float(value)
    out.update(_spray_flat(p))
    for i in range(MAX_OBSTACLES):
        ob = p.obstacles[i] if i < len(p.obstacles) else None
        for attribute in OBSTACLE_FIELDS:
            value = getattr(ob, attribute) if ob is not None else 0
            out[obstacle_name(i, attribute)] = int(value) if attribute == "shape" else float(value)
    return out


def _number(values: Mapping[str, Any], key: str, origin: str, integer: bool = False) -> float | int:
    if key not in values:
        raise ParameterError(origin, key, "missing parameter")
    value = values[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(origin, key, f"must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ParameterError(origin, key, f"must be finite, got {value!r}")
    if integer:
        if value != round(value):
            raise ParameterError(origin, key, f"must be a whole number, got {value!r}")
        return int(round(value))
    return float(value)


def from_flat(values: Mapping[str, Any], origin: str) -> CommanderParams:
    """Inverse of :func:`to_flat`, validated; an error names ``origin`` and the parameter.

    Slots beyond ``n_waypoints`` / ``n_obstacles`` are ignored (they may be absent)."""
    n_wp = _number(values, "n_waypoints", origin, integer=True)
    if not 2 <= n_wp <= MAX_WAYPOINTS:
        raise ParameterError(origin, "n_waypoints", f"must be 2 to {MAX_WAYPOINTS}, got {n_wp}")
    n_ob = _number(values, "n_obstacles", origin, integer=True)
    if not 0 <= n_ob <= MAX_OBSTACLES:
        raise ParameterError(origin, "n_obstacles", f"must be 0 to {MAX_OBSTACLES}, got {n_ob}")
    route = tuple((_number(values, kx, origin), _number(values, ky, origin))
                  for kx, ky in (waypoint_names(i) for i in range(n_wp)))
    obstacles = tuple(Obstacle(**{a: _number(values, obstacle_name(i, a), origin, integer=(a == "shape"))
                                  for a in OBSTACLE_FIELDS}) for i in range(n_ob))
    constants = paramfile.from_mapping(FieldConstants, {k: values[k] for k in FIELD_NAMES if k in values}, origin)
    # The safety layer's parameters are optional here (systems written before the layer: off).
    layer = _number(values, "safety_layer", origin, integer=True) if "safety_layer" in values else 0
    if layer not in (0, 1):
        raise ParameterError(origin, "safety_layer", f"must be 0 (off) or 1 (on), got {layer}")
    safety = dict(zip(SAFETY_NAMES, (getattr(default_safety_constants(), n) for n in SAFETY_NAMES)))
    for name in SAFETY_NAMES:
        if flat_name(name) in values:
            safety[name] = values[flat_name(name)]
    params = CommanderParams(method=_number(values, "method", origin, integer=True), route=route,
                             cruise_speed=_number(values, "cruise_speed", origin),
                             spray_height=_number(values, "spray_height", origin),
                             field=constants, obstacles=obstacles, safety_layer=bool(layer),
                             safety=safety_from_mapping(safety, origin, "safety.{name}"),
                             spray_logic=_spray_from_flat(values, n_wp, origin))
    validate_commander(params, origin)
    return params


def flat_parameter_table() -> list[tuple[str, str, str, str]]:
    """``(name, fmi_type, unit, description)`` of every FMU parameter, in registration order."""
    rows = [("method", "Integer", "", "avoidance field: 0 improved (the paper's), 1 traditional (spherical, [R8])"),
            ("safety_layer", "Integer", "", "safety layer of the shipped commander (design.md section 3b [S1]-[S6], "
             "docs/design.md section 3c): 1 on, 0 off (the paper's field as published); range 0 to 1"),
            ("cruise_speed", "Real", "m/s", "nominal horizontal speed along the route"),
            ("spray_height", "Real", "m", "spraying height zd above ground (altitude hold, classification)")]
    rows += [(name, "Integer" if name in INTEGER_FIELDS else "Real", unit, description)
             for name, unit, description in paramfile.describe(FieldConstants)]
    rows += [(flat_name(name), "Integer" if name in SAFETY_INTEGER else "Real", unit,
              f"safety layer: {description}; range {paramfile.range_text(SafetyConstants, name)}")
             for name, unit, description in paramfile.describe(SafetyConstants)]
    rows.append(("n_waypoints", "Integer", "", f"number of route waypoints used, 2 to {MAX_WAYPOINTS} "
                 "(waypoint[0] start ... waypoint[n-1] goal)"))
    for i in range(MAX_WAYPOINTS):
        kx, ky = waypoint_names(i)
        rows += [(kx, "Real", "m", f"route waypoint {i}, north"), (ky, "Real", "m", f"route waypoint {i}, east")]
    rows += _spray_rows()
    rows.append(("n_obstacles", "Integer", "", f"number of obstacles used, 0 to {MAX_OBSTACLES}"))
    for i in range(MAX_OBSTACLES):
        for attribute in OBSTACLE_FIELDS:
            rows.append((obstacle_name(i, attribute), "Integer" if attribute == "shape" else "Real",
                         OBSTACLE_UNITS[attribute], f"obstacle {i}: {OBSTACLE_DESCRIPTIONS[attribute]}"))
    return rows


# -- the spray logic's flat parameters (design.md section 9, eppo_blocks/commander/spray_logic.py) ----------

SPRAY_REALS = ("line_tolerance", "heading_tolerance", "min_speed", "turn_speed", "turn_decel", "lookahead_time",
               "lookahead_min", "skip_clearance", "return_clearance")
SPRAY_INTEGERS = ("flow_mode", "resume")


def _spray_flat(p: CommanderParams) -> dict[str, float | int]:
    logic = p.spray_logic if p.spray_logic is not None else SprayLogicParams(segment_spray=())
    out: dict[str, float | int] = {"spray_logic": int(p.spray_logic is not None)}
    out.update({f"spray.{n}": float(getattr(logic, n)) for n in SPRAY_REALS})
    out.update({f"spray.{n}": int(getattr(logic, n)) for n in SPRAY_INTEGERS})
    for i in range(MAX_WAYPOINTS):
        out[f"waypoint[{i}].spray"] = int(logic.segment_spray[i]) if i < len(logic.segment_spray) else 0
    return out


def _spray_from_flat(values: Mapping[str, Any], n_wp: int, origin: str) -> SprayLogicParams | None:
    """The spray logic from flat parameters; absent ``spray_logic`` (systems written before it) is off."""
    on = _number(values, "spray_logic", origin, integer=True) if "spray_logic" in values else 0
    if on not in (0, 1):
        raise ParameterError(origin, "spray_logic", f"must be 0 (off) or 1 (on), got {on}")
    if not on:
        given = {n: _number(values, f"spray.{n}", origin) for n in SPRAY_REALS if f"spray.{n}" in values}
        check_spray_ranges(SprayLogicParams(segment_spray=(), **given), origin)
        return None
    flags = []
    for i in range(n_wp - 1):
        flag = _number(values, f"waypoint[{i}].spray", origin, integer=True)
        if flag not in (0, 1):
            raise ParameterError(origin, f"waypoint[{i}].spray", f"must be 0 (no spray) or 1 (spray), got {flag}")
        flags.append(bool(flag))
    kw = {n: _number(values, f"spray.{n}", origin) for n in SPRAY_REALS}
    kw.update({n: _number(values, f"spray.{n}", origin, integer=True) for n in SPRAY_INTEGERS})
    return SprayLogicParams(segment_spray=tuple(flags), **kw)


# The real spray-logic parameters: (name, unit, what it does); ranges from spray_logic.SPRAY_RANGES.
SPRAY_REAL_ROWS = (
    ("line_tolerance", "m", "nozzle off while farther than this from the spray line"),
    ("heading_tolerance", "rad", "nozzle opens once the ground track is within this of the segment's bearing"),
    ("min_speed", "m/s", "flow proportional to speed is 0 below this ground speed"),
    ("turn_speed", "m/s", "speed on turns and before corners over 30 deg"),
    ("turn_decel", "m/s2", "deceleration of the ramp before a corner"),
    ("lookahead_time", "s", "look-ahead = min(lookahead, max(lookahead_min, lookahead_time |v|)); 0: the "
     "constant lookahead"),
    ("lookahead_min", "m", "least speed-scheduled look-ahead"),
    ("skip_clearance", "m", "next swath: the direct leg to the next swath is flown once it clears every "
     "obstacle's footprint by this"),
    ("return_clearance", "m", "breakpoint: the return leg ends where the line comes within this of an obstacle's "
     "footprint, and is not flown if shorter"),
)


def _spray_rows() -> list[tuple[str, str, str, str]]:
    rows = [("spray_logic", "Integer", "", "nozzle logic of a spraying mission (design.md section 9): 1 on "
             "(per-segment flags, off when displaced, resume rule, flow mode), 0 off (1 on the route); range 0 to 1"),
            *((f"spray.{name}", "Real", unit, f"spray logic: {text}; {spray_range_text(name)}")
              for name, unit, text in SPRAY_REAL_ROWS),
            ("spray.flow_mode", "Integer", "", "spray logic: 0 constant flow, 1 proportional to ground speed"),
            ("spray.resume", "Integer", "", "spray logic: resume after a displacement, 0 projection onto the "
             "line, 1 next swath (the route skips to the next swath's lead-in)")]
    rows += [(f"waypoint[{i}].spray", "Integer", "", f"spray logic: 1 if the segment waypoint[{i}] -> "
              f"waypoint[{i + 1}] is sprayed") for i in range(MAX_WAYPOINTS)]
    return rows

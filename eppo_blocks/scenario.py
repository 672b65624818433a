"""Scenario files: a mission written by hand in TOML, loaded into a frozen, validated dataclass.

A scenario file (SI units, angles in rad; ``*_deg`` variants are accepted where noted)::

    name = "paper"                     # required, text
    description = "..."                # optional, text
    stop_time = 380.0                  # required, s
    step = 0.02                        # optional, s: co-simulation step (default: models/defaults.toml)
    method = "shipped"                 # optional: "shipped" (default: the improved field plus the
                                       #   safety layer, design.md section 3c), "improved" or
                                       #   "traditional" (the paper's fields as published, layer off)
    class = "thin_wall"                # optional, text: the scenario's class in a library (reports group by it)
    payload = "payload_10kg"           # required: a models/ payload file name, or a mass in kg
                                       #   (resolved to kg on loading: Scenario.payload)
    airframe = "r50"                   # optional: an airframe set of models/airframes.toml
                                       #   (default: its meta.default; design.md section 2.7)
    cruise_speed = 3.0                 # required, m/s
    spray_height = 3.0                 # required, m
    start_altitude = 3.0               # optional, m (default: spray_height)
    initial_yaw = 0.0                  # optional, rad (default 0)
    initial_vertical_speed = 0.0       # optional, m/s up (default 0)
    field_file = "avoidance"           # optional: models/ file of the field constants
    route = [[0.0, 0.0], [750.0, 750.0]]   # required, m: [north, east] waypoints, start ... goal

    [wind]                             # optional: a steady wind (the plant's wind inputs' start values)
    speed = 5.0                        #   m/s, horizontal
    from_deg = 270.0                   #   direction it blows FROM, meteorological: degrees clockwise from
                                       #   north (270 = a west wind, blowing towards the east)
    # or north = ..., east = ... (m/s, the velocity it blows TOWARDS, as a study's [wind]); not both forms

    [field]                            # optional: overrides of the field constants
    g = 18.0                           #   (names and units as in models/avoidance.toml)

    safety_file = "safety"             # optional: models/ file of the safety layer's constants
    [safety]                           # optional: overrides of the safety layer's constants
    margin = 1.0                       #   (names and units as in models/safety.toml)

    [wind]                             # optional: steady wind, turbulence, gusts (eppo_blocks/wind/spec.py)
    speed = 4.0                        #   m/s
    from_deg = 90.0                    #   deg, the direction it blows FROM (meteorological)
    turbulence = { W20 = 15.0, seed = 7 }      # optional: Dryden, W20 in knots, integer seed

    [[obstacles]]                      # optional, repeatable
    name = "tree"                      # optional, text
    shape = "cylinder"                 # "cone", "cylinder" or "cuboid"
    x = 230.0                          # m north (base centre)
    y = 230.0                          # m east
    height = 15.0                      # m
    radius = 3.0                       # m (cylinder)
    # cone: alpha (rad) or alpha_deg; cuboid: width (D1), length (D2), optional heading (rad)
    # or heading_deg (direction of D1 from north towards east, default 0)

Every problem raises :class:`~eppo_blocks.paramfile.ParameterError` naming the file and the
key (``obstacles[2].radius``, ``route[1]``, ``field.g``). The obstacle, route and constant
checks are those of the commander block (:func:`eppo_blocks.commander.params.validate_commander`),
so the file loader and the FMU reject the same things. Beyond those (rules as data in
``models/scenario_rules.toml``): every route point (start, goal, waypoints) must keep
``waypoint_margin`` from every minimum safety area (the obstacle is named); an obstacle given
twice is refused; overlapping footprints are accepted with a warning naming both.

Methods: ``improved`` and ``traditional`` are the paper's fields; ``shipped`` is the commander
that ships (the improved field with the safety layer of design.md section 3c). A scenario accepts all three;
:meth:`Scenario.commander_params` fails with a clear error when the commander of this build
does not implement the scenario's method.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from models import model_path

from eppo_blocks import defaults, paramfile
from eppo_blocks.commander.footprints import footprint_gap
from eppo_blocks.commander.obstacles import (OBSTACLE_FIELDS, SHAPE_CODES, SHAPE_FIELDS, Obstacle, signed_clearance,
                                             validate_obstacle)
from eppo_blocks.commander.params import (DEFAULT_SCENARIO_METHOD, FIELD_NAMES, SCENARIO_METHODS, CommanderParams,
                                          FieldConstants, Naming, check_field_constants, default_safety_constants,
                                          load_field_constants, to_flat, validate_commander)
from eppo_blocks.commander.spray_logic import SprayLogicParams
from eppo_blocks.commander.safety_params import SAFETY_NAMES, SafetyConstants, load_safety_constants
from eppo_blocks.paramfile import ParameterError, param, read_toml
from eppo_blocks.wind.spec import WindSpec, wind_spec_from_table

#: Scenario method names (the CLI's --apf choices) and their field codes: "shipped", "improved", "traditional".
METHOD_CODES = {name: code for name, (code, _layer) in SCENARIO_METHODS.items()}

SCENARIO_NAMING = Naming(waypoint="route[{i}]", obstacle="obstacles[{i}]", field="field.{name}", top="{name}",
                         n_waypoints="route", n_obstacles="obstacles")
_TOP_KEYS = {"name", "description", "stop_time", "step", "method", "payload", "cruise_speed", "spray_height",
             "start_altitude", "initial_yaw", "initial_vertical_speed", "field_file", "route", "field", "obstacles",
             "class", "wind", "safety_file", "safety", "airframe"}
WIND_SPEED_MAX = 30.0           # m/s: far beyond any spraying flight (the studies go to 8 m/s)
_REQUIRED = ("name", "stop_time", "payload", "cruise_speed", "spray_height", "route")
_DEGREE_KEYS = {"alpha_deg": "alpha", "heading_deg": "heading"}
_EXTRA_KEYS = {"cone": ("alpha_deg",), "cylinder": (), "cuboid": ("heading", "heading_deg")}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario; ``origin`` is the file it came from (for messages)."""
    origin: str
    name: str
    description: str
    stop_time: float
    step: float
    method: str
    payload: float                      # kg of pesticide at the start (resolved by resolve_payload)
    cruise_speed: float
    spray_height: float
    start_altitude: float
    initial_yaw: float
    initial_vertical_speed: float
    route: tuple[tuple[float, float], ...]
    field: FieldConstants
    obstacles: tuple[Obstacle, ...]
    obstacle_names: tuple[str, ...]
    scenario_class: str = ""
    wind: WindSpec | None = None        # [wind]; None: calm, no Wind FMU
    safety: SafetyConstants | None = None      # None: models/safety.toml
    airframe: str | None = None         # an airframe set of models/airframes.toml; None: its default
    spray_logic: SprayLogicParams | None = None   # a spraying mission's nozzle logic (design.md section 9)

    @property
    def wind_north(self) -> float:
        """m/s, the steady wind towards north (0 in calm air)."""
        return self.wind.steady[0] if self.wind is not None else 0.0

    @property
    def wind_east(self) -> float:
        """m/s, the steady wind towards east (0 in calm air)."""
        return self.wind.steady[1] if self.wind is not None else 0.0

    @property
    def start(self) -> tuple[float, float, float]:
        """Start position (x north, y east, h up), m: the first waypoint at the start altitude."""
        return self.route[0][0], self.route[0][1], self.start_altitude

    @property
    def goal(self) -> tuple[float, float]:
        return self.route[-1]

    @property
    def n_steps(self) -> int:
        """Number of co-simulation steps: stop_time = n_steps * step (checked on loading)."""
        return int(round(self.stop_time / self.step))

    def commander_params(self) -> CommanderParams:
        """The commander block's parameters."""
        code, layer = SCENARIO_METHODS[self.method]
        return CommanderParams(method=code, route=self.route, cruise_speed=self.cruise_speed,
                               spray_height=self.spray_height, field=self.field, obstacles=self.obstacles,
                               safety_layer=layer, safety=self.safety, spray_logic=self.spray_logic)

    def commander_parameter_values(self) -> dict[str, float | int]:
        """``{AvoidanceCommander FMU parameter: value}``, every slot included (see ``to_flat``)."""
        return to_flat(self.commander_params())

    def with_changes(self, **changes: Any) -> "Scenario":
        """A copy with some fields replaced (e.g. ``method="traditional"``, ``payload="payload_16kg"``
        or ``payload=12.5``: a payload file or kg, resolved as on loading), validated again."""
        if "payload" in changes:
            changes["payload"] = resolve_payload(changes["payload"], self.origin, "payload",
                                                 airframe=changes.get("airframe", self.airframe))
        scenario = dataclasses.replace(self, **changes)
        _check_scenario(scenario)
        return scenario


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario file; a bare name (no '/') is looked up in models/."""
    path = Path(path) if isinstance(path, Path) or "/" in str(path) else model_path(str(path))
    origin = str(path)
    doc = read_toml(path, "scenario file")
    return scenario_from_mapping(doc, origin)


def scenario_from_mapping(doc: Mapping[str, Any], origin: str) -> Scenario:
    """Build a scenario from the parsed document (the loader's work after TOML parsing)."""
    unknown = sorted(set(doc) - _TOP_KEYS)
    if unknown:
        raise ParameterError(origin, unknown[0], f"unknown key (known: {', '.join(sorted(_TOP_KEYS))})")
    for key in _REQUIRED:
        if key not in doc:
            raise ParameterError(origin, key, "missing required key")
    spray_height = _number(doc, "spray_height", origin)
    field_file = _text(doc, "field_file", origin, default="avoidance")
    try:
        base = load_field_constants(field_file)
    except FileNotFoundError as exc:
        raise ParameterError(origin, "field_file", str(exc)) from None
    obstacles_doc = doc.get("obstacles", [])
    if not isinstance(obstacles_doc, list):
        raise ParameterError(origin, "obstacles", "must be an array of tables ([[obstacles]])")
    obstacles, names = obstacles_from_entries(obstacles_doc, origin)
    scenario = Scenario(
        origin=origin, name=_text(doc, "name", origin), description=_text(doc, "description", origin, default=""),
        stop_time=_number(doc, "stop_time", origin), step=_number(doc, "step", origin, default=defaults.STEP),
        method=_method(doc, origin), payload=resolve_payload(doc["payload"], origin, "payload",
                                                             airframe=_airframe(doc, origin)),
        cruise_speed=_number(doc, "cruise_speed", origin), spray_height=spray_height,
        start_altitude=_number(doc, "start_altitude", origin, default=spray_height),
        initial_yaw=_number(doc, "initial_yaw", origin, default=0.0),
        initial_vertical_speed=_number(doc, "initial_vertical_speed", origin, default=0.0),
        route=_route(doc, origin), field=_field(doc, base, origin),
        obstacles=obstacles, obstacle_names=names, scenario_class=_text(doc, "class", origin, default=""),
        wind=wind_spec_from_table(doc["wind"], origin) if "wind" in doc else None, safety=_safety(doc, origin),
        airframe=_airframe(doc, origin))
    _check_scenario(scenario)
    return scenario


def obstacles_from_entries(entries: list, origin: str) -> tuple[tuple[Obstacle, ...], tuple[str, ...]]:
    """Obstacles and their names from ``[[obstacles]]`` entries (dicts as in a scenario file);
    errors name ``obstacles[i].key``."""
    parsed = [_obstacle(entry, origin, i) for i, entry in enumerate(entries)]
    return tuple(ob for ob, _ in parsed), tuple(name for _, name in parsed)


def _check_scenario(s: Scenario) -> None:
    origin = s.origin
    if not s.name.strip():
        raise ParameterError(origin, "name", "must not be empty")
    if not s.stop_time > 0.0:
        raise ParameterError(origin, "stop_time", f"must be positive, got {s.stop_time!r} s")
    if not 0.0 < s.step <= s.stop_time:
        raise ParameterError(origin, "step", f"must be positive and at most stop_time, got {s.step!r} s")
    if abs(s.stop_time / s.step - round(s.stop_time / s.step)) > 1e-9 * max(1.0, s.stop_time / s.step):
        raise ParameterError(origin, "step", f"stop_time {s.stop_time!r} s is not a whole number of steps "
                                             f"of {s.step!r} s")
    if s.method not in SCENARIO_METHODS:
        raise ParameterError(origin, "method", f"unknown method {s.method!r} (known: {', '.join(SCENARIO_METHODS)})")
    resolve_payload(s.payload, origin, "payload", airframe=s.airframe)
    if not 0.0 <= s.start_altitude <= 500.0:
        raise ParameterError(origin, "start_altitude", f"must be in [0, 500] m, got {s.start_altitude!r}")
    if not abs(s.initial_vertical_speed) <= 20.0:
        raise ParameterError(origin, "initial_vertical_speed", f"must be within +-20 m/s, got "
                                                               f"{s.initial_vertical_speed!r}")
    if len(s.obstacle_names) != len(s.obstacles):
        raise ParameterError(origin, "obstacles", "one name per obstacle")
    if not (math.hypot(s.wind_north, s.wind_east) <= WIND_SPEED_MAX):
        raise ParameterError(origin, "wind", f"steady wind must be at most {WIND_SPEED_MAX:g} m/s, got "
                                             f"({s.wind_north!r}, {s.wind_east!r}) m/s (north, east)")
    for i, ob in enumerate(s.obstacles):            # sizes first: the margin check needs valid shapes
        validate_obstacle(ob, origin, SCENARIO_NAMING.obstacle.format(i=i))
    check_route_margins(s)                          # before the commander's inside-check: names the obstacle
    validate_commander(s.commander_params(), origin, SCENARIO_NAMING)
    check_duplicates(s)
    warn_overlaps(s)


# -- route points clear of the areas, no duplicated obstacle, overlaps warned about -------

@dataclass(frozen=True)
class ScenarioRules:
    """Validation rules of scenario files (``models/scenario_rules.toml``)."""
    waypoint_margin: float = param("m", "smallest clearance of a route point to any minimum safety area", min=0.0,
                                   max=100.0)
    duplicate_tolerance: float = param("m", "obstacles agreeing within this in every parameter are duplicates",
                                       min=0.0, max=1.0)
    overlap_gap: float = param("m", "footprints closer than this overlap (warned about)", min=-100.0, max=100.0)


@functools.lru_cache(maxsize=4)
def load_scenario_rules(name: str = "scenario_rules") -> ScenarioRules:
    return paramfile.load(ScenarioRules, model_path(name))


def check_route_margins(s: Scenario, rules: ScenarioRules | None = None) -> None:
    """Every route point keeps ``waypoint_margin`` from every minimum safety area, at spraying
    height (and the start also at its start altitude); the error names the obstacle."""
    rules = rules or load_scenario_rules()
    for j, (x, y) in enumerate(s.route):
        heights = {s.spray_height, s.start_altitude} if j == 0 else {s.spray_height}
        what = "start" if j == 0 else "goal" if j == len(s.route) - 1 else "waypoint"
        for i, ob in enumerate(s.obstacles):
            for h in sorted(heights):
                clearance = signed_clearance(ob, x, y, h)
                if clearance < rules.waypoint_margin:
                    inside = "lies inside" if clearance < 0.0 else f"lies within {rules.waypoint_margin:g} m of"
                    raise ParameterError(s.origin, f"obstacles[{i}]",
                                         f"the {what} route[{j}] = ({x:g}, {y:g}) m at {h:g} m {inside} the minimum "
                                         f"safety area of {s.obstacle_names[i]!r} ({ob.shape_name}; clearance "
                                         f"{clearance:.3g} m, the margin waypoint_margin = {rules.waypoint_margin:g} "
                                         f"m of models/scenario_rules.toml)")


def _same(a: Obstacle, b: Obstacle, tol: float) -> bool:
    if a.shape != b.shape:
        return False
    keys = ("x", "y", *SHAPE_FIELDS[a.shape]) + (("heading",) if a.shape == SHAPE_CODES["cuboid"] else ())
    return all(abs(getattr(a, k) - getattr(b, k)) <= tol for k in keys)


def check_duplicates(s: Scenario, rules: ScenarioRules | None = None) -> None:
    """An obstacle given twice (same shape, position and sizes) is refused, naming both keys."""
    rules = rules or load_scenario_rules()
    for i, a in enumerate(s.obstacles):
        for j in range(i):
            if _same(a, s.obstacles[j], rules.duplicate_tolerance):
                raise ParameterError(s.origin, f"obstacles[{i}]", f"{s.obstacle_names[i]!r} duplicates obstacles[{j}] "
                                     f"({s.obstacle_names[j]!r}): the same {a.shape_name} given twice would double "
                                     f"its field; remove one")


def warn_overlaps(s: Scenario, rules: ScenarioRules | None = None) -> None:
    """Overlapping ground footprints are allowed (composite buildings) but warned about."""
    rules = rules or load_scenario_rules()
    for i, a in enumerate(s.obstacles):
        for j in range(i):
            gap = footprint_gap(a, s.obstacles[j])
            if gap < rules.overlap_gap:
                warnings.warn(f"{s.origin}: obstacles[{i}] ({s.obstacle_names[i]!r}) and obstacles[{j}] "
                              f"({s.obstacle_names[j]!r}) overlap (footprint gap {gap:.3g} m)", stacklevel=2)


# -- readers: each names its key on error ---------------------------------------------------------

def _number(doc: Mapping[str, Any], key: str, origin: str, default: float | None = None, label: str | None = None
            ) -> float:
    label = label or key
    if key not in doc:
        if default is None:
            raise ParameterError(origin, label, "missing required key")
        return float(default)
    value = doc[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(origin, label, f"must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ParameterError(origin, label, f"must be finite, got {value!r}")
    return float(value)


def _text(doc: Mapping[str, Any], key: str, origin: str, default: str | None = None) -> str:
    if key not in doc:
        if default is None:
            raise ParameterError(origin, key, "missing required key")
        return default
    if not isinstance(doc[key], str):
        raise ParameterError(origin, key, f"must be a string, got {doc[key]!r}")
    return doc[key]


def _method(doc: Mapping[str, Any], origin: str) -> str:
    method = _text(doc, "method", origin, default=DEFAULT_SCENARIO_METHOD)
    if method not in SCENARIO_METHODS:
        raise ParameterError(origin, "method", f"unknown method {method!r} (known: {', '.join(SCENARIO_METHODS)})")
    return method


def _safety(doc: Mapping[str, Any], origin: str) -> SafetyConstants:
    """The safety layer's constants: ``safety_file`` (default models/safety.toml) with ``[safety]``
    overrides."""
    if "safety_file" not in doc and "safety" not in doc:
        return default_safety_constants()
    name = _text(doc, "safety_file", origin, default="safety")
    try:
        base = load_safety_constants(name)
    except FileNotFoundError as exc:
        raise ParameterError(origin, "safety_file", str(exc)) from None
    overrides = doc.get("safety", {})
    if not isinstance(overrides, dict):
        raise ParameterError(origin, "safety", "must be a table of safety-layer constant overrides")
    values = dataclasses.asdict(base)
    for key, value in overrides.items():
        if key not in SAFETY_NAMES:
            raise ParameterError(origin, f"safety.{key}", f"unknown safety-layer constant (known: "
                                                          f"{', '.join(SAFETY_NAMES)})")
        try:
            values[key] = paramfile.check_value(SafetyConstants, key, value, origin)
        except ParameterError as exc:
            raise ParameterError(origin, f"safety.{key}", exc.problem) from None
    return SafetyConstants(**values)


def _airframe(doc: Mapping[str, Any], origin: str) -> str | None:
    """The ``airframe`` key: the name of a set of models/airframes.toml (checked), or None."""
    if "airframe" not in doc:
        return None
    from eppo_blocks.airframes import airframe_set
    return airframe_set(_text(doc, "airframe", origin), origin=origin, key="airframe").name


def resolve_payload(payload: Any, origin: str, key: str, airframe: str | None = None) -> float:
    """The payload in kg: a models/ payload file (name or path) or a mass in kg, checked once
    against the plant's own parameter sets of ``airframe`` (a set of models/airframes.toml; None:
    the default) for range and tank capacity; every problem is a :class:`ParameterError` naming
    ``origin`` and ``key``."""
    from eppo_blocks.airframes import airframe_set
    from eppo_blocks.plant.params import Payload
    if isinstance(payload, str):
        ref = Path(payload) if "/" in payload else None
        try:
            kg = paramfile.load(Payload, ref if ref is not None else model_path(payload)).payload_mass
        except FileNotFoundError as exc:
            raise ParameterError(origin, key, str(exc)) from None
        except ParameterError as exc:
            raise ParameterError(origin, key, f"payload file {payload!r} is invalid: {exc}") from None
    elif isinstance(payload, bool) or not isinstance(payload, (int, float)):
        raise ParameterError(origin, key, f"must be a payload file name or a mass in kg, got {payload!r}")
    else:
        kg = float(payload)
    try:
        airframe_set(airframe, origin=origin, key="airframe").plant_params(kg)
    except ParameterError as exc:
        raise ParameterError(origin, key, f"{kg:g} kg: {exc.problem}") from None
    return kg


def _route(doc: Mapping[str, Any], origin: str) -> tuple[tuple[float, float], ...]:
    route = doc["route"]
    if not isinstance(route, list):
        raise ParameterError(origin, "route", "must be an array of [north, east] waypoints")
    points = []
    for i, point in enumerate(route):
        key = f"route[{i}]"
        if (not isinstance(point, list) or len(point) != 2
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in point)):
            raise ParameterError(origin, key, f"must be [north, east] in m, got {point!r}")
        points.append((float(point[0]), float(point[1])))
    return tuple(points)


def _field(doc: Mapping[str, Any], base: FieldConstants, origin: str) -> FieldConstants:
    overrides = doc.get("field", {})
    if not isinstance(overrides, dict):
        raise ParameterError(origin, "field", "must be a table of field-constant overrides")
    values = dataclasses.asdict(base)
    for key, value in overrides.items():
        if key not in FIELD_NAMES:
            raise ParameterError(origin, f"field.{key}", f"unknown field constant (known: {', '.join(FIELD_NAMES)})")
        try:
            values[key] = paramfile.check_value(FieldConstants, key, value, origin)
        except ParameterError as exc:
            raise ParameterError(origin, f"field.{key}", exc.problem) from None
    constants = FieldConstants(**values)
    check_field_constants(constants, origin, SCENARIO_NAMING)
    return constants


def _obstacle(entry: Any, origin: str, i: int) -> tuple[Obstacle, str]:
    prefix = f"obstacles[{i}]"
    if not isinstance(entry, dict):
        raise ParameterError(origin, prefix, "must be a table ([[obstacles]])")
    if "shape" not in entry:
        raise ParameterError(origin, f"{prefix}.shape", f"missing (one of {', '.join(SHAPE_CODES)})")
    shape_name = entry["shape"]
    if shape_name not in SHAPE_CODES:
        raise ParameterError(origin, f"{prefix}.shape", f"unknown shape {shape_name!r} "
                                                        f"(known: {', '.join(SHAPE_CODES)})")
    shape = SHAPE_CODES[shape_name]
    allowed = {"name", "shape", "x", "y", *SHAPE_FIELDS[shape], *_EXTRA_KEYS[shape_name]}
    for key in entry:
        if key not in allowed:
            raise ParameterError(origin, f"{prefix}.{key}", f"does not apply to a {shape_name} "
                                                            f"(allowed: {', '.join(sorted(allowed))})")
    values: dict[str, float] = {}
    for degrees, radians in _DEGREE_KEYS.items():
        if degrees in entry and radians in entry:
            raise ParameterError(origin, f"{prefix}.{degrees}", f"give either {radians} (rad) or {degrees}, not both")
        if degrees in entry:
            values[radians] = math.radians(_number(entry, degrees, origin, label=f"{prefix}.{degrees}"))
    for key in OBSTACLE_FIELDS[1:]:
        if key in values:
            continue
        required = key in ("x", "y") or key in SHAPE_FIELDS[shape]
        values[key] = _number(entry, key, origin, default=None if required else 0.0, label=f"{prefix}.{key}")
    name = entry.get("name", f"obstacle {i + 1}")
    if not isinstance(name, str):
        raise ParameterError(origin, f"{prefix}.name", f"must be a string, got {name!r}")
    return Obstacle(shape=shape, **values), name

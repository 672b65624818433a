"""Field files: a field to spray, as data (design.md section 9).

A field is a polygon in the local frame (x north, y east, m) with optional exclusion zones
(polygons inside it that must not be sprayed: a pond, a yard), the obstacles that stand in it
(the scenario file's ``[[obstacles]]`` entries: a house is a cuboid, a tree line a long cuboid,
a power pole a thin cylinder) and the spraying settings. Two formats:

TOML, local metres (``models/field_example.toml``)::

    name = "example"
    boundary = [[0.0, 0.0], [0.0, 240.0], [200.0, 240.0], [200.0, 0.0]]   # [north, east], m
    start = [-10.0, -10.0]               # optional: take-off point (default: the route's first point)
    payload = "payload_16kg"             # a models/ payload file or a mass in kg
    [[exclusions]]                       # optional, repeatable
    name = "pond"
    polygon = [[...], ...]
    [spraying]
    swath_width = 6.0                    # m
    headland_width = 6.0                 # m: the headland passes fill it (one per swath width)
    row_angle_deg = 0.0                  # optional: swath bearing from north towards east (default: the longest edge)
    height = 3.0                         # m above ground
    speed = 4.0                          # m/s ground speed along the swaths
    flow_mode = "constant"               # or "speed": flow proportional to ground speed, off below min_speed
    resume = "projection"                # after an avoidance: "projection", "next_swath" or "breakpoint"
    # optional, defaults in models/mission.toml: line_tolerance, heading_tolerance(_deg), min_speed,
    # turn_extension, turn_speed, turn_decel, lookahead, lookahead_time, lookahead_min, keep_line,
    # skip_clearance, return_clearance
    [[obstacles]]                        # as in a scenario file
    name = "house"
    shape = "cuboid"
    ...

GeoJSON (RFC 7946), WGS84 longitude/latitude (``models/field_example.geojson``): a
FeatureCollection whose features carry ``properties.role``: one ``"boundary"`` Polygon (its
``properties`` also hold ``name``, ``payload`` and the ``spraying`` table as above), any number
of ``"exclusion"`` Polygons (``name``) and ``"obstacle"`` Points (the obstacle's keys besides x and
y in ``properties``), optionally a ``"start"`` Point. Coordinates are converted to the local
frame with a real map projection (:mod:`eppo_blocks.mission.geo`, an azimuthal equidistant
projection at the boundary's centroid). Every problem raises
:class:`~eppo_blocks.paramfile.ParameterError` naming the file and the key
(``spraying.swath_width``, ``exclusions[0].polygon``, ``features[3].properties.height``).
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from shapely.geometry import Point, Polygon
from shapely.validation import explain_validity

from models import MODELS_DIR, model_path

from eppo_blocks import paramfile
from eppo_blocks.commander.obstacles import Obstacle
from eppo_blocks.commander.footprints import footprint_radius, rectangle_corners
from eppo_blocks.paramfile import ParameterError, param

FLOW_MODES = ("constant", "speed")
RESUME_RULES = ("projection", "next_swath", "breakpoint")
_TOP_KEYS = {"name", "description", "boundary", "start", "payload", "exclusions", "spraying", "obstacles"}


@dataclass(frozen=True)
class OptionalSpraying:
    """The spraying settings a field may leave out (defaults: models/mission.toml)."""
    line_tolerance: float = param("m", "nozzle off while more than this off the spray line", min=0.05, max=20.0)
    heading_tolerance: float = param("rad", "nozzle opens on a swath once the track is within this of its bearing",
                                     min=0.01, max=math.pi / 2)
    min_speed: float = param("m/s", "flow proportional to speed: pump off below this ground speed", min=0.0,
                             max=15.0)
    turn_extension: float = param("m", "each swath flown this far beyond its sprayed ends, nozzle off", min=0.0,
                                  max=100.0)
    turn_speed: float = param("m/s", "speed on turns between swaths", min=0.2, max=15.0)
    turn_decel: float = param("m/s2", "deceleration before a turn", min=0.1, max=10.0)
    lookahead: float = param("m", "line-of-sight look-ahead of the route guidance on the field", min=1.0, max=100.0)
    lookahead_time: float = param("s", "look-ahead scheduled as lookahead_time x ground speed (0: constant)",
                                  min=0.0, max=60.0)
    lookahead_min: float = param("m", "least scheduled look-ahead", min=0.5, max=100.0)
    keep_line: float = param("1", "shipped commander's route layer: 1 keeps each swath's line and detours round "
                                  "blocked stretches only, 0 the shortest path per leg", min=0.0, max=1.0, integer=True)
    skip_clearance: float = param("m", "next swath: the direct leg to the next swath is flown once it clears every "
                                       "obstacle's footprint by this", min=0.0, max=100.0)
    return_clearance: float = param("m", "breakpoint: the return leg ends where the line comes within this of an "
                                         "obstacle's footprint, and is not flown if shorter than this",
                                    min=0.0, max=100.0)


@dataclass(frozen=True)
class SprayingNumbers(OptionalSpraying):
    """The numeric spraying settings of a field."""
    swath_width: float = param("m", "width of ground one pass sprays", min=0.5, max=50.0)
    headland_width: float = param("m", "width of the headland along the boundary, filled by headland passes",
                                  min=0.0, max=100.0)
    height: float = param("m", "spraying height above ground", min=0.5, max=30.0)
    speed: float = param("m/s", "ground speed along the swaths", min=0.2, max=15.0)


@dataclass(frozen=True)
class MissionDefaults(OptionalSpraying):
    """models/mission.toml: the optional spraying settings and the coverage raster."""
    coverage_cell: float = param("m", "coverage raster cell", min=0.01, max=5.0)


def load_mission_defaults(path: str | Path = "mission") -> MissionDefaults:
    path = Path(path) if isinstance(path, Path) or "/" in str(path) else model_path(str(path))
    return paramfile.load(MissionDefaults, path)


@dataclass(frozen=True)
class Spraying:
    """Validated spraying settings; ``row_angle`` is None for 'along the longest edge'."""
    numbers: SprayingNumbers
    flow_mode: str
    resume: str
    row_angle: float | None

    def __getattr__(self, name: str) -> Any:          # swath_width, speed, ... straight from the numbers
        numbers = self.__dict__.get("numbers")
        if numbers is not None and hasattr(numbers, name):
            return getattr(numbers, name)
        raise AttributeError(name)


@dataclass(frozen=True)
class Field:
    """A validated field in the local frame (x north, y east, m)."""
    origin: str
    name: str
    description: str
    boundary: tuple[tuple[float, float], ...]
    exclusions: tuple[tuple[tuple[float, float], ...], ...]
    exclusion_names: tuple[str, ...]
    obstacles: tuple[Obstacle, ...]
    obstacle_names: tuple[str, ...]
    spraying: Spraying
    payload: float
    start: tuple[float, float] | None = None
    geo_origin: tuple[float, float] | None = None       # (lon, lat) of the local origin, GeoJSON only

    def polygon(self) -> Polygon:
        """The field boundary (shapely, coordinates (north, east))."""
        return Polygon(self.boundary)

    def exclusion_polygons(self) -> list[Polygon]:
        return [Polygon(p) for p in self.exclusions]

    def sprayable(self):
        """Field minus exclusion zones (the area coverage is counted on)."""
        area = self.polygon()
        for zone in self.exclusion_polygons():
            area = area.difference(zone)
        return area

    def with_changes(self, **changes: Any) -> "Field":
        """A copy with fields replaced; ``spraying`` entries by name (``resume="breakpoint"``)."""
        spray_keys = {k: changes.pop(k) for k in list(changes) if k in ("flow_mode", "resume", "row_angle")}
        number_keys = {k: changes.pop(k) for k in list(changes) if k in _NUMBER_NAMES}
        spraying = self.spraying
        if number_keys:
            values = dataclasses.asdict(spraying.numbers)
            for key, value in number_keys.items():
                values[key] = paramfile.check_value(SprayingNumbers, key, value, self.origin)
            spraying = dataclasses.replace(spraying, numbers=SprayingNumbers(**values))
        if spray_keys:
            for key, allowed in (("flow_mode", FLOW_MODES), ("resume", RESUME_RULES)):
                if key in spray_keys and spray_keys[key] not in allowed:
                    raise ParameterError(self.origin, f"spraying.{key}",
                                         f"unknown {spray_keys[key]!r} (known: {', '.join(allowed)})")
            spraying = dataclasses.replace(spraying, **spray_keys)
        return dataclasses.replace(self, spraying=spraying, **changes)


_NUMBER_NAMES = tuple(f.name for f in paramfile.fields_of(SprayingNumbers))
_OPTIONAL_NUMBERS = tuple(f.name for f in paramfile.fields_of(OptionalSpraying))
_SPRAY_KEYS = set(_NUMBER_NAMES) | {"flow_mode", "resume", "row_angle", "row_angle_deg", "heading_tolerance_deg"}


# -- loading -----------------------------------------------------------------------------------

def load_field(path: str | Path) -> Field:
    """Load and validate a field file (``.toml`` local metres, ``.geojson``/``.json`` WGS84); a
    bare name (no '/') is looked up in models/."""
    path = Path(path)
    if "/" not in str(path) and not path.exists():
        path = MODELS_DIR / path.name
        if not path.suffix:
            path = path.with_suffix(".toml")
    origin = str(path)
    if path.suffix.lower() in (".geojson", ".json"):
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ParameterError(origin, None, "field file not found") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ParameterError(origin, None, f"cannot be read: {exc}") from None
        except json.JSONDecodeError as exc:
            raise ParameterError(origin, None, f"not valid JSON: {exc}") from None
        from eppo_blocks.mission.geo import field_mapping_from_geojson
        mapping, geo_origin = field_mapping_from_geojson(doc, origin)
        return field_from_mapping(mapping, origin, geo_origin=geo_origin)
    return field_from_mapping(paramfile.read_toml(path, "field file"), origin)


def field_from_mapping(doc: Mapping[str, Any], origin: str, *, geo_origin: tuple[float, float] | None = None,
                       key_names: Mapping[str, str] | None = None) -> Field:
    """A field from a parsed document in the TOML layout; ``key_names`` maps a key of the layout
    to the name it has in the source file (GeoJSON features), for messages."""
    from eppo_blocks.scenario import obstacles_from_entries, resolve_payload
    names = dict(key_names or {})

    def key(k: str) -> str:
        for prefix, real in sorted(names.items(), key=lambda kv: -len(kv[0])):
            if k == prefix or k.startswith(prefix + ".") or k.startswith(prefix + "["):
                return real + k[len(prefix):]
        return k

    def fail(k: str | None, problem: str):
        raise ParameterError(origin, key(k) if k else None, problem)

    unknown = sorted(set(doc) - _TOP_KEYS)
    if unknown:
        fail(unknown[0], f"unknown key (known: {', '.join(sorted(_TOP_KEYS))})")
    for required in ("name", "boundary", "payload", "spraying"):
        if required not in doc:
            fail(required, "missing required key")
    name = doc["name"]
    if not isinstance(name, str) or not name:
        fail("name", f"must be a non-empty string, got {name!r}")
    description = doc.get("description", "")
    if not isinstance(description, str):
        fail("description", f"must be a string, got {description!r}")
    boundary = _polygon(doc["boundary"], "boundary", fail)
    outline = Polygon(boundary)
    exclusions, exclusion_names = [], []
    entries = doc.get("exclusions", [])
    if not isinstance(entries, list):
        fail("exclusions", "must be an array of tables ([[exclusions]])")
    for i, entry in enumerate(entries):
        prefix = f"exclusions[{i}]"
        if not isinstance(entry, dict):
            fail(prefix, "must be a table with a polygon")
        extra = sorted(set(entry) - {"name", "polygon"})
        if extra:
            fail(f"{prefix}.{extra[0]}", "unknown key (known: name, polygon)")
        if "polygon" not in entry:
            fail(f"{prefix}.polygon", "missing required key")
        zone = _polygon(entry["polygon"], f"{prefix}.polygon", fail)
        if not outline.buffer(1e-6).contains(Polygon(zone)):
            fail(f"{prefix}.polygon", "must lie inside the field boundary")
        label = entry.get("name", f"exclusion {i + 1}")
        if not isinstance(label, str):
            fail(f"{prefix}.name", f"must be a string, got {label!r}")
        exclusions.append(zone)
        exclusion_names.append(label)
    try:
        obstacles, obstacle_names = obstacles_from_entries(doc.get("obstacles", []), origin)
    except ParameterError as exc:
        fail(exc.key, exc.problem)
    for i, ob in enumerate(obstacles):
        if not outline.buffer(50.0).contains(Point(ob.x, ob.y)):
            fail(f"obstacles[{i}]", f"stands {outline.exterior.distance(Point(ob.x, ob.y)):.0f} m outside the "
                                    "field: obstacles are those in or at the field (within 50 m)")
    start = None
    if "start" in doc:
        start = _point(doc["start"], "start", fail)
    try:
        payload = resolve_payload(doc["payload"], origin, key("payload"))
    except ParameterError as exc:
        raise exc
    spraying = _spraying(doc["spraying"], fail)
    for i, zone in enumerate(exclusions):
        for j in range(i):
            if Polygon(zone).intersects(Polygon(exclusions[j])):
                fail(f"exclusions[{i}].polygon", f"overlaps exclusions[{j}]: give overlapping zones as one polygon")
    return Field(origin, name, description, boundary, tuple(exclusions), tuple(exclusion_names), obstacles,
                 obstacle_names, spraying, payload, start, geo_origin)


def _point(value: Any, k: str, fail) -> tuple[float, float]:
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in value)):
        fail(k, f"must be [north, east] in m (finite numbers), got {value!r}")
    return float(value[0]), float(value[1])


def _polygon(value: Any, k: str, fail) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, list) or len(value) < 3:
        fail(k, f"must be an array of at least 3 [north, east] points, got {value!r}")
    points = [_point(p, f"{k}[{i}]", fail) for i, p in enumerate(value)]
    if len(points) > 3 and points[0] == points[-1]:
        points = points[:-1]                   # a closed ring, as GeoJSON writes it
    polygon = Polygon(points)
    if not polygon.is_valid:
        fail(k, f"is not a simple polygon: {explain_validity(polygon)}")
    if polygon.area <= 1.0:
        fail(k, f"encloses {polygon.area:.3g} m^2: a field or zone needs more than 1 m^2")
    return tuple(points)


def _spraying(table: Any, fail) -> Spraying:
    if not isinstance(table, dict):
        fail("spraying", "must be a table of spraying settings")
    unknown = sorted(set(table) - _SPRAY_KEYS)
    if unknown:
        fail(f"spraying.{unknown[0]}", f"unknown key (known: {', '.join(sorted(_SPRAY_KEYS))})")
    defaults = load_mission_defaults()
    values: dict[str, Any] = {}
    for degrees, radians in (("row_angle_deg", "row_angle"), ("heading_tolerance_deg", "heading_tolerance")):
        if degrees in table and radians in table:
            fail(f"spraying.{degrees}", f"give either {radians} (rad) or {degrees}, not both")
    for name in _NUMBER_NAMES:
        label = f"spraying.{name}"
        if name == "heading_tolerance" and "heading_tolerance_deg" in table:
            name_in, scale = "heading_tolerance_deg", math.pi / 180.0
        else:
            name_in, scale = name, 1.0
        if name_in not in table:
            if name not in _OPTIONAL_NUMBERS:
                fail(label, "missing required key")
            values[name] = getattr(defaults, name)
            continue
        raw = table[name_in]
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            fail(f"spraying.{name_in}", f"must be a number, got {raw!r}")
        try:
            values[name] = paramfile.check_value(SprayingNumbers, name, raw * scale, "")
        except ParameterError as exc:
            fail(f"spraying.{name_in}", exc.problem)
    if values["min_speed"] >= values["speed"]:
        fail("spraying.min_speed", f"{values['min_speed']:g} m/s must be below the spraying speed "
                                   f"{values['speed']:g} m/s")
    if values["line_tolerance"] >= values["swath_width"] / 2:
        fail("spraying.line_tolerance", f"{values['line_tolerance']:g} m must be below half the swath width "
                                        f"({values['swath_width'] / 2:g} m)")
    row_angle = None
    for name_in, scale in (("row_angle", 1.0), ("row_angle_deg", math.pi / 180.0)):
        if name_in in table:
            raw = table[name_in]
            if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
                fail(f"spraying.{name_in}", f"must be a finite number, got {raw!r}")
            row_angle = float(raw) * scale
    choices = {}
    for name_in, allowed, default in (("flow_mode", FLOW_MODES, "constant"), ("resume", RESUME_RULES, "projection")):
        value = table.get(name_in, default)
        if value not in allowed:
            fail(f"spraying.{name_in}", f"unknown {value!r} (known: {', '.join(allowed)})")
        choices[name_in] = value
    return Spraying(SprayingNumbers(**values), choices["flow_mode"], choices["resume"], row_angle)


def obstacle_footprints(field: Field) -> list[Polygon]:
    """The obstacles' ground footprints (shapely polygons in (north, east)): the cone's base circle,
    the cylinder's circle, the cuboid's rectangle (design.md section 3)."""
    out = []
    for ob in field.obstacles:
        radius = footprint_radius(ob)
        out.append(Point(ob.x, ob.y).buffer(radius, quad_segs=16) if radius is not None
                   else Polygon(rectangle_corners(ob)))
    return out

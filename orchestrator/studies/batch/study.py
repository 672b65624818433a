"""Study files of ``eppo batch``: a base scenario, grid factors and Monte-Carlo factors.

A study file (TOML; every key is checked, every error names the file and the key)::

    name = "mc_fields"                 # required, text (default output folder out/batch/<name>)
    description = "..."                # optional
    scenario = "scenario_paper"        # a models/ scenario name, or a path relative to this file; or:
    scenarios = ["scenarios/*.toml"]   # a scenario library: files or glob patterns relative to this file
                                       #   (exactly one of scenario / scenarios / field); each scenario is flown at
                                       #   every grid point, as sample k (k = its place in the sorted list)
    field = "field_example"            # or a spraying mission: a field file (models/ name or path); grid factor
                                       #   resume, obstacles drawn inside the field, mission columns
                                       #   (orchestrator/flight/mission_study.py)
    engine = "fmu"                     # optional: "fmu" (the FMUs through fmpy, default) or "blocks"
    seed = 20160243                    # required with [random]: an integer >= 0 (numpy SeedSequence entropy)

    [set]                              # optional: fixed changes of the base scenario, FACTOR = value
    stop_time = 420.0

    [grid]                             # optional: FACTOR = [values]; every combination is run
    method = ["improved", "traditional"]

    [wind]                             # optional: a fixed wind for every run (m/s, towards north/east/up)
    north = 0.0
    east = 0.0
    up = 0.0
    gusts = [{ start = 100.0, duration = 5.0, north = 1.0, east = 0.0, up = 0.0 }]   # 1-cosine gusts

    [random]                           # optional: Monte-Carlo factors
    samples = 100                      # number of draws; each draw is flown at EVERY grid point

    [random.obstacles]                 # a random obstacle field replaces the scenario's obstacles
    ranges = "batch_field_ranges"      #   models/ file of shapes, sizes and placement rules
    count = { dist = "integers", low = 2, high = 4 }

    [random.field]                     # a hard random mission replaces the route, the cruise speed,
    ranges = "batch_hard_ranges"       #   the stop time and the obstacles (orchestrator/studies/batch/fields_hard.py);
                                       #   not together with random.obstacles

    [random.wind]                      # a random constant wind (replaces [wind]'s constant part)
    speed = { dist = "uniform", low = 0.0, high = 2.0 }          # m/s, horizontal
    towards_deg = { dist = "uniform", low = 0.0, high = 360.0 }  # direction it blows towards (from north to east)
    up = 0.0                                                     # m/s

    [random.gusts]                     # random 1-cosine gusts, added to [wind]'s
    count = { dist = "integers", low = 0, high = 2 }
    amplitude = { dist = "uniform", low = 0.5, high = 3.0 }      # m/s horizontal peak
    duration = { dist = "uniform", low = 2.0, high = 8.0 }       # s
    towards_deg = { dist = "uniform", low = 0.0, high = 360.0 }
    up = 0.0                                                     # m/s vertical peak
    # start: default uniform over [0, stop_time - duration]

    [random.factors]                   # any FACTOR drawn per sample
    cruise_speed = { dist = "uniform", low = 2.5, high = 3.5 }

    [output]
    traces = true                      # decimated per-run traces in DIR/traces (default true)
    trace_interval = 1.0               # s (default 1.0; a multiple of the 0.1 s recording interval)

FACTOR names: the scenario's ``method``, ``payload``, ``cruise_speed``, ``spray_height``,
``start_altitude``, ``initial_yaw``, ``initial_vertical_speed``, ``stop_time``, ``step``;
``field.<constant>`` (models/avoidance.toml); ``wind.north``, ``wind.east``, ``wind.up``;
and any parameter of the plant or controller FMU by name: ``Plant.<name>``,
``Controller.<name>`` (the commander's parameters are the scenario's, above).

Distributions: a plain number (fixed), or ``{ dist = ..., ... }`` with ``uniform`` (low, high),
``normal`` (mean, std), ``lognormal`` (mean, sigma: of the logarithm), ``triangular`` (low,
mode, high), ``integers`` (low, high, both included), ``choice`` (values, optional weights).

Seeds: sample s of part p draws from ``numpy.random.default_rng(SeedSequence(seed,
spawn_key=(s, p, ...)))``, with one stream for the obstacles, one for the wind, one for the
gusts and one per random factor (keyed by the CRC-32 of its name). A sample's values thus
depend on (seed, s) only: not on the scheduling, the number of workers, the other samples,
nor on which other parts the study draws. Paired design: every grid point (in particular
both fields, ``method = ["improved", "traditional"]``) flies the very same samples. A hard
mission (``[random.field]``) is drawn from the obstacles' stream (part 0).

Wind: a scenario's steady ``[wind]`` is flown unless the study gives a wind of its own (a
non-zero ``[wind]`` constant, ``[random.wind]``, or ``wind.*`` factors), which replaces it;
gusts are added to either.
"""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import json
import math
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from eppo_blocks import paramfile
from eppo_blocks.commander.params import FIELD_NAMES, FieldConstants, check_field_constants
from eppo_blocks.commander.obstacles import CLASS_LOW, classify
from eppo_blocks.paramfile import ParameterError
from eppo_blocks.scenario import SCENARIO_NAMING, Scenario, load_scenario
from models import model_path

from orchestrator.studies.batch.distributions import Distribution, is_number, parse_distribution
from orchestrator.studies.batch.fields import FieldPlacementError, load_field_ranges, random_field
from orchestrator.studies.batch.fields_hard import HardMission, draw_mission, hard_stop_time, load_hard_ranges
from orchestrator.studies.batch.wind import Gust, Wind, gust_peak
from orchestrator.flight.system import CONTROLLER, PLANT

ENGINES = ("fmu", "blocks")
TOP_KEYS = ("name", "description", "scenario", "scenarios", "field", "engine", "seed", "set", "grid", "wind", "random",
            "output")
RANDOM_KEYS = ("samples", "obstacles", "field", "wind", "gusts", "factors")
SCENARIO_FACTORS = {"method": str, "payload": (str, float), "cruise_speed": float, "spray_height": float,
                    "start_altitude": float, "initial_yaw": float, "initial_vertical_speed": float,
                    "stop_time": float, "step": float}
WIND_FACTORS = {"wind.north": "north", "wind.east": "east", "wind.up": "up"}
MISSION_FACTORS = ("resume",)          # a field base's factors (orchestrator/flight/mission_study.py)
FMU_IDENTIFIERS = {PLANT: "HelicopterPlant", CONTROLLER: "BacksteppingController"}
#: Plant parameters the scenario sets (orchestrator/flight/system.py: plant_start_values) or the wind owns.
SET_BY_SCENARIO = {"payload_mass": "payload", "x0": "route", "y0": "route", "h0": "start_altitude",
                   "vh0": "initial_vertical_speed", "phi0": "the hover trim", "theta0": "the hover trim",
                   "psi0": "initial_yaw", "a_flap0": "the hover trim", "b_flap0": "the hover trim",
                   "wind_x": "wind.north", "wind_y": "wind.east", "wind_h": "wind.up"}
PART_OBSTACLES, PART_WIND, PART_GUSTS, PART_FACTORS = 0, 1, 2, 3
DEFAULT_TRACE_INTERVAL = 1.0
RECORD_INTERVAL = 0.1           # orchestrator/flight/system.py: scenario_system's default


# -- factors ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Factor:
    """What a factor name refers to: ``kind`` scenario / field / wind / fmu."""
    name: str
    kind: str
    target: str                      # scenario attribute, field constant, wind axis or FMU variable
    component: str | None = None
    fmi_type: str | None = None


def fmu_table(component: str):
    """``{variable: VarInfo}`` of a component's FMU, from its variable table (no build needed)."""
    from fmus.build import slave_classes
    from orchestrator.cosim.interface import interface_from_table
    return interface_from_table(slave_classes()[FMU_IDENTIFIERS[component]].TABLE)


def factor(name: str, origin: str, key: str) -> Factor:
    """Resolve a factor name; an unknown one is a ParameterError naming ``key``."""
    if name in SCENARIO_FACTORS:
        return Factor(name, "scenario", name)
    if name in WIND_FACTORS:
        return Factor(name, "wind", WIND_FACTORS[name])
    if name in MISSION_FACTORS:
        return Factor(name, "mission", name)
    if name.startswith("field."):
        const = name.removeprefix("field.")
        if const not in FIELD_NAMES:
            raise ParameterError(origin, key, f"unknown field constant {const!r} (known: {', '.join(FIELD_NAMES)})")
        return Factor(name, "field", const)
    comp, _, var = name.partition(".")
    if comp == "Commander" and var:
        raise ParameterError(origin, key, "the commander's parameters are the scenario's: use method, cruise_speed, "
                                          "spray_height or field.<constant> (random.obstacles for the obstacles)")
    if comp in FMU_IDENTIFIERS and var:
        info = fmu_table(comp).get(var)
        if info is None or info.causality not in ("parameter", "input"):
            raise ParameterError(origin, key, f"{FMU_IDENTIFIERS[comp]} has no parameter {var!r}")
        if comp == PLANT and var in SET_BY_SCENARIO:
            raise ParameterError(origin, key, f"Plant.{var} is set from the scenario's {SET_BY_SCENARIO[var]}; "
                                              f"vary that instead")
        return Factor(name, "fmu", var, comp, info.type)
    known = list(SCENARIO_FACTORS) + list(WIND_FACTORS) + list(MISSION_FACTORS) + ["field.<constant>", "Plant.<parameter>",
                                                           "Controller.<parameter>"]
    raise ParameterError(origin, key, f"unknown factor {name!r} (known: {', '.join(known)})")


def check_value(fac: Factor, value, origin: str, key: str):
    """Type (and for field constants range) check of one factor value; returns it normalised."""
    if fac.kind == "scenario":
        kind = SCENARIO_FACTORS[fac.target]
        if kind is str and not isinstance(value, str):
            raise ParameterError(origin, key, f"must be text, got {value!r}")
        if kind is float and not is_number(value):
            raise ParameterError(origin, key, f"must be a number, got {value!r}")
        if kind == (str, float) and not (isinstance(value, str) or is_number(value)):
            raise ParameterError(origin, key, f"must be a payload file name or a mass in kg, got {value!r}")
        return float(value) if is_number(value) else value
    if fac.kind == "field":
        try:
            return paramfile.check_value(FieldConstants, fac.target, value, origin)
        except ParameterError as exc:
            raise ParameterError(origin, key, exc.problem) from None
    if fac.kind == "wind":
        if not is_number(value) or not math.isfinite(value):
            raise ParameterError(origin, key, f"must be a finite number (m/s), got {value!r}")
        return float(value)
    if fac.kind == "mission":
        from orchestrator.flight.mission_study import check_resume
        return check_resume(value, origin, key)
    if fac.fmi_type == "Real":
        if not is_number(value) or not math.isfinite(value):
            raise ParameterError(origin, key, f"{fac.component}.{fac.target} is Real: must be a finite number, "
                                              f"got {value!r}")
        return float(value)
    if fac.fmi_type in ("Integer", "Enumeration"):
        if not (is_number(value) and float(value).is_integer()):
            raise ParameterError(origin, key, f"{fac.component}.{fac.target} is an Integer, got {value!r}")
        return int(value)
    if fac.fmi_type == "Boolean":
        if not isinstance(value, bool):
            raise ParameterError(origin, key, f"{fac.component}.{fac.target} is a Boolean, got {value!r}")
        return value
    return value


@dataclass
class Applied:
    scenario: Scenario
    overrides: dict[str, dict[str, Any]]
    wind_axes: dict[str, float]


def apply_factors(base: Scenario, values: Mapping[Factor, Any], origin: str, key: str) -> Applied:
    """The base scenario with the factor values; scenario errors are re-raised naming ``key``."""
    changes: dict[str, Any] = {}
    field_changes: dict[str, float] = {}
    overrides: dict[str, dict[str, Any]] = {}
    wind_axes: dict[str, float] = {}
    for fac, value in values.items():
        if fac.kind == "scenario":
            changes[fac.target] = value
        elif fac.kind == "field":
            field_changes[fac.target] = value
        elif fac.kind == "wind":
            wind_axes[fac.target] = value
        elif fac.kind == "mission":
            from orchestrator.flight.mission_study import resume_change
            changes.update(resume_change(base, value, origin, key))
        else:
            overrides.setdefault(fac.component, {})[fac.target] = value
    what = ", ".join(f"{f.name} = {v!r}" for f, v in values.items())
    try:
        if field_changes:
            constants = dataclasses.replace(base.field, **field_changes)
            check_field_constants(constants, base.origin, SCENARIO_NAMING)
            changes["field"] = constants
        scenario = base.with_changes(**changes) if changes else base
    except ParameterError as exc:
        raise ParameterError(origin, key, f"{what} makes the scenario invalid: {exc.key}: {exc.problem}") from None
    return Applied(scenario, overrides, wind_axes)


# -- the study ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class GustFactors:
    count: Distribution
    amplitude: Distribution
    duration: Distribution
    towards_deg: Distribution
    up: Distribution
    start: Distribution | None


@dataclass(frozen=True)
class Study:
    """A validated study file."""
    origin: str
    name: str
    description: str
    base: Scenario                          # the scenario file with [set] applied
    engine: str
    seed: int | None
    fixed: tuple[tuple[Factor, Any], ...]
    grid: tuple[tuple[Factor, tuple], ...]
    samples: int                            # 0: no Monte-Carlo part (one run per grid point)
    obstacle_ranges: str | None
    obstacle_count: Distribution | None
    wind: Wind                              # [wind]
    random_wind: tuple[Distribution, Distribution, Distribution] | None    # speed, towards_deg, up
    gusts: GustFactors | None
    random_factors: tuple[tuple[Factor, Distribution], ...]
    traces: bool
    trace_interval: float
    base_wind_overrides: tuple[tuple[str, float], ...] = ()     # wind.* factors of [set]
    base_overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)   # FMU factors of [set]
    library: tuple[Scenario, ...] = ()      # ``scenarios``: every scenario with [set] applied (base = the first)
    library_files: tuple[str, ...] = ()
    hard_ranges: str | None = None          # [random.field]: the hard missions' ranges file
    mission: Any = None                     # ``field``: the spraying mission (orchestrator/flight/mission_study.py)

    @property
    def factor_names(self) -> list[str]:
        """The factors that vary between runs (the results table's factor columns)."""
        return [f.name for f, _ in self.grid] + [f.name for f, _ in self.random_factors]


def load_study(path: str | Path) -> Study:
    """Load and validate a study file; a bare name (no '/', no '.toml') is looked up in models/."""
    text = str(path)
    path = Path(path) if ("/" in text or text.endswith(".toml")) else model_path(text)
    doc = paramfile.read_toml(path, "study file")
    return study_from_mapping(doc, str(path), path.parent)


def _table(doc: Mapping, key: str, origin: str, label: str | None = None) -> dict:
    value = doc.get(key, {})
    if not isinstance(value, dict):
        raise ParameterError(origin, label or key, f"must be a table, got {value!r}")
    return value


def _unknown(table: Mapping, allowed, origin: str, prefix: str) -> None:
    for key in table:
        if key not in allowed:
            raise ParameterError(origin, f"{prefix}{key}", f"unknown key (known: {', '.join(allowed)})")


def _number(doc: Mapping, key: str, origin: str, label: str, default=None, minimum=None, strict=False) -> float:
    if key not in doc:
        if default is None:
            raise ParameterError(origin, label, "missing required key")
        return default
    value = doc[key]
    if not is_number(value) or not math.isfinite(value):
        raise ParameterError(origin, label, f"must be a finite number, got {value!r}")
    if minimum is not None and (value < minimum or (strict and value == minimum)):
        raise ParameterError(origin, label, f"must be {'above' if strict else 'at least'} {minimum:g}, got {value!r}")
    return float(value)


def study_from_mapping(doc: Mapping[str, Any], origin: str, base_dir: Path | str = ".") -> Study:
    """Validate a parsed study document (see the module docstring)."""
    _unknown(doc, TOP_KEYS, origin, "")
    if sum(k in doc for k in ("scenario", "scenarios", "field")) != 1:
        raise ParameterError(origin, "scenario", "give exactly one of scenario (one scenario), scenarios (a "
                                                 "scenario library) and field (a spraying mission)")
    for key in ("name", "scenario") if "scenario" in doc else ("name",):
        if key not in doc:
            raise ParameterError(origin, key, "missing required key")
        if not isinstance(doc[key], str) or not doc[key].strip():
            raise ParameterError(origin, key, f"must be non-empty text, got {doc[key]!r}")
    name = doc["name"]
    if any(c in name for c in "/\\") or name.startswith("."):
        raise ParameterError(origin, "name", f"must be usable as a folder name, got {name!r}")
    description = doc.get("description", "")
    if not isinstance(description, str):
        raise ParameterError(origin, "description", f"must be text, got {description!r}")
    engine = doc.get("engine", "fmu")
    if engine not in ENGINES:
        raise ParameterError(origin, "engine", f"must be one of {', '.join(ENGINES)}, got {engine!r}")
    library_files: tuple[str, ...] = ()
    mission = None
    if "field" in doc:
        from orchestrator.flight.mission_study import field_base
        scenario, mission = field_base(doc["field"], origin, Path(base_dir))
        library = []
    elif "scenarios" in doc:
        library_files = _library_files(doc["scenarios"], origin, Path(base_dir))
        library = [_base_scenario(f, origin, Path(base_dir), key=f"scenarios ({f})") for f in library_files]
        scenario = library[0]
    else:
        scenario = _base_scenario(doc["scenario"], origin, Path(base_dir))
        library = []

    fixed = []
    for key, value in _table(doc, "set", origin).items():
        fac = factor(key, origin, f"set.{key}")
        fixed.append((fac, check_value(fac, value, origin, f"set.{key}")))
    applied = apply_factors(scenario, dict(fixed), origin, "set")
    scenario = applied.scenario
    library = tuple(apply_factors(sc, dict(fixed), origin, f"set ({f})").scenario
                    for sc, f in zip(library, library_files))

    grid = []
    for key, values in _table(doc, "grid", origin).items():
        label = f"grid.{key}"
        fac = factor(key, origin, label)
        if not isinstance(values, list) or not values:
            raise ParameterError(origin, label, f"must be a non-empty array of values, got {values!r}")
        checked = tuple(check_value(fac, v, origin, f"{label}[{i}]") for i, v in enumerate(values))
        if len(set(map(repr, checked))) != len(checked):
            raise ParameterError(origin, label, f"repeats a value: {list(checked)!r}")
        for i, v in enumerate(checked):                  # each value alone must give a valid scenario
            apply_factors(scenario, {fac: v}, origin, f"{label}[{i}]")
        grid.append((fac, checked))
    _no_repeats([f for f, _ in fixed], [f for f, _ in grid], origin)

    wind = _fixed_wind(_table(doc, "wind", origin), origin)
    random = _table(doc, "random", origin)
    _unknown(random, RANDOM_KEYS, origin, "random.")
    samples = 0
    seed = doc.get("seed")
    if random:
        samples = int(_number(random, "samples", origin, "random.samples", minimum=1))
        if not float(random["samples"]).is_integer():
            raise ParameterError(origin, "random.samples", f"must be a whole number, got {random['samples']!r}")
        if seed is None:
            raise ParameterError(origin, "seed", "required with [random]: an integer >= 0")
        if library:
            raise ParameterError(origin, "random", "a scenario library (scenarios) is flown as it is: [random] needs "
                                                   "one scenario (scenario = ...)")
    if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool) or seed < 0):
        raise ParameterError(origin, "seed", f"must be an integer >= 0, got {seed!r}")

    ranges_name, count = None, None
    obstacles = _table(random, "obstacles", origin, "random.obstacles")
    if obstacles:
        _unknown(obstacles, ("ranges", "count"), origin, "random.obstacles.")
        ranges_name = obstacles.get("ranges", "batch_field_ranges" if mission is None else "mission_field_ranges")
        if not isinstance(ranges_name, str):
            raise ParameterError(origin, "random.obstacles.ranges", f"must be a models/ file name, got {ranges_name!r}")
        if mission is not None:             # drawn inside the field (the missions' generator)
            from orchestrator.flight.mission_study import check_ranges
            check_ranges(ranges_name, origin)
        else:
            try:
                load_field_ranges(ranges_name)
            except (FileNotFoundError, ParameterError) as exc:
                raise ParameterError(origin, "random.obstacles.ranges", str(exc)) from None
        if "count" not in obstacles:
            raise ParameterError(origin, "random.obstacles.count", "missing required key")
        count = parse_distribution(obstacles["count"], origin, "random.obstacles.count", integer=True, minimum=0)

    hard_ranges = None
    hard = _table(random, "field", origin, "random.field")
    if hard:
        if mission is not None:
            raise ParameterError(origin, "random.field", "a field base keeps its field: draw its obstacles with "
                                                         "random.obstacles")
        _unknown(hard, ("ranges",), origin, "random.field.")
        if obstacles:
            raise ParameterError(origin, "random.field", "a hard mission draws its own obstacles: give random.field "
                                                         "or random.obstacles, not both")
        hard_ranges = hard.get("ranges", "batch_hard_ranges")
        if not isinstance(hard_ranges, str):
            raise ParameterError(origin, "random.field.ranges", f"must be a models/ file name, got {hard_ranges!r}")
        try:
            load_hard_ranges(hard_ranges)
        except (FileNotFoundError, ParameterError) as exc:
            raise ParameterError(origin, "random.field.ranges", str(exc)) from None

    random_wind = None
    rw = _table(random, "wind", origin, "random.wind")
    if rw:
        _unknown(rw, ("speed", "towards_deg", "up"), origin, "random.wind.")
        if "speed" not in rw:
            raise ParameterError(origin, "random.wind.speed", "missing required key")
        random_wind = (parse_distribution(rw["speed"], origin, "random.wind.speed", minimum=0.0),
                       parse_distribution(rw.get("towards_deg", {"dist": "uniform", "low": 0.0, "high": 360.0}),
                                          origin, "random.wind.towards_deg"),
                       parse_distribution(rw.get("up", 0.0), origin, "random.wind.up"))

    gusts = None
    rg = _table(random, "gusts", origin, "random.gusts")
    if rg:
        _unknown(rg, ("count", "amplitude", "duration", "towards_deg", "up", "start"), origin, "random.gusts.")
        for key in ("count", "amplitude", "duration"):
            if key not in rg:
                raise ParameterError(origin, f"random.gusts.{key}", "missing required key")
        gusts = GustFactors(
            count=parse_distribution(rg["count"], origin, "random.gusts.count", integer=True, minimum=0),
            amplitude=parse_distribution(rg["amplitude"], origin, "random.gusts.amplitude", minimum=0.0),
            duration=parse_distribution(rg["duration"], origin, "random.gusts.duration", minimum=0.0, strict=True),
            towards_deg=parse_distribution(rg.get("towards_deg", {"dist": "uniform", "low": 0.0, "high": 360.0}),
                                           origin, "random.gusts.towards_deg"),
            up=parse_distribution(rg.get("up", 0.0), origin, "random.gusts.up"),
            start=(parse_distribution(rg["start"], origin, "random.gusts.start", minimum=0.0)
                   if "start" in rg else None))

    random_factors = []
    for key, value in _table(random, "factors", origin, "random.factors").items():
        label = f"random.factors.{key}"
        fac = factor(key, origin, label)
        integer = fac.fmi_type in ("Integer", "Enumeration")
        random_factors.append((fac, parse_distribution(value, origin, label, integer=integer,
                                                       allow_text=fac.kind == "scenario")))
    _no_repeats([f for f, _ in fixed] + [f for f, _ in grid], [f for f, _ in random_factors], origin,
                "random.factors")

    output = _table(doc, "output", origin)
    _unknown(output, ("traces", "trace_interval"), origin, "output.")
    traces = output.get("traces", True)
    if not isinstance(traces, bool):
        raise ParameterError(origin, "output.traces", f"must be true or false, got {traces!r}")
    interval = _number(output, "trace_interval", origin, "output.trace_interval", default=DEFAULT_TRACE_INTERVAL,
                       minimum=0.0, strict=True)
    k = interval / RECORD_INTERVAL
    if abs(k - round(k)) > 1e-9 or round(k) < 1:
        raise ParameterError(origin, "output.trace_interval", f"must be a multiple of the {RECORD_INTERVAL:g} s "
                                                              f"recording interval, got {interval!r}")
    return Study(origin=origin, name=name, description=description, base=scenario, engine=engine, seed=seed,
                 fixed=tuple(fixed), grid=tuple(grid), samples=samples, obstacle_ranges=ranges_name,
                 obstacle_count=count, wind=wind, random_wind=random_wind, gusts=gusts,
                 random_factors=tuple(random_factors), traces=traces, trace_interval=interval,
                 base_wind_overrides=tuple(applied.wind_axes.items()), base_overrides=applied.overrides,
                 library=library, library_files=library_files, hard_ranges=hard_ranges, mission=mission)


def _no_repeats(first, second, origin: str, where: str = "grid") -> None:
    names = {f.name for f in first}
    for fac in second:
        if fac.name in names:
            raise ParameterError(origin, f"{where}.{fac.name}", "is given twice (a factor is either set, "
                                                                "a grid factor or a random factor)")


def _base_scenario(ref: str, origin: str, base_dir: Path, key: str = "scenario") -> Scenario:
    try:
        if "/" in ref or ref.endswith(".toml"):
            return load_scenario(Path(ref) if Path(ref).is_absolute() else base_dir / ref)
        return load_scenario(ref)
    except FileNotFoundError as exc:
        raise ParameterError(origin, key, str(exc)) from None
    except ParameterError as exc:
        raise ParameterError(origin, key, f"the base scenario is invalid: {exc}") from None


def _library_files(value, origin: str, base_dir: Path) -> tuple[str, ...]:
    """``scenarios``: a file or glob pattern, or a list of them, relative to the study file's folder;
    the matches, sorted per pattern, in the order given (a file matched twice is an error)."""
    patterns = [value] if isinstance(value, str) else value
    if not isinstance(patterns, list) or not patterns or not all(isinstance(p, str) and p for p in patterns):
        raise ParameterError(origin, "scenarios", f"must be a file or glob pattern, or a non-empty list of them, "
                                                  f"got {value!r}")
    files: list[str] = []
    for i, pattern in enumerate(patterns):
        key = f"scenarios[{i}]" if not isinstance(value, str) else "scenarios"
        matches = (sorted(str(p) for p in Path("/").glob(pattern.lstrip("/"))) if Path(pattern).is_absolute()
                   else sorted(str(p.relative_to(base_dir)) for p in base_dir.glob(pattern)))
        if not matches:
            raise ParameterError(origin, key, f"{pattern!r} matches no file (relative to {base_dir})")
        for m in matches:
            if m in files:
                raise ParameterError(origin, key, f"{m} is listed twice")
            files.append(m)
    return tuple(files)


def _fixed_wind(table: Mapping, origin: str) -> Wind:
    _unknown(table, ("north", "east", "up", "gusts"), origin, "wind.")
    axes = {k: _number(table, k, origin, f"wind.{k}", default=0.0) for k in ("north", "east", "up")}
    gusts_doc = table.get("gusts", [])
    if not isinstance(gusts_doc, list):
        raise ParameterError(origin, "wind.gusts", "must be an array of tables {start, duration, north, east, up}")
    gusts = []
    for i, g in enumerate(gusts_doc):
        prefix = f"wind.gusts[{i}]"
        if not isinstance(g, dict):
            raise ParameterError(origin, prefix, "must be a table {start, duration, north, east, up}")
        _unknown(g, ("start", "duration", "north", "east", "up"), origin, f"{prefix}.")
        gusts.append(Gust(start=_number(g, "start", origin, f"{prefix}.start", minimum=0.0),
                          duration=_number(g, "duration", origin, f"{prefix}.duration", minimum=0.0, strict=True),
                          **{k: _number(g, k, origin, f"{prefix}.{k}", default=0.0) for k in ("north", "east", "up")}))
    return Wind(**axes, gusts=tuple(gusts))


# -- the plan ----------------------------------------------------------------------------------------

@dataclass
class RunSpec:
    """One planned run: everything a worker needs (picklable)."""
    index: int
    run_id: str
    sample: int
    grid_index: int
    seed: int | None
    factors: dict[str, Any]
    scenario: Scenario
    overrides: dict[str, dict[str, Any]]
    wind: Wind
    engine: str
    trace_interval: float | None
    columns: dict[str, Any] = field(default_factory=dict)    # descriptive columns of the results table
    mission: Any = None                      # a mission study: the run's field (orchestrator/flight/mission_study.py)


@dataclass
class Plan:
    study: Study
    runs: list[RunSpec]

    @property
    def factor_names(self) -> list[str]:
        return self.study.factor_names

    def digest(self) -> str:
        """SHA-256 of everything that determines the runs (not of the file's wording)."""
        items = [[r.run_id, r.factors, _scenario_json(r.scenario), r.overrides, dataclasses.asdict(r.wind),
                  r.engine, r.trace_interval] for r in self.runs]
        return hashlib.sha256(json.dumps(items, sort_keys=True, default=repr).encode()).hexdigest()


def _scenario_json(s: Scenario) -> dict:
    d = dataclasses.asdict(s)
    d.pop("origin")
    return d


def sample_rng(seed: int, sample: int, *part: int) -> np.random.Generator:
    """The Generator of one part of one sample: SeedSequence(seed, spawn_key=(sample, *part))."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(sample, *part)))


def factor_stream(name: str) -> int:
    """Stable per-name stream number of a random factor (CRC-32 of its name)."""
    return zlib.crc32(name.encode())


@dataclass
class Sample:
    obstacles: tuple | None
    obstacle_names: tuple | None
    wind: Wind
    factors: dict[Factor, Any]
    changes: dict[str, Any] = field(default_factory=dict)     # other scenario changes (hard missions)
    features: tuple[str, ...] = ()                             # what a hard mission holds (walls, clusters, ...)
    hard: HardMission | None = None                            # the drawn hard mission (its stop time needs the field)


def _hard_sample(study: Study, s: int) -> Sample:
    """Sample ``s`` of a study with [random.field]: a hard mission, then wind, gusts and factors as usual."""
    rng = sample_rng(study.seed, s, PART_OBSTACLES)
    mission = draw_mission(rng, load_hard_ranges(study.hard_ranges), study.base.spray_height)
    plain = dataclasses.replace(study, hard_ranges=None)
    sample = draw_sample(plain, s)
    features = ", ".join(mission.features) or "no obstacle"
    sample.obstacles, sample.obstacle_names = mission.obstacles, mission.obstacle_names
    sample.features = mission.features
    sample.hard = mission
    sample.changes = {"route": mission.route, "cruise_speed": mission.cruise_speed, "stop_time": mission.stop_time,
                      "scenario_class": f"hard_{mission.route_kind}",
                      "description": f"hard mission, sample {s}: {mission.route_kind} route, {features}"
                                     + (f"; {mission.left_out} obstacles found no place" if mission.left_out else "")}
    return sample


def _scenario_wind(study: Study, wind: Wind, scenario: Scenario) -> Wind:
    """The run's wind: the study's own if it gives one; else a scenario's steady-only ``[wind]``
    as the run's constant wind; a scenario wind with turbulence or gusts stays the scenario's
    (its WindSource FMU flies it; the worker drops it only when the run has a wind of its own)."""
    own = study.random_wind is not None or not wind.calm
    spec = scenario.wind
    if own or spec is None or spec.W20_kt > 0.0 or spec.gusts:
        return wind
    north, east, up = spec.steady
    return dataclasses.replace(wind, north=north, east=east, up=up)


@functools.lru_cache(maxsize=8)
def _ranges(name: str):
    return load_field_ranges(name)


def draw_sample(study: Study, s: int) -> Sample:
    """The Monte-Carlo values of sample ``s`` (a pure function of the seed and s)."""
    obstacles = names = None
    if study.hard_ranges is not None:
        return _hard_sample(study, s)
    if study.obstacle_count is not None:
        rng = sample_rng(study.seed, s, PART_OBSTACLES)
        count = study.obstacle_count.sample(rng)
        if study.mission is not None:
            from orchestrator.flight.mission_study import draw_obstacles
            obstacles, names = draw_obstacles(study.mission, rng, study.obstacle_ranges, count, study.origin, s)
        else:
            try:
                obstacles, names = random_field(rng, _ranges(study.obstacle_ranges), study.base.route, count)
            except FieldPlacementError as exc:
                raise ParameterError(study.origin, "random.obstacles.count", f"sample {s}: {exc}") from None
    wind = study.wind
    if study.random_wind is not None:
        rng = sample_rng(study.seed, s, PART_WIND)
        speed, towards, up = (d.sample(rng) for d in study.random_wind)
        a = math.radians(towards)
        wind = dataclasses.replace(wind, north=speed * math.cos(a), east=speed * math.sin(a), up=float(up))
    if study.gusts is not None:
        wind = dataclasses.replace(wind, gusts=wind.gusts + _draw_gusts(study, s))
    factors = {}
    for fac, dist in study.random_factors:
        rng = sample_rng(study.seed, s, PART_FACTORS, factor_stream(fac.name))
        factors[fac] = check_value(fac, dist.sample(rng), study.origin, f"random.factors.{fac.name}")
    return Sample(obstacles, names, wind, factors)


def _draw_gusts(study: Study, s: int) -> tuple[Gust, ...]:
    g = study.gusts
    rng = sample_rng(study.seed, s, PART_GUSTS)
    out = []
    for _ in range(g.count.sample(rng)):
        amplitude, duration = g.amplitude.sample(rng), g.duration.sample(rng)
        a = math.radians(g.towards_deg.sample(rng))
        up = float(g.up.sample(rng))
        latest = max(0.0, study.base.stop_time - duration)
        start = g.start.sample(rng) if g.start is not None else float(rng.uniform(0.0, latest))
        out.append(Gust(start=float(start), duration=float(duration), north=amplitude * math.cos(a),
                        east=amplitude * math.sin(a), up=up))
    return tuple(out)


def grid_points(study: Study) -> list[dict[Factor, Any]]:
    """Every combination of the grid values (first factor slowest)."""
    factors = [f for f, _ in study.grid]
    return [dict(zip(factors, combo)) for combo in itertools.product(*(v for _, v in study.grid))]


def run_id(sample: int, grid_index: int) -> str:
    return f"s{sample:04d}_g{grid_index:03d}"


def plan_study(study: Study) -> Plan:
    """Every run of the study, sample by sample, each sample at every grid point (validated here,
    so that a bad combination fails before any run)."""
    points = grid_points(study)
    runs: list[RunSpec] = []
    library = study.library or (study.base,)
    for s in range(len(study.library) if study.library else max(1, study.samples)):
        sample = draw_sample(study, s) if study.samples else Sample(None, None, study.wind, {})
        base = library[s] if study.library else study.base
        if sample.obstacles is not None:
            try:
                base = base.with_changes(obstacles=sample.obstacles, obstacle_names=sample.obstacle_names,
                                         **sample.changes)
            except ParameterError as exc:
                raise ParameterError(study.origin, "random.field" if sample.changes else "random.obstacles",
                                     f"sample {s}: {exc}") from None
            if sample.hard is not None:
                base = base.with_changes(stop_time=hard_stop_time(sample.hard, base))
        sample.wind = _scenario_wind(study, sample.wind, base)
        base_name = Path(study.library_files[s]).stem if study.library else base.name
        for g, point in enumerate(points):
            values = {**point, **sample.factors}
            where = (f"grid point {g} ({', '.join(f'{f.name} = {v!r}' for f, v in point.items())})"
                     if point else "random.factors") + (f", sample {s}" if study.samples else "")
            applied = apply_factors(base, values, study.origin, where)
            wind_axes = {**dict(study.base_wind_overrides), **applied.wind_axes}
            wind = dataclasses.replace(sample.wind, **wind_axes) if wind_axes else sample.wind
            overrides = {c: dict(p) for c, p in study.base_overrides.items()}
            for comp, params in applied.overrides.items():
                overrides.setdefault(comp, {}).update(params)
            rid = run_id(s, g)
            scenario = dataclasses.replace(applied.scenario, name=f"{study.name}_{rid}")
            spec = RunSpec(index=len(runs), run_id=rid, sample=s, grid_index=g,
                           seed=study.seed, factors={f.name: v for f, v in values.items()},
                           scenario=scenario, overrides=overrides, wind=wind, engine=study.engine,
                           trace_interval=study.trace_interval if study.traces else None)
            spec.columns = describe_run(spec, study, base_name, sample.features)
            if study.mission is not None:
                from orchestrator.flight.mission_study import run_field
                spec.mission = run_field(study.mission, scenario)
            runs.append(spec)
    return Plan(study, runs)


def describe_run(spec: RunSpec, study: Study, scenario_name: str = "", features: tuple[str, ...] = ()
                 ) -> dict[str, Any]:
    """The descriptive columns of a run: what was flown (not how it went)."""
    sc = spec.scenario
    low = sum(classify(ob, sc.field.kL, sc.spray_height) == CLASS_LOW for ob in sc.obstacles)
    return {"scenario": scenario_name, "scenario_class": sc.scenario_class, "features": "+".join(features),
            "n_obstacles": len(sc.obstacles), "n_low": low, "n_tall": len(sc.obstacles) - low,
            **_wind_columns(spec)}


def _wind_columns(spec: RunSpec) -> dict[str, Any]:
    """The steady wind flown (the run's, else the scenario's) and the run's gusts."""
    north, east, up = ((spec.wind.north, spec.wind.east, spec.wind.up)
                       if not spec.wind.calm or spec.scenario.wind is None else spec.scenario.wind.steady)
    gusts = len(spec.wind.gusts) if not spec.wind.calm or spec.scenario.wind is None else len(spec.scenario.wind.gusts)
    return {"wind_north_mps": north, "wind_east_mps": east, "wind_up_mps": up, "n_gusts": gusts,
            "gust_peak_mps": gust_peak(spec.wind)}

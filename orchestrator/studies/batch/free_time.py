"""The obstacle-free time of each mission of a batch study, and the fair time criterion (design.md section 3b [S5]).

A run's time to goal is judged against the time the *same mission without obstacles* takes:
the same route, cruise speed, spraying height, payload, FMU parameters and wind, flown by the
shipped commander (scenario method ``shipped``) with every obstacle removed and a stop time
long enough to reach the goal (``FREE_STOP_FACTOR`` x route / cruise + ``FREE_STOP_PAD``). Its
start from hover, its corner and goal ramps and the wind are then in the reference, which the
route length at cruise speed (``nominal_time_s``) leaves out.

The detour allowance is the detour's *flown* time (design.md section 3c, "The time criterion"):
the shipped commander's planned route round the mission's tall obstacles (its waypoints, the
route planner of eppo_blocks/commander/route_planner.py) is flown once more as the route, also
without obstacles, by the same commander in the same wind::

    detour_s = planned_free_time - free_time          (0 where the plan is the route itself)

so the detour's corners, its reversals at route points in pockets and its ramps are counted as
the commander flies them at speed, while every slow-down the obstacles cause in flight (barrier
filter, reactive field, waiting in a gap) is not. The criterion: ``time_to_goal <=
max_time_ratio x free_time + detour_s``, reported as

    fair_time_ratio = (time_to_goal - detour_s) / free_time      (the criterion: <= max_time_ratio)
    allowance_time_ratio = time_to_goal / (free_time + detour_s) (the other reading, beside it)

``detour_length_s`` = (planned route length - route length) / cruise speed, the allowance used
before, is kept beside it.

Each obstacle-free flight is flown once per mission (the methods of a paired design share it) and
each planned-route flight once per planned route; both are cached in ``DIR/free_times.json`` by a
digest of everything that determines them, so that a resumed study or a second report does not
fly them again; the flights are deterministic.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from pathlib import Path

from eppo_blocks.commander.spray_logic import route_indices
from orchestrator.flight.metrics import nominal_time
from orchestrator.flight.system import COMMANDER
from orchestrator.studies.batch.fields import route_length
from orchestrator.studies.batch.study import Plan, RunSpec

FREE_FILE = "free_times.json"
FREE_STOP_FACTOR = 3.0      # stop time of an obstacle-free flight: 3 x route / cruise + 60 s (always reached)
FREE_STOP_PAD = 60.0
PLANNED_PREFIX = "planned:"  # cache keys of the planned-route flights (the mission keys have none)


def free_scenario(spec: RunSpec, route=None):
    """The run's scenario without obstacles, flown by the shipped commander, with a long stop time;
    ``route``: fly these waypoints instead of the mission's route (the planned route)."""
    s = spec.scenario
    logic = s.spray_logic
    if route is None:
        route = tuple(s.route)
    else:
        route = tuple(route)
        if logic is not None:                 # a mission's nozzle flags, carried onto the planned segments
            logic = dataclasses.replace(logic, segment_spray=planned_segment_flags(s.route, route, logic.segment_spray))
    stop = math.ceil(FREE_STOP_FACTOR * nominal_time(route, s.cruise_speed) + FREE_STOP_PAD)
    return s.with_changes(obstacles=(), obstacle_names=(), method="shipped", stop_time=float(max(stop, s.stop_time)),
                          route=route, name=f"{s.name}_free", spray_logic=logic)


def planned_segment_flags(route, planned, flags) -> tuple[bool, ...]:
    """``flags`` of the route's segments carried onto the planned route's segments: each planned
    segment between route waypoints r and r + 1 (the plan passes through every route waypoint in
    order, ``spray_logic.route_indices``) takes route segment r's flag."""
    indices = route_indices(route, planned)
    out = []
    for r, flag in enumerate(flags):
        out += [bool(flag)] * (indices[r + 1] - indices[r])
    return tuple(out)


def _digest(spec: RunSpec, scenario) -> str:
    s = dataclasses.asdict(scenario)
    for k in ("origin", "name", "description"):
        s.pop(k, None)
    overrides = {comp: {k: v for k, v in values.items() if k != "safety_layer"}
                 for comp, values in spec.overrides.items()}
    item = [s, overrides, dataclasses.asdict(spec.wind), spec.engine]
    return hashlib.sha256(json.dumps(item, sort_keys=True, default=repr).encode()).hexdigest()


def mission_key(spec: RunSpec) -> str:
    """SHA-256 of what determines the obstacle-free flight of ``spec`` (not its obstacles or method)."""
    return _digest(spec, free_scenario(spec))


_PLANS: dict[str, tuple] = {}      # planned waypoints by field digest (the methods of a field share them)


def planned_route(spec: RunSpec) -> tuple[tuple[float, float], ...]:
    """The shipped commander's planned waypoints for the run's field (the same for every method),
    with the run's own AvoidanceCommander parameters (a study's overrides of the planner's margin,
    buffer or polygon, say, are what its FMU plans with)."""
    from eppo_blocks.commander.avoidance import AvoidanceCommanderBlock
    from eppo_blocks.commander.params import from_flat, to_flat
    s = spec.scenario.with_changes(method="shipped")
    overrides = {k: v for k, v in spec.overrides.get(COMMANDER, {}).items() if k != "safety_layer"}
    d = dataclasses.asdict(s)
    for k in ("origin", "name", "description"):
        d.pop(k, None)
    key = hashlib.sha256(json.dumps([d, overrides], sort_keys=True, default=repr).encode()).hexdigest()
    if key not in _PLANS:
        params = s.commander_params()
        if overrides:
            params = from_flat({**to_flat(params), **overrides}, f"run {spec.run_id}: {COMMANDER} parameters")
        waypoints = AvoidanceCommanderBlock(params).safety_layer.plan.waypoints
        _PLANS[key] = tuple(tuple(map(float, w)) for w in waypoints)
    return _PLANS[key]


def planned_key(spec: RunSpec, route=None) -> str:
    """Cache key of the planned-route flight of ``spec``'s field (``PLANNED_PREFIX`` + SHA-256)."""
    return PLANNED_PREFIX + _digest(spec, free_scenario(spec, planned_route(spec) if route is None else route))


def _spec(spec: RunSpec, index: int, route, prefix: str) -> RunSpec:
    overrides = {comp: {k: v for k, v in values.items() if k != "safety_layer"}
                 for comp, values in spec.overrides.items()}
    return dataclasses.replace(spec, index=index, run_id=f"{prefix}_{spec.run_id}", scenario=free_scenario(spec, route),
                               overrides=overrides, trace_interval=None, factors={}, columns={})


def free_spec(spec: RunSpec, index: int) -> RunSpec:
    """The obstacle-free run of ``spec``'s mission (run id ``free_<run id>``, no trace)."""
    return _spec(spec, index, None, "free")


def planned_free_spec(spec: RunSpec, index: int, route=None) -> RunSpec:
    """The planned route of ``spec``'s field flown as the route without obstacles (run id ``planned_<run id>``)."""
    return _spec(spec, index, planned_route(spec) if route is None else route, "planned")


def detour_time(spec: RunSpec) -> float:
    """(planned route length of the shipped commander - route length) / cruise speed, s: the detour at
    cruise speed (``detour_length_s``, reported beside the flown allowance; module docstring). The plan is
    ``fields_hard.planned_detour_length``'s, taken from :func:`planned_route`'s memo, not planned again."""
    s = spec.scenario
    return max(0.0, route_length(planned_route(spec)) - route_length(tuple(s.route))) / s.cruise_speed


def load_free_times(out: Path | str) -> dict:
    path = Path(out) / FREE_FILE
    return json.loads(path.read_text()) if path.is_file() else {}


#: Progress and the cache are written every this many reference flights (a long study shows
#: it is alive, and an interrupted one keeps the flights it had made).
FLY_REPORT_EVERY = 25


def _write_cache(out: Path, cache: dict) -> None:
    tmp = out / (FREE_FILE + ".part")
    tmp.write_text(json.dumps(cache, indent=1, sort_keys=True))
    tmp.replace(out / FREE_FILE)


def _fly(executor, source, pending: dict, cache: dict, log, name: str, what: str, record, save) -> None:
    """Fly ``pending`` {key: spec}; ``record(key, row)`` each flight that completes into ``cache`` (a
    failed one is logged and recorded with its error, never raised); progress is logged and
    ``save()`` called every :data:`FLY_REPORT_EVERY` flights and at the end."""
    if not pending:
        return
    log(f"{name}: {len(pending)} {what} (cached in {FREE_FILE})")
    keys = list(pending)
    started = time.monotonic()
    for count, outcome in enumerate(executor.run(list(pending.values()), source), start=1):
        key, row = keys[outcome.index], outcome.row
        if row.get("status") != "ok":         # recorded, not raised: the study's own runs are kept
            log(f"{name}: {what[:-1] if what.endswith('s') else what} {outcome.run_id} failed: {row.get('error')}")
            cache[key] = {"reached": False, "run_id": outcome.run_id, "error": row.get("error")}
        else:
            record(key, dict(row, run_id=outcome.run_id))
        if count % FLY_REPORT_EVERY == 0 or count == len(keys):
            save()
            elapsed = time.monotonic() - started
            log(f"{name}: {count}/{len(keys)} {what}, {elapsed / 60.0:.1f} min elapsed, "
                f"{elapsed / count * (len(keys) - count) / 60.0:.1f} min left")


def obstacle_free_times(plan: Plan, out: Path | str, executor, source, log=print) -> dict:
    """Fly (on ``executor``) the obstacle-free flight of every mission and the planned-route flight of
    every field not yet in ``DIR/free_times.json``; returns the cache and writes it:
    {mission key: {"free_time_s", "reached", "run_id"}, planned key: {"planned_time_s", "reached",
    "detour_length_s", "run_id"}}. A failed flight is recorded with its ``error`` (its runs then
    have no fair ratio), never raised."""
    out = Path(out)
    cache = load_free_times(out)
    free_pending: dict[str, RunSpec] = {}
    planned_pending: dict[str, RunSpec] = {}
    lengths: dict[str, float] = {}
    for spec in plan.runs:
        key = mission_key(spec)
        if key not in cache and key not in free_pending:
            free_pending[key] = free_spec(spec, len(free_pending))
        route = planned_route(spec)
        pkey = planned_key(spec, route)
        if pkey in cache or pkey in planned_pending or pkey in lengths:
            continue
        lengths[pkey] = detour_time(spec)
        if route != tuple(map(tuple, spec.scenario.route)):     # the plan is the route: no second flight
            planned_pending[pkey] = planned_free_spec(spec, len(planned_pending), route)
        else:
            cache[pkey] = {"planned_time_s": None, "same_as": key, "detour_length_s": 0.0, "run_id": None}
    name = plan.study.name

    def save() -> None:
        for key in planned_pending:                 # a failed planned flight keeps its length allowance
            if key in cache:
                cache[key].setdefault("detour_length_s", lengths[key])
        _write_cache(out, cache)

    def record_free(key: str, row: dict) -> None:
        cache[key] = {"free_time_s": row["time_to_goal_s"], "reached": bool(row["reached_goal"]),
                      "run_id": row["run_id"]}

    def record_planned(key: str, row: dict) -> None:
        cache[key] = {"planned_time_s": row["time_to_goal_s"], "reached": bool(row["reached_goal"]),
                      "detour_length_s": lengths[key], "run_id": row["run_id"]}

    _fly(executor, source, free_pending, cache, log, name, "obstacle-free flights", record_free, save)
    _fly(executor, source, planned_pending, cache, log, name, "planned-route flights without obstacles",
         record_planned, save)
    if free_pending or lengths:
        save()
    return cache


def fair_columns(plan: Plan, rows: list[dict], free: dict) -> None:
    """Add ``free_time_s``, ``planned_free_time_s``, ``detour_s`` (flown), ``detour_length_s`` (at cruise),
    ``fair_time_ratio`` and ``allowance_time_ratio`` to each row (None where unknown; module docstring)."""
    by_id = {spec.run_id: spec for spec in plan.runs}
    for row in rows:
        spec = by_id.get(row["run_id"])
        entry = free.get(mission_key(spec)) if spec is not None else None
        free_t = entry["free_time_s"] if entry and entry.get("reached") and entry.get("free_time_s") else None
        planned = free.get(planned_key(spec)) if spec is not None else None
        planned_t = None
        if planned is not None and "same_as" in planned:
            planned_t = free_t                       # the plan is the route: the same flight
        elif planned is not None and planned.get("reached"):
            planned_t = planned["planned_time_s"]
        detour = max(0.0, planned_t - free_t) if planned_t is not None and free_t is not None else None
        t = row.get("time_to_goal_s")
        row["free_time_s"], row["planned_free_time_s"], row["detour_s"] = free_t, planned_t, detour
        row["detour_length_s"] = planned.get("detour_length_s") if planned is not None else None
        known = t is not None and free_t and detour is not None
        row["fair_time_ratio"] = (t - detour) / free_t if known else None
        row["allowance_time_ratio"] = t / (free_t + detour) if known else None

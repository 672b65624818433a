"""The obstacle-free time of each mission of a batch study, and the fair time criterion (design.md section 3b [S5]).

A run's time to goal is judged against the time the *same mission without obstacles* takes:
the same route, cruise speed, spraying height, payload, FMU parameters and wind, flown by the
shipped commander (scenario method ``shipped``) with every obstacle removed and a stop time
long enough to reach the goal (``FREE_STOP_FACTOR`` x route / cruise + ``FREE_STOP_PAD``). Its
start from hover, its corner and goal ramps and the wind are then in the reference, which the
route length at cruise speed (``nominal_time_s``) leaves out.

The criterion (the safety requirements, design.md section 3b): ``time_to_goal <= max_time_ratio x
free_time + detour_s``, where ``detour_s`` = (length of the shipped commander's planned route
round the tall obstacles - the route's length) / cruise speed: the detour the field's geometry
asks for, the same for every method of the mission. Reported as

    fair_time_ratio = (time_to_goal - detour_s) / free_time      (the criterion: <= max_time_ratio)

Each obstacle-free flight is flown once per mission (the methods of a paired design share it)
and cached in ``DIR/free_times.json`` by a digest of everything that determines it, so that a
resumed study or a second report does not fly it again; the flights are deterministic.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path

from orchestrator.flight.metrics import nominal_time
from orchestrator.studies.batch.fields_hard import planned_detour_length
from orchestrator.studies.batch.study import Plan, RunSpec

FREE_FILE = "free_times.json"
FREE_STOP_FACTOR = 3.0      # stop time of an obstacle-free flight: 3 x route / cruise + 60 s (always reached)
FREE_STOP_PAD = 60.0


def free_scenario(spec: RunSpec):
    """The run's scenario without obstacles, flown by the shipped commander, with a long stop time."""
    s = spec.scenario
    stop = math.ceil(FREE_STOP_FACTOR * nominal_time(s.route, s.cruise_speed) + FREE_STOP_PAD)
    return s.with_changes(obstacles=(), obstacle_names=(), method="shipped", stop_time=float(max(stop, s.stop_time)),
                          name=f"{s.name}_free")


def mission_key(spec: RunSpec) -> str:
    """SHA-256 of what determines the obstacle-free flight of ``spec`` (not its obstacles or method)."""
    s = dataclasses.asdict(free_scenario(spec))
    for k in ("origin", "name", "description"):
        s.pop(k, None)
    overrides = {comp: {k: v for k, v in values.items() if k != "safety_layer"}
                 for comp, values in spec.overrides.items()}
    item = [s, overrides, dataclasses.asdict(spec.wind), spec.engine]
    return hashlib.sha256(json.dumps(item, sort_keys=True, default=repr).encode()).hexdigest()


def free_spec(spec: RunSpec, index: int) -> RunSpec:
    """The obstacle-free run of ``spec``'s mission (run id ``free_<run id>``, no trace)."""
    overrides = {comp: {k: v for k, v in values.items() if k != "safety_layer"}
                 for comp, values in spec.overrides.items()}
    return dataclasses.replace(spec, index=index, run_id=f"free_{spec.run_id}", scenario=free_scenario(spec),
                               overrides=overrides, trace_interval=None, factors={}, columns={})


def detour_time(spec: RunSpec) -> float:
    """(planned route length of the shipped commander - route length) / cruise speed, s (module docstring)."""
    return planned_detour_length(spec.scenario) / spec.scenario.cruise_speed


def load_free_times(out: Path | str) -> dict:
    path = Path(out) / FREE_FILE
    return json.loads(path.read_text()) if path.is_file() else {}


def obstacle_free_times(plan: Plan, out: Path | str, executor, source, log=print) -> dict:
    """Fly (on ``executor``) the obstacle-free flight of every mission not yet in ``DIR/free_times.json``;
    returns {mission key: {"free_time_s", "detour_s", "reached", "run_id"}} and writes the file. A failed
    flight is recorded with its ``error`` (its missions then have no fair ratio), never raised."""
    out = Path(out)
    cache = load_free_times(out)
    pending: dict[str, RunSpec] = {}
    missions: dict[str, RunSpec] = {}           # a run of each mission, with its obstacles (for the detour)
    for spec in plan.runs:
        key = mission_key(spec)
        if key not in cache and key not in pending:
            pending[key] = free_spec(spec, len(pending))
            missions[key] = spec
    if pending:
        log(f"{plan.study.name}: {len(pending)} obstacle-free flights (one per mission, cached in {out / FREE_FILE})")
        keys = list(pending)
        for outcome in executor.run(list(pending.values()), source):
            key = keys[outcome.index]
            row = outcome.row
            if row.get("status") != "ok":         # recorded, not raised: the study's own runs are kept
                log(f"{plan.study.name}: obstacle-free flight {outcome.run_id} failed: {row.get('error')}")
                cache[key] = {"free_time_s": None, "reached": False, "detour_s": None, "run_id": outcome.run_id,
                              "error": row.get("error")}
                continue
            cache[key] = {"free_time_s": row["time_to_goal_s"], "reached": bool(row["reached_goal"]),
                          "detour_s": detour_time(missions[key]), "run_id": outcome.run_id}
            # (the detour of the mission's field, not of the obstacle-free flight, whose is always 0)
        tmp = out / (FREE_FILE + ".part")
        tmp.write_text(json.dumps(cache, indent=1, sort_keys=True))
        tmp.replace(out / FREE_FILE)
    return cache


def fair_columns(plan: Plan, rows: list[dict], free: dict) -> None:
    """Add ``free_time_s``, ``detour_s`` and ``fair_time_ratio`` to each row (None where unknown)."""
    by_id = {spec.run_id: spec for spec in plan.runs}
    for row in rows:
        spec = by_id.get(row["run_id"])
        entry = free.get(mission_key(spec)) if spec is not None else None
        free_t = entry["free_time_s"] if entry and entry["reached"] else None
        detour = entry["detour_s"] if entry else None
        t = row.get("time_to_goal_s")
        row["free_time_s"], row["detour_s"] = free_t, detour
        row["fair_time_ratio"] = ((t - detour) / free_t if t is not None and free_t and detour is not None
                                  else None)

"""Spraying missions as the base of ``eppo batch`` studies (design.md section 9).

A study names a field file instead of a scenario (``field = "field_example"``: a models/ name, or a
path relative to the study file, ``.toml`` or ``.geojson``). Its base scenario is the field's mission
(:func:`orchestrator.flight.mission.mission_scenario`: the coverage route as waypoints with their
spray flags, the field's spray logic, its obstacles, the stop time of the route); then

* ``method`` (improved, traditional, shipped) is a grid factor as for any scenario, and ``resume``
  (projection, next_swath) is the mission's factor: the spray logic's resume rule;
* ``[random.obstacles]`` draws the obstacles inside the field with the missions' Monte-Carlo
  generator (:func:`orchestrator.flight.mission_fields.place_obstacles`: a house, a tree line,
  a pole in the inner area shrunk by ``edge_clearance``), ``ranges`` a models/ file of that layout
  (default ``mission_field_ranges``), ``count`` 0 to 3;
* every row gets the mission's columns (:data:`MISSION_COLUMNS`: finished, job time, sprayed,
  missed and double-sprayed area, chemical, tank dry), counted from the flown track like
  ``eppo mission`` does, and the report a section with them per grid point and, with ``method`` in
  the grid, the paired ratios improved / traditional of the missed area and the job time.

The hooks in the batch machinery (orchestrator/studies/batch/) are small: the study's ``field`` key,
the ``resume`` factor, the obstacle draw, the worker's extra columns, the report's section. This
module lives in the shared room ``orchestrator.flight`` because the studies import each other only
through it (tests/test_architecture.py).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from scipy import stats as scistats

from eppo_blocks.commander.spray_logic import RESUME_CODES
from eppo_blocks.mission.field import RESUME_RULES, Field, load_field
from eppo_blocks.mission.planner import plan_coverage
from eppo_blocks.paramfile import ParameterError
from eppo_blocks.scenario import Scenario

MISSION_COLUMNS = ("finished", "job_time_s", "sprayed_percent", "missed_percent", "double_sprayed_percent",
                   "sprayed_area_m2", "missed_area_m2", "double_sprayed_area_m2", "chemical_used_L", "tank_empty")
BOOL_COLUMNS = ("finished", "tank_empty")
#: The resume rules a study may vary (design.md section 9).
RESUME_FACTOR_VALUES = RESUME_RULES
DEFAULT_RANGES = "mission_field_ranges"


@dataclass(frozen=True)
class MissionBase:
    """The field a study flies: as loaded (its own obstacles), with its coverage route's size."""
    field: Field
    waypoints: int


def field_base(ref: str, origin: str, base_dir: Path) -> tuple[Scenario, MissionBase]:
    """The study's base scenario from its ``field`` key: the field's mission flown by the shipped
    commander (``method`` may change it), and the field."""
    if not isinstance(ref, str) or not ref.strip():
        raise ParameterError(origin, "field", f"must be a field file (models/ name or path), got {ref!r}")
    path = Path(ref)
    if "/" in ref or path.suffix.lower() in (".toml", ".geojson", ".json"):
        path = path if path.is_absolute() else base_dir / path
    from orchestrator.flight.mission import mission_scenario
    try:
        field = load_field(path)
        route = plan_coverage(field)
        scenario = mission_scenario(field, route, "shipped")
    except ParameterError as exc:
        raise ParameterError(origin, "field", f"the field is invalid: {exc}") from None
    return scenario, MissionBase(field, len(route.waypoints))


def check_resume(value: Any, origin: str, key: str) -> str:
    if value not in RESUME_FACTOR_VALUES:
        raise ParameterError(origin, key, f"must be one of {', '.join(RESUME_FACTOR_VALUES)} "
                                          f"(design.md section 9), got {value!r}")
    return value


def resume_change(base: Scenario, value: str, origin: str, key: str) -> dict:
    """The scenario change of the ``resume`` factor: the spray logic's resume rule."""
    if base.spray_logic is None:
        raise ParameterError(origin, key, "resume is a mission factor: the study needs a field (field = ...) as "
                                          "its base")
    return {"spray_logic": dataclasses.replace(base.spray_logic, resume=RESUME_CODES[value])}


def check_ranges(name: str, origin: str) -> None:
    from orchestrator.flight.mission_fields import load_ranges
    try:
        load_ranges(name)
    except (FileNotFoundError, ParameterError) as exc:
        raise ParameterError(origin, "random.obstacles.ranges", str(exc)) from None


def draw_obstacles(mission: MissionBase, rng: np.random.Generator, ranges: str, count: int, origin: str,
                   sample: int) -> tuple[tuple, tuple]:
    """The obstacles of one sample, drawn inside the field (module docstring)."""
    from orchestrator.flight.mission_fields import load_ranges, place_obstacles
    try:
        field = place_obstacles(mission.field, rng, load_ranges(ranges), count)
    except ValueError as exc:
        raise ParameterError(origin, "random.obstacles.count", f"sample {sample}: {exc}") from None
    return field.obstacles, field.obstacle_names


def run_field(mission: MissionBase, scenario: Scenario) -> Field:
    """The field of one run: its obstacles are the run's (drawn or the field's own)."""
    return mission.field.with_changes(obstacles=tuple(scenario.obstacles), obstacle_names=tuple(scenario.obstacle_names))


def mission_row(field: Field, scenario: Scenario, results) -> dict:
    """The mission columns of one flown run (counted as ``eppo mission`` counts them)."""
    from orchestrator.flight.mission import flown_coverage
    cov, figures = flown_coverage(field, scenario, results)
    summary = cov.summary()
    return {"finished": figures["completed"], "job_time_s": figures["job_time_s"],
            "chemical_used_L": figures["chemical_used_L"], "tank_empty": figures["tank_empty"],
            **{k: summary[k] for k in MISSION_COLUMNS if k in summary}}


def paired_ratio(pairs: list[tuple[float, float]]) -> dict:
    """Geometric mean of a / b over the pairs with the 95 % Student t interval on the logarithms."""
    r = np.array([a / b for a, b in pairs if a is not None and b is not None and a > 0 and b > 0], float)
    if len(r) < 2:
        return {"n": int(len(r))}
    logs = np.log(r)
    half = float(scistats.t.ppf(0.975, len(r) - 1)) * float(logs.std(ddof=1)) / math.sqrt(len(r))
    return {"n": int(len(r)), "geometric_mean": math.exp(logs.mean()), "ci95": [math.exp(logs.mean() - half),
            math.exp(logs.mean() + half)], "improved_smaller": int(np.sum(r < 1.0)), "median": float(np.median(r))}


# -- the report --------------------------------------------------------------------------------------

def _mean(values) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.mean(v)) if v else None


def mission_stats(plan, rows: list[dict]) -> dict:
    """Per grid point: runs, finished, mean sprayed / missed / double %, mean job time of the finished;
    with ``method`` in the grid, the paired ratios improved / traditional (same sample, same other
    factors) of the missed area and of the job time (pairs both finished; and every pair with an
    unfinished mission censored at its stop time)."""
    by_id = {r["run_id"]: r for r in rows if r.get("status") == "ok"}
    points: dict[int, dict] = {}
    for spec in plan.runs:
        points.setdefault(spec.grid_index, {f.name: spec.factors[f.name] for f, _ in plan.study.grid})
    groups = []
    for g in sorted(points):
        members = [by_id[s.run_id] for s in plan.runs if s.grid_index == g and s.run_id in by_id]
        done = [r for r in members if r["finished"]]
        groups.append({"factors": points[g], "runs": len(members), "finished": len(done),
                       "violations": sum(1 for r in members if r["violation"]),
                       **{f"mean_{k}": _mean(r[k] for r in members)
                          for k in ("sprayed_percent", "missed_percent", "double_sprayed_percent")},
                       "mean_job_time_s": _mean(r["job_time_s"] for r in done)})
    paired = []
    if "method" in points.get(0, {}):
        cells: dict[tuple, list] = {}
        specs = {s.run_id: s for s in plan.runs}
        index = {}
        for rid, row in by_id.items():
            spec = specs[rid]
            other = tuple(sorted((k, v) for k, v in spec.factors.items() if k != "method"))
            index[(spec.sample, other, spec.factors["method"])] = (row, spec.scenario.stop_time)
        for (sample, other, method), (row, stop) in index.items():
            if method == "improved" and (sample, other, "traditional") in index:
                cells.setdefault(other, []).append((row, stop, *index[(sample, other, "traditional")]))
        for other, pairs in sorted(cells.items()):
            both = [(a, b) for a, _, b, _ in pairs if a["finished"] and b["finished"]]

            def censored(row, stop):
                return row["job_time_s"] if row["finished"] else stop
            paired.append({
                "factors": dict(other), "pairs": len(pairs), "both_finished": len(both),
                "missed_area_ratio": paired_ratio([(a["missed_area_m2"], b["missed_area_m2"]) for a, _, b, _ in pairs]),
                "job_time_ratio": paired_ratio([(a["job_time_s"], b["job_time_s"]) for a, b in both]),
                "job_time_ratio_censored": paired_ratio([(censored(a, sa), censored(b, sb)) for a, sa, b, sb in pairs]),
            })
    return {"groups": groups, "paired": paired}


def mission_section(section, stats: Mapping) -> None:
    """The report's mission section (``stats`` from :func:`mission_stats`)."""
    from orchestrator.reports import Paragraph, Table
    section.add(Paragraph("Coverage counted from the flown track, the nozzle command and the swath width "
                          "(design.md section 9), in % of the sprayable area; job time to the goal, over the "
                          "finished missions."))
    rows = [[", ".join(f"{k} = {v}" for k, v in g["factors"].items()) or "all", g["runs"], g["finished"],
             g["violations"], g["mean_sprayed_percent"], g["mean_missed_percent"], g["mean_double_sprayed_percent"],
             g["mean_job_time_s"]] for g in stats["groups"]]
    section.add(Table(["grid point", "runs", "finished", "entered an area", "sprayed %", "missed %", "double %",
                       "job time s"], rows, caption="Missions per grid point (means)", digits=3))
    if stats["paired"]:
        out = []
        for cell in stats["paired"]:
            label = ", ".join(f"{k} = {v}" for k, v in cell["factors"].items()) or "all"
            for key, what in (("missed_area_ratio", "missed area"), ("job_time_ratio", "job time, both finished"),
                              ("job_time_ratio_censored", "job time, unfinished censored at the stop time")):
                q = cell[key]
                ci = q.get("ci95")
                out.append([label, what, q.get("n"), q.get("geometric_mean"),
                            f"{ci[0]:.3f} - {ci[1]:.3f}" if ci else None])
        section.add(Table(["cell", "ratio improved / traditional", "pairs", "geometric mean", "95 % interval"], out,
                          caption="Paired mission ratios (geometric mean, Student t on the logarithms)", digits=3))


"""Safety sections of a batch report: per method and per scenario class.

For each method (the grid's ``method``, else the scenario's) and each scenario class (the
scenario file's ``class``; hard missions: ``hard_<route kind>``) the report gives, over the
completed runs: the worst clearance (from the plant's state at every recorded sample), the
runs that entered a minimum safety area, the goals reached, the largest goal overshoot, the
largest yaw-command jump at near-zero force and the yaw-command reversals, the largest time
to goal / obstacle-free time. The requirements the runs are checked against are those of
the safety requirements (``models/safety_metrics.toml``):

- *entered*: min clearance < 0; *below margin*: min clearance < ``required_clearance``;
- *goal missed*: the goal was not reached within the stop time;
- *overshoot*: goal overshoot > ``max_overshoot``;
- *yaw jump*: yaw-command jump at near-zero force > ``max_small_force_jump_deg``;
- *slow*: fair time ratio (time to goal - detour) / obstacle-free time > ``max_time_ratio``, the
  obstacle-free time flown (free_time.py: the same mission without obstacles; the detour is the
  time the shipped commander's planned route flown without obstacles takes beyond it); where it
  is not known, the time ratio against route / cruise speed. The other reading, time to goal /
  (obstacle-free time + detour), is reported beside it (``max_allowance_time_ratio``);
- *error*: the run did not complete (e.g. a method the commander does not implement).

Hard missions are also summarised per *feature* (wall, cluster, single, near_start, near_goal,
near_turn): a run counts under each feature its field holds.

Every run with at least one of these is a *failure*; the scenarios (samples) with failures are
drawn in plan view with every method that flew them (up to ``MAX_PLAN_VIEWS``).
"""
from __future__ import annotations

import math
from pathlib import Path

from orchestrator.studies.batch.study import Plan
from orchestrator.flight.metrics import SafetyMetricSettings, load_safety_metric_settings
from orchestrator.reports import Code, Paragraph, Section, Table

MAX_PLAN_VIEWS = 60


def _method(spec) -> str:
    return spec.factors.get("method", spec.scenario.method)


def failure_reasons(row: dict, req: SafetyMetricSettings) -> list[str]:
    """The issue-13 requirements a run misses (the module docstring)."""
    if row["status"] != "ok":
        return ["error"]
    out = []
    c = row["min_clearance_m"]
    if c is not None and c < 0.0:
        out.append("entered")
    elif c is not None and c < req.required_clearance:
        out.append("below margin")
    if not row["reached_goal"]:
        out.append("goal missed")
    if row["goal_overshoot_m"] is not None and row["goal_overshoot_m"] > req.max_overshoot:
        out.append("overshoot")
    if (row["yaw_cmd_jump_small_force_deg"] is not None
            and row["yaw_cmd_jump_small_force_deg"] > req.max_small_force_jump_deg):
        out.append("yaw jump")
    ratio = _time_ratio(row)
    if ratio is not None and ratio > req.max_time_ratio:
        out.append("slow")
    return out


def _time_ratio(row: dict):
    """The fair time ratio where the obstacle-free flight is known, else route / cruise's."""
    fair = row.get("fair_time_ratio")
    return fair if fair is not None else row["time_ratio"]


def _summary(rows: list[dict], req: SafetyMetricSettings) -> dict:
    ok = [r for r in rows if r["status"] == "ok"]

    def worst(key, pick):
        values = [r[key] for r in ok if r[key] is not None and math.isfinite(r[key])]
        return pick(values) if values else None
    reasons = [failure_reasons(r, req) for r in rows]
    return {"runs": len(rows), "completed": len(ok), "errors": len(rows) - len(ok),
            "worst_clearance_m": worst("min_clearance_m", min),
            "entered": sum(1 for r in ok if r["min_clearance_m"] is not None and r["min_clearance_m"] < 0.0),
            "below_margin": sum(1 for r in ok if r["min_clearance_m"] is not None
                                and r["min_clearance_m"] < req.required_clearance),
            "reached_goal": sum(1 for r in ok if r["reached_goal"]),
            "max_overshoot_m": worst("goal_overshoot_m", max),
            "max_yaw_jump_deg": worst("yaw_cmd_jump_max_deg", max),
            "max_small_force_yaw_jump_deg": worst("yaw_cmd_jump_small_force_deg", max),
            "runs_with_yaw_jump": sum(1 for x in reasons if "yaw jump" in x),
            "yaw_reversals": sum(r["yaw_cmd_reversals"] for r in ok if r["yaw_cmd_reversals"] is not None),
            "runs_with_reversals": sum(1 for r in ok if r["yaw_cmd_reversals"]),
            "max_time_ratio": max((_time_ratio(r) for r in ok if _time_ratio(r) is not None), default=None),
            "max_route_time_ratio": worst("time_ratio", max),
            "max_allowance_time_ratio": max((r["allowance_time_ratio"] for r in ok
                                             if r.get("allowance_time_ratio") is not None), default=None),
            "slow": sum(1 for x in reasons if "slow" in x),
            "failures": sum(1 for x in reasons if x)}


def safety_stats(plan: Plan, rows: list[dict], settings: SafetyMetricSettings | None = None) -> dict:
    """stats.json's ``safety`` part: per method, per class and method, the failures."""
    req = settings or load_safety_metric_settings()
    by_id = {r["run_id"]: r for r in rows}
    specs = [s for s in plan.runs if s.run_id in by_id]
    methods = list(dict.fromkeys(_method(s) for s in specs))
    classes = sorted({s.scenario.scenario_class or "-" for s in specs})
    per_method = {m: _summary([by_id[s.run_id] for s in specs if _method(s) == m], req) for m in methods}
    per_class = {c: {m: _summary([by_id[s.run_id] for s in specs if _method(s) == m
                                  and (s.scenario.scenario_class or "-") == c], req) for m in methods}
                 for c in classes}
    def feats(spec) -> list[str]:
        return [f for f in spec.columns.get("features", "").split("+") if f]
    features = sorted({f for s in specs for f in feats(s)})
    per_feature = {f: {m: _summary([by_id[s.run_id] for s in specs if _method(s) == m and f in feats(s)], req)
                       for m in methods} for f in features}
    failures = []
    for s in specs:
        reasons = failure_reasons(by_id[s.run_id], req)
        if reasons:
            r = by_id[s.run_id]
            failures.append({"run_id": s.run_id, "sample": s.sample, "method": _method(s),
                             "scenario": r.get("scenario"), "class": s.scenario.scenario_class or "-",
                             "reasons": reasons, "min_clearance_m": r["min_clearance_m"],
                             "reached_goal": r["reached_goal"], "goal_overshoot_m": r["goal_overshoot_m"],
                             "yaw_cmd_jump_small_force_deg": r["yaw_cmd_jump_small_force_deg"],
                             "yaw_cmd_reversals": r["yaw_cmd_reversals"], "time_ratio": r["time_ratio"],
                             "fair_time_ratio": r.get("fair_time_ratio"),
                             "error": (r["error"] or "")[:300]})
    return {"requirements": {k: getattr(req, k) for k in ("required_clearance", "max_overshoot", "max_time_ratio",
                                                            "max_small_force_jump_deg", "small_force",
                                                            "reversal_deg")},
            "methods": methods, "classes": classes, "per_method": per_method, "per_class": per_class,
            "features": features, "per_feature": per_feature,
            "failures": failures,
            "definitions": __doc__.split("the safety requirements (``models/safety_metrics.toml``):")[1].strip()}


def safety_figures(plan: Plan, safety: dict, out: Path, fig_dir: Path, skip=()) -> dict[str, Path]:
    """A plan view (every method) of each scenario with a failure that is not only an error
    (samples in ``skip`` are drawn elsewhere in the report already)."""
    from orchestrator.studies.batch.report import figure_field
    figures = {}
    samples = []
    for f in safety["failures"]:
        if f["reasons"] != ["error"] and f["sample"] not in samples and f["sample"] not in skip:
            samples.append(f["sample"])
    for sample in samples[:MAX_PLAN_VIEWS]:
        runs = [s.run_id for s in plan.runs if s.sample == sample]
        fails = [f for f in safety["failures"] if f["sample"] == sample and f["reasons"] != ["error"]]
        name = fails[0]["scenario"] or f"sample {sample}"
        what = "; ".join(f"{f['method']}: {', '.join(f['reasons'])}" for f in fails)
        figures[f"Failure: {name} (sample {sample})"] = figure_field(
            plan, runs, out, fig_dir / f"safety_sample_{sample:04d}.png", f"{name}: {what}")
    return figures


def _row(label, s: dict) -> list:
    return [*label, s["runs"], s["errors"], s["worst_clearance_m"], s["entered"], s["below_margin"],
            f"{s['reached_goal']}/{s['completed']}", s["max_overshoot_m"], s["max_yaw_jump_deg"],
            s["max_small_force_yaw_jump_deg"], s["runs_with_yaw_jump"], s["yaw_reversals"],
            s["runs_with_reversals"], s["max_time_ratio"], s.get("max_allowance_time_ratio"), s["slow"], s["failures"]]


HEAD = ["runs", "errors", "worst clearance (m)", "entered", "below margin", "goal reached",
        "max overshoot (m)", "max yaw jump (deg)", "max yaw jump, |F| small (deg)", "runs with such a jump",
        "yaw reversals", "runs with reversals", "max fair time ratio", "max t / (free + detour)", "slow", "failures"]
DIGITS = [0, 0, 2, 0, 0, 0, 2, 1, 1, 0, 0, 0, 3, 3, 0, 0]


def safety_section(section: Section, safety: dict) -> Section:
    """The safety part of the batch report (module docstring), as blocks of ``section``."""
    req = safety["requirements"]
    section.add(Paragraph(
        f"Requirements: clearance at least {req['required_clearance']:g} m, every goal reached, overshoot at "
        f"most {req['max_overshoot']:g} m, no yaw-command jump over {req['max_small_force_jump_deg']:g} deg in "
        f"one 0.1 s interval while |F| < {req['small_force']:g} m/s, time to goal at most "
        f"{req['max_time_ratio']:g} x the obstacle-free time plus the detour (the obstacle-free time flown: "
        f"the same mission without obstacles; the detour: the planned route flown without obstacles, less "
        f"that time; route / cruise speed where they are not known; the other reading, time / (obstacle-free "
        f"time + detour), beside it). "
        f"A reversal is a yaw-command change over {req['reversal_deg']:g} deg in one interval. Clearances from "
        f"the plant's state at every recorded sample."))
    section.section("Per method").add(Table(["method"] + HEAD, [_row([m], s) for m, s in safety["per_method"].items()],
                                            digits=[0] + DIGITS))
    section.section("Per scenario class and method").add(Table(
        ["class", "method"] + HEAD, [_row([c, m], s) for c, per in safety["per_class"].items() for m, s in per.items()],
        digits=[0, 0] + DIGITS))
    if safety.get("per_feature"):
        section.section("Per feature and method").add(
            Paragraph("Hard missions: a run counts under each feature its field holds "
                      "(orchestrator/studies/batch/fields_hard.py)."),
            Table(["feature", "method"] + HEAD, [_row([f, m], s) for f, per in safety["per_feature"].items()
                                                 for m, s in per.items()], digits=[0, 0] + DIGITS))
    fails = safety["failures"]
    failures = section.section(f"Failures ({len(fails)} runs)")
    if fails:
        failures.add(Table(["run", "scenario", "class", "method", "reasons", "clearance (m)", "goal", "overshoot (m)",
                            "yaw jump, |F| small (deg)", "reversals", "fair time ratio", "error"],
                           [[f["run_id"], f["scenario"], f["class"], f["method"], ", ".join(f["reasons"]),
                             f["min_clearance_m"], f["reached_goal"], f["goal_overshoot_m"],
                             f["yaw_cmd_jump_small_force_deg"], f["yaw_cmd_reversals"],
                             f["fair_time_ratio"] if f.get("fair_time_ratio") is not None else f["time_ratio"],
                             f["error"][:160]] for f in fails], digits=[0, 0, 0, 0, 0, 2, 0, 2, 1, 0, 3, 0]),
                     Paragraph("Plan views of the scenarios with failures are among the figures."))
    else:
        failures.add(Paragraph("Every run met every requirement."))
    section.section("Safety definitions").add(Code(safety["definitions"]))
    return section

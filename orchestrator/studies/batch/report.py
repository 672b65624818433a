"""Statistics and report of a batch study: ``DIR/stats.json``, ``DIR/report.md`` and a self-contained
``DIR/report.html``.

Definitions (ours; design.md section 7 gives the per-run metrics):

- a run *succeeds* when it completed without error, reached the goal within the simulated
  time and never entered a minimum safety area (``violation`` false);
- distributions (clearance, time to goal, path length, extra path, avoidance time) are
  summarised by n, mean, standard deviation (ddof 1), min, 5/25/50/75/95 % percentiles
  (numpy's linear interpolation) and max, per *group* = grid point (e.g. per field method);
  time to goal over the runs that reached the goal, the others over completed runs;
- *paired ratios*: for each sample (random field) and each cell of the grid factors other
  than ``method``, r = improved / traditional of a metric, over the pairs where both runs
  have a positive value (time to goal: both reached the goal). We report the geometric mean
  of r with the 95 % confidence interval of the Student t interval on log r,
  exp(mean(log r) +- t(0.975, n-1) s / sqrt(n)), the median of r, and how many pairs have
  r < 1 (improved shorter).
- the *worst field*: the sample of the shipped commander's run (the improved field's when no
  shipped run completed; all runs if ``method`` is not a grid factor) with the smallest
  clearance, drawn in plan view with every run that flew it.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy import stats as scistats  # noqa: E402

from orchestrator.studies.batch.replay import write_replay  # noqa: E402
from orchestrator.studies.batch.free_time import fair_columns, load_free_times  # noqa: E402
from orchestrator.studies.batch.safety_report import safety_figures, safety_section, safety_stats  # noqa: E402
from orchestrator.studies.batch.store import RESULTS, read_table, read_trace  # noqa: E402
from orchestrator.studies.batch.study import Plan  # noqa: E402
from orchestrator.studies.batch.worker import TIMING_COLUMNS  # noqa: E402
from orchestrator.reports import (Code, Document, Figure, Paragraph, Section, Table, format_value,  # noqa: E402
                                  save_figure, write_document)
from orchestrator.flight.run import write_json  # noqa: E402

DISTRIBUTION_METRICS = (("min_clearance_m", "minimum clearance (m)"), ("time_to_goal_s", "time to goal (s)"),
                        ("path_length_m", "path length (m)"), ("extra_path_total_m", "extra path, all obstacles (m)"),
                        ("avoidance_time_total_s", "avoidance time, all obstacles (s)"))
RATIO_METRICS = (("time_to_goal_s", "time to goal"), ("path_length_m", "path length"),
                 ("extra_path_total_m", "extra path"), ("avoidance_time_total_s", "avoidance time"))
METHODS = ("improved", "traditional")
COLOURS = {"improved": "tab:blue", "traditional": "tab:red", "shipped": "tab:green"}
FIGURE_DPI = 90


# -- statistics -------------------------------------------------------------------------------------

def describe(values) -> dict:
    """n, mean, std (ddof 1), min, percentiles 5/25/50/75/95 (linear), max; None when empty."""
    v = np.array([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if len(v) == 0:
        return {"n": 0}
    q = np.percentile(v, [5, 25, 50, 75, 95])
    return {"n": int(len(v)), "mean": float(v.mean()), "std": float(v.std(ddof=1)) if len(v) > 1 else None,
            "min": float(v.min()), "p05": float(q[0]), "p25": float(q[1]), "median": float(q[2]),
            "p75": float(q[3]), "p95": float(q[4]), "max": float(v.max())}


def ratio_summary(ratios) -> dict:
    """Geometric mean of ratios with the 95 % Student t interval on their logarithms."""
    r = np.asarray(list(ratios), dtype=float)
    if len(r) == 0:
        return {"n": 0}
    logs = np.log(r)
    mean = float(logs.mean())
    out = {"n": int(len(r)), "geometric_mean": math.exp(mean), "median": float(np.median(r)),
           "improved_smaller": int(np.sum(r < 1.0)), "ci95": None}
    if len(r) > 1:
        half = float(scistats.t.ppf(0.975, len(r) - 1)) * float(logs.std(ddof=1)) / math.sqrt(len(r))
        out["ci95"] = [math.exp(mean - half), math.exp(mean + half)]
    return out


def _label(factors: dict) -> str:
    return ", ".join(f"{k} = {v}" for k, v in factors.items()) or "all runs"


def compute_stats(plan: Plan, rows: list[dict], out: Path | None = None) -> dict:
    """stats.json's content from the plan and the typed rows of the results table."""
    study = plan.study
    grid_names = [f.name for f, _ in study.grid]
    by_id = {r["run_id"]: r for r in rows}
    groups = []
    names = {s.run_id: s.scenario.obstacle_names for s in plan.runs}
    for g, point in enumerate(_grid_points(plan)):
        members = [by_id[s.run_id] for s in plan.runs if s.grid_index == g and s.run_id in by_id]
        groups.append(_group_stats(point, members, names))
    paired = _paired(plan, by_id) if "method" in grid_names else []
    failures = [{"run_id": r["run_id"], "factors": _factors(r, plan), "error": r["error"],
                 "error_file": f"errors/{r['run_id']}.txt"} for r in rows if r["status"] != "ok"]
    ok = [r for r in rows if r["status"] == "ok"]
    return {
        "study": study.name, "study_file": study.origin, "description": study.description,
        "engine": study.engine, "seed": study.seed, "samples": study.samples, "grid": {f.name: list(v) for f, v in
                                                                                        study.grid},
        "runs_planned": len(plan.runs), "runs_in_table": len(rows), "runs_ok": len(ok),
        "runs_failed": len(rows) - len(ok), "violations": sum(1 for r in ok if r["violation"]),
        "success_rate": _rate(sum(1 for r in ok if _success(r)), len(rows)),
        "groups": groups, "paired": paired, "failures": failures,
        "worst_field": _worst_field(plan, by_id),
        "timing_columns": list(TIMING_COLUMNS),
        "execution": _sessions(out) if out is not None else [],
        "definitions": __doc__.split("Definitions (ours; design.md section 7 gives the per-run metrics):")[1].strip(),
    }


def _grid_points(plan: Plan) -> list[dict]:
    points = {}
    for spec in plan.runs:
        points.setdefault(spec.grid_index, {f.name: spec.factors[f.name] for f, _ in plan.study.grid})
    return [points[g] for g in sorted(points)]


def _factors(row: dict, plan: Plan) -> dict:
    return {name: row.get(name) for name in plan.factor_names}


def _success(row: dict) -> bool:
    return row["status"] == "ok" and bool(row["reached_goal"]) and not row["violation"]


def _rate(k: int, n: int):
    return k / n if n else None


def _obstacle_name(names: dict, row: dict) -> str | None:
    i = row.get("worst_obstacle")
    return None if i is None else names[row["run_id"]][i]


def _group_stats(point: dict, members: list[dict], names: dict) -> dict:
    ok = [r for r in members if r["status"] == "ok"]
    reached = [r for r in ok if r["reached_goal"]]
    violating = [r for r in ok if r["violation"]]
    entry = {"factors": point, "label": _label(point), "runs": len(members), "failed": len(members) - len(ok),
             "reached_goal": len(reached), "successes": sum(1 for r in members if _success(r)),
             "success_rate": _rate(sum(1 for r in members if _success(r)), len(members)),
             "violations": len(violating),
             "violation_runs": [{"run_id": r["run_id"], "sample": r["sample"], "min_clearance_m": r["min_clearance_m"],
                                 "worst_obstacle": r["worst_obstacle"],
                                 "worst_obstacle_shape": r["worst_obstacle_shape"],
                                 "worst_obstacle_name": _obstacle_name(names, r),
                                 "replay": f"replay/{r['run_id']}_study.toml"} for r in violating]}
    for key, _ in DISTRIBUTION_METRICS:
        source = reached if key == "time_to_goal_s" else ok
        entry[key] = describe(r[key] for r in source)
    return entry


def paired_rows(plan: Plan, by_id: dict) -> dict[tuple, list[tuple[dict, dict]]]:
    """``{cell: [(improved row, traditional row), ...]}``, one pair per sample flown by both."""
    others = [f.name for f, _ in plan.study.grid if f.name != "method"]
    cells: dict[tuple, dict[int, dict[str, dict]]] = {}
    for spec in plan.runs:
        method = spec.factors.get("method")
        row = by_id.get(spec.run_id)
        if method not in METHODS or row is None:
            continue
        key = tuple((n, spec.factors[n]) for n in others)
        cells.setdefault(key, {}).setdefault(spec.sample, {})[method] = row
    return {key: [(p["improved"], p["traditional"]) for _, p in sorted(samples.items()) if all(m in p for m in METHODS)]
            for key, samples in cells.items()}


def ratio_values(pairs: list[tuple[dict, dict]], metric: str) -> list[float]:
    """improved / traditional of ``metric`` over the pairs where both are positive (and, for the
    time to goal, both reached the goal)."""
    values = []
    for a, b in pairs:
        if a["status"] != "ok" or b["status"] != "ok":
            continue
        if metric == "time_to_goal_s" and not (a["reached_goal"] and b["reached_goal"]):
            continue
        x, y = a[metric], b[metric]
        if x is not None and y is not None and x > 0 and y > 0:
            values.append(x / y)
    return values


def _paired(plan: Plan, by_id: dict) -> list[dict]:
    """Improved / traditional ratios per cell of the other grid factors."""
    out = []
    for key, pairs in paired_rows(plan, by_id).items():
        entry = {"factors": dict(key), "label": _label(dict(key)), "pairs": len(pairs), "ratios": {}}
        for metric, label in RATIO_METRICS:
            summary = ratio_summary(ratio_values(pairs, metric))
            summary["label"] = label
            summary["excluded"] = len(pairs) - summary["n"]
            entry["ratios"][metric] = summary
        entry["improved_violations"] = sum(1 for a, _ in pairs if a["status"] == "ok" and a["violation"])
        entry["traditional_violations"] = sum(1 for _, b in pairs if b["status"] == "ok" and b["violation"])
        out.append(entry)
    return out


def _worst_field(plan: Plan, by_id: dict) -> dict | None:
    has_method = "method" in [f.name for f, _ in plan.study.grid]
    completed = [s for s in plan.runs if s.run_id in by_id and by_id[s.run_id]["status"] == "ok"]
    # the shipped commander's worst field when it flew, else the improved field's
    method = "shipped" if any(s.factors.get("method") == "shipped" for s in completed) else "improved"
    candidates = [(by_id[s.run_id]["min_clearance_m"], s) for s in completed
                  if not has_method or s.factors.get("method") == method]
    if not candidates:
        return None
    clearance, spec = min(candidates, key=lambda c: (c[0], c[1].index))
    cell = {k: v for k, v in spec.factors.items() if k != "method"}
    runs = [s.run_id for s in plan.runs if s.sample == spec.sample
            and {k: v for k, v in s.factors.items() if k != "method"} == cell]
    return {"sample": spec.sample, "run_id": spec.run_id, "method": method if has_method else None,
            "min_clearance_m": clearance,
            "violation": bool(by_id[spec.run_id]["violation"]), "runs": runs,
            "worst_obstacle": by_id[spec.run_id]["worst_obstacle"],
            "worst_obstacle_name": _obstacle_name({spec.run_id: spec.scenario.obstacle_names}, by_id[spec.run_id]),
            "replay": f"replay/{spec.run_id}_study.toml"}


def _sessions(out: Path) -> list[dict]:
    path = out / "sessions.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.is_file() else []


# -- figures ----------------------------------------------------------------------------------------

def _group_colour(point: dict, i: int):
    return COLOURS.get(point.get("method"), f"C{i % 10}")


def _values(plan: Plan, by_id: dict, g: int, key: str) -> list[float]:
    out = []
    for s in plan.runs:
        r = by_id.get(s.run_id)
        if s.grid_index != g or r is None or r["status"] != "ok" or r[key] is None:
            continue
        if key == "time_to_goal_s" and not r["reached_goal"]:
            continue
        if not math.isfinite(r[key]):        # a field without obstacles has no clearance (inf): not drawn
            continue
        out.append(r[key])
    return out


def figure_histograms(plan: Plan, by_id: dict, path: Path) -> Path:
    points = _grid_points(plan)
    keys = DISTRIBUTION_METRICS[:3]
    fig, axes = plt.subplots(1, len(keys), figsize=(14, 4.2))
    for ax, (key, label) in zip(axes, keys):
        every = [v for g in range(len(points)) for v in _values(plan, by_id, g, key)]
        bins = np.histogram_bin_edges(every, bins=20) if every else 10
        for g, point in enumerate(points):
            ax.hist(_values(plan, by_id, g, key), bins=bins, alpha=0.5, color=_group_colour(point, g),
                    label=_label(point))
        if key == "min_clearance_m":
            ax.axvline(0.0, color="k", lw=1.0, ls=":")
        ax.set_xlabel(label)
        ax.set_ylabel("runs")
        ax.grid(True, alpha=0.3)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=8)
    fig.suptitle("Distributions over the runs (dotted: the minimum safety boundary)")
    return save_figure(fig, path, FIGURE_DPI)


def figure_boxplots(plan: Plan, by_id: dict, path: Path) -> Path:
    points = _grid_points(plan)
    fig, axes = plt.subplots(1, 4, figsize=(15, 4.5))
    for ax, (key, label) in zip(axes, DISTRIBUTION_METRICS[:4]):
        data = [_values(plan, by_id, g, key) for g in range(len(points))]
        labels = [_label(p).replace(", ", "\n") for p in points]
        keep = [i for i, d in enumerate(data) if d]
        if keep:
            box = ax.boxplot([data[i] for i in keep], patch_artist=True)
            ax.set_xticks(range(1, len(keep) + 1), [labels[i] for i in keep], fontsize=7)
            for patch, i in zip(box["boxes"], keep):
                patch.set_facecolor(_group_colour(points[i], i))
                patch.set_alpha(0.5)
        ax.set_title(label, fontsize=9)
        ax.grid(True, alpha=0.3)
    fig.suptitle("Box plots per grid point (box: quartiles, whiskers: 1.5 IQR, circles: beyond)")
    return save_figure(fig, path, FIGURE_DPI)


def figure_ratios(stats: dict, plan: Plan, by_id: dict, path: Path) -> Path | None:
    cells = paired_rows(plan, by_id)
    if not cells:
        return None
    fig, axes = plt.subplots(1, len(RATIO_METRICS), figsize=(15, 4))
    for ax, (metric, label) in zip(axes, RATIO_METRICS):
        for c, (key, pairs) in enumerate(cells.items()):
            ratios = ratio_values(pairs, metric)
            if ratios:
                ax.hist(ratios, bins=20, alpha=0.6, color=f"C{c}", label=_label(dict(key)))
                ax.axvline(math.exp(float(np.mean(np.log(ratios)))), color=f"C{c}", lw=1.5)
        ax.axvline(1.0, color="k", lw=1.0, ls=":")
        ax.set_xlabel(f"{label}: improved / traditional")
        ax.set_ylabel("pairs")
        ax.grid(True, alpha=0.3)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=8)
    fig.suptitle("Paired ratios over the same fields (solid: geometric mean; dotted: 1 = equal)")
    return save_figure(fig, path, FIGURE_DPI)


def figure_field(plan: Plan, run_ids: list[str], out: Path, path: Path, title: str) -> Path:
    from orchestrator.flight.figures import _footprint
    specs = [s for s in plan.runs if s.run_id in run_ids]
    scenario = specs[0].scenario
    fig, ax = plt.subplots(figsize=(7.5, 7.0))
    route = np.array(scenario.route)
    ax.plot(route[:, 1], route[:, 0], color="0.6", lw=0.8, label="route")
    for ob, name in zip(scenario.obstacles, scenario.obstacle_names):
        outline = _footprint(ob, 0.0)
        ax.fill(outline[:, 1], outline[:, 0], color="0.85", ec="0.3", lw=0.8)
        ax.annotate(name, (ob.y, ob.x), fontsize=7, color="0.3", ha="center")
    drawn = 0
    for i, spec in enumerate(specs):
        trace_path = out / "traces" / f"{spec.run_id}.csv"
        if not trace_path.is_file():
            continue
        trace = read_trace(trace_path)
        method = spec.factors.get("method", spec.scenario.method)
        ax.plot(trace["Plant.y"], trace["Plant.x"], color=COLOURS.get(method, f"C{i}"),
                ls="--" if method == "traditional" else "-", lw=1.2, label=f"{spec.run_id} ({method})")
        drawn += 1
    if not drawn:
        ax.text(0.5, 0.02, "no traces recorded (output.traces = false)", transform=ax.transAxes, ha="center")
    ax.set_xlabel("y, east (m)")
    ax.set_ylabel("x, north (m)")
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title(title + "\n(grey: minimum safety areas at ground level)", fontsize=10)
    return save_figure(fig, path, FIGURE_DPI)


# -- the report -------------------------------------------------------------------------------------

def write_report(plan: Plan, out: Path | str) -> dict:
    """Read ``DIR/results.csv``, write ``DIR/stats.json``, the figures, ``DIR/report.md`` and ``DIR/report.html``."""
    out = Path(out)
    _, rows = read_table(out / RESULTS, plan.factor_names)
    stats = compute_stats(plan, rows, out)
    fair_columns(plan, rows, load_free_times(out))       # the fair time criterion (free_time.py)
    stats["safety"] = safety_stats(plan, rows)
    if plan.study.mission is not None:           # a spraying mission study (orchestrator/flight/mission_study.py)
        from orchestrator.flight.mission_study import mission_stats
        stats["mission"] = mission_stats(plan, rows)
    write_json(out / "stats.json", stats)
    by_id = {r["run_id"]: r for r in rows}
    fig_dir = out / "figures"
    fig_dir.mkdir(exist_ok=True)
    figures = {"Distributions": figure_histograms(plan, by_id, fig_dir / "histograms.png"),
               "Box plots": figure_boxplots(plan, by_id, fig_dir / "boxplots.png")}
    ratios = figure_ratios(stats, plan, by_id, fig_dir / "paired_ratios.png")
    if ratios:
        figures["Paired ratios, improved / traditional"] = ratios
    worst = stats["worst_field"]
    if worst:
        for spec in (s for s in plan.runs if s.run_id in worst["runs"]):
            write_replay(spec, out / "replay", f"the study's worst field: smallest clearance of the "
                                               f"{worst['method'] or 'study'} runs")
        figures[f"The worst field: sample {worst['sample']}"] = figure_field(
            plan, worst["runs"], out, fig_dir / "worst_field.png",
            f"Worst field (sample {worst['sample']}): smallest clearance {worst['min_clearance_m']:.2f} m "
            f"in {worst['run_id']}")
    shown = {worst["sample"]} if worst else set()
    for group in stats["groups"]:
        for v in group["violation_runs"][:4]:
            if v["sample"] in shown:
                continue
            shown.add(v["sample"])
            spec = next(s for s in plan.runs if s.run_id == v["run_id"])
            cell = {k: x for k, x in spec.factors.items() if k != "method"}
            runs = [s.run_id for s in plan.runs if s.sample == spec.sample
                    and {k: x for k, x in s.factors.items() if k != "method"} == cell]
            figures[f"Violation in {v['run_id']}"] = figure_field(
                plan, runs, out, fig_dir / f"violation_{v['run_id']}.png",
                f"Violation: {v['run_id']}, clearance {v['min_clearance_m']:.2f} m")
    figures.update(safety_figures(plan, stats["safety"], out, fig_dir, skip=shown))
    write_document(report_document(stats, figures), out)
    return stats


def report_document(stats: dict, figures: dict[str, Path]) -> Document:
    """The report: the study's summary, then execution, grid points, paired ratios, violations,
    failures, figures and the definitions."""
    doc = Document(f"Batch study {stats['study']}")
    doc.add(Paragraph(stats["description"]) if stats["description"] else None, _overview(stats))
    doc.add(*(Paragraph(_safety_sentence(cell)) for cell in stats["paired"]))
    if stats["execution"]:
        doc.section("Execution").add(_execution(stats["execution"]))
    doc.section("Per grid point").add(_grid_points_table(stats["groups"]))
    if "mission" in stats:
        from orchestrator.flight.mission_study import mission_section
        mission_section(doc.section("Spraying missions"), stats["mission"])
    if stats["paired"]:
        doc.section("Paired ratios: improved / traditional on the same fields").add(
            Paragraph("Geometric mean of the per-field ratio with its 95 % confidence interval (Student t on the "
                      "logarithms); below 1 the improved field is shorter."), _ratios_table(stats["paired"]))
    _violations(doc, stats)
    _failures(doc.section(f"Failures ({len(stats['failures'])})"), stats["failures"])
    if "safety" in stats:
        safety_section(doc.section("Safety"), stats["safety"])
    doc.section("Figures").add(*(Figure(path, title) for title, path in figures.items()))
    doc.section("Definitions").add(Code(stats["definitions"]))
    return doc


def _overview(stats: dict) -> Table:
    """The study in one row: file, engine, seed, run counts and the success rate."""
    return Table(["study file", "engine", "seed", "samples", "runs planned", "in the table", "completed", "failed",
                  "violations", "success rate"],
                 [[stats["study_file"], stats["engine"], stats["seed"], stats["samples"], stats["runs_planned"],
                   stats["runs_in_table"], stats["runs_ok"], stats["runs_failed"], stats["violations"],
                   stats["success_rate"]]], digits=3)


def _safety_sentence(cell: dict) -> str:
    """How often each field entered a minimum safety area over the paired fields of one cell."""
    where = f" ({cell['label']})" if cell["factors"] else ""
    return (f"Safety{where}: the improved field entered a minimum safety area in {cell['improved_violations']} of "
            f"{cell['pairs']} fields, the traditional field in {cell['traditional_violations']}.")


def _execution(sessions: list[dict]) -> Table:
    """One row per execution session (sessions.jsonl)."""
    return Table(["session", "runs", "wall (s)", "runs/min", "executor", "finished"],
                 [[i + 1, s["ran"], s["wall_s"], s["runs_per_min"], s["executor"], s["finished_at"]]
                  for i, s in enumerate(sessions)], digits=[0, 0, 1, 2, 0, 0])


def _grid_points_table(groups: list[dict]) -> Table:
    """Counts and distribution percentiles per grid point."""
    rows = [[g["label"], g["runs"], g["failed"], g["reached_goal"], g["success_rate"], g["violations"],
             g["min_clearance_m"].get("min"), g["min_clearance_m"].get("p05"), g["min_clearance_m"].get("median"),
             g["time_to_goal_s"].get("median"), g["time_to_goal_s"].get("p95"), g["path_length_m"].get("median"),
             g["path_length_m"].get("p95")] for g in groups]
    return Table(["grid point", "runs", "failed", "reached goal", "success rate", "violations", "clearance min (m)",
                  "clearance p5 (m)", "clearance median (m)", "time to goal median (s)", "time to goal p95 (s)",
                  "path median (m)", "path p95 (m)"], rows, digits=[0, 0, 0, 0, 3, 0, 2, 2, 2, 1, 1, 1, 1])


def _ratios_table(paired: list[dict]) -> Table:
    """The paired ratios per cell and metric: geometric mean, its 95 % interval, median."""
    rows = [[cell["label"], r["label"], r["n"], r["excluded"], r.get("geometric_mean"), _interval(r.get("ci95")),
             r.get("median"), r.get("improved_smaller")]
            for cell in paired for r in cell["ratios"].values()]
    return Table(["cell", "metric", "pairs", "excluded", "geometric mean", "95 % CI", "median", "improved smaller"],
                 rows, digits=3)


def _interval(ci) -> str:
    """A confidence interval as text, '-' when there is none (fewer than two pairs)."""
    return f"[{ci[0]:.3f}, {ci[1]:.3f}]" if ci else "-"


def _violations(doc: Document, stats: dict) -> None:
    """The violations section: the table with the replay studies, and the worst field."""
    violations = [v for g in stats["groups"] for v in g["violation_runs"]]
    section = doc.section(f"Violations ({len(violations)})")
    if violations:
        section.add(Paragraph("Each has a replay study next to the results: eppo batch DIR/replay/RUN_study.toml."),
                    Table(["run", "sample", "clearance (m)", "obstacle", "replay"],
                          [[v["run_id"], v["sample"], v["min_clearance_m"], v["worst_obstacle_name"], v["replay"]]
                           for v in violations]))
    else:
        section.add(Paragraph("No run entered a minimum safety area."))
    worst = stats["worst_field"]
    if worst:
        section.add(Paragraph(f"The worst field: sample {worst['sample']}, run {worst['run_id']}, smallest clearance "
                              f"{worst['min_clearance_m']:.2f} m at {format_value(worst['worst_obstacle_name'])}; "
                              f"replay: eppo batch DIR/{worst['replay']}."))


def _failures(section: Section, failures: list[dict]) -> None:
    """The failed runs with the start of their error, or a sentence that none failed."""
    if failures:
        section.add(Table(["run", "factors", "error (full text in errors/)"],
                          [[f["run_id"], _label(f["factors"]), f["error"][:400]] for f in failures]))
    else:
        section.add(Paragraph("No run failed."))

"""Monte-Carlo study of spraying missions (design.md section 9): random fields with obstacles
drawn inside them, each flown by the improved and the traditional field (paired: both fly the
same field), the resume rule as a factor; paired ratios improved / traditional of the missed area
and the job time with 95 % intervals.

``python -m orchestrator.studies.mission.montecarlo --fields 100 [--workers 2] [--seed N]
[--resume projection next_swath breakpoint] [--out DIR]`` writes ``runs.csv`` (one row a mission),
``stats.json`` and ``report.md``/``report.html``.

Field f is drawn from ``numpy.random.default_rng(SeedSequence(seed, spawn_key=(f,)))`` only, so a
field does not depend on the number of fields, the workers or the order of the runs
(:mod:`orchestrator.flight.mission_fields`, ranges ``models/mission_field_ranges.toml``).
"""
from __future__ import annotations

import argparse
import csv
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy import stats as scistats

from orchestrator.flight.mission import fly_mission
from orchestrator.flight.mission_fields import SEED, load_ranges, random_field   # noqa: F401 - the study's API
from orchestrator.flight.mission_study import RESUME_FACTOR_VALUES, paired_ratio  # noqa: F401
from orchestrator.flight.run import write_json
from orchestrator.reports import Document, Paragraph, Table, write_document

METHODS = ("improved", "traditional")
COLUMNS = ("field", "apf", "resume", "area_m2", "obstacles", "completed", "job_time_s", "simulated_s",
           "sprayed_percent", "missed_area_m2", "missed_percent", "double_sprayed_area_m2", "double_sprayed_percent",
           "chemical_used_L", "min_clearance_m", "violation", "wall_time_s", "error")


def _fly(task) -> dict:
    f, seed, method, resume, ranges = task
    field = random_field(f, seed, load_ranges(ranges)).with_changes(resume=resume)
    row = {"field": f, "apf": method, "resume": resume, "area_m2": field.polygon().area,
           "obstacles": len(field.obstacles), "error": ""}
    try:
        s = fly_mission(field, method, engine="blocks").summary
        row.update({k: s[k] for k in COLUMNS if k in s and k not in row})
    except Exception as exc:            # noqa: BLE001 - recorded in the row, the study goes on
        row["error"] = f"{type(exc).__name__}: {exc}"
    return row


def censored_job_time(row: dict) -> float:
    """The job time, or for an unfinished mission the stop time (simulated_s): a lower bound of the
    time it would have needed (right-censored)."""
    return row["job_time_s"] if row["completed"] else row["simulated_s"]


def finish_table(pairs) -> dict:
    """Who finished, per pair: both, improved only, traditional only, neither; and the exact
    two-sided sign test (McNemar) on the discordant pairs."""
    both = sum(1 for a, b in pairs if a["completed"] and b["completed"])
    imp = sum(1 for a, b in pairs if a["completed"] and not b["completed"])
    trad = sum(1 for a, b in pairs if b["completed"] and not a["completed"])
    p = float(scistats.binomtest(imp, imp + trad, 0.5).pvalue) if imp + trad else None
    return {"both": both, "improved_only": imp, "traditional_only": trad, "neither": len(pairs) - both - imp - trad,
            "sign_test_p": p}


def study_stats(rows: list[dict]) -> dict:
    """Per resume rule: paired ratios improved / traditional of the missed area (every pair) and of
    the job time, (a) over the pairs both finished and (b) over every pair with an unfinished
    mission's job time censored at its stop time (a lower bound: a pair where neither finished
    counts as 1, one where only one finished is biased towards 1 against the finisher); who
    finished, and the sign test on it."""
    out = {}
    for resume in sorted({r["resume"] for r in rows}):
        by = {(r["field"], r["apf"]): r for r in rows if r["resume"] == resume and not r["error"]}
        fields = sorted({f for f, m in by if m == METHODS[0] and (f, METHODS[1]) in by})
        pairs = [(by[(f, METHODS[0])], by[(f, METHODS[1])]) for f in fields]
        both_done = [(a, b) for a, b in pairs if a["completed"] and b["completed"]]
        out[resume] = {
            "pairs": len(pairs), "both_completed": len(both_done),
            "completed": {m: sum(1 for f in fields if by[(f, m)]["completed"]) for m in METHODS},
            "violations": {m: sum(1 for f in fields if by[(f, m)]["violation"]) for m in METHODS},
            "missed_area_ratio": paired_ratio([(a["missed_area_m2"], b["missed_area_m2"]) for a, b in pairs]),
            "job_time_ratio": paired_ratio([(a["job_time_s"], b["job_time_s"]) for a, b in both_done]),
            "job_time_ratio_censored": paired_ratio([(censored_job_time(a), censored_job_time(b)) for a, b in pairs]),
            "finished": finish_table(pairs),
            "mean_missed_percent": {m: float(np.mean([by[(f, m)]["missed_percent"] for f in fields])) if fields else None
                                    for m in METHODS},
        }
    return out


def run_study(fields: int, out: Path | str, *, seed: int = SEED, workers: int = 1,
              resumes=("projection",), ranges: str | Path = "mission_field_ranges", log=print) -> dict:
    """Fly ``fields`` random fields with both paper fields and every resume rule; write the
    rows, the statistics and the report into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tasks = [(f, seed, m, r, str(ranges)) for r in resumes for f in range(fields) for m in METHODS]
    rows = []
    with open(out / "runs.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        writer.writeheader()
        if workers > 1:
            with ProcessPoolExecutor(workers) as pool:
                results = pool.map(_fly, tasks)
                for row in results:
                    rows.append(row)
                    writer.writerow(row)
                    handle.flush()
        else:
            for task in tasks:
                row = _fly(task)
                rows.append(row)
                writer.writerow(row)
                handle.flush()
    stats = write_summary(rows, out, fields, seed)
    log(f"wrote {out / 'runs.csv'}, {out / 'stats.json'}, {out / 'report.html'}")
    return stats


def write_summary(rows: list[dict], out: Path, fields: int, seed: int) -> dict:
    """stats.json and report.md/html of the rows."""
    stats = {"fields": fields, "seed": seed, "methods": list(METHODS), "by_resume": study_stats(rows)}
    write_json(out / "stats.json", stats)
    doc = Document("Spraying missions: Monte-Carlo over random fields")
    doc.add(Paragraph(f"{fields} random fields (models/mission_field_ranges.toml, seed {seed}), each flown by the "
                      f"improved and the traditional field (paired). Ratios improved / traditional: geometric mean "
                      f"and 95 % Student t interval on the logarithms. Job time: over the pairs both finished, and "
                      f"over every pair with an unfinished mission's job time censored at its stop time (a lower "
                      f"bound of the time it needed)."))
    rows_t, rows_f = [], []
    for resume, st in stats["by_resume"].items():
        for key, label in (("missed_area_ratio", "missed area"), ("job_time_ratio", "job time (both finished)"),
                           ("job_time_ratio_censored", "job time (unfinished censored at the stop time)")):
            q = st[key]
            rows_t.append([resume, label, q.get("n"), q.get("geometric_mean"),
                           None if "ci95" not in q else f"{q['ci95'][0]:.3f} - {q['ci95'][1]:.3f}",
                           q.get("improved_smaller")])
        f = st["finished"]
        rows_f.append([resume, st["pairs"], f["both"], f["improved_only"], f["traditional_only"], f["neither"],
                       f["sign_test_p"], st["violations"]["improved"], st["violations"]["traditional"]])
    doc.add(Table(["resume", "metric", "pairs", "geometric mean", "95 % interval", "improved smaller"], rows_t,
                  caption="Paired ratios improved / traditional", digits=3))
    doc.add(Table(["resume", "pairs", "both finished", "improved only", "traditional only", "neither",
                   "sign test p", "improved entered an area", "traditional entered an area"], rows_f,
                  caption="Finished missions per pair (stop time: 1.5 x the route at spraying and turn speed + 120 s)",
                  digits=3))
    write_document(doc, out)
    return stats


def read_rows(path: Path | str) -> list[dict]:
    """The rows of a runs.csv written by :func:`run_study`, typed again."""
    rows = []
    with open(path, newline="") as handle:
        for raw in csv.DictReader(handle):
            row = dict(raw)
            row["field"] = int(row["field"])
            for key in ("completed", "violation"):
                row[key] = row[key] == "True"
            for key in COLUMNS:
                if key not in ("field", "apf", "resume", "completed", "violation", "error"):
                    row[key] = float(row[key]) if row.get(key) not in (None, "", "None") else None
            rows.append(row)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--fields", type=int, default=100)
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--resume", nargs="+", default=["projection"], choices=list(RESUME_FACTOR_VALUES))
    parser.add_argument("--out", default="out/mission_mc")
    parser.add_argument("--summarise", action="store_true", help="only recompute stats and report from OUT/runs.csv")
    args = parser.parse_args(argv)
    if args.summarise:
        rows = read_rows(Path(args.out) / "runs.csv")
        write_summary(rows, Path(args.out), len({r["field"] for r in rows}), args.seed)
        return 0
    run_study(args.fields, args.out, seed=args.seed, workers=args.workers, resumes=tuple(args.resume))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

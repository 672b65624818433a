"""Monte-Carlo study of spraying missions (design.md section 9): random fields with obstacles
drawn inside them, each flown by the improved and the traditional field (paired: both fly the
same field), the resume rule as a factor; paired ratios improved / traditional of the missed area
and the job time with 95 % intervals.

``python -m orchestrator.studies.mission.montecarlo --fields 100 [--workers 2] [--seed N]
[--resume projection next_swath] [--out DIR]`` writes ``runs.csv`` (one row a mission),
``stats.json`` and ``report.md``/``report.html``.

Field f is drawn from ``numpy.random.default_rng(SeedSequence(seed, spawn_key=(f,)))`` only, so a
field does not depend on the number of fields, the workers or the order of the runs. Ranges:
``models/mission_field_ranges.toml``.
"""
from __future__ import annotations

import argparse
import csv
import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import stats as scistats
from shapely.geometry import Point, Polygon

from models import model_path

from eppo_blocks import paramfile
from eppo_blocks.mission.field import Field, field_from_mapping, obstacle_footprints
from eppo_blocks.mission.planner import inner_area
from eppo_blocks.paramfile import param

from orchestrator.flight.mission import fly_mission
from orchestrator.flight.run import write_json
from orchestrator.reports import Document, Paragraph, Table, write_document

METHODS = ("improved", "traditional")
SEED = 20160243
SPRAYING = {"swath_width": 8.0, "headland_width": 8.0, "height": 3.0, "speed": 5.0, "flow_mode": "speed"}
COLUMNS = ("field", "apf", "resume", "area_m2", "obstacles", "completed", "job_time_s", "simulated_s",
           "sprayed_percent", "missed_area_m2", "missed_percent", "double_sprayed_area_m2", "double_sprayed_percent",
           "chemical_used_L", "min_clearance_m", "violation", "wall_time_s", "error")


@dataclass(frozen=True)
class FieldRanges:
    area_min: float = param("m2", "smallest field", min=500.0, max=1e6)
    area_max: float = param("m2", "largest field", min=500.0, max=1e6)
    aspect_min: float = param("1", "least long/short side ratio", min=1.0, max=10.0)
    aspect_max: float = param("1", "largest long/short side ratio", min=1.0, max=10.0)
    corner_jitter: float = param("1", "corner displacement / short side", min=0.0, max=0.3)
    obstacles_min: float = param("1", "fewest obstacles", min=0.0, max=3.0, integer=True)
    obstacles_max: float = param("1", "most obstacles", min=0.0, max=3.0, integer=True)
    house_side_min: float = param("m", "smallest house side", min=2.0, max=100.0)
    house_side_max: float = param("m", "largest house side", min=2.0, max=100.0)
    house_height: float = param("m", "house height", min=1.0, max=50.0)
    tree_length_min: float = param("m", "shortest tree line", min=2.0, max=500.0)
    tree_length_max: float = param("m", "longest tree line", min=2.0, max=500.0)
    tree_width: float = param("m", "tree line width", min=0.5, max=50.0)
    tree_height: float = param("m", "tree line height", min=1.0, max=50.0)
    pole_radius: float = param("m", "pole safety radius", min=0.1, max=10.0)
    pole_height: float = param("m", "pole height", min=1.0, max=50.0)
    edge_clearance: float = param("m", "obstacles this far inside the inner area", min=0.0, max=100.0)
    obstacle_gap: float = param("m", "least gap between footprints", min=0.0, max=100.0)


def load_ranges(name: str | Path = "mission_field_ranges") -> FieldRanges:
    path = Path(name) if "/" in str(name) else model_path(str(name))
    ranges = paramfile.load(FieldRanges, path)
    paramfile.check_min_max(ranges, str(path), ("area", "aspect", "obstacles", "house_side", "tree_length"))
    return ranges


def random_field(f: int, seed: int = SEED, ranges: FieldRanges | None = None, attempts: int = 200) -> Field:
    """Field ``f`` of the study: a jittered, rotated rectangle with a house, a tree line and a pole
    (1 to 3 of them, in that order) inside its inner area."""
    r = ranges or load_ranges()
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(f,)))
    area = rng.uniform(r.area_min, r.area_max)
    aspect = rng.uniform(r.aspect_min, r.aspect_max)
    short = math.sqrt(area / aspect)
    long_ = short * aspect
    turn = rng.uniform(0.0, math.pi)
    c, s = math.cos(turn), math.sin(turn)
    corners = []
    for u, v in ((0.0, 0.0), (long_, 0.0), (long_, short), (0.0, short)):
        u += rng.uniform(-1, 1) * r.corner_jitter * short
        v += rng.uniform(-1, 1) * r.corner_jitter * short
        corners.append([round(u * c - v * s, 3), round(u * s + v * c, 3)])
    doc = {"name": f"mc_field_{f:03d}", "boundary": corners, "payload": 16.0, "spraying": dict(SPRAYING)}
    base = field_from_mapping(doc, f"random field {f}")
    count = int(rng.integers(int(r.obstacles_min), int(r.obstacles_max) + 1))
    return place_obstacles(base, rng, r, count, attempts)


KINDS = ("house", "tree line", "power pole")


def place_obstacles(base: Field, rng: np.random.Generator, r: FieldRanges, count: int, attempts: int = 200) -> Field:
    """``base`` with ``count`` (at most 3) new obstacles in place of its own: a house, a tree line and
    a pole, in that order, each placed at random in the inner area shrunk by ``edge_clearance``
    (headland, swath extensions and route waypoints stay clear) and ``obstacle_gap`` from the others;
    one that finds no place in ``attempts`` draws is left out."""
    if not 0 <= count <= len(KINDS):
        raise ValueError(f"{count} obstacles asked for; the field generator places 0 to {len(KINDS)} "
                         f"(a house, a tree line, a pole)")
    doc = _field_document(base)
    room = inner_area(base).buffer(-r.edge_clearance)
    obstacles = []
    for kind in KINDS[:count]:
        for _ in range(attempts):
            if room.is_empty:
                break
            x0, y0, x1, y1 = room.bounds
            x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
            if kind == "house":
                entry = {"shape": "cuboid", "width": rng.uniform(r.house_side_min, r.house_side_max),
                         "length": rng.uniform(r.house_side_min, r.house_side_max), "height": r.house_height,
                         "heading": rng.uniform(0.0, math.pi)}
            elif kind == "tree line":
                entry = {"shape": "cuboid", "width": rng.uniform(r.tree_length_min, r.tree_length_max),
                         "length": r.tree_width, "height": r.tree_height, "heading": rng.uniform(0.0, math.pi)}
            else:
                entry = {"shape": "cylinder", "radius": r.pole_radius, "height": r.pole_height}
            entry.update(name=kind, x=float(x), y=float(y))
            trial = field_from_mapping({**doc, "obstacles": obstacles + [entry]}, base.origin)
            prints = obstacle_footprints(trial)
            if not room.contains(prints[-1]):
                continue
            if any(prints[-1].distance(p) < r.obstacle_gap for p in prints[:-1]):
                continue
            obstacles.append(entry)
            break
    placed = field_from_mapping({**doc, "obstacles": obstacles}, base.origin)
    return base.with_changes(obstacles=placed.obstacles, obstacle_names=placed.obstacle_names)


def _field_document(field: Field) -> dict:
    """A field document with ``field``'s boundary and spraying settings, without obstacles (to
    validate the drawn obstacles the way a field file's are)."""
    return {"name": field.name, "boundary": [list(p) for p in field.boundary], "payload": field.payload,
            "spraying": {"swath_width": field.spraying.swath_width, "headland_width": field.spraying.headland_width,
                         "height": field.spraying.height, "speed": field.spraying.speed}}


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


def paired_ratio(pairs: list[tuple[float, float]]) -> dict:
    """Geometric mean of a / b over the pairs with the 95 % Student t interval on the logarithms."""
    r = np.array([a / b for a, b in pairs if a is not None and b is not None and a > 0 and b > 0], float)
    if len(r) < 2:
        return {"n": int(len(r))}
    logs = np.log(r)
    half = float(scistats.t.ppf(0.975, len(r) - 1)) * float(logs.std(ddof=1)) / math.sqrt(len(r))
    return {"n": int(len(r)), "geometric_mean": math.exp(logs.mean()), "ci95": [math.exp(logs.mean() - half),
            math.exp(logs.mean() + half)], "improved_smaller": int(np.sum(r < 1.0)), "median": float(np.median(r))}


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
    parser.add_argument("--resume", nargs="+", default=["projection"], choices=["projection", "next_swath"])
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

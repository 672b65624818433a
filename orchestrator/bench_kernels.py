"""``eppo bench`` section ``kernels``: the paper run with compiled and with interpreted kernels.

Each variant runs in a fresh process (the kernels a process uses are fixed when it first
imports them, and the FMUs share the host's interpreter and module cache: design.md
section 11), so the variants are child processes taken round-robin, ``repeat`` times:

* ``compiled``: ``EPPO_KERNELS=compiled`` (the import fails rather than fall back);
* ``interpreted``: ``EPPO_KERNELS=interpreted``, the same FMU files;
* ``today`` (with ``--baseline-tree``): another source tree (a checkout of the main branch)
  and its FMUs (``--baseline-fmus``), in the same round-robin, so that "not slower than
  today" is a ratio measured in one run.

Each child runs engine (a) (the blocks in-process) and (b) (our master on the FMUs through
fmpy), alternating their order, after a 0.2 s warm-up flight of each (the process's one-time
costs are not the flight's), and reports wall and process CPU time per run (the CPU time
is the steadier figure on a shared machine). Each FMU file is extracted and its model description
parsed once per process (orchestrator/cosim/extraction.py): in the warm-up, not in the timed run
(``COUNTED`` says so in the report). The first repetition of ``compiled`` and of
``interpreted`` also saves every recorded signal, for the largest difference between the two
flights, and the compiled one times each block's ``do_step`` in (a) on the thread's CPU clock (the per-layer
profile; the clock itself costs about a microsecond per call).
"""
from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

#: Runs in the child: only ``orchestrator.bench``'s ``Setup``/``engine_call``, which the main
#: branch has too, so that a baseline tree runs the same script.
CHILD = r'''
import json, sys, time
args = json.loads(sys.argv[1])
from orchestrator.bench import Setup, engine_call
from fmus import build as _build
import numpy as np
setup = Setup(args["fmu_dir"], args.get("ssp", ""), args["stop"])
out = {"engines": {}}
layers = {}
if args.get("layers"):
    original = _build.slave_classes
    def timed_classes():
        classes = {}
        for name, cls in original().items():
            layers[name] = 0.0
            def do_step(self, t, h, _cls=cls, _name=name, _clock=time.thread_time):
                start = _clock()
                done = _cls.do_step(self, t, h)
                layers[_name] += _clock() - start
                return done
            classes[name] = type(name, (cls,), {"do_step": do_step})
        return classes
# warm-up: one short flight per engine first, so that the timed run has the process's one-time
# costs (imports inside the FMUs, pythonfmu's interpreter set-up, first extraction) behind it,
# as every run of a study but its worker's first has
for key in args["engines"]:
    engine_call(key, Setup(args["fmu_dir"], args.get("ssp", ""), 0.2))()
for key in args["engines"]:
    if args.get("layers") and key == "a":
        import orchestrator.bench as _bench
        _bench.slave_classes = timed_classes
    run = engine_call(key, setup)
    c0, w0 = time.process_time(), time.perf_counter()
    result = run()
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    if args.get("layers") and key == "a":
        _bench.slave_classes = original
        out["layers_s"] = dict(layers)
        out["layers_total_s"] = cpu
    else:
        out["engines"][key] = {"wall_s": wall, "cpu_s": cpu}
    if args.get("save") and key == "b":
        np.savez(args["save"], columns=np.array(result.columns), data=result.data, time=result.time)
try:
    from eppo_blocks import compiled
    out["kernels"] = compiled.status()
    out["messages"] = list(compiled.MESSAGES)
except ImportError:
    out["kernels"] = "no compiled-kernel support (a tree before design.md section 11)"
import eppo_blocks
out["eppo_blocks"] = eppo_blocks.__file__
print("KERNEL-BENCH " + json.dumps(out))
'''

VARIANTS = ("compiled", "interpreted")


def _child(tree: Path, env_mode: str | None, args: dict, timeout: float = 1800.0) -> dict:
    env = dict(os.environ)
    env.pop("EPPO_KERNELS", None)
    if env_mode is not None:
        env["EPPO_KERNELS"] = env_mode
    env["PYTHONPATH"] = str(tree)
    done = subprocess.run([sys.executable, "-c", CHILD, json.dumps(args)], cwd=tree, env=env,
                          capture_output=True, text=True, timeout=timeout)
    for line in done.stdout.splitlines():
        if line.startswith("KERNEL-BENCH "):
            return json.loads(line.removeprefix("KERNEL-BENCH "))
    raise RuntimeError(f"kernel bench child ({env_mode or 'baseline'} in {tree}) failed "
                       f"(rc {done.returncode}):\n{done.stderr[-3000:]}")


def flight_difference(a: Path, b: Path) -> dict:
    """Largest absolute difference between two saved flights, over every signal and time."""
    x, y = np.load(a), np.load(b)
    if list(x["columns"]) != list(y["columns"]) or x["data"].shape != y["data"].shape:
        return {"comparable": False, "shapes": [list(x["data"].shape), list(y["data"].shape)]}
    diff = np.abs(x["data"] - y["data"])
    finite = np.isfinite(diff)
    worst = int(np.argmax(np.where(finite, diff, -1.0)))
    row, col = divmod(worst, diff.shape[1])
    scale = np.maximum(np.abs(x["data"]), 1.0)
    return {"comparable": True, "max_abs": float(diff[finite].max()) if finite.any() else 0.0,
            "max_rel_to_max1": float((diff / scale)[finite].max()) if finite.any() else 0.0,
            "worst_signal": str(x["columns"][col]), "worst_time_s": float(x["time"][row]),
            "bit_for_bit": bool(np.array_equal(x["data"], y["data"])),
            "signals": int(diff.shape[1]), "rows": int(diff.shape[0])}


def bench_kernels(fmu_dir: Path, stop: float, n_steps: int, repeat: int, log=print, baseline_tree: Path | None = None,
                  baseline_fmus: Path | None = None, repo: Path | None = None) -> dict:
    """The ``kernels`` section of ``eppo bench`` (module docstring)."""
    repo = Path(repo or Path(__file__).resolve().parent.parent)
    variants: list[tuple[str, Path, str | None, Path]] = [(v, repo, v, Path(fmu_dir)) for v in VARIANTS]
    if baseline_tree is not None:
        base_fmus = Path(baseline_fmus or Path(baseline_tree) / "build" / "fmus")
        variants.append(("today", Path(baseline_tree), None, base_fmus))
        # the fallback against the fallback: "the interpreted kernels not slower" once today has compiled ones
        variants.append(("today interpreted", Path(baseline_tree), "interpreted", base_fmus))
    times: dict[str, dict[str, dict[str, list[float]]]] = {
        v[0]: {k: {"wall_s": [], "cpu_s": []} for k in ("a", "b")} for v in variants}
    info: dict[str, dict] = {}
    layers = None
    with tempfile.TemporaryDirectory(prefix="eppo_kernel_bench_") as tmp:
        saved = {}
        for r in range(repeat):
            for name, tree, env_mode, fmus in variants:
                args = {"fmu_dir": str(Path(fmus).resolve()), "stop": stop,
                        "engines": ["a", "b"] if r % 2 == 0 else ["b", "a"]}
                if r == 0 and name in VARIANTS:
                    saved[name] = str(Path(tmp) / f"{name}.npz")
                    args["save"] = saved[name]
                got = _child(tree, env_mode, args)
                info.setdefault(name, {"kernels": got.get("kernels"), "messages": got.get("messages"),
                                       "eppo_blocks": got.get("eppo_blocks")})
                for key, entry in got["engines"].items():
                    for what in ("wall_s", "cpu_s"):
                        times[name][key][what].append(entry[what])
                b = got["engines"]["b"]
                log(f"  {name} #{r + 1}: (a) {got['engines']['a']['wall_s']:.2f} s wall, "
                    f"{got['engines']['a']['cpu_s']:.2f} s CPU; (b) {b['wall_s']:.2f} s wall, {b['cpu_s']:.2f} s CPU")
        difference = flight_difference(Path(saved["compiled"]), Path(saved["interpreted"]))
        got = _child(repo, "compiled", {"fmu_dir": str(Path(fmu_dir).resolve()), "stop": stop, "engines": ["a"],
                                        "layers": True})
        layers = {"per_step_us": {k: v / n_steps * 1e6 for k, v in got["layers_s"].items()},
                  "total_per_step_us": got["layers_total_s"] / n_steps * 1e6}
        layers["per_step_us"]["master, value exchange, recording"] = (
            layers["total_per_step_us"] - sum(v for k, v in layers["per_step_us"].items()))
    summary = {}
    for name in times:
        summary[name] = {}
        for key in ("a", "b"):
            wall, cpu = times[name][key]["wall_s"], times[name][key]["cpu_s"]
            summary[name][key] = {"wall_s": wall, "cpu_s": cpu, "wall_median_s": statistics.median(wall),
                                  "cpu_median_s": statistics.median(cpu), "cpu_min_s": min(cpu),
                                  "x_real_time_wall": stop / statistics.median(wall),
                                  "x_real_time_cpu": stop / statistics.median(cpu),
                                  "us_per_step_cpu": statistics.median(cpu) / n_steps * 1e6}
    c, i = summary["compiled"], summary["interpreted"]
    ratios = {"fmu_x_real_time_compiled_cpu": c["b"]["x_real_time_cpu"],
              "fmu_x_real_time_compiled_wall": c["b"]["x_real_time_wall"],
              "fmu_x_real_time_interpreted_cpu": i["b"]["x_real_time_cpu"],
              "fmu_x_real_time_interpreted_wall": i["b"]["x_real_time_wall"],
              "compiled_speedup_fmu_cpu": i["b"]["cpu_median_s"] / c["b"]["cpu_median_s"],
              "fmu_over_blocks_compiled_cpu": c["b"]["cpu_median_s"] / c["a"]["cpu_median_s"],
              "fmu_over_blocks_compiled_wall": c["b"]["wall_median_s"] / c["a"]["wall_median_s"],
              "fmu_over_blocks_interpreted_cpu": i["b"]["cpu_median_s"] / i["a"]["cpu_median_s"]}
    if "today" in summary:
        t = summary["today"]
        ratios["fmu_today_x_real_time_cpu"] = t["b"]["x_real_time_cpu"]
        ratios["interpreted_over_today_fmu_cpu"] = i["b"]["cpu_median_s"] / t["b"]["cpu_median_s"]
        ratios["compiled_over_today_fmu_cpu"] = c["b"]["cpu_median_s"] / t["b"]["cpu_median_s"]
    if "today interpreted" in summary:
        ratios["interpreted_over_today_interpreted_fmu_cpu"] = (
            i["b"]["cpu_median_s"] / summary["today interpreted"]["b"]["cpu_median_s"])
    return {"variants": summary, "info": info, "difference_compiled_interpreted": difference,
            "layers_compiled_blocks": layers, "ratios": ratios, "repeat": repeat, "simulated_s": stop,
            "n_steps": n_steps}


#: what a timed run of (b) includes and what it does not (design.md section 11)
COUNTED = ("Counted per run of (b): reading the system, instantiating each FMU (pythonfmu executes its script "
           "again), start values, initialisation, the flight, freeing the instances; not counted: unzipping each "
           "FMU file and parsing its modelDescription.xml, done once per process for an unchanged file (in the "
           "warm-up flight here, in a study by each worker's first run).")


def format_kernels(section: dict, projection: dict | None = None) -> list[str]:
    """Text lines of the kernels section (for the bench's report)."""
    lines = ["Kernels, compiled vs interpreted (fresh process per run, round-robin; CPU = the child's process time):",
             "| variant | (a) blocks CPU s | (b) FMUs CPU s | (b) wall s | (b) x real time (CPU) | (b) us/step (CPU) | (b)/(a) CPU |",
             "|---|---|---|---|---|---|---|"]
    lines.insert(1, COUNTED)
    for name, v in section["variants"].items():
        lines.append(f"| {name} | {v['a']['cpu_median_s']:.2f} | {v['b']['cpu_median_s']:.2f} | "
                     f"{v['b']['wall_median_s']:.2f} | {v['b']['x_real_time_cpu']:.0f} | {v['b']['us_per_step_cpu']:.0f} | "
                     f"{v['b']['cpu_median_s'] / v['a']['cpu_median_s']:.2f} |")
    d = section["difference_compiled_interpreted"]
    if d.get("comparable"):
        lines.append(f"Compiled vs interpreted flight (b): largest difference {d['max_abs']:.3g} "
                     f"({d['worst_signal']} at t = {d['worst_time_s']:g} s) over {d['signals']} signals x {d['rows']} rows; "
                     f"bit for bit: {'yes' if d['bit_for_bit'] else 'no'}")
    else:
        lines.append(f"Compiled vs interpreted flights not comparable: {d}")
    lay = section.get("layers_compiled_blocks")
    if lay:
        parts = ", ".join(f"{k} {v:.1f}" for k, v in lay["per_step_us"].items())
        lines.append(f"Per layer, compiled, blocks engine (us per step, CPU time): {parts}; total {lay['total_per_step_us']:.1f}")
    if projection:
        wall = projection.get("here_measured_wall_h")
        lines.append(f"A {projection['runs']}-run study of paper flights ({projection['per_run_cpu_s']:.2f} s CPU per run, "
                     f"compiled): {projection['here_h']:.2f} h here on 2 cores, {projection['cluster_h']:.2f} h on "
                     f"{projection['cluster_cores']} Dask cores (CPU time, 2-worker efficiency {projection['efficiency']:.2f})"
                     + (f"; {wall:.1f} h at this run's measured 2-worker throughput and load" if wall else ""))
    return lines


STUDY_RUNS = 10_000
CLUSTER_CORES = 64


def projection(section: dict, batch: dict) -> dict:
    """A 10 000-run study of paper-length flights, from the measured per-run cost (compiled (b)).

    On CPU time (what the machine's other work does not change): here, 2 workers at the
    per-run CPU time times the process pool's 2-worker efficiency on CPU time (speed-up / 2,
    start-up and contention included); a 64-core Dask cluster, 64 workers at this machine's
    per-run CPU time and the same efficiency (the scheduler's per-task overhead, milliseconds
    against seconds per run, neglected). Also the wall time this run's measured 2-worker
    throughput gives, at this run's load."""
    per_run = section["variants"]["compiled"]["b"]["cpu_median_s"]
    out = {"runs": STUDY_RUNS, "per_run_cpu_s": per_run, "simulated_s_per_run": section["simulated_s"]}
    pool = batch.get("process_pool", {})
    efficiency = 1.0
    if pool.get("status") == "ok":
        efficiency = min(1.0, pool.get("speedup_2_over_1_cpu", 2.0) / 2.0)
        out["here_measured_wall_h"] = STUDY_RUNS / pool["2"]["runs_per_minute"] / 60.0
    out["efficiency"] = efficiency
    out["here_h"] = STUDY_RUNS * per_run / (2.0 * efficiency) / 3600.0
    out["cluster_cores"] = CLUSTER_CORES
    out["cluster_h"] = STUDY_RUNS * per_run / (CLUSTER_CORES * efficiency) / 3600.0
    return out


def kernel_targets(section: dict, batch: dict) -> list[dict]:
    """The targets of design.md section 11 with the figures of this run."""
    r, d = section["ratios"], section["difference_compiled_interpreted"]
    rows = [("(b) compiled x real time at least 300 (CPU time)", r["fmu_x_real_time_compiled_cpu"], 300.0, "min"),
            ("(b) compiled x real time at least 300 (wall)", r["fmu_x_real_time_compiled_wall"], 300.0, "min"),
            ("compiled vs interpreted flight, largest difference at most 1e-9", d.get("max_abs"), 1e-9, "max"),
            ("(b) / (a) with compiled kernels at most 1.3 (CPU time)", r["fmu_over_blocks_compiled_cpu"], 1.3, "max")]
    if "interpreted_over_today_fmu_cpu" in r:
        rows.append(("(b) interpreted / today's (b) at most 1 (CPU time)", r["interpreted_over_today_fmu_cpu"], 1.0, "max"))
    if "interpreted_over_today_interpreted_fmu_cpu" in r:
        rows.append(("(b) interpreted / today's interpreted (b) at most 1 (CPU time)",
                     r["interpreted_over_today_interpreted_fmu_cpu"], 1.0, "max"))
    for kind in ("process_pool", "dask"):
        entry = batch.get(kind, {})
        if entry.get("status") == "ok":
            rows.append((f"2 workers / 1 worker at least 1.8 ({kind.replace('_', ' ')}, CPU time)",
                         entry.get("speedup_2_over_1_cpu"), 1.8, "min"))
    out = []
    for name, measured, limit, kind in rows:
        met = None if measured is None else bool(measured >= limit if kind == "min" else measured <= limit)
        out.append({"target": name, "measured": measured, "limit": limit, "met": met})
    return out

"""``eppo bench``: what one paper run costs, on our engines and on three others.

The paper run: 380 s simulated (design.md section 6), improved field, 10 kg payload, the
scenario's step (0.02 s), recorded every 0.1 s. It goes, in one process and on the same FMU
files (built afresh into ``OUT/fmus`` from the current sources), through

====  ===================  ==============================================================
key   engine               what runs
====  ===================  ==============================================================
a     ``blocks``           our FMU classes in-process under our master (no FMI): the floor
b     ``fmu``              our master on the FMUs through fmpy, Gauss-Seidel (the default)
b_j   ``fmu_jacobi``       the same, Jacobi: the master the other engines have
c     ``fmpy_ssp``         ``fmpy.ssp.simulate_ssp`` on the SSP of the system
d     ``ecospy``           Vico/ecos in process
e     ``libcosim``         the Open Simulation Platform's libcosim in process
====  ===================  ==============================================================

(c)-(e) run the SSP that :func:`~orchestrator.cosim.ssp.write_ssp` writes for the system, at the
same step, recording the plant's position at every step (they have no decimation); (a)-(b_j)
record all 45 connected and probed signals every 5 steps. Each engine first runs once in a
fresh process (its peak memory: the high-water mark of the resident set, and how much the run
added to it; an engine that crashes there is reported and not timed), then ``repeat`` times
in this process, round-robin over the engines (a slow spell of the shared machine then falls
on all of them), so that the ratios are comparable. Figures per engine: wall time (median,
min, max over the repetitions, from the call that loads the FMUs to the results; each FMU file
is unzipped and its model description parsed once per process, so in this process's first
repetition only, which also has the first imports: orchestrator/cosim/extraction.py), real-time
factor (simulated / wall), microseconds per macro step (wall / steps), ratio of the median
to (a)'s; and, less sensitive to the other work on a shared machine, the ratios of the
minima and of the process CPU times (this process's, all its threads; the FMUs run in it).

Also measured:

- **batch throughput**: the paper's four runs (both fields, both payloads; engine b) under
  4 random light winds each (16 runs, so that the pool's start-up is a small part, as in a
  real study; 4 with ``--quick``) through ``eppo batch``'s runner with 1 and with 2 workers, on its local process pool and
  on a Dask LocalCluster of worker processes; runs per minute and the speed-up of 2 workers
  over 1 on wall time and on the workers' CPU time;
- **cost against simulated duration**: engine (b) at 1/8, 1/4, 1/2 and all of the horizon;
- **cost against the number of obstacles**: engine (b) with 0, 4, 8, 16 and 32 obstacles
  (the commander's maximum) placed alongside the route, alternately left and right, beyond
  the field's reach (so the flight is the same and only the work per obstacle grows), over
  95 s; the master's loop per step (the FMUs' loading, the same for every count, left out);

each point the minimum of ``repeat`` runs taken round-robin, with a least-squares line, its
slope and intercept and the largest deviation of a point from it. The machine is shared and
the figures are noisy: compare ratios measured in one run. ``bench.json`` has every figure,
``bench.md`` the tables of the README's Performance section, ``--profile`` adds
``profile.txt`` (cProfile of one run of (b)).
``--quick`` shortens every horizon (a 40 s paper run) for a smoke test.

- **kernels** (:mod:`orchestrator.bench_kernels`): engines (a) and (b) with the compiled and
  with the interpreted kernels (and, with ``--baseline-tree``, another source tree's: today's
  main), one fresh process per run, round-robin; the largest difference between the compiled
  and the interpreted flight; the compiled blocks' time per layer; the projection of a
  10 000-run study (design.md section 11). The other sections run the kernels this process
  loaded (compiled after ``eppo build``, unless ``EPPO_KERNELS=interpreted``); ``bench.json``
  says which (``kernels_in_this_process``).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing
import os
import platform
import resource
import shutil
import statistics
import sys
import time as wallclock
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from fmus.build import slave_classes
from orchestrator.flight.system import PLANT, scenario_system
from orchestrator.cosim.system import System
from eppo_blocks import defaults

DEFAULT_REPEAT = 3
QUICK_STOP = 40.0                      # s: about a tenth of the paper run (a multiple of 8 steps)
DURATION_FRACTIONS = (0.125, 0.25, 0.5, 1.0)
OBSTACLE_COUNTS = (0, 4, 8, 16, 32)
OBSTACLE_HORIZON = 95.0                # s simulated per obstacle-count point (quick: 9.5 s)
OBSTACLE_MARGIN = 20.0                 # m beyond the field's reach
SECTIONS = ("engines", "memory", "kernels", "batch", "dask", "scaling", "fmi3")
EXTERNAL_OUTPUTS = (f"{PLANT}.x", f"{PLANT}.y", f"{PLANT}.h")

ENGINES = {
    "a": ("blocks", "blocks engine: our FMU classes in-process, our master (Gauss-Seidel)"),
    "b": ("fmu", "our master on the FMUs through fmpy (Gauss-Seidel)"),
    "b_j": ("fmu_jacobi", "our master on the FMUs through fmpy (Jacobi, like c-e)"),
    "c": ("fmpy_ssp", "fmpy.ssp.simulate_ssp on the SSP (Jacobi)"),
    "d": ("ecospy", "Vico/ecos (ecospy) on the SSP (Jacobi)"),
    "e": ("libcosim", "libcosim (libcosimpy) on the SSP (Jacobi)"),
}


# -- what is run -------------------------------------------------------------------------------

@dataclass(frozen=True)
class Setup:
    """Everything an engine run needs; picklable, so that a fresh process can rebuild it."""
    fmu_dir: str
    ssp_path: str
    stop_time: float
    scenario_path: str | None = None

    def scenario(self):
        from eppo_blocks.scenario import load_scenario
        from models import model_path
        scenario = load_scenario(self.scenario_path or model_path("scenario_paper"))
        return scenario.with_changes(stop_time=self.stop_time)

    def system(self, method: str = "gauss-seidel", scenario=None) -> System:
        return scenario_system(scenario or self.scenario(), self.fmu_dir, method=method)


def engine_call(key: str, setup: Setup) -> Callable[[], object]:
    """A function running engine ``key`` once on ``setup`` (everything from loading the FMUs)."""
    name = ENGINES[key][0]
    if name == "blocks":
        from orchestrator.cosim.blocks_engine import simulate_blocks
        system, classes = setup.system(), slave_classes()
        return lambda: simulate_blocks(system, classes)
    if name in ("fmu", "fmu_jacobi"):
        from orchestrator.cosim.fmu_engine import simulate_fmus
        system = setup.system("jacobi" if name == "fmu_jacobi" else "gauss-seidel")
        return lambda: simulate_fmus(system)
    from orchestrator import interop
    interop.check_engine(name)
    runner = interop.RUNNERS[name]
    step = setup.system().step
    return lambda: runner(setup.ssp_path, step, setup.stop_time, list(EXTERNAL_OUTPUTS))


def final_position(result) -> list[float]:
    """The plant's last (x, y, h) of a run's result (our Results or an interop signal dict)."""
    return [float(result[c][-1]) for c in EXTERNAL_OUTPUTS]


def prepare(out: Path, stop_time: float, fmu_dir: Path | None = None, scenario_path: str | None = None) -> Setup:
    """Build the FMUs into ``out/fmus`` (unless ``fmu_dir`` is given) and write the SSP (Jacobi)."""
    from fmus.build import build_all
    from orchestrator.cosim.interface import interface_from_fmu
    from orchestrator.cosim.ssp import write_ssp
    if fmu_dir is None:
        fmu_dir = out / "fmus"
        build_all(fmu_dir, log=lambda *_: None)
    setup = Setup(str(fmu_dir), str(out / "paper.ssp"), stop_time, scenario_path)
    system = setup.system("jacobi")
    interfaces = {c.name: interface_from_fmu(c.source) for c in system.components}
    write_ssp(system, interfaces, setup.ssp_path)
    return setup


# -- timing ------------------------------------------------------------------------------------

def wall_summary(walls: Sequence[float], simulated: float, n_steps: int) -> dict:
    median = statistics.median(walls)
    return {"wall_s": {"median": median, "min": min(walls), "max": max(walls), "all": list(walls)},
            "real_time_factor": simulated / median, "us_per_step": median / n_steps * 1e6}


def bench_engines(setup: Setup, keys: Sequence[str], repeat: int, memory: dict[str, dict], log) -> dict:
    """Time every engine of ``keys`` ``repeat`` times in this process (module docstring), the
    repetitions round-robin over the engines so that a slow spell of the shared machine does
    not fall on one engine only."""
    system = setup.system()
    simulated, n_steps = system.stop_time - system.start_time, system.n_steps
    out: dict[str, dict] = {}
    calls: dict[str, Callable[[], object]] = {}
    for key in keys:
        name, label = ENGINES[key]
        out[key] = {"engine": name, "label": label, **memory.get(key, {})}
        if out[key].get("status", "ok") != "ok":
            log(f"  ({key}) {name}: {out[key]['status']}")
            continue
        try:
            calls[key] = engine_call(key, setup)
        except Exception as exc:                      # noqa: BLE001 - an unavailable engine is a figure too
            out[key]["status"] = f"unavailable: {exc}"
            log(f"  ({key}) {name}: unavailable: {exc}")
    walls: dict[str, list[float]] = {key: [] for key in calls}
    cpus: dict[str, list[float]] = {key: [] for key in calls}
    results: dict[str, object] = {}
    for _ in range(repeat):
        for key, call in calls.items():
            started, cpu = wallclock.perf_counter(), wallclock.process_time()
            results[key] = call()
            walls[key].append(wallclock.perf_counter() - started)
            cpus[key].append(wallclock.process_time() - cpu)
    for key in calls:
        out[key].update(status="ok", **wall_summary(walls[key], simulated, n_steps),
                        cpu_s={"median": statistics.median(cpus[key]), "min": min(cpus[key]),
                               "max": max(cpus[key]), "all": cpus[key]},
                        final_position_m=final_position(results[key]))
        log(f"  ({key}) {ENGINES[key][0]}: median {statistics.median(walls[key]):.3f} s over {repeat}")
    a = out.get("a", {})
    for entry in out.values():
        if "wall_s" in a and "wall_s" in entry:
            entry["ratio_to_a"] = entry["wall_s"]["median"] / a["wall_s"]["median"]
            entry["ratio_to_a_of_min"] = entry["wall_s"]["min"] / a["wall_s"]["min"]
            entry["ratio_to_a_cpu"] = entry["cpu_s"]["median"] / a["cpu_s"]["median"]
    return out


# -- peak memory in a fresh process ----------------------------------------------------------------

def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0       # Linux: kB


def _memory_child(key: str, setup: Setup, queue) -> None:
    call = engine_call(key, setup)
    before = _rss_mb()
    call()
    queue.put({"peak_rss_mb": _rss_mb(), "rss_before_run_mb": before})


def measure_memory(key: str, setup: Setup, timeout: float = 900.0) -> dict:
    """One run of engine ``key`` in a fresh (spawned) process: peak RSS and what the run added.

    A crash or an exception there gives ``status`` with the reason (and the engine is not timed)."""
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_memory_child, args=(key, setup, queue))
    proc.start()
    proc.join(timeout)
    if proc.is_alive():
        proc.kill()
        proc.join()
        return {"status": f"no result after {timeout:g} s in a fresh process"}
    if proc.exitcode != 0 or queue.empty():
        return {"status": f"failed in a fresh process (exit code {proc.exitcode}; see its stderr above)"}
    got = queue.get()
    return {"status": "ok", "peak_rss_mb": got["peak_rss_mb"],
            "rss_added_by_run_mb": got["peak_rss_mb"] - got["rss_before_run_mb"]}


# -- batch throughput --------------------------------------------------------------------------------

BATCH_GRID = {"method": ["improved", "traditional"], "payload": list(defaults.PAPER_PAYLOADS)}
#: Monte-Carlo samples of the batch study, each flown at the 4 grid points: 16 runs, so that each of
#: 2 workers flies 8 and the pool's start-up (the workers' imports, the first FMU extraction) is
#: a small part of the study, as in a real one (with 4 runs it dominated: 1.45 wall, 1.60 CPU).
BATCH_SAMPLES = 4
BATCH_SEED = 20160243
#: a light random constant wind per sample (m/s): flights of the paper run's cost, not four copies
BATCH_WIND_MAX = 1.0


def batch_study(setup: Setup, folder: Path, name: str, samples: int = BATCH_SAMPLES):
    """The paper's four grid points (both fields x both payloads) times ``samples`` random light
    winds over the bench's horizon, as an ``eppo batch`` study file in ``folder``, without traces."""
    from orchestrator.studies.batch.study import load_study
    scenario = setup.scenario_path or "scenario_paper"
    grid = "\n".join(f"{key} = {json.dumps(values)}" for key, values in BATCH_GRID.items())
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.toml"
    path.write_text(f"# written by eppo bench\nname = {json.dumps(name)}\nscenario = {json.dumps(scenario)}\n"
                    f"seed = {BATCH_SEED}\n\n[set]\nstop_time = {setup.stop_time!r}\n\n[grid]\n{grid}\n\n"
                    f"[random]\nsamples = {int(samples)}\n\n[random.wind]\n"
                    f"speed = {{ dist = \"uniform\", low = 0.0, high = {BATCH_WIND_MAX!r} }}\n\n"
                    f"[output]\ntraces = false\n")
    return load_study(path)


def bench_batch_runner(setup: Setup, out: Path, workers: int, dask: bool, samples: int = BATCH_SAMPLES) -> dict:
    """The study's runs (:func:`batch_study`) through ``eppo batch``'s runner (orchestrator/studies/batch/run.py): its local
    process pool of ``workers`` or a Dask LocalCluster of ``workers`` processes (one thread
    each, started before the clock runs). The wall time is the runner's own (pool start-up
    and the workers' first imports included, as a user sees them). The missions' obstacle-free
    reference flights are left out (``free_times=False``): they would add 8 flights three times
    as long to the workers' CPU time, which the runner's wall time does not count."""
    from orchestrator.studies.batch.run import run_batch
    name = f"{'dask' if dask else 'pool'}_{workers}"
    study = batch_study(setup, out / "batch", name, samples)
    folder = out / "batch" / name
    shutil.rmtree(folder, ignore_errors=True)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)      # the workers' CPU time, once they end
    with open(os.devnull, "w") as quiet:
        if dask:
            from dask.distributed import LocalCluster
            with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                              silence_logs=40) as cluster:
                result = run_batch(study, folder, scheduler=cluster.scheduler_address, fmu_dir=setup.fmu_dir,
                                   log=lambda *_: None, progress_stream=quiet, report=False, free_times=False)
        else:
            result = run_batch(study, folder, workers=workers, fmu_dir=setup.fmu_dir, log=lambda *_: None,
                               progress_stream=quiet, report=False, free_times=False)
    failed = _failed_rows(folder)
    ended = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (ended.ru_utime - children.ru_utime) + (ended.ru_stime - children.ru_stime)
    return {"workers": workers, "runs": result.ran, "wall_s": result.wall_s,
            "runs_per_minute": result.ran / result.wall_s * 60.0, "failed_runs": failed,
            "executor": result.executor, "workers_cpu_s": cpu, "workers_cpu_s_per_run": cpu / max(1, result.ran)}


def _failed_rows(folder: Path) -> int:
    import csv
    path = folder / "results.csv"
    if not path.is_file():
        return -1
    with path.open(newline="") as handle:
        return sum(1 for row in csv.DictReader(handle) if row.get("status") != "ok")


def bench_batch(setup: Setup, out: Path, use_dask: bool, log, samples: int = BATCH_SAMPLES) -> dict:
    """Runs per minute with 1 and 2 workers, process pool and Dask (module docstring)."""
    result: dict = {"engine": "fmu (b), eppo batch's runner",
                    "study": f"the paper's 4 grid points ({', '.join(BATCH_GRID)}) x {samples} random light winds "
                             f"(up to {BATCH_WIND_MAX:g} m/s): {4 * samples} runs"}
    for kind, dask in (("process_pool", False), ("dask", True)):
        if dask and not use_dask:
            result[kind] = {"status": "skipped"}
            continue
        try:
            entry: dict = {str(w): bench_batch_runner(setup, out, w, dask, samples) for w in (1, 2)}
        except ImportError as exc:
            result[kind] = {"status": f"not measured: {exc}"}
            log(f"  {kind}: not measured ({exc})")
            continue
        entry["speedup_2_over_1"] = entry["2"]["runs_per_minute"] / entry["1"]["runs_per_minute"]
        # CPU-time basis: the speed-up 2 workers give when each has a core (other jobs on the
        # machine lengthen the wall time, not the CPU time; contention between the workers does both)
        if entry["2"]["workers_cpu_s_per_run"] > 0.0:
            entry["speedup_2_over_1_cpu"] = 2.0 * entry["1"]["workers_cpu_s_per_run"] / entry["2"]["workers_cpu_s_per_run"]
        entry["status"] = "ok"
        result[kind] = entry
        log(f"  {kind}: {entry['1']['runs_per_minute']:.1f} runs/min with 1 worker, "
            f"{entry['2']['runs_per_minute']:.1f} with 2 (x{entry['speedup_2_over_1']:.2f} wall, "
            f"x{entry.get('speedup_2_over_1_cpu', math.nan):.2f} on CPU time)")
    return result


# -- scaling ------------------------------------------------------------------------------------------

def linear_fit(x: Sequence[float], y: Sequence[float]) -> dict:
    """Least-squares line y = intercept + slope x and the largest relative deviation of a point."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    slope, intercept = np.polyfit(x, y, 1)
    fitted = intercept + slope * x
    return {"slope": float(slope), "intercept": float(intercept),
            "max_relative_deviation": float(np.max(np.abs(y - fitted) / np.abs(fitted)))}


def obstacles_beside_route(scenario, count: int):
    """``count`` obstacles spaced evenly along the route's first segment, alternately left and
    right of it at a distance that keeps them beyond the field's reach (shapes cycle through
    cylinder, cone, small cuboid)."""
    from eppo_blocks.commander.obstacles import SHAPE_CONE, SHAPE_CUBOID, SHAPE_CYLINDER, Obstacle
    (x0, y0), (x1, y1) = scenario.route[0], scenario.route[1]
    length = math.hypot(x1 - x0, y1 - y0)
    ux, uy = (x1 - x0) / length, (y1 - y0) / length
    footprint = 10.0                        # m: the largest minimum-safety radius of the shapes below
    offset = footprint + scenario.field.rho0 + OBSTACLE_MARGIN
    shapes = (Obstacle(SHAPE_CYLINDER, 0.0, 0.0, 15.0, radius=3.0),
              Obstacle(SHAPE_CONE, 0.0, 0.0, 6.0, alpha=math.radians(45.0)),
              Obstacle(SHAPE_CUBOID, 0.0, 0.0, 10.0, width=10.0, length=10.0))
    obstacles = []
    for i in range(count):
        s = length * (i + 1) / (count + 1)
        side = 1.0 if i % 2 == 0 else -1.0
        x = x0 + s * ux - side * offset * uy
        y = y0 + s * uy + side * offset * ux
        obstacles.append(dataclasses.replace(shapes[i % 3], x=x, y=y))
    return tuple(obstacles), tuple(f"beside the route {i}" for i in range(count))


def bench_scaling(setup: Setup, repeat: int, quick: bool, log) -> dict:
    """Engine (b) against simulated duration and against the number of obstacles.

    Each point is the minimum over ``repeat`` runs, taken round-robin over the points (a slow
    spell of the shared machine then hits every point alike rather than one), after one
    warm-up run that is not counted."""
    from orchestrator.cosim.fmu_engine import simulate_fmus
    base = setup.scenario()
    durations = []
    for fraction in DURATION_FRACTIONS:
        stop = round(setup.stop_time * fraction / base.step) * base.step
        durations.append(setup.system(scenario=base.with_changes(stop_time=stop)))
    horizon = OBSTACLE_HORIZON / 10.0 if quick else OBSTACLE_HORIZON
    crowds = []
    for count in OBSTACLE_COUNTS:
        obstacles, names = obstacles_beside_route(base, count)
        crowds.append(setup.system(scenario=base.with_changes(stop_time=horizon, obstacles=obstacles,
                                                              obstacle_names=names)))
    simulate_fmus(crowds[0])                                   # warm-up
    walls = {i: [] for i in range(len(durations))}
    loops = {i: [] for i in range(len(crowds))}
    for _ in range(repeat):
        for i, system in enumerate(durations):
            started = wallclock.perf_counter()
            simulate_fmus(system)
            walls[i].append(wallclock.perf_counter() - started)
        for i, system in enumerate(crowds):
            loops[i].append(simulate_fmus(system).wall_time_s)
    duration_points = [{"simulated_s": system.stop_time, "n_steps": system.n_steps, "wall_s": min(walls[i])}
                       for i, system in enumerate(durations)]
    obstacle_points = [{"obstacles": count, "simulated_s": horizon, "n_steps": system.n_steps,
                        "loop_wall_s": min(loops[i]), "us_per_step": min(loops[i]) / system.n_steps * 1e6}
                       for i, (count, system) in enumerate(zip(OBSTACLE_COUNTS, crowds))]
    duration_fit = linear_fit([p["simulated_s"] for p in duration_points], [p["wall_s"] for p in duration_points])
    obstacle_fit = linear_fit([p["obstacles"] for p in obstacle_points], [p["us_per_step"] for p in obstacle_points])
    log(f"  duration: {duration_fit['slope'] * base.step * 1e6:.1f} us per step + {duration_fit['intercept']:.3f} s, "
        f"worst deviation {duration_fit['max_relative_deviation']:.1%}")
    log(f"  obstacles: {obstacle_fit['slope']:.2f} us per step per obstacle + {obstacle_fit['intercept']:.1f} us, "
        f"worst deviation {obstacle_fit['max_relative_deviation']:.1%}")
    return {"engine": "fmu (b)", "statistic": f"min of {repeat}, round-robin",
            "duration": {"points": duration_points, "fit_wall_s_vs_simulated_s": duration_fit,
                         "us_per_step_from_slope": duration_fit["slope"] * base.step * 1e6},
            "obstacles": {"placement": "beside the route, beyond the field's reach",
                          "measured": "the master's loop (initialisation to last step, without loading the FMUs)",
                          "points": obstacle_points, "fit_us_per_step_vs_obstacles": obstacle_fit}}


# -- the whole benchmark ----------------------------------------------------------------------------

def machine() -> dict:
    import fmpy
    import pythonfmu
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "logical_cpus": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version(), "numpy": np.__version__, "fmpy": fmpy.__version__,
            "pythonfmu": pythonfmu.__version__,
            "load_average_at_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None}


def targets(engines: dict, batch: dict) -> list[dict]:
    """The performance targets with the measured figures (``met`` None when a figure is missing)."""
    def median(key):
        return engines.get(key, {}).get("wall_s", {}).get("median")
    b = median("b")
    out = [("(b) x real time at least 100", engines.get("b", {}).get("real_time_factor"), 100.0, "min"),
           ("(b) / (a) at most 1.3", engines.get("b", {}).get("ratio_to_a"), 1.3, "max")]
    for key in ("c", "d", "e"):
        other = median(key)
        out.append((f"(b) / ({key}) {ENGINES[key][0]} below 1", (b / other) if (b and other) else None, 1.0, "below"))
    for kind in ("process_pool", "dask"):
        out.append((f"2 workers / 1 worker throughput at least 1.8 ({kind.replace('_', ' ')})",
                    batch.get(kind, {}).get("speedup_2_over_1"), 1.8, "min"))
    rows = []
    for name, measured, limit, kind in out:
        met = None
        if measured is not None:
            met = bool(measured >= limit if kind == "min" else measured <= limit if kind == "max" else measured < limit)
        rows.append({"target": name, "measured": measured, "limit": limit, "met": met})
    return rows


def run_bench(out: Path, *, repeat: int = DEFAULT_REPEAT, quick: bool = False, fmu_dir: Path | None = None,
              skip: Sequence[str] = (), engines: Sequence[str] | None = None, profile: bool = False,
              log=print, baseline_tree: Path | None = None, baseline_fmus: Path | None = None) -> dict:
    """Run the benchmark, write ``out/bench.json`` and ``out/bench.md`` (and ``out/profile.txt``
    with ``profile``)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stop = QUICK_STOP if quick else None
    from eppo_blocks.scenario import load_scenario
    from models import model_path
    scenario = load_scenario(model_path("scenario_paper"))
    stop = stop or scenario.stop_time
    started = wallclock.perf_counter()
    setup = prepare(out, stop, fmu_dir)
    system = setup.system()
    keys = list(engines or ENGINES)
    report: dict = {"machine": machine(), "argv": list(sys.argv),
                    "run": {"scenario": scenario.name, "apf": scenario.method, "payload": str(scenario.payload),
                            "step_s": system.step, "simulated_s": stop, "n_steps": system.n_steps,
                            "record_interval_s": system.record_interval, "repeat": repeat, "quick": quick},
                    "note": "2-core machine shared with other work: absolute figures are noisy, compare the "
                            "ratios of one run"}
    memory: dict[str, dict] = {}
    if "memory" not in skip and "engines" not in skip:
        log("peak memory (one run per engine in a fresh process):")
        for key in keys:
            memory[key] = measure_memory(key, setup) if _available(key) else {"status": _unavailable(key)}
            log(f"  ({key}) {ENGINES[key][0]}: {memory[key]}")
    if "engines" not in skip:
        log(f"engines ({repeat} repetitions each, this process):")
        report["engines"] = bench_engines(setup, keys, repeat, memory, log)
    if "kernels" not in skip:
        from orchestrator.bench_kernels import bench_kernels
        log(f"kernels, compiled vs interpreted ({repeat} repetitions, a fresh process each):")
        report["kernels"] = bench_kernels(Path(setup.fmu_dir), stop, system.n_steps, repeat, log,
                                          baseline_tree=baseline_tree, baseline_fmus=baseline_fmus)
    if "batch" not in skip:
        log("batch throughput:")
        report["batch"] = bench_batch(setup, out, "dask" not in skip, log, 1 if quick else BATCH_SAMPLES)
    if "scaling" not in skip:
        log("scaling:")
        report["scaling"] = bench_scaling(setup, repeat, quick, log)
    if profile:
        report["profile"] = str(write_profile(setup, out / "profile.txt"))
    report["targets"] = targets(report.get("engines", {}), report.get("batch", {}))
    if "kernels" in report:
        from orchestrator.bench_kernels import kernel_targets, projection
        report["projection_10000_runs"] = projection(report["kernels"], report.get("batch", {}))
        report["targets"] += kernel_targets(report["kernels"], report.get("batch", {}))
    if "fmi3" not in skip:                         # FMI 3.0 against FMI 2.0: orchestrator/bench_fmi3.py
        from orchestrator.bench_fmi3 import bench_editions
        log("FMI editions:")
        report["fmi3"] = bench_editions(Path(setup.fmu_dir), stop, repeat, log=lambda text: log(text))
        report["targets"].append(report["fmi3"]["target"])
    report["machine"]["load_average_at_end"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    from eppo_blocks import compiled            # which kernels sections (a)-(e) ran here (design.md section 11)
    report["kernels_in_this_process"] = compiled.status()
    report["bench_wall_s"] = wallclock.perf_counter() - started
    path = out / "bench.json"
    path.write_text(json.dumps(report, indent=2) + "\n")
    (out / "bench.md").write_text(markdown_report(report))
    log(format_report(report))
    log(f"wrote {path}")
    return report


def _available(key: str) -> bool:
    return _unavailable(key) is None


def _unavailable(key: str) -> str | None:
    name = ENGINES[key][0]
    if name in ("blocks", "fmu", "fmu_jacobi"):
        return None
    from orchestrator import interop
    try:
        interop.check_engine(name)
    except interop.EngineUnavailable as exc:
        return f"unavailable: {exc}"
    return None


def write_profile(setup: Setup, path: Path, top: int = 30) -> Path:
    """cProfile of one run of (b): pythonfmu calls back into this interpreter, so the FMUs'
    Python code shows up too. The top ``top`` functions by own time and by cumulative time."""
    import cProfile
    import io
    import pstats
    from orchestrator.cosim.fmu_engine import simulate_fmus
    system = setup.system()
    profiler = cProfile.Profile()
    profiler.enable()
    simulate_fmus(system)
    profiler.disable()
    text = io.StringIO()
    stats = pstats.Stats(profiler, stream=text)
    stats.sort_stats("tottime").print_stats(top)
    stats.sort_stats("cumulative").print_stats(top)
    path.write_text(text.getvalue())
    return path


def format_report(report: dict) -> str:
    """The figures as a plain-text table (what the README's Performance section shows)."""
    lines = []
    engines = report.get("engines", {})
    if engines:
        run = report["run"]
        lines.append(f"paper run: {run['simulated_s']:g} s simulated, {run['n_steps']} steps of {run['step_s']:g} s, "
                     f"{run['repeat']} repetitions")
        lines.append(f"{'':5}{'engine':11} {'median s':>9} {'min s':>7} {'max s':>7} {'x real time':>11} "
                     f"{'us/step':>8} {'/ (a)':>6} {'min/(a)':>7} {'cpu/(a)':>7} {'peak MB':>8}")
        for key, e in engines.items():
            if "wall_s" not in e:
                lines.append(f"{'(' + key + ')':5}{e['engine']:11} {e.get('status', '')}")
                continue
            w = e["wall_s"]
            peak = f"{e['peak_rss_mb']:.0f}" if "peak_rss_mb" in e else "-"
            lines.append(f"{'(' + key + ')':5}{e['engine']:11} {w['median']:9.3f} {w['min']:7.3f} {w['max']:7.3f} "
                         f"{e['real_time_factor']:11.1f} {e['us_per_step']:8.1f} {e.get('ratio_to_a', math.nan):6.2f} "
                         f"{e.get('ratio_to_a_of_min', math.nan):7.2f} {e.get('ratio_to_a_cpu', math.nan):7.2f} {peak:>8}")
    batch = report.get("batch", {})
    for kind in ("process_pool", "dask"):
        entry = batch.get(kind, {})
        if entry.get("status") == "ok":
            lines.append(f"{kind}: {entry['1']['runs_per_minute']:.1f} runs/min (1 worker), "
                         f"{entry['2']['runs_per_minute']:.1f} (2 workers), x{entry['speedup_2_over_1']:.2f} wall, "
                         f"x{entry.get('speedup_2_over_1_cpu', math.nan):.2f} CPU time ({entry['1']['runs']} runs)")
        elif entry:
            lines.append(f"{kind}: {entry.get('status')}")
    scaling = report.get("scaling")
    if scaling:
        d = scaling["duration"]
        lines.append(f"cost vs duration: {d['us_per_step_from_slope']:.1f} us/step + "
                     f"{d['fit_wall_s_vs_simulated_s']['intercept']:.3f} s fixed, worst deviation from the line "
                     f"{d['fit_wall_s_vs_simulated_s']['max_relative_deviation']:.1%}")
        o = scaling["obstacles"]["fit_us_per_step_vs_obstacles"]
        lines.append(f"cost vs obstacles: {o['intercept']:.1f} us/step + {o['slope']:.2f} us/step per obstacle, "
                     f"worst deviation {o['max_relative_deviation']:.1%}")
    if "kernels" in report:
        from orchestrator.bench_kernels import format_kernels
        lines += format_kernels(report["kernels"], report.get("projection_10000_runs"))
    for t in report.get("targets", []):
        measured = "n/a" if t["measured"] is None else f"{t['measured']:.3g}"
        verdict = {True: "met", False: "MISSED", None: "not measured"}[t["met"]]
        lines.append(f"target: {t['target']}: {measured} ({verdict})")
    return "\n".join(lines)


def markdown_report(report: dict) -> str:
    """The figures as Markdown tables (``bench.md``; the README's Performance section shows them)."""
    m, run = report["machine"], report["run"]
    lines = [f"Machine: {m['cpu']}, {m['logical_cpus']} logical CPUs (shared), {m['platform']}, Python {m['python']}, "
             f"numpy {m['numpy']}, fmpy {m['fmpy']}, pythonfmu {m['pythonfmu']}; load average "
             f"{_load(m.get('load_average_at_start'))} at the start, {_load(m.get('load_average_at_end'))} at the end.",
             "", f"Paper run: {run['simulated_s']:g} s simulated, {run['n_steps']} steps of {run['step_s']:g} s, "
             f"{run['repeat']} repetitions per engine in one process.", ""]
    engines = report.get("engines", {})
    if engines:
        lines += ["| engine | wall median (min-max) s | x real time | us / step | / (a) | min / min (a) "
                  "| CPU / CPU (a) | peak RSS MB |", "|---|---|---|---|---|---|---|---|"]
        for key, e in engines.items():
            if "wall_s" not in e:
                lines.append(f"| ({key}) {e['engine']} | {e.get('status', '')} | | | | | | |")
                continue
            w = e["wall_s"]
            peak = f"{e['peak_rss_mb']:.0f}" if "peak_rss_mb" in e else "-"
            lines.append(f"| ({key}) {e['label']} | {w['median']:.2f} ({w['min']:.2f}-{w['max']:.2f}) | "
                         f"{e['real_time_factor']:.0f} | {e['us_per_step']:.0f} | {e['ratio_to_a']:.2f} | "
                         f"{e['ratio_to_a_of_min']:.2f} | {e['ratio_to_a_cpu']:.2f} | {peak} |")
        lines.append("")
    batch = report.get("batch", {})
    rows = [(kind, batch[kind]) for kind in ("process_pool", "dask") if batch.get(kind, {}).get("status") == "ok"]
    if rows:
        lines += [f"Batch ({batch['study']}, {batch['engine']}):", "",
                  "| runner | runs/min, 1 worker | runs/min, 2 workers | speed-up |", "|---|---|---|---|"]
        for kind, e in rows:
            lines.append(f"| {kind.replace('_', ' ')} | {e['1']['runs_per_minute']:.1f} | {e['2']['runs_per_minute']:.1f} | "
                         f"{e['speedup_2_over_1']:.2f} |")
        lines.append("")
    scaling = report.get("scaling")
    if scaling:
        d = scaling["duration"]
        fit = d["fit_wall_s_vs_simulated_s"]
        o = scaling["obstacles"]["fit_us_per_step_vs_obstacles"]
        lines += [f"Cost against simulated duration (engine b, {len(d['points'])} horizons): "
                  f"{d['us_per_step_from_slope']:.0f} us per step + {fit['intercept']:.2f} s fixed; largest "
                  f"deviation of a point from the line {fit['max_relative_deviation']:.1%}.",
                  f"Cost against the number of obstacles ({', '.join(str(p['obstacles']) for p in scaling['obstacles']['points'])}; "
                  f"the loop): {o['intercept']:.0f} us per step + {o['slope']:.2f} us per step and obstacle; largest "
                  f"deviation {o['max_relative_deviation']:.1%}.", ""]
    if "kernels" in report:
        from orchestrator.bench_kernels import format_kernels
        lines += format_kernels(report["kernels"], report.get("projection_10000_runs")) + [""]
    targets = report.get("targets", [])
    if targets:
        lines += ["| target | measured | |", "|---|---|---|"]
        for t in targets:
            measured = "n/a" if t["measured"] is None else f"{t['measured']:.3g}"
            lines.append(f"| {t['target']} | {measured} | {({True: 'met', False: 'missed', None: 'not measured'})[t['met']]} |")
    return "\n".join(lines) + "\n"


def _load(values) -> str:
    return "/".join(f"{v:.1f}" for v in values) if values else "?"


# -- command line ------------------------------------------------------------------------------------

def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="out/bench", help="output folder (default: out/bench)")
    parser.add_argument("--repeat", type=int, default=DEFAULT_REPEAT, metavar="N",
                        help=f"repetitions per engine and scaling point (default {DEFAULT_REPEAT})")
    parser.add_argument("--quick", action="store_true", help=f"short horizons ({QUICK_STOP:g} s paper run): a smoke test")
    parser.add_argument("--fmus", default=None, metavar="DIR",
                        help="use these built FMUs (default: build them afresh into OUT/fmus)")
    parser.add_argument("--engine", action="append", choices=list(ENGINES), metavar="KEY",
                        help=f"only this engine (repeatable; keys {', '.join(ENGINES)})")
    parser.add_argument("--skip", action="append", choices=SECTIONS, default=[],
                        help="leave a part out (repeatable)")
    parser.add_argument("--profile", action="store_true", help="also write OUT/profile.txt (cProfile of (b))")
    parser.add_argument("--baseline-tree", default=None, metavar="DIR",
                        help="kernels section: also time this source tree (e.g. a checkout of main) as 'today'")
    parser.add_argument("--baseline-fmus", default=None, metavar="DIR",
                        help="the FMUs built from --baseline-tree (default: DIR/build/fmus)")


def run_from_args(args) -> int:
    if args.repeat < 1:
        raise ValueError(f"--repeat must be at least 1, got {args.repeat}")
    run_bench(Path(args.out), repeat=args.repeat, quick=args.quick,
              fmu_dir=Path(args.fmus) if args.fmus else None, skip=args.skip, engines=args.engine,
              profile=args.profile, baseline_tree=Path(args.baseline_tree) if args.baseline_tree else None,
              baseline_fmus=Path(args.baseline_fmus) if args.baseline_fmus else None)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m orchestrator.bench", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run_from_args(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())

"""Batch workers: fly one planned run and return its row of the results table.

A worker process (a local pool process or a Dask worker) keeps, per thread, one
:class:`FmuCache` per set of FMU files: each FMU is extracted once, each component's
instance is created once and reset (``fmi2Reset``, fmpy's ``slave.reset()``) before every
further run instead of being loaded again. pythonfmu's reset builds a fresh Python slave
object, so a reset instance gives bit for bit the results of a new one (tested). An instance
that returned fmi2Fatal is replaced by a new one (and left allocated: see
:meth:`orchestrator.cosim.fmu_instance.FmuInstance.close`).

:func:`execute_run` never raises for a failing run: the failure (exception type, message,
the FMU's log, the simulation time) becomes the row's ``error`` and the full traceback is
returned with it, so the study goes on and nothing is lost.
"""
from __future__ import annotations

import atexit
import dataclasses
import hashlib
import math
import os
import shutil
import socket
import sys
import tempfile
import threading
import time as wallclock
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fmus.build import slave_classes
from orchestrator.cosim import master
from orchestrator.studies.batch.study import RunSpec
from orchestrator.studies.batch.wind import WIND, WIND_OUTPUTS, WIND_SOURCE, Wind, WindRuntime
from orchestrator.flight.system import COMMANDER, FMU_FILES, PLANT, scenario_system
from orchestrator.flight.run import summarise
from orchestrator.cosim.system import Component, Connection, System

HEAD_COLUMNS = ("run_id", "index", "sample", "grid_index", "seed")
DESCRIPTION_COLUMNS = ("scenario", "scenario_class", "features", "n_obstacles", "n_low", "n_tall", "wind_north_mps",
                       "wind_east_mps", "wind_up_mps", "n_gusts", "gust_peak_mps")
STATUS_COLUMNS = ("status", "error")
METRIC_COLUMNS = ("reached_goal", "time_to_goal_s", "path_length_m", "min_clearance_m", "violation",
                  "worst_obstacle", "worst_obstacle_shape", "extra_path_total_m", "avoidance_time_total_s",
                  "peak_deviation_max_m", "unrecovered_episodes", "final_mass_kg", "final_m_hat_kg",
                  "max_height_error_off_avoidance_m", "simulated_s", "failed_at_s",
                  "goal_overshoot_m", "yaw_cmd_jump_max_deg", "yaw_cmd_jump_small_force_deg", "yaw_cmd_reversals",
                  "nominal_time_s", "time_ratio")
#: Columns that depend on the machine and the moment, not on the study (left out of comparisons).
TIMING_COLUMNS = ("wall_time_s", "worker")
TRACE_SIGNALS = (f"{PLANT}.x", f"{PLANT}.y", f"{PLANT}.h", f"{PLANT}.psi", f"{COMMANDER}.psi_cmd",
                 f"{COMMANDER}.clearance",
                 f"{COMMANDER}.dominant_index", f"{COMMANDER}.violation") + tuple(f"{WIND}.{v}" for v in WIND_OUTPUTS)
ERROR_CELL_MAX = 2000


def table_columns(factor_names, mission: bool = False) -> list[str]:
    """The results table's columns, in order (a mission study's columns after the metrics)."""
    from orchestrator.flight.mission_study import MISSION_COLUMNS
    return [*HEAD_COLUMNS, *factor_names, *DESCRIPTION_COLUMNS, *STATUS_COLUMNS, *METRIC_COLUMNS,
            *(MISSION_COLUMNS if mission else ()), *TIMING_COLUMNS]


# -- where the FMUs come from ----------------------------------------------------------------------

@dataclass(frozen=True)
class FmuSource:
    """The three FMU files, by folder (same machine, shared disk) or embedded (remote workers)."""
    digest: str
    folder: str | None = None
    blobs: tuple[tuple[str, bytes], ...] | None = None

    @classmethod
    def from_folder(cls, folder: Path | str, embed: bool = False) -> "FmuSource":
        folder = Path(folder).resolve()
        files = {}
        for name in FMU_FILES.values():
            path = folder / name
            if not path.is_file():
                raise FileNotFoundError(f"FMU file {path} not found (run 'eppo build --out {folder}')")
            files[name] = path.read_bytes()
        digest = hashlib.sha256(b"".join(hashlib.sha256(files[n]).digest() for n in sorted(files))).hexdigest()
        if embed:
            return cls(digest, None, tuple(sorted(files.items())))
        return cls(digest, str(folder))


class FmuCache:
    """Extracted FMUs and reusable instances of one :class:`FmuSource` (one per worker thread)."""

    def __init__(self, source: FmuSource):
        from fmpy import extract

        from orchestrator.cosim.interface import interface_from_fmu
        self.work = Path(tempfile.mkdtemp(prefix="eppo_batch_"))
        if source.blobs is not None:
            (self.work / "fmus").mkdir()
            for name, data in source.blobs:
                (self.work / "fmus" / name).write_bytes(data)
            self.folder = self.work / "fmus"
        else:
            self.folder = Path(source.folder)
        self.extracted = {}
        for i, name in enumerate(FMU_FILES.values()):
            path = self.folder / name
            unzip = Path(extract(str(path), unzipdir=str(self.work / f"unzip{i}")))
            self.extracted[Path(name).stem] = (path, unzip, interface_from_fmu(path))
        self.runtimes: dict[str, tuple[str, object]] = {}
        self.loads = 0
        self.resets = 0

    def runtimes_for(self, system: System) -> tuple[dict, dict]:
        """A runtime per FMU component of ``system``: reset when reusable, else newly loaded."""
        from orchestrator.cosim.fmu_instance import FmuError
        from orchestrator.cosim.runtime import FmuRuntime
        runtimes, interfaces = {}, {}
        for comp in system.components:
            if comp.source == WIND_SOURCE:
                continue
            ident = Path(comp.source).stem
            if ident not in self.extracted:
                raise FileNotFoundError(f"component {comp.name!r}: {comp.source} is not one of the study's FMUs")
            path, unzip, interface = self.extracted[ident]
            entry = self.runtimes.get(comp.name)
            runtime = None
            if entry is not None and entry[0] == ident and not entry[1].instance.dead:
                runtime = entry[1]
                runtime.instance.log_lines.clear()
                try:
                    runtime.instance.reset()
                    self.resets += 1
                except FmuError:
                    runtime = None            # replaced below; a failed instance is not reused
            if runtime is None:
                runtime = FmuRuntime(comp.name, path, interface, unzip)
                self.loads += 1
                self.runtimes[comp.name] = (ident, runtime)
            runtimes[comp.name], interfaces[comp.name] = runtime, interface
        return runtimes, interfaces

    def close(self) -> None:
        """Free the instances (terminate, freeInstance; a dead one is left, see FmuInstance.close)
        and remove the extracted files. Freeing before the interpreter shuts down matters: a
        pythonfmu instance still alive at exit corrupts the heap while the process ends."""
        for _, runtime in self.runtimes.values():
            try:
                runtime.close()
            except Exception as exc:           # noqa: BLE001 - the process is ending: say so, go on freeing
                print(f"eppo batch worker {os.getpid()}: freeing {runtime.name!r} failed: {exc}", file=sys.stderr)
        self.runtimes.clear()
        shutil.rmtree(self.work, ignore_errors=True)


_LOCAL = threading.local()
_ALL_CACHES: list[FmuCache] = []
_ALL_LOCK = threading.Lock()


def fmu_cache(source: FmuSource) -> FmuCache:
    """This thread's cache for ``source`` (created on first use)."""
    caches = getattr(_LOCAL, "caches", None)
    if caches is None:
        caches = _LOCAL.caches = {}
    cache = caches.get(source.digest)
    if cache is None:
        cache = caches[source.digest] = FmuCache(source)
        with _ALL_LOCK:
            _ALL_CACHES.append(cache)
    return cache


@atexit.register
def _remove_extracted() -> None:
    for cache in _ALL_CACHES:
        cache.close()


# -- one run -----------------------------------------------------------------------------------------

@dataclass
class RunOutcome:
    """What a worker sends back: the row, an optional decimated trace, the full error text."""
    run_id: str
    index: int
    row: dict
    trace_columns: list[str] | None = None
    trace: np.ndarray | None = None
    error_text: str | None = None


def wind_fmu_parameters(wind: Wind) -> dict[str, float] | None:
    """The study's wind as WindSource FMU parameters (design.md section 8), or None when it has
    more gusts than the FMU has slots (models/wind.toml max_gusts; the in-process WindRuntime
    then carries it)."""
    from eppo_blocks.wind.params import load_wind_model
    if len(wind.gusts) > int(load_wind_model().max_gusts):
        return None
    # north/east is the direction the air moves towards; the FMU takes the direction it comes FROM.
    values = {"wind_speed": math.hypot(wind.north, wind.east), "wind_from": math.atan2(-wind.east, -wind.north),
              "wind_up": wind.up}
    for k, g in enumerate(wind.gusts, start=1):
        values.update({f"gust{k}_start": g.start, f"gust{k}_duration": g.duration, f"gust{k}_north": g.north,
                       f"gust{k}_east": g.east, f"gust{k}_up": g.up})
    return values


def uses_wind_runtime(spec: RunSpec) -> bool:
    """True when the run's wind needs the in-process WindRuntime (more gusts than FMU slots)."""
    return not spec.wind.calm and wind_fmu_parameters(spec.wind) is None


def build_system(spec: RunSpec, fmu_dir: Path | str) -> System:
    """The scenario's three-FMU system with the run's FMU parameters, and the wind: the WindSource
    FMU (steady wind and gusts) when the run has wind."""
    scenario = spec.scenario
    if not spec.wind.calm and scenario.wind is not None:
        scenario = dataclasses.replace(scenario, wind=None)     # the run's own wind replaces the scenario's
    system = scenario_system(scenario, fmu_dir)
    components = []
    for comp in system.components:
        params = dict(comp.parameters)
        params.update(spec.overrides.get(comp.name, {}))
        components.append(dataclasses.replace(comp, parameters=params))
    connections = system.connections
    if not spec.wind.calm and WIND not in [c.name for c in components]:
        wind_values = wind_fmu_parameters(spec.wind)
        source = WIND_SOURCE if wind_values is None else str(Path(fmu_dir) / FMU_FILES[WIND])
        components.insert(0, Component(WIND, source, wind_values or {}))
        connections += tuple(Connection(WIND, v, PLANT, v) for v in WIND_OUTPUTS)
    return dataclasses.replace(system, components=tuple(components), connections=connections)


def execute_run(spec: RunSpec, source: FmuSource | None) -> RunOutcome:
    """Fly ``spec`` (engine ``fmu``: on this thread's cached FMU instances) and summarise it."""
    started = wallclock.perf_counter()
    row = {"run_id": spec.run_id, "index": spec.index, "sample": spec.sample, "grid_index": spec.grid_index,
           "seed": spec.seed, **spec.factors, **spec.columns}
    outcome = RunOutcome(spec.run_id, spec.index, row)
    results = None
    runtimes: dict = {}
    try:
        if spec.engine == "fmu":
            if source is None:
                raise ValueError("the fmu engine needs the FMU files (FmuSource)")
            cache = fmu_cache(source)
            system = build_system(spec, cache.folder)
            runtimes, interfaces = cache.runtimes_for(system)
        else:
            system = build_system(spec, "fmus")
            runtimes, interfaces = _block_runtimes(system)
        if uses_wind_runtime(spec):
            runtimes[WIND] = WindRuntime(WIND, spec.wind)
            interfaces[WIND] = runtimes[WIND].interface
        try:
            results = master.run(system, runtimes, interfaces)
        finally:
            if spec.engine != "fmu":
                for rt in runtimes.values():
                    rt.close()
        summary = summarise(spec.run_id, spec.scenario, system, results, spec.engine, results.wall_time_s)
        row.update(status="ok", error="", **metrics_of(summary))
        if spec.mission is not None:        # a spraying mission: its coverage (orchestrator/flight/mission_study.py)
            from orchestrator.flight.mission_study import mission_row
            row.update(mission_row(spec.mission, spec.scenario, results))
    except Exception as exc:                   # noqa: BLE001 - recorded in the row and returned in full
        results = getattr(exc, "results", results)
        when = getattr(exc, "time", None)
        text = f"{type(exc).__name__}: {exc}" + _fmu_log(runtimes)
        row.update({k: None for k in METRIC_COLUMNS})
        row.update(status="failed", error=text[:ERROR_CELL_MAX], failed_at_s=when)
        outcome.error_text = text + "\n\n" + traceback.format_exc()
    if spec.trace_interval is not None and results is not None and len(results.time):
        outcome.trace_columns, outcome.trace = decimate(results, spec.trace_interval)
    row["wall_time_s"] = wallclock.perf_counter() - started
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return outcome


def _fmu_log(runtimes: dict) -> str:
    """The log lines of every FMU instance of the run.

    fmpy's logger proxy (``fmpy.logging.addLoggerProxy``, used by FmuInstance) keeps one
    logger per process, so the lines of every FMU end up with the instance loaded last, not
    with the one that failed: the failing call's error would miss the FMU's message (which
    names the bad parameter). Each line starts with the FMU's own name, so they are all kept."""
    lines = [line for rt in runtimes.values() for line in getattr(getattr(rt, "instance", None), "log_lines", ())]
    return ("\n  FMU log (all instances of this run):\n  " + "\n  ".join(lines[-20:])) if lines else ""


def _block_runtimes(system: System) -> tuple[dict, dict]:
    from orchestrator.cosim.blocks_engine import SlaveRuntime, slave_class_for
    classes = slave_classes()
    runtimes = {c.name: SlaveRuntime(c.name, slave_class_for(c.source, classes)) for c in system.components
                if c.source != WIND_SOURCE}
    return runtimes, {name: rt.interface for name, rt in runtimes.items()}


def metrics_of(summary: dict) -> dict:
    """The scalar metrics of a run's summary (orchestrator/flight/run.py: summarise; design.md section 7)."""
    obstacles = summary["obstacles"]
    worst = min(obstacles, key=lambda o: o["min_clearance_m"]) if obstacles else None
    return {
        "reached_goal": summary["reached_goal"], "time_to_goal_s": summary["time_to_goal_s"],
        "path_length_m": summary["path_length_m"], "min_clearance_m": summary["min_clearance_m"],
        "violation": summary["violation"],
        "worst_obstacle": worst["index"] if worst else None, "worst_obstacle_shape": worst["shape"] if worst else None,
        "extra_path_total_m": float(sum(o["extra_path_m"] for o in obstacles)),
        "avoidance_time_total_s": float(sum(o["avoidance_time_s"] for o in obstacles)),
        "peak_deviation_max_m": float(max((o["peak_deviation_m"] for o in obstacles), default=0.0)),
        "unrecovered_episodes": sum(1 for o in obstacles if not o["recovered"]),
        "final_mass_kg": summary["final_mass_kg"], "final_m_hat_kg": summary["final_m_hat_kg"],
        "max_height_error_off_avoidance_m": summary["max_height_error_off_avoidance_m"],
        "simulated_s": summary["simulated_s"], "failed_at_s": None,
        **{k: summary[k] for k in ("goal_overshoot_m", "yaw_cmd_jump_max_deg", "yaw_cmd_jump_small_force_deg",
                                   "yaw_cmd_reversals", "nominal_time_s", "time_ratio")},
    }


def decimate(results: master.Results, interval: float) -> tuple[list[str], np.ndarray]:
    """Every ``interval`` seconds of the recorded signals of :data:`TRACE_SIGNALS` (time first)."""
    dt = float(results.time[1] - results.time[0]) if len(results.time) > 1 else interval
    every = max(1, int(round(interval / dt)))
    columns = [c for c in TRACE_SIGNALS if c in results.columns]
    rows = slice(0, len(results.time), every)
    table = np.column_stack([results.time[rows]] + [results[c][rows] for c in columns])
    return ["time"] + columns, table

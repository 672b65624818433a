"""The master algorithm: fixed-step co-simulation of a :class:`~orchestrator.cosim.system.System`.

Semantics (the same for FMUs and for the in-process blocks engine):

- time is ``t_n = t0 + n*h``, never accumulated;
- initialisation in FMI 2.0 order: every component setupExperiment,
  enterInitializationMode, parameters and start values; then, one after the other in
  Gauss-Seidel order, its connected inputs (from a source already initialised: its outputs
  after exitInitializationMode; from a source still in initialisation mode: its outputs as
  read there, FMI 2.0 allows it), exitInitializationMode, outputs read. For FMUs whose outputs
  are valid in initialisation mode (ours) this is the fixed point that engines exchanging
  there (ecos, libcosim) reach;
- **Jacobi**: at each step every active component gets its inputs from the outputs of
  ``t_n``, then all step, then outputs are read (a one-step delay on every connection);
- **Gauss-Seidel**: components step one after the other in the order of
  :func:`orchestrator.cosim.checks.gauss_seidel_order`; each reads the outputs its predecessors
  have just produced;
- **multi-rate**: a component with ``rate = k`` steps at base steps ``n = 0, k, 2k, ...``
  with step ``k*h``; its outputs become visible at the end of its macro step
  (``t_{n+k}``) and are held until the next one; its inputs are sampled when it steps;
- outputs recorded every ``record_every`` base steps, and at ``t0``.

A failing call raises :class:`SimulationError`, which names the component, the call and
the time, and carries the results recorded up to that time. A component that asks to end
the simulation (doStep returns fmi2Discard with fmi2Terminated set) ends the run normally:
the outputs are read once more and recorded at the time it reached, and ``Results.meta``
says who stopped it and when (``"stopped_by"``). A system that names nothing to record
records every output of every component.
"""
from __future__ import annotations

import dataclasses
import gc
import math
import time as wallclock
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from orchestrator.cosim.checks import NUMERIC_TYPES, check_system, gauss_seidel_order
from orchestrator.cosim.interface import VarInfo
from orchestrator.cosim.system import Probe, System


class TerminateRequest(Exception):
    """Raised by a runtime's ``step`` when its component asks to end the simulation (FMI 2.0:
    doStep returned fmi2Discard and fmi2GetBooleanStatus(fmi2Terminated) is true); not a
    failure. ``last_time`` is the time the component reached (None: the step's start)."""

    def __init__(self, component: str, time: float, last_time: float | None, reason: str = ""):
        self.component, self.time, self.last_time, self.reason = component, time, last_time, reason
        super().__init__(f"component {component!r} asked to end the simulation in the step from t={time:.6g} s"
                         + (f": {reason}" if reason else ""))


class SystemCheckError(ValueError):
    """The system has problems; ``problems`` lists them all."""

    def __init__(self, system: str, problems: list[str]):
        self.problems = list(problems)
        super().__init__(f"system {system!r} cannot run:\n  - " + "\n  - ".join(problems))


class SimulationError(RuntimeError):
    """A component failed during the run; ``results`` holds what was recorded before."""

    def __init__(self, message: str, results: "Results", time: float | None):
        super().__init__(message)
        self.results, self.time = results, time


@dataclass
class Results:
    """Recorded signals: ``time`` and one column per ``component.variable``."""
    columns: list[str]
    units: list[str]
    time: np.ndarray
    data: np.ndarray
    wall_time_s: float = 0.0
    meta: dict = field(default_factory=dict)

    def __getitem__(self, column: str) -> np.ndarray:
        try:
            return self.data[:, self.columns.index(column)]
        except ValueError:
            raise KeyError(f"no recorded signal {column!r}") from None

    def to_csv(self, path: Path | str) -> Path:
        """CSV with units in the header (``name [unit]``), full double precision."""
        path = Path(path)
        header = ["time [s]"] + [f"{c} [{u}]" if u else c for c, u in zip(self.columns, self.units)]
        table = np.column_stack([self.time, self.data]) if len(self.time) else np.zeros((0, len(header)))
        tmp = path.with_suffix(path.suffix + ".part")
        np.savetxt(tmp, table, delimiter=",", header=",".join(header), comments="", fmt="%.17g")
        tmp.replace(path)
        return path


Progress = Callable[[int, int], None]


def run(system: System, runtimes: Mapping[str, object], interfaces: Mapping[str, Mapping[str, VarInfo]],
        progress: Progress | None = None) -> Results:
    """Check, initialise and run ``system`` on ``runtimes`` (one per component, by name)."""
    check(system, interfaces)
    if not system.probes:
        system = dataclasses.replace(system, probes=every_output(system, interfaces))
    plan = _Plan(system, interfaces)
    for name in plan.order:
        runtimes[name].wire(plan.inputs[name], plan.outputs[name])
    recorder = _Recorder(system, plan, interfaces)
    recorder.watch(runtimes)
    started = wallclock.perf_counter()
    t = system.start_time
    try:
        _initialise(system, plan, runtimes)
        recorder.record(0, t, plan.signals, runtimes)
        with _old_objects_frozen():
            _loop(system, plan, runtimes, recorder, progress)
    except TerminateRequest as request:
        try:
            stopped = _last_row(system, plan, runtimes, recorder, request)
        except Exception as exc:                   # noqa: BLE001 - re-raised with the results
            raise SimulationError(str(exc), recorder.results(wallclock.perf_counter() - started),
                                  request.time) from exc
        results = recorder.results(wallclock.perf_counter() - started)
        results.meta["stopped_by"] = {"component": request.component, "time": stopped, "reason": request.reason}
        return results
    except Exception as exc:                       # noqa: BLE001 - re-raised with the results
        results = recorder.results(wallclock.perf_counter() - started)
        when = getattr(exc, "time", None)
        raise SimulationError(str(exc), results, when) from exc
    return recorder.results(wallclock.perf_counter() - started)


@contextmanager
def _old_objects_frozen():
    """The objects that exist before the loop (the interpreter's, the FMUs' and their
    parameters: hundreds of thousands) are left out of the cyclic collector's scans while it
    runs (``gc.freeze``); what the steps allocate is collected as before. The steps allocate
    short-lived tuples and lists, so the collector runs every few hundred steps, and a full
    collection walks every old object again: on a paper flight through the FMUs the collector
    took 0.053 s CPU of 2.9 s without the freeze (one full collection) and 0.013 s with it
    (callgrind put one full collection at about 32 million instructions). Undone on the way
    out, unless someone had frozen objects before (their freeze is theirs to undo)."""
    if gc.get_freeze_count():
        yield
        return
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def check(system: System, interfaces: Mapping[str, Mapping[str, VarInfo]]) -> None:
    """Raise :class:`SystemCheckError` listing every problem of ``system`` (before any instance
    needs to exist: the checks read interfaces only)."""
    problems = check_system(system, interfaces)
    if problems:
        raise SystemCheckError(system.name, problems)


def every_output(system: System, interfaces) -> tuple[Probe, ...]:
    """Every recordable (numeric) output of every component: what a system that names nothing
    to record records."""
    return tuple(Probe(c.name, name) for c in system.components
                 for name, info in interfaces[c.name].items()
                 if info.causality == "output" and info.type in NUMERIC_TYPES)



def _last_row(system: System, plan: "_Plan", runtimes, recorder: "_Recorder", request: TerminateRequest) -> float:
    """After a terminate request: read every output once more and record them at the time the
    requesting component reached, unless that time already has a row. Returns that time."""
    reached = request.last_time if request.last_time is not None else request.time
    grid = system.start_time + round((reached - system.start_time) / system.step) * system.step
    if abs(reached - grid) <= 1e-9 * system.step:       # t0 + n*h, not the FMU's accumulated t + h
        reached = grid
    last_recorded = recorder.time[recorder.rows - 1] if recorder.rows else -math.inf
    for name in plan.order:
        runtimes[name].read_outputs(plan.signals, reached)
    if reached > last_recorded and recorder.rows < len(recorder.time):
        n = int(round((reached - system.start_time) / system.step))
        recorder.record(n, reached, plan.signals, runtimes, force=True)
    return reached


class _Plan:
    """Signal slots and who reads/writes them; computed once before the first step."""

    def __init__(self, system: System, interfaces):
        self.order = gauss_seidel_order(system)
        slots: dict[tuple[str, str], int] = {}
        for conn in system.connections:
            slots.setdefault((conn.start, conn.start_var), len(slots))
        self.slots = slots
        self.signals = np.zeros(len(slots))
        self.inputs = {c.name: {} for c in system.components}
        self.outputs = {c.name: {} for c in system.components}
        for (comp, var), slot in slots.items():
            self.outputs[comp][var] = slot
        for conn in system.connections:
            self.inputs[conn.end][conn.end_var] = slots[(conn.start, conn.start_var)]
        self.rates = {c.name: c.rate for c in system.components}
        self.parameters = {c.name: dict(c.parameters) for c in system.components}


def _initialise(system: System, plan: _Plan, runtimes) -> None:
    t0 = system.start_time
    for name in plan.order:
        runtimes[name].enter_initialization(t0, system.stop_time, plan.parameters[name])
    sources = {slot: key for key, slot in plan.slots.items()}
    ready: set[str] = set()
    for name in plan.order:
        rt = runtimes[name]
        fed = {}
        for var, slot in plan.inputs[name].items():
            comp, output = sources[slot]
            fed[var] = plan.signals[slot] if comp in ready else runtimes[comp].get([output], t0)[0]
        if fed:
            rt.set_values(fed, t0)
        rt.exit_initialization(t0)
        rt.read_outputs(plan.signals, t0)
        ready.add(name)


def _loop(system: System, plan: _Plan, runtimes, recorder: "_Recorder", progress: Progress | None) -> None:
    """The stepping loop; every list it uses is built before the first step (no per-step
    allocation in the master: the schedule of a multi-rate system repeats with the least
    common multiple of the rates and is tabulated per phase)."""
    t0, h, n_steps = system.start_time, system.step, system.n_steps
    order = [(runtimes[name], plan.rates[name]) for name in plan.order]
    signals = plan.signals
    every = system.record_every
    tick = max(1, n_steps // 100)
    record = recorder.record
    if all(k == 1 for _, k in order):
        calls = [(rt.set_inputs, rt.step, rt.read_outputs) for rt, _ in order]
        if system.method == "jacobi":
            sets = [c[0] for c in calls]
            steps = [c[1] for c in calls]
            reads = [c[2] for c in calls]
            for n in range(n_steps):
                t, t_next = t0 + n * h, t0 + (n + 1) * h
                for set_inputs in sets:
                    set_inputs(signals, t)
                for step in steps:
                    step(t, h)
                for read_outputs in reads:
                    read_outputs(signals, t_next)
                if (n + 1) % every == 0:
                    record(n + 1, t_next, signals, runtimes)
                if progress is not None and ((n + 1) % tick == 0 or n + 1 == n_steps):
                    progress(n + 1, n_steps)
        else:
            for n in range(n_steps):
                t, t_next = t0 + n * h, t0 + (n + 1) * h
                for set_inputs, step, read_outputs in calls:
                    set_inputs(signals, t)
                    step(t, h)
                    read_outputs(signals, t_next)
                if (n + 1) % every == 0:
                    record(n + 1, t_next, signals, runtimes)
                if progress is not None and ((n + 1) % tick == 0 or n + 1 == n_steps):
                    progress(n + 1, n_steps)
        return
    schedule = _Schedule(order)
    jacobi = system.method == "jacobi"
    for n in range(n_steps):
        t, t_next = t0 + n * h, t0 + (n + 1) * h
        starting, ending = schedule.at(n)
        if jacobi:
            for rt, k in starting:
                rt.set_inputs(signals, t)
            for rt, k in starting:
                rt.step(t, k * h)
            for rt in ending:
                rt.read_outputs(signals, t_next)
        else:
            for rt, k in order:
                if n % k == 0:
                    rt.set_inputs(signals, t)
                    rt.step(t, k * h)
                if (n + 1) % k == 0:
                    rt.read_outputs(signals, t_next)
        if (n + 1) % every == 0:
            record(n + 1, t_next, signals, runtimes)
        if progress is not None and ((n + 1) % tick == 0 or n + 1 == n_steps):
            progress(n + 1, n_steps)


class _Schedule:
    """Which components start a macro step at base step n (``n % k == 0``) and which end one
    (``(n + 1) % k == 0``), tabulated over one period lcm(rates) when that is short."""

    MAX_PERIOD = 4096

    def __init__(self, order):
        self.order = order
        period = math.lcm(*[k for _, k in order]) if order else 1
        self.period = period if period <= self.MAX_PERIOD else None
        if self.period is not None:
            self.table = [self._compute(n) for n in range(period)]

    def _compute(self, n: int):
        return (tuple((rt, k) for rt, k in self.order if n % k == 0),
                tuple(rt for rt, k in self.order if (n + 1) % k == 0))

    def at(self, n: int):
        return self.table[n % self.period] if self.period is not None else self._compute(n)


class _Recorder:
    """Pre-allocated table of the connected signals and the probes (decimated: one row every
    ``record_every`` base steps). Probes that are not connected signals are read from their
    component with one call per FMI type (``watch``/``read_watched``)."""

    def __init__(self, system: System, plan: _Plan, interfaces):
        self.slot_names = [f"{c}.{v}" for (c, v), _ in sorted(plan.slots.items(), key=lambda kv: kv[1])]
        self.probe_groups: dict[str, list[str]] = {}
        for probe in system.probes:
            if (probe.component, probe.variable) not in plan.slots:
                self.probe_groups.setdefault(probe.component, []).append(probe.variable)
        self.columns = self.slot_names + [f"{c}.{v}" for c, vs in self.probe_groups.items() for v in vs]
        self.units = [interfaces[c][v].unit or "" for c, v in
                      [tuple(name.split(".", 1)) for name in self.columns]]
        n_rows = system.n_steps // system.record_every + 1
        self.time = np.zeros(n_rows)
        self.data = np.zeros((n_rows, len(self.columns)))
        self.rows = 0
        self.n_slots = len(plan.slots)
        self.rates = plan.rates
        self.cache = {comp: np.zeros(len(names)) for comp, names in self.probe_groups.items()}
        self.groups: list[tuple[str, int, int]] = []
        col = self.n_slots
        for comp, names in self.probe_groups.items():
            self.groups.append((comp, col, col + len(names)))
            col += len(names)
        self.readers: dict[str, Callable[[np.ndarray, float], None]] = {}

    def watch(self, runtimes) -> None:
        """Tell each component which of its variables the recorder reads. A runtime without
        ``watch``/``read_watched`` is read by name with its ``get`` (the slow path)."""
        for comp, names in self.probe_groups.items():
            rt = runtimes[comp]
            if hasattr(rt, "watch") and hasattr(rt, "read_watched"):
                rt.watch(names)
                self.readers[comp] = rt.read_watched
            else:
                def read(out, t, rt=rt, names=tuple(names)):
                    out[:] = rt.get(names, t)
                self.readers[comp] = read

    def record(self, n: int, t: float, signals: np.ndarray, runtimes, force: bool = False) -> None:
        row = self.rows
        self.time[row] = t
        data = self.data[row]
        data[:self.n_slots] = signals
        for comp, start, stop in self.groups:
            if force or n % self.rates[comp] == 0:   # a multi-rate component shows new values at its macro step ends
                self.readers[comp](self.cache[comp], t)
            data[start:stop] = self.cache[comp]
        self.rows += 1

    def results(self, wall: float) -> Results:
        return Results(self.columns, self.units, self.time[:self.rows].copy(),
                       self.data[:self.rows].copy(), wall_time_s=wall)

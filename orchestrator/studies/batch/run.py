"""`eppo batch`: run a study's planned runs on a local process pool or a Dask cluster.

- **Local** (default): a ``ProcessPoolExecutor`` of ``workers`` processes (spawned, so that no
  FMU library or interpreter state is inherited by fork). At most one run per worker is in
  flight, so that when a worker process dies (a crash inside an FMU takes the pool down) the
  runs that were in flight are known: they are run again one at a time in a new pool, and a
  run that kills its worker while running alone is recorded as failed; the others go on.
  Nothing to start, nothing to install beyond the project.
- **Dask** (``scheduler="tcp://host:8786"``): the same runs as tasks on an existing Dask
  distributed cluster. The FMU files go to every worker once (``scatter(broadcast=True)``),
  so the workers need no shared disk; a task lost with its worker is retried by Dask and, if
  it keeps failing, recorded with Dask's error.

Either way each worker reuses its extracted FMUs and instances (orchestrator/studies/batch/worker.py),
each finished run is stored at once (orchestrator/studies/batch/store.py), and the seeds do not depend
on the scheduling: the process pool and a Dask cluster give identical results tables.
"""
from __future__ import annotations

import json
import multiprocessing
import os
import time as wallclock
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Iterator

from orchestrator.studies.batch.progress import BatchProgress
from orchestrator.studies.batch.store import ResultStore
from orchestrator.studies.batch.free_time import obstacle_free_times
from orchestrator.studies.batch.study import Plan, RunSpec, Study, load_study, plan_study
from orchestrator.studies.batch.worker import METRIC_COLUMNS, FmuSource, RunOutcome, execute_run
from eppo_blocks import defaults

def failed_outcome(spec: RunSpec, message: str, worker: str = "") -> RunOutcome:
    """The row of a run that could not report itself (its worker died)."""
    row = {"run_id": spec.run_id, "index": spec.index, "sample": spec.sample, "grid_index": spec.grid_index,
           "seed": spec.seed, **spec.factors, **spec.columns, **{k: None for k in METRIC_COLUMNS},
           "status": "failed", "error": message, "wall_time_s": None, "worker": worker}
    return RunOutcome(spec.run_id, spec.index, row, error_text=message)


def die_with_parent(parent: int, poll_s: float = 0.5) -> None:
    """Pool-worker initializer: a daemon thread ends this worker as soon as its parent is gone
    (a killed ``eppo batch`` would otherwise leave its workers blocked on the call pipe for
    ever; on Linux a process whose parent died is re-parented, so ``getppid`` changes)."""
    import threading

    def watch():
        while os.getppid() == parent:
            wallclock.sleep(poll_s)
        os._exit(1)
    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


class LocalExecutor:
    """A process pool on this machine."""

    def __init__(self, workers: int | None = None, task: Callable = execute_run):
        if workers is not None and workers < 1:
            raise ValueError(f"--workers must be at least 1, got {workers}")
        self.workers = workers or os.cpu_count() or 1
        self.task = task
        self.pool_starts = 0

    def describe(self) -> str:
        return f"local process pool, {self.workers} worker{'s' if self.workers > 1 else ''}"

    def run(self, specs: Iterable[RunSpec], source: FmuSource | None) -> Iterator[RunOutcome]:
        pending: deque = deque(specs)
        suspects: deque = deque()          # in flight when a worker died: run again, one at a time
        context = multiprocessing.get_context("spawn")
        while pending or suspects:
            pool = ProcessPoolExecutor(self.workers, mp_context=context, initializer=die_with_parent,
                                       initargs=(os.getpid(),))
            self.pool_starts += 1
            in_flight: dict = {}
            solo: str | None = None        # the suspect running alone, if any
            broken = False
            try:
                while (pending or suspects or in_flight) and not broken:
                    if suspects and not in_flight:
                        spec = suspects.popleft()
                        solo = spec.run_id
                        broken = not self._submit(pool, in_flight, spec, source, suspects)
                    while not broken and not suspects and solo is None and pending and len(in_flight) < self.workers:
                        broken = not self._submit(pool, in_flight, pending.popleft(), source, pending)
                    if broken:
                        break
                    finished, _ = wait(in_flight, return_when=FIRST_COMPLETED)
                    for future in finished:
                        try:
                            outcome = future.result()
                        except BrokenProcessPool:
                            broken = True
                            continue
                        spec = in_flight.pop(future)
                        if spec.run_id == solo:
                            solo = None
                        yield outcome
                if broken:
                    dead = []
                    for future, spec in in_flight.items():
                        if future.done() and future.exception() is None:
                            yield future.result()          # finished before the pool went down
                        else:
                            dead.append(spec)
                    if len(dead) == 1 and dead[0].run_id == solo:
                        yield failed_outcome(dead[0], "BrokenProcessPool: the worker process died while running "
                                                      "this run (alone, after it was in flight at an earlier death)")
                    else:
                        suspects.extend(dead)
            finally:
                pool.shutdown(wait=not broken, cancel_futures=True)

    def _submit(self, pool, in_flight: dict, spec: RunSpec, source, queue: deque) -> bool:
        """Submit ``spec``; False (and ``spec`` back at the head of ``queue``) when the pool broke
        before it could take it (a worker died between two submissions)."""
        try:
            in_flight[pool.submit(self.task, spec, source)] = spec
        except BrokenProcessPool:
            queue.appendleft(spec)
            return False
        return True


CONNECT_TIMEOUT_S = 10.0


class DaskExecutor:
    """An existing Dask distributed cluster, reached at its scheduler's address."""

    def __init__(self, address: str, task: Callable = execute_run):
        self.address = address
        self.task = task

    def describe(self) -> str:
        return f"Dask cluster at {self.address}"

    def check(self) -> None:
        """Connect once and disconnect: an unreachable scheduler is an error before any run."""
        from distributed import Client
        try:
            client = Client(self.address, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise RuntimeError(f"--scheduler {self.address}: cannot reach the Dask scheduler within "
                               f"{CONNECT_TIMEOUT_S:g} s ({type(exc).__name__}: {exc})") from None
        client.close()

    def run(self, specs: Iterable[RunSpec], source: FmuSource | None) -> Iterator[RunOutcome]:
        try:
            from distributed import Client, as_completed
        except ImportError as exc:                      # pragma: no cover - dask is a dependency
            raise RuntimeError("--scheduler needs dask[distributed] (pip install 'dask[distributed]')") from exc
        specs = list(specs)
        if not specs:
            return
        try:
            client = Client(self.address, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise RuntimeError(f"--scheduler {self.address}: cannot reach the Dask scheduler within "
                               f"{CONNECT_TIMEOUT_S:g} s ({type(exc).__name__}: {exc})") from None
        with client:
            shared = client.scatter(source, broadcast=True) if source is not None else None
            futures = {client.submit(self.task, spec, shared, pure=False, key=f"eppo-{spec.run_id}-{os.getpid()}-"
                                     f"{wallclock.time_ns()}"): spec for spec in specs}
            for future in as_completed(futures):
                spec = futures[future]
                try:
                    yield future.result()
                except Exception as exc:            # noqa: BLE001 - e.g. KilledWorker: recorded as the run's error
                    yield failed_outcome(spec, f"{type(exc).__name__} (Dask): {exc}")
                finally:
                    future.release()


@dataclass
class BatchResult:
    out: Path
    plan: Plan
    ran: int                 # runs executed in this session
    wall_s: float            # wall time of this session's runs
    executor: str
    stats: dict | None


def run_batch(study: Study | str | Path, out_dir: Path | str | None = None, *, workers: int | None = None,
              scheduler: str | None = None, resume: bool = False, fmu_dir: Path | str = defaults.FMU_DIR,
              log=print, progress_stream=None, report: bool = True, executor=None,
              free_times: bool = True) -> BatchResult:
    """Plan the study (every check before any run), run what is missing, store, report.

    ``free_times=False`` leaves out the missions' obstacle-free flights (the fair time criterion's
    reference, flown after the runs): ``eppo bench`` times the runs alone, on wall and CPU time."""
    study = study if isinstance(study, Study) else load_study(study)
    plan = plan_study(study)
    out = Path(out_dir) if out_dir is not None else Path("out/batch") / study.name
    source = FmuSource.from_folder(fmu_dir, embed=scheduler is not None) if study.engine == "fmu" else None
    store = ResultStore(out, plan, resume=resume, log=log, fmu_digest=source.digest if source else None)
    try:
        pending = [spec for spec in plan.runs if spec.run_id not in store.done]
        if executor is None:
            executor = DaskExecutor(scheduler) if scheduler else LocalExecutor(workers)
        if hasattr(executor, "check"):
            executor.check()
        log(f"{study.name}: {len(plan.runs)} runs planned, {len(plan.runs) - len(pending)} already done, "
            f"{len(pending)} to run on the {study.engine} engine ({executor.describe()}); results in {out}")
        progress = BatchProgress(study.name, len(plan.runs), already=len(plan.runs) - len(pending),
                                 stream=progress_stream)
        started = wallclock.perf_counter()
        for outcome in executor.run(pending, source):
            store.append(outcome, plan.runs[outcome.index])
            progress.update(failed=outcome.row.get("status") != "ok", violation=bool(outcome.row.get("violation")))
        wall = wallclock.perf_counter() - started
        missing = [r.run_id for r in plan.runs if r.run_id not in store.done]
        if missing:
            raise RuntimeError(f"{len(missing)} planned runs have no result (first: {missing[0]})")
        store.finalise()
        # the fair time criterion's reference: each mission flown without obstacles (design.md section 3b)
        if free_times:
            obstacle_free_times(plan, out, executor, source, log=log)
    finally:
        store.close()
    session = {"ran": len(pending), "wall_s": wall, "runs_per_min": 60.0 * len(pending) / wall if wall > 0 else None,
               "executor": executor.describe(), "engine": study.engine, "resumed": resume,
               "finished_at": wallclock.strftime("%Y-%m-%dT%H:%M:%S")}
    with open(out / "sessions.jsonl", "a") as handle:
        handle.write(json.dumps(session) + "\n")
    stats = None
    if report:
        from orchestrator.studies.batch.report import write_report
        stats = write_report(plan, out)
        log(f"{study.name}: wrote {out / 'results.csv'}, {out / 'stats.json'} and {out / 'report.html'}")
    return BatchResult(out, plan, len(pending), wall, executor.describe(), stats)

"""The results folder of a batch study: one row per finished run, appended at once, never lost.

Layout of ``DIR``::

    manifest.json        the study's name, file, plan digest, FMU digest, run count and table columns
    study.toml           a copy of the study file as it was run
    results.csv          one row per finished run (see orchestrator/studies/batch/worker.py: table_columns)
    traces/<run>.csv     decimated traces (when the study asks for them)
    errors/<run>.txt     the full error (traceback, the FMU's log) of a failed run
    replay/<run>*.toml   scenario and one-run study of every violation and failure

Atomicity: a finished run's files are written first (each to ``*.part``, then renamed), its
row last, as one ``write`` of one whole line on a file opened for appending, followed by
``fsync``: the row is the run's commit mark. A kill can at worst cut the last line short; a
line without its newline is discarded (and cut off) when the table is opened again, so the
run is simply run again by ``--resume``. Rows are appended in the order the runs finish;
when the study completes, the table is rewritten (atomically) in plan order, so that the
same study gives the same file. A lock (``flock`` on ``DIR/.lock``) keeps a second
``eppo batch`` out of a folder in use.
"""
from __future__ import annotations

import csv
import fcntl
import io
import json
import os
import shutil
from pathlib import Path

import numpy as np

from orchestrator.studies.batch.replay import write_replay
from orchestrator.studies.batch.study import Plan, RunSpec
from orchestrator.studies.batch.worker import RunOutcome, table_columns

RESULTS = "results.csv"
MANIFEST = "manifest.json"
INT_COLUMNS = {"index", "sample", "grid_index", "seed", "n_obstacles", "n_low", "n_tall", "n_gusts",
               "worst_obstacle", "unrecovered_episodes", "yaw_cmd_reversals"}
BOOL_COLUMNS = {"reached_goal", "violation", "finished", "tank_empty"}     # the last two: mission studies
TEXT_COLUMNS = {"run_id", "status", "error", "worst_obstacle_shape", "worker", "scenario", "scenario_class", "features"}


class StudyFolderError(ValueError):
    """The output folder cannot take this study (in use, another study, a damaged table)."""


def encode_cell(value) -> str:
    """A cell: floats as their shortest round-trip repr (bit for bit), booleans true/false,
    None empty, newlines in text escaped as ``\\n`` (a row is one line)."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return str(value).replace("\\", "\\\\").replace("\r", "\\r").replace("\n", "\\n")


def decode_cell(column: str, text: str, factor: bool = False):
    """Inverse of :func:`encode_cell` given the column (factor columns: bool, int, float or text)."""
    if factor:
        return None if text == "" else _guess(text)
    if column in TEXT_COLUMNS:
        return _unescape(text)
    if text == "":
        return None
    if column in BOOL_COLUMNS:
        return text == "true"
    if column in INT_COLUMNS:
        return int(text)
    return float(text)


def _guess(text: str):
    if text in ("true", "false"):
        return text == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return _unescape(text)


def _unescape(text: str) -> str:
    out, i = [], 0
    while i < len(text):
        c = text[i]
        if c == "\\" and i + 1 < len(text):
            out.append({"n": "\n", "r": "\r", "\\": "\\"}.get(text[i + 1], text[i + 1]))
            i += 2
        else:
            out.append(c)
            i += 1
    return "".join(out)


def encode_row(row: dict, columns: list[str]) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow([encode_cell(row.get(c)) for c in columns])
    return buffer.getvalue()


def read_table(path: Path, factor_names=()) -> tuple[list[str], list[dict]]:
    """Header and typed rows of a results table (a cut-off last line is ignored)."""
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        data = data[:data.rfind(b"\n") + 1]
    reader = csv.reader(io.StringIO(data.decode()))
    try:
        header = next(reader)
    except StopIteration:
        return [], []
    rows = []
    for number, cells in enumerate(reader, start=2):
        if len(cells) != len(header):
            raise StudyFolderError(f"{path}: line {number} has {len(cells)} cells, the header {len(header)}")
        rows.append({c: decode_cell(c, v, c in factor_names) for c, v in zip(header, cells)})
    return header, rows


class ResultStore:
    """The results folder of one study (see the module docstring)."""

    def __init__(self, out_dir: Path | str, plan: Plan, resume: bool = False, log=print,
                 fmu_digest: str | None = None):
        self.out = Path(out_dir)
        self.plan = plan
        self.fmu_digest = fmu_digest
        self.columns = table_columns(plan.factor_names, mission=plan.study.mission is not None)
        self.path = self.out / RESULTS
        self.out.mkdir(parents=True, exist_ok=True)
        self._lock = open(self.out / ".lock", "w")
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._lock.close()
            raise StudyFolderError(f"{self.out} is in use by another 'eppo batch'") from None
        self.rows: dict[str, dict] = {}
        manifest = self.out / MANIFEST
        if manifest.is_file() or self.path.is_file():
            if not resume:
                self.close()
                raise StudyFolderError(f"{self.out} already holds a study; finish it with --resume or choose "
                                       f"another --out")
            self._reopen(manifest)
        else:
            if resume:
                log(f"{self.out}: nothing to resume, starting the study")
            self._create(manifest)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)

    def _manifest(self) -> dict:
        study = self.plan.study
        return {"name": study.name, "study_file": study.origin, "digest": self.plan.digest(),
                "fmu_digest": self.fmu_digest, "runs": len(self.plan.runs), "columns": self.columns}

    def _create(self, manifest: Path) -> None:
        for sub in ("traces", "errors", "replay"):
            shutil.rmtree(self.out / sub, ignore_errors=True)
        _atomic_text(self.out / "study.toml", Path(self.plan.study.origin).read_text())
        _atomic_text(self.path, encode_row({c: c for c in self.columns}, self.columns))
        _atomic_text(manifest, json.dumps(self._manifest(), indent=2) + "\n")

    def _reopen(self, manifest: Path) -> None:
        if not manifest.is_file():
            raise StudyFolderError(f"{self.out}: {RESULTS} without {MANIFEST}; not a batch folder")
        saved = json.loads(manifest.read_text())
        if saved.get("digest") != self.plan.digest():
            raise StudyFolderError(f"{self.out} holds another study (or this one changed since: plan digest "
                                   f"{saved.get('digest', '?')[:12]} there, {self.plan.digest()[:12]} now); "
                                   f"choose another --out")
        if saved.get("fmu_digest") != self.fmu_digest:
            raise StudyFolderError(f"{self.out}: the FMUs differ from those the study started with (SHA-256 "
                                   f"{str(saved.get('fmu_digest'))[:12]} there, {str(self.fmu_digest)[:12]} now): "
                                   f"its rows would mix two builds; use the same FMUs (--fmus) or another --out")
        raw = self.path.read_bytes()
        if raw and not raw.endswith(b"\n"):                    # a row cut off by a kill: run it again
            with open(self.path, "r+b") as handle:
                handle.truncate(raw.rfind(b"\n") + 1)
        header, rows = read_table(self.path, self.plan.factor_names)
        if header != self.columns:
            raise StudyFolderError(f"{self.path}: columns differ from the study's")
        planned = {r.run_id for r in self.plan.runs}
        for row in rows:
            rid = row["run_id"]
            if rid not in planned:
                raise StudyFolderError(f"{self.path}: run {rid!r} is not in the study's plan")
            if rid in self.rows:
                raise StudyFolderError(f"{self.path}: run {rid!r} appears twice")
            self.rows[rid] = row

    @property
    def done(self) -> set[str]:
        return set(self.rows)

    def append(self, outcome: RunOutcome, spec: RunSpec) -> None:
        """Store a finished run: traces, error and replay files first, the row last (the commit)."""
        rid = outcome.run_id
        if outcome.trace is not None:
            (self.out / "traces").mkdir(exist_ok=True)
            _atomic_array(self.out / "traces" / f"{rid}.csv", outcome.trace_columns, outcome.trace)
        if outcome.error_text:
            (self.out / "errors").mkdir(exist_ok=True)
            _atomic_text(self.out / "errors" / f"{rid}.txt", outcome.error_text)
        row = outcome.row
        if row.get("status") != "ok" or row.get("violation"):
            reason = "failed" if row.get("status") != "ok" else "minimum safety area entered"
            write_replay(spec, self.out / "replay", reason)
        os.write(self._fd, encode_row(row, self.columns).encode())
        os.fsync(self._fd)
        self.rows[rid] = {c: row.get(c) for c in self.columns}

    def finalise(self) -> Path:
        """Rewrite the complete table in plan order (atomically)."""
        order = {r.run_id: r.index for r in self.plan.runs}
        rows = sorted(self.rows.values(), key=lambda r: order[r["run_id"]])
        text = encode_row({c: c for c in self.columns}, self.columns) + "".join(encode_row(r, self.columns)
                                                                             for r in rows)
        os.close(self._fd)
        _atomic_text(self.path, text)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        return self.path

    def close(self) -> None:
        if getattr(self, "_fd", None) is not None:
            os.close(self._fd)
            self._fd = None
        if not self._lock.closed:
            fcntl.flock(self._lock, fcntl.LOCK_UN)
            self._lock.close()


def _atomic_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "w") as handle:
        handle.write(text)
        handle.flush()
        os.fsync(handle.fileno())
    tmp.replace(path)


def _atomic_array(path: Path, columns: list[str], table: np.ndarray) -> None:
    tmp = path.with_name(path.name + ".part")
    np.savetxt(tmp, table, delimiter=",", header=",".join(columns), comments="", fmt="%.17g")
    tmp.replace(path)


def read_trace(path: Path) -> dict[str, np.ndarray]:
    """A trace file as ``{column: values}``."""
    with open(path) as handle:
        header = handle.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(header)}

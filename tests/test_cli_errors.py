"""The `eppo` command on bad input and failing runs: one message naming the thing, exit 2
(1 for a run that failed, with what it produced written); outputs never lose an earlier good
run; strict JSON; batch workers die with their parent; run safety (step range, ground contact)."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
import zipfile
from pathlib import Path

import pytest

from orchestrator.cli import main
from orchestrator.cosim.interface import interface_from_fmu
from orchestrator.cosim.ssp import write_ssp
from orchestrator.cosim.system import Component, System
from orchestrator.flight.run import write_json

from test_master import test_fmus  # noqa: F401  (the session fixture of small FMUs)


def run_cli(capsys, *argv):
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def one_line_error(err: str, *words) -> None:
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err and all(w in lines[0] for w in words), err


@pytest.fixture()
def decay_ssp(test_fmus, tmp_path):
    """An SSP of the fixture decay FMU (x' = -a x + b u) with parameters a, b, u, fail_at."""
    def make(name="decay.ssp", **parameters):
        system = System(name="decay", components=(Component("Decay", str(test_fmus["decay"]),
                                                            {"a": 0.5, "b": 1.0, "u": 2.0, **parameters}),),
                        connections=(), step=0.1, stop_time=2.0)
        interfaces = {"Decay": interface_from_fmu(test_fmus["decay"])}
        return write_ssp(system, interfaces, tmp_path / name)
    return make


def strict_json(path: Path):
    def refuse(constant):
        raise ValueError(f"{path}: {constant} is not JSON")
    return json.loads(path.read_text(), parse_constant=refuse)


# -- one line naming the thing, exit 2 -------------------------------------------------------------

def test_directory_as_scenario(capsys, tmp_path):
    code, _, err = run_cli(capsys, "simulate", tmp_path, "--out", tmp_path / "o", "--engine", "blocks")
    assert code == 2
    one_line_error(err, str(tmp_path), "directory")


def test_out_that_is_a_file_or_cannot_be_created(capsys, tmp_path):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    code, _, err = run_cli(capsys, "simulate", "models/scenario_paper.toml", "--engine", "blocks", "--out", blocker)
    assert code == 2
    one_line_error(err, "--out", str(blocker), "not a directory")
    code, _, err = run_cli(capsys, "simulate", "models/scenario_paper.toml", "--engine", "blocks",
                           "--out", blocker / "sub")
    assert code == 2
    one_line_error(err, "--out", str(blocker / "sub"), "cannot create")


def test_non_utf8_scenario(capsys, tmp_path):
    bad = tmp_path / "latin1.toml"
    bad.write_bytes("name = 'caf\xe9'\n".encode("latin-1"))
    code, _, err = run_cli(capsys, "simulate", bad, "--engine", "blocks", "--out", tmp_path / "o")
    assert code == 2
    one_line_error(err, str(bad), "UTF-8")


def test_non_numeric_ssv_value(capsys, decay_ssp, tmp_path):
    path = decay_ssp()
    with zipfile.ZipFile(path) as zin:
        entries = {i.filename: zin.read(i) for i in zin.infolist()}
    entries["resources/Decay.ssv"] = entries["resources/Decay.ssv"].replace(b'value="0.5"', b'value="fast"')
    broken = tmp_path / "broken.ssp"
    with zipfile.ZipFile(broken, "w") as zout:
        for name, data in entries.items():
            zout.writestr(name, data)
    code, _, err = run_cli(capsys, "simulate", broken, "--out", tmp_path / "o")
    assert code == 2
    one_line_error(err, str(broken), "'Decay'", "'a'", "'fast'")


@pytest.mark.parametrize("delay", ["-1", "nan", "inf"])
def test_margins_delay_must_be_finite_and_not_negative(capsys, tmp_path, delay):
    code, _, err = run_cli(capsys, "margins", "--delay", delay, "--out", tmp_path / "m")
    assert code == 2
    one_line_error(err, "--delay")


def test_unreachable_scheduler(capsys, tmp_path, built_fmus):
    started = time.monotonic()
    code, _, err = run_cli(capsys, "batch", "batch_grid_example", "--scheduler", "tcp://127.0.0.1:9",
                           "--out", tmp_path / "b", "--fmus", Path(built_fmus["HelicopterPlant"]).parent)
    assert code == 2 and time.monotonic() - started < 60
    one_line_error(err, "--scheduler", "tcp://127.0.0.1:9")


def test_corrupt_fmu_in_an_ssp_is_named(capsys, decay_ssp, tmp_path):
    path = decay_ssp()
    with zipfile.ZipFile(path) as zin:
        entries = {i.filename: zin.read(i) for i in zin.infolist()}
    fmu = next(n for n in entries if n.endswith(".fmu"))
    entries[fmu] = b"not an FMU\n"
    broken = tmp_path / "corrupt.ssp"
    with zipfile.ZipFile(broken, "w") as zout:
        for name, data in entries.items():
            zout.writestr(name, data)
    code, _, err = run_cli(capsys, "simulate", broken, "--out", tmp_path / "o")
    assert code == 2
    one_line_error(err, "component 'Decay'", "not a readable FMU")


# -- outputs: never lose a good run, never leave stale files, strict JSON ---------------------------

def test_failed_simulate_keeps_the_earlier_results_and_a_new_run_removes_stale_files(capsys, decay_ssp, tmp_path):
    out = tmp_path / "out"
    assert run_cli(capsys, "simulate", decay_ssp("good.ssp"), "--out", out)[0] == 0
    good_csv, good_summary = (out / "results.csv").read_bytes(), (out / "summary.json").read_bytes()
    assert good_csv.count(b"\n") == 22                                  # header + 21 rows
    code, _, err = run_cli(capsys, "simulate", decay_ssp("bad.ssp", fail_at=0.5), "--out", out)
    assert code == 1 and "'Decay'" in err and "doStep" in err
    assert (out / "results.csv").read_bytes() == good_csv                # not truncated
    assert (out / "summary.json").read_bytes() == good_summary
    assert (out / "results.partial.csv").read_bytes().count(b"\n") == 7     # header + t = 0 .. 0.5
    assert "doStep" in (out / "error.txt").read_text()
    assert run_cli(capsys, "simulate", decay_ssp("good.ssp"), "--out", out)[0] == 0
    assert sorted(p.name for p in out.iterdir()) == ["results.csv", "summary.json"]


def test_simulate_of_an_ssp_leaves_no_temporary_folder(capsys, decay_ssp, tmp_path, monkeypatch):
    import tempfile
    private = tmp_path / "tmp"                  # this process's temporary folders only (/tmp is shared)
    private.mkdir()
    ssp, bad = decay_ssp(), decay_ssp("bad.ssp", fail_at=0.5)
    monkeypatch.setattr(tempfile, "tempdir", str(private))
    assert run_cli(capsys, "simulate", ssp, "--out", tmp_path / "o")[0] == 0
    assert run_cli(capsys, "simulate", bad, "--out", tmp_path / "o")[0] == 1
    assert run_cli(capsys, "export-ssp", ssp, "--out", tmp_path / "again.ssp")[0] == 0
    assert list(private.iterdir()) == []


def test_summary_json_is_strict_json(tmp_path):
    path = write_json(tmp_path / "s.json", {"a": math.inf, "b": [math.nan, 1.5], "c": {"d": -math.inf}})
    assert strict_json(path) == {"a": None, "b": [None, 1.5], "c": {"d": None}}


# -- run safety ------------------------------------------------------------------------------------

def test_a_step_beyond_what_the_controller_declares_is_refused_before_the_run(capsys, tmp_path):
    code, _, err = run_cli(capsys, "simulate", "models/scenario_paper.toml", "--engine", "blocks", "--step", "10",
                           "--out", tmp_path / "o")
    assert code == 2
    assert "component 'Controller': communication step 10 s is above its declared step_max = 0.2 s" in err
    assert not (tmp_path / "o" / "results.csv").exists()


def test_ground_contact_ends_the_run_as_a_reported_event(capsys, built_fmus, tmp_path):
    """The plant alone, no thrust: it falls from 3 m and the run ends at ground contact."""
    plant = built_fmus["HelicopterPlant"]
    system = System(name="drop", components=(Component("Plant", str(plant), {"h0": 3.0, "payload_mass": 10.0}),),
                    connections=(), step=0.02, stop_time=5.0)
    ssp = write_ssp(system, {"Plant": interface_from_fmu(plant)}, tmp_path / "drop.ssp")
    out = tmp_path / "out"
    code, stdout, _ = run_cli(capsys, "simulate", ssp, "--out", out)
    assert code == 0 and "ground contact" in stdout
    summary = strict_json(out / "summary.json")
    stopped = summary["stopped_by"]
    assert stopped["component"] == "Plant" and "ground contact" in stopped["reason"]
    fall = math.sqrt(2 * 3.0 / 9.81)                                    # 0.78 s in free fall (plus drag)
    assert fall - 0.05 < stopped["time"] < fall + 0.2
    assert summary["simulated_s"] == pytest.approx(stopped["time"])


# -- batch -----------------------------------------------------------------------------------------

def test_batch_with_failed_runs_exits_1_and_still_writes_its_report(capsys, built_fmus, tmp_path):
    study = tmp_path / "fail.toml"
    study.write_text(textwrap.dedent("""
        name = "fail"
        scenario = "scenario_paper"
        [set]
        stop_time = 1.0
        [grid]
        "Controller.Ki_phi" = [-1.0, 2.0]
        """))
    code, stdout, _ = run_cli(capsys, "batch", study, "--out", tmp_path / "b", "--workers", "1",
                              "--fmus", Path(built_fmus["HelicopterPlant"]).parent)
    assert code == 1 and "1 failed" in stdout
    assert (tmp_path / "b" / "report.html").is_file() and (tmp_path / "b" / "stats.json").is_file()


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_pool_workers_die_with_a_killed_batch(tmp_path):
    study = tmp_path / "long.toml"
    study.write_text(textwrap.dedent("""
        name = "long"
        scenario = "scenario_paper"
        engine = "blocks"
        [grid]
        method = ["improved", "traditional"]
        payload = [10.0, 16.0]
        """))
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "batch", str(study), "--out",
                             str(tmp_path / "b"), "--workers", "1"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        workers = []
        while time.monotonic() < deadline and not workers:
            time.sleep(0.2)
            workers = [p for p in _children(proc.pid) if "spawn_main" in Path(f"/proc/{p}/cmdline").read_text()]
        assert workers, "no pool worker started"
        time.sleep(1.0)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        deadline = time.monotonic() + 60      # a worker still importing notices only once its initializer runs
        while time.monotonic() < deadline and any(_alive(p) for p in workers):
            time.sleep(0.1)
        assert not any(_alive(p) for p in workers), f"workers {workers} outlived their parent"
    finally:
        if proc.poll() is None:
            proc.kill()
        for p in _children(proc.pid):
            os.kill(p, signal.SIGKILL)

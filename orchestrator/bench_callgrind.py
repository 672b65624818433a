"""Instruction counts per step and per layer of the paper flight (README "Performance").

``python -m orchestrator.bench_callgrind [--fmus DIR] [--engines a,b] [--mode compiled] [--out DIR] [--setup]``
runs, under ``valgrind --tool=callgrind``, one child that flies the paper run for 4 s and for
14 s on each engine (after a 0.2 s warm-up flight), each flight between two ``os.getppid()``
calls; ``--dump-before=getppid`` makes each flight a profile part of its own. The difference
of the two flights, over the 500 steps between, is the cost per step without the set-up; the
inclusive counts of named functions split it into layers. Instruction counts do not depend on
the load of a shared machine, which CPU times do. Takes several minutes (callgrind runs the
interpreter about 50 times slower).
"""
from __future__ import annotations

import argparse
import glob
import os
import re
import subprocess
import sys
from pathlib import Path

STOPS = (4.0, 14.0)
#: layer -> regular expression on callgrind_annotate's function name (inclusive counts)
FUNCTIONS = {
    "plant": r"__pyx_pw_\w*dynamics_\d+advance_floats$",
    "plant rate evaluations": r"__pyx_f_\w*dynamics_\d+PlantRates_evaluate$",
    "controller": r"__pyx_pw_\w*ControllerBlock_\d+step_values$",
    "commander": r"__pyx_pw_\w*AvoidanceCommanderBlock_\d+step$",
    "fmi2DoStep": r"^fmi2DoStep$", "fmi2SetReal": r"^fmi2SetReal$", "fmi2GetReal": r"^fmi2GetReal$",
    "fmi2GetInteger": r"^fmi2GetInteger$", "ffi_call": r"^ffi_call$", "ctypes": r"^PyCFuncPtr_call$",
    # our guard's direct path to the slave (fmus/guard_python.h), in place of pythonfmu's calls
    "direct doStep": r"^py_do_step(\.\w+)*$", "direct getReal": r"^py_get_real(\.\w+)*$",
    "direct setReal": r"^py_set_real(\.\w+)*$", "direct getInteger": r"^py_get_integer(\.\w+)*$",
    "collector": r"^gc_collect_main$",
}


def child(fmu_dir: str, engines: list[str]) -> None:
    from orchestrator.bench import Setup, engine_call
    for key in engines:
        engine_call(key, Setup(fmu_dir, "", 0.2))()
    for key in engines:
        for stop in STOPS:
            run = engine_call(key, Setup(fmu_dir, "", stop))
            os.getppid()                     # the profile part of this flight starts here ...
            run()
            os.getppid()                     # ... and ends here
    os.getppid()                             # the interpreter's exit is a part of its own


#: --setup: a flight this short after a warm-up run is the set-up of a run (design.md section 11)
SETUP_STOP = 0.1


def child_setup(fmu_dir: str, engines: list[str]) -> None:
    from orchestrator.bench import Setup, engine_call
    for key in engines:
        engine_call(key, Setup(fmu_dir, "", 0.2))()          # imports, first extraction and parse
    for key in engines:
        run = engine_call(key, Setup(fmu_dir, "", SETUP_STOP))
        os.getppid()
        run()
        os.getppid()
    os.getppid()


def analyse_setup(out: Path, engines: list[str]) -> dict[str, int]:
    """Instructions of each engine's short run (its set-up and 5 steps), from the last parts."""
    parts = sorted(glob.glob(str(out / "cg.out.*")), key=lambda p: int(p.rsplit(".", 1)[1]))
    last_flight = len(parts) - 2
    return {key: inclusive(parts[last_flight - 2 * (len(engines) - 1 - i)])["total"]
            for i, key in enumerate(engines)}


def inclusive(path: str) -> dict[str, int]:
    out = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", path],
                         capture_output=True, text=True, check=True).stdout
    counts = {"total": int(re.search(r"([\d,]+) \(100.0%\)\s+PROGRAM TOTALS", out).group(1).replace(",", ""))}
    for line in out.splitlines():
        found = re.match(r"\s*([\d,]+) \([^)]*\)\s+(\S+)", line)
        if not found:
            continue
        name = found.group(2).split(":")[-1]
        for key, pattern in FUNCTIONS.items():
            if key not in counts and re.search(pattern, name):
                counts[key] = int(found.group(1).replace(",", ""))
    return counts


def layers(per_step: dict[str, float]) -> dict[str, float]:
    """kI per step by layer (engine (b) has the FMI rows; (a) only the kernels and the rest)."""
    g = per_step.get
    kernels = g("plant", 0.0) + g("controller", 0.0) + g("commander", 0.0)
    rows = {"plant": g("plant", 0.0), "  of which rate evaluations": g("plant rate evaluations", 0.0),
            "controller": g("controller", 0.0), "commander": g("commander", 0.0)}
    do_step = g("fmi2DoStep", 0.0) + g("direct doStep", 0.0)
    if do_step:
        # pythonfmu's functions, or our guard's direct ones (EPPO_GUARD_DIRECT=0: pythonfmu's)
        fmi_get_set = (g("fmi2SetReal", 0.0) + g("fmi2GetReal", 0.0) + g("fmi2GetInteger", 0.0)
                       + g("direct getReal", 0.0) + g("direct setReal", 0.0) + g("direct getInteger", 0.0))
        rows["FMU doStep outside the kernels"] = do_step - kernels
        rows["FMI get/set"] = fmi_get_set
        rows["other FMI calls"] = g("ffi_call", 0.0) - do_step - fmi_get_set
        rows["ctypes call overhead"] = g("ctypes", 0.0) - g("ffi_call", 0.0)
        rows["master, exchange, recorder"] = g("total") - g("ctypes", 0.0)
    else:
        rows["wrappers, master, exchange, recorder"] = g("total") - kernels
    rows["collector (counted in the rows above)"] = g("collector", 0.0)
    rows["total"] = g("total")
    return rows


def analyse(out: Path, engines: list[str]) -> dict[str, dict[str, float]]:
    parts = sorted(glob.glob(str(out / "cg.out.*")), key=lambda p: int(p.rsplit(".", 1)[1]))
    last_flight = len(parts) - 2     # parts[-1]: up to the sentinel (the exit is dumped to cg.out itself)
    result = {}
    for i, key in enumerate(engines):
        index = {stop: last_flight - 2 * ((len(engines) - 1 - i) * len(STOPS) + (len(STOPS) - 1 - j))
                 for j, stop in enumerate(STOPS)}
        short, long = inclusive(parts[index[STOPS[0]]]), inclusive(parts[index[STOPS[1]]])
        steps = round((STOPS[1] - STOPS[0]) / 0.02)
        per_step = {k: (long[k] - short.get(k, 0)) / steps / 1000.0 for k in long}
        result[key] = layers(per_step)
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m orchestrator.bench_callgrind", description=__doc__.splitlines()[0])
    parser.add_argument("--fmus", default="build/fmus", help="built FMUs (default build/fmus)")
    parser.add_argument("--engines", default="a,b", help="engine keys of orchestrator.bench (default a,b)")
    parser.add_argument("--mode", default="compiled", choices=("compiled", "interpreted", "auto"),
                        help="EPPO_KERNELS of the child (default compiled)")
    parser.add_argument("--out", default="out/callgrind", help="folder for the profile parts")
    parser.add_argument("--setup", action="store_true",
                        help=f"instead: the instructions of one {SETUP_STOP} s run after a warm-up run "
                             "(a run's set-up and 5 steps)")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    engines = [e for e in args.engines.split(",") if e]
    if args.child:
        (child_setup if args.setup else child)(args.fmus, engines)
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for old in glob.glob(str(out / "cg.out*")):
        os.remove(old)
    command = ["valgrind", "--tool=callgrind", "--dump-before=getppid", f"--callgrind-out-file={out / 'cg.out'}",
               sys.executable, "-m", "orchestrator.bench_callgrind", "--child", "--fmus", str(Path(args.fmus).resolve()),
               "--engines", ",".join(engines)] + (["--setup"] if args.setup else [])
    done = subprocess.run(command, env={**os.environ, "EPPO_KERNELS": args.mode}, capture_output=True, text=True)
    if done.returncode != 0:
        print(done.stderr[-4000:], file=sys.stderr)
        return done.returncode
    if args.setup:
        for key, total in analyse_setup(out, engines).items():
            print(f"engine ({key}), {args.mode} kernels: {total / 1e9:.3f} thousand million instructions "
                  f"for a {SETUP_STOP} s run after a warm-up run (its set-up and 5 steps)")
        return 0
    for key, rows in analyse(out, engines).items():
        print(f"engine ({key}), {args.mode} kernels: thousand instructions per 0.02 s step")
        for name, value in rows.items():
            print(f"  {name:40s} {value:8.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

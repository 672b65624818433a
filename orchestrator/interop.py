"""Run an SSP archive written by :func:`orchestrator.cosim.ssp.write_ssp` in engines nobody here
wrote, and say what a non-Python host needs to load our pythonfmu FMUs.

One function per engine, all with the same call and the same result::

    run_ENGINE(ssp_path, step, stop, outputs) -> {"time": t, "Component.variable": values, ...}

The start time is the SSD's ``DefaultExperiment startTime`` (libcosim takes no other), the
parameters are the SSP's own SSV parameter sets, and ``outputs`` are component outputs. Each
engine's master is fixed-step **Jacobi** (every connection delayed one step), so compare them
with our master run as ``method="jacobi"`` at the same step (:func:`max_differences`). The
engine-specific details (when outputs are sampled, how time is counted, what differs) are in
each function's docstring; in short:

============  ===========  =============================  ===================  ======================
engine        samples      time                           initialisation       other differences
============  ===========  =============================  ===================  ======================
ecospy        t0 .. tN     accumulated ``t += h``         exchange             ignores rates; clock
                                                                               from 0
libcosim      t1 .. tN     integer nanoseconds            exchange             none found (rates
                                                                               honoured)
fmpy SSP      t1 .. tN     accumulated ``t += h``         none: the first      no rates
                                                          step gives 0.0 to
                                                          every input
ecos CLI      t0 .. tN     as ecospy                      exchange             as ecospy; CSV values
                                                                               to 6 decimals
============  ===========  =============================  ===================  ======================

The stepping is the same as ours (Jacobi); the **initialisation** differs. Our master enters
every component into initialisation mode and then, one after the other, feeds each input from
its source (its outputs after exitInitializationMode, or as read in initialisation mode);
ecos and libcosim exchange values *in* initialisation mode until nothing changes. Our FMUs
compute their outputs in initialisation mode, so both reach the same start and the same
flight (bit for bit in ecospy, 5e-10 in libcosim on the paper's 380 s Jacobi flight). fmpy
exchanges nothing and gives 0.0 to every input in the first step, which a closed loop carries
on: :func:`simulate_like` runs our master with each engine's initialisation, and then every
engine agrees with it to rounding (see tests/test_interop_paper.py).

The Vico/ecos engine (PyPI ``ecospy``) needs Debian's ``libtbb12``; its wheel ships the
``ecos`` and ``proxyfmu`` executables without the execute bit (:func:`make_ecos_executable`).
A host that is not a Python process needs libpython preloaded and the site-packages on
``PYTHONPATH`` (:func:`host_environment`).
"""
from __future__ import annotations

import csv
import importlib.util
import os
import shlex
import shutil
import stat
import subprocess
import sys
import sysconfig
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from orchestrator.cosim import master
from orchestrator.cosim.fmu_engine import fmu_runtimes
from orchestrator.cosim.interface import VarInfo, interface_from_fmu
from orchestrator.cosim.ssp import PARAMETER_SET, read_ssp
from orchestrator.cosim.system import System

Signals = dict[str, np.ndarray]
ENGINES = ("ecospy", "libcosim", "fmpy_ssp", "ecos_cli")
ECOS_BINARIES = ("ecos", "proxyfmu")
ECOS_CLI_MIN_STEPS = 10        # ecos 0.7.2 `simulate` divides by numSteps // 10 (SIGFPE below 10)


class EngineUnavailable(RuntimeError):
    """An engine is not installed or cannot start here; the message says what to install."""


class EngineError(RuntimeError):
    """An engine was found but failed to load or run the SSP; names the engine and the cause."""


# -- what every runner needs from the SSP ------------------------------------------------------

@dataclass(frozen=True)
class _Experiment:
    system: System
    interfaces: dict[str, dict[str, VarInfo]]
    start: float
    n_steps: int
    outputs: tuple[tuple[str, str, str], ...]      # (component, variable, FMI type)


def _experiment(ssp_path: Path | str, step: float, stop: float, outputs: Sequence[str],
                engine: str) -> _Experiment:
    """Read the SSP with our reader, check the grid and the requested outputs."""
    ssp_path = Path(ssp_path)
    folder = Path(tempfile.mkdtemp(prefix="eppo_interop_"))
    try:
        system, _ = read_ssp(ssp_path, folder)
        interfaces = {c.name: interface_from_fmu(c.source) for c in system.components}
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    start = system.start_time
    if not step > 0:
        raise ValueError(f"{engine}: step must be > 0, got {step!r}")
    steps = (stop - start) / step
    n_steps = int(round(steps))
    if n_steps < 1 or abs(steps - n_steps) > 1e-9 * max(1.0, steps):
        raise ValueError(f"{engine}: stop time {stop!r} is not start {start!r} + a positive whole number of "
                         f"steps {step!r}")
    picked = []
    for name in outputs:
        comp, _, var = name.partition(".")
        if comp not in interfaces:
            raise ValueError(f"{engine}: output {name!r}: {ssp_path.name} has no component {comp!r}")
        info = interfaces[comp].get(var)
        if info is None or info.causality != "output":
            raise ValueError(f"{engine}: output {name!r}: component {comp!r} has no output {var!r}")
        picked.append((comp, var, _engine_type(info.type)))
    return _Experiment(system, interfaces, start, n_steps, tuple(picked))


def _engine_type(fmi_type: str) -> str:
    """The engines' APIs read values by FMI 2.0 type: an FMI 3.0 Float64 as a Real, an Int32 as an
    Integer (design.md section 5.1)."""
    from orchestrator.cosim.checks import value_kind
    return {"real": "Real", "integer": "Integer"}.get(value_kind(fmi_type), fmi_type)


def _single_rate(exp: _Experiment, engine: str) -> None:
    multi = [c.name for c in exp.system.components if c.rate != 1]
    if multi:
        raise ValueError(f"{engine}: component {multi[0]!r} has rate {exp.system.component(multi[0]).rate}; "
                         f"{engine} steps every component at every step (it reads no rate from the SSP), so its "
                         f"run would not have our master's semantics")


def _zero_start(exp: _Experiment, engine: str) -> None:
    if exp.start != 0.0:
        raise ValueError(f"{engine}: the SSP starts at t={exp.start!r} s; ecos 0.7.2 passes the start time to "
                         f"setupExperiment only and counts its own time (and doStep's) from 0, so only a start "
                         f"at 0 s gives our master's time grid")


def _table(exp: _Experiment, rows: list[list[float]], times: list[float]) -> Signals:
    data = np.array(rows, dtype=float).reshape(len(rows), len(exp.outputs))
    out: Signals = {"time": np.array(times, dtype=float)}
    for j, (comp, var, _) in enumerate(exp.outputs):
        out[f"{comp}.{var}"] = data[:, j].copy()
    return out


# -- ecospy (Vico/ecos, in process) ---------------------------------------------------------------

def run_ecospy(ssp_path: Path | str, step: float, stop: float, outputs: Sequence[str]) -> Signals:
    """Run the SSP in the Vico/ecos engine (PyPI ``ecospy``) in a child Python process.

    ecos loads the FMUs into the process that calls it, and pythonfmu FMUs run their Python in
    that process's one interpreter: whatever this process has imported or changed of our
    packages would be what the FMUs run (seen: a test session's earlier tests left the FMUs
    returning zeros under ecos). A fresh interpreter per run keeps the engine independent of the
    caller; :func:`run_ecospy_here` is the same run in this process.
    """
    return _in_child_process("run_ecospy_here", str(ssp_path), float(step), float(stop), list(outputs))


_CHILD = """import pickle, sys
from orchestrator import interop
name, args = pickle.loads(open(sys.argv[1], "rb").read())
try:
    answer = (True, getattr(interop, name)(*args))
except Exception as exc:                      # handed to the parent, which raises it
    answer = (False, exc)
open(sys.argv[2], "wb").write(pickle.dumps(answer))
"""


def _kernels_of_this_process() -> dict[str, str]:
    """``EPPO_KERNELS`` for a child engine process: the kernels this process flies ours with
    (design.md section 11), so that the two flights differ by the engine only. A session that
    imported the kernels before ``eppo build`` compiled them runs the Python source, and a fresh
    interpreter would load the FMUs' compiled ones: the last bits of ``hypot`` differ. Empty
    when none or a mix is loaded (the child then decides as any host does)."""
    from eppo_blocks import compiled
    loaded = {state for state in compiled.status().values() if state != "not imported"}
    return {compiled.MODE_VARIABLE: loaded.pop()} if len(loaded) == 1 else {}


def _in_child_process(name: str, *args):
    """``name(*args)`` of this module in a fresh interpreter; its exception is raised here."""
    import pickle
    import warnings
    with tempfile.TemporaryDirectory(prefix="eppo_child_") as work:
        request, answer = Path(work, "request.pkl"), Path(work, "answer.pkl")
        request.write_bytes(pickle.dumps((name, args)))
        done = subprocess.run([sys.executable, "-c", _CHILD, str(request), str(answer)],
                              capture_output=True, text=True, env={**os.environ, **_kernels_of_this_process()})
        sys.stdout.write(done.stdout)
        sys.stderr.write(done.stderr)
        if not answer.is_file():
            raise EngineError(f"{name} in a child process ended with exit status {done.returncode} and no "
                              f"result: {done.stderr.strip()[-2000:]}")
        ok, value = pickle.loads(answer.read_bytes())
    if not ok:
        raise value
    if done.returncode != 0:
        warnings.warn(f"{name}: the child process returned its result, then exited with status "
                      f"{done.returncode}", RuntimeWarning, stacklevel=2)
    return value


def run_ecospy_here(ssp_path: Path | str, step: float, stop: float, outputs: Sequence[str]) -> Signals:
    """Run the SSP in the Vico/ecos engine in this process (PyPI ``ecospy``).

    Semantics (ecos 0.7.2 ``fixed_step_algorithm``, read from its source and checked here):

    - initialisation: ``enterInitializationMode(t0)``, then the SSP parameter set named
      :data:`~orchestrator.cosim.ssp.PARAMETER_SET` (ecos merges the component-level SSV files by
      their ``name``; without a name it applies none), N rounds of exchanging connections,
      ``exitInitializationMode``, one more exchange: :func:`simulate_like` ``"exchange"``;
    - each step: every instance gets its inputs, steps ``h`` and its outputs are read, then
      all connections are transferred: **Jacobi**; ``t`` is accumulated (``t += h``), so the
      time passed to ``doStep`` can differ from ``t0 + n*h`` by a few ulps;
    - sampled here after initialisation (``t0``) and after every step (``t1 .. tN``);
    - component rates: the SSP loader sets no step-size hint, so every component steps at
      every step; a system with a rate != 1 is refused (ValueError);
    - start time: ecos passes it to ``setupExperiment`` only; its clock (and the time given to
      ``doStep``) starts at 0 whatever the start, so an SSP that does not start at 0 is refused;
    - a failing ``doStep`` is not reported: ecos ignores the status (our FMUs return fmi2Error and
      refuse every later step, logging why; nothing crashes), so check the log or use our master.
    """
    exp = _experiment(ssp_path, step, stop, outputs, "ecospy")
    _single_rate(exp, "ecospy")
    _zero_start(exp, "ecospy")
    ecospy = _import_ecospy()
    ecospy.EcosLib.set_log_level("warn")
    try:
        sim = ecospy.EcosSimulation(step_size=float(step), ssp_path=str(Path(ssp_path).resolve()))
    except Exception as exc:       # ecospy raises a bare Exception with ecos' last error message
        raise EngineError(f"ecospy could not load {ssp_path}: {exc}") from exc
    getters = {"Real": sim.get_real, "Integer": sim.get_integer, "Enumeration": sim.get_integer,
               "Boolean": sim.get_bool}
    ids = [(getters[t], f"{c}::{v}") for c, v, t in exp.outputs]
    try:
        if not sim.init(float(exp.start), PARAMETER_SET):
            raise EngineError(f"ecospy: initialisation of {ssp_path} failed: {ecospy.EcosLib.get_last_error()}")
        rows, times = [[float(get(i)) for get, i in ids]], [sim.get_time()]
        for _ in range(exp.n_steps):
            sim.step(1)
            times.append(sim.get_time())
            rows.append([float(get(i)) for get, i in ids])
        sim.terminate()
    finally:
        sim.free()
    return _table(exp, rows, times)


def _import_ecospy():
    try:
        import ecospy
    except ImportError as exc:
        raise EngineUnavailable(f"ecospy is not installed (pip install 'eppo-cosim[interop]'): {exc}") from exc
    except OSError as exc:          # libecosc.so loads at import; it links libtbb.so.12
        raise EngineUnavailable(f"ecospy's libecosc.so does not load ({exc}); on Debian: "
                                f"apt-get install libtbb12") from exc
    return ecospy


# -- libcosim (Open Simulation Platform, in process) --------------------------------------------

def run_libcosim(ssp_path: Path | str, step: float | None, stop: float, outputs: Sequence[str]) -> Signals:
    """Run the SSP in the Open Simulation Platform's libcosim in this process (PyPI ``libcosimpy``).

    ``step=None`` uses the SSD's own step (the ``com.opensimulationplatform`` annotation that
    :func:`~orchestrator.cosim.ssp.write_ssp` writes); otherwise ``step`` overrides it.

    Semantics (libcosim ``fixed_step_algorithm``):

    - start values: each component's first SSV parameter set, set in the *instantiated*
      state (before ``setupExperiment``); libcosim drops (with a warning) values for variables
      that are neither parameters nor inputs;
    - initialisation: ``setupExperiment(t0, stop)``, ``enterInitializationMode``, N rounds of
      exchanging connections, ``exitInitializationMode``, one more exchange (as ecos:
      :func:`simulate_like` ``"exchange"``);
    - each step: all components step ``h`` (in a thread pool), then every connection is
      transferred: **Jacobi**; time is an integer count of nanoseconds, so ``h`` must be a
      whole number of ns and ``t_n = t0 + n*h`` is exact in ns (converted to seconds for doStep);
    - rates: ``osp:StepSizeHint`` (written for ``rate = k``) gives a decimation factor ``k``:
      the component steps ``k*h`` at ``n = 0, k, 2k, ...`` and a connection is transferred when
      both ends are at a macro-step boundary, which is our master's multi-rate rule;
    - sampled here after every step (``t1 .. tN``): libcosim initialises lazily at its first
      step, so it has no sample at ``t0``;
    - a failing step raises :class:`EngineError` with libcosim's message.
    """
    h = step if step is not None else _ssd_step(ssp_path)
    exp = _experiment(ssp_path, h, stop, outputs, "libcosim")
    execution_mod, observer_mod, logging_mod, internal = _import_libcosim()
    logging_mod.log_output_level(logging_mod.CosimLogLevel.WARNING)
    path = str(Path(ssp_path).resolve())
    try:
        if step is None:
            execution = execution_mod.CosimExecution.from_ssp_file(path)
        else:
            step_ns = int(round(step * 1e9))
            if step_ns <= 0 or abs(step_ns * 1e-9 - step) > 1e-9 * step:
                raise ValueError(f"libcosim: step {step!r} s is not a whole number of nanoseconds")
            execution = execution_mod.CosimExecution.from_ssp_file(path, step_size=step_ns)
    except AssertionError as exc:    # libcosimpy asserts on a null execution pointer
        raise EngineError(f"libcosim could not load {ssp_path}: {internal.get_last_error_message()}") from exc
    observer = observer_mod.CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    reads = _libcosim_reads(execution, observer, index, exp)
    rows, times = [], []
    for n in range(exp.n_steps):
        if not execution.step(1):
            raise EngineError(f"libcosim: step {n + 1} from t={exp.start + n * h:.6g} s failed: "
                              f"{internal.get_last_error_message()}")
        times.append(execution.status().current_time * 1e-9)
        row = [0.0] * len(exp.outputs)
        for read, refs, cols in reads:
            for col, value in zip(cols, read(refs)):
                row[col] = float(value)
        rows.append(row)
    del observer, execution
    return _table(exp, rows, times)


def _libcosim_reads(execution, observer, index, exp: _Experiment):
    """Group the outputs by component and FMI type: one observer call per group and step."""
    readers = {"Real": "last_real_values", "Integer": "last_integer_values",
               "Enumeration": "last_integer_values", "Boolean": "last_boolean_values"}
    refs = {}
    for comp in {c for c, _, _ in exp.outputs}:
        refs[comp] = {v.name.decode(): v.reference for v in execution.slave_variables(index[comp])}
    groups: dict[tuple[str, str], tuple[list[int], list[int]]] = {}
    for col, (comp, var, fmi_type) in enumerate(exp.outputs):
        vrs, cols = groups.setdefault((comp, readers[fmi_type]), ([], []))
        vrs.append(refs[comp][var])
        cols.append(col)
    return [(lambda r, m=method, i=index[comp]: getattr(observer, m)(i, r), vrs, cols)
            for (comp, method), (vrs, cols) in groups.items()]


def _import_libcosim():
    try:
        from libcosimpy import CosimExecution, CosimLogging, CosimObserver, _internal
    except (ImportError, OSError) as exc:
        raise EngineUnavailable("libcosimpy is not installed or its libcosimc.so does not load "
                                "(pip install 'eppo-cosim[interop]'): " + str(exc)) from exc
    return CosimExecution, CosimObserver, CosimLogging, _internal


def _ssd_step(ssp_path) -> float:
    system, folder = read_ssp(ssp_path, tempfile.mkdtemp(prefix="eppo_interop_"))
    shutil.rmtree(folder, ignore_errors=True)
    return system.step


# -- fmpy.ssp.simulate_ssp ------------------------------------------------------------------------

def run_fmpy_ssp(ssp_path: Path | str, step: float, stop: float, outputs: Sequence[str]) -> Signals:
    """Run the SSP with ``fmpy.ssp.simulation.simulate_ssp`` (fmpy's own SSP master).

    fmpy ignores the SSD's ParameterBindings, so the SSP's SSV values are read here (with our
    reader) and passed as its ``parameter_set`` (names ``Component.variable``).

    Semantics (fmpy 0.3.x, read from its source):

    - initialisation: ``setupExperiment(t0)``, the parameter set, ``enter/exitInitialization``;
      no values are exchanged: every connector starts at **0.0**, so the *first* step feeds 0.0
      to every input connector instead of the initialised outputs (our master and the others
      feed the initialised outputs). In an open chain the runs agree from the second step
      on; in a closed loop the first step's zeros last (our controller starts its references
      from its first inputs: an altitude reference of 0 m): compare with
      :func:`simulate_like` ``(system, "none")``;
    - each step: every component sets all its input connectors, steps ``h`` and reads its
      output connectors, then all connections are transferred: **Jacobi**; ``t`` is
      accumulated (``t += h``) and the loop runs while ``t < stop`` (so ``stop`` is passed
      as ``t0 + (N - 1/2) h`` to get exactly N steps);
    - an input connector that no connection drives is still set to 0.0 at every step, which is
      why :func:`~orchestrator.cosim.ssp.write_ssp` declares only driven inputs as connectors;
    - fmpy labels each row with the step's start time but records the outputs after the step:
      the rows are returned here at the step's end time ``t + h`` (``t1 .. tN``, no ``t0``);
    - rates are not supported (refused); fmpy matches parameters to components by name prefix,
      so a component name that begins another component's name is refused too.
    """
    exp = _experiment(ssp_path, step, stop, outputs, "fmpy_ssp")
    _single_rate(exp, "fmpy_ssp")
    names = [c.name for c in exp.system.components]
    for a in names:
        for b in names:
            if a != b and b.startswith(a):
                raise ValueError(f"fmpy_ssp: component name {a!r} is a prefix of {b!r}; fmpy would apply "
                                 f"{b!r}'s parameters to {a!r}")
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet
    parameters = [Parameter(name=f"{comp.name}.{key}", type=exp.interfaces[comp.name][key].type, value=value)
                  for comp in exp.system.components for key, value in comp.parameters.items()]
    try:
        table = simulate_ssp(str(ssp_path), start_time=exp.start, stop_time=exp.start + (exp.n_steps - 0.5) * step,
                             step_size=step, parameter_set=ParameterSet(name=PARAMETER_SET, parameters=parameters))
    except Exception as exc:                 # fmpy raises FMICallException / Exception from its parser
        raise EngineError(f"fmpy_ssp: {ssp_path}: {exc}") from exc
    if len(table) != exp.n_steps:
        raise EngineError(f"fmpy_ssp: {len(table)} steps instead of {exp.n_steps}")
    missing = [f"{c}.{v}" for c, v, _ in exp.outputs if f"{c}.{v}" not in table.dtype.names]
    if missing:
        raise EngineError(f"fmpy_ssp: output {missing[0]!r} is not a connector of the SSD")
    rows = [[float(row[f"{c}.{v}"]) for c, v, _ in exp.outputs] for row in table]
    return _table(exp, rows, list(table["time"] + step))


# -- the ecos command-line tool (a non-Python host) -----------------------------------------------

def run_ecos_cli(ssp_path: Path | str, step: float, stop: float, outputs: Sequence[str],
                 environment: Mapping[str, str] | None = None, timeout: float = 600.0) -> Signals:
    """Run the SSP with the ``ecos`` command-line tool (shipped in the ecospy wheel) in its own
    process: a C++ host with no Python of its own, loading our pythonfmu FMUs.

    ``environment`` is added to this process's environment; by default
    :func:`host_environment` (libpython preloaded, site-packages on PYTHONPATH): without
    them the tool crashes as soon as it instantiates a pythonfmu FMU.

    The command (``--noCsv`` off; the CSV is written as ``<ssp stem>.csv`` in the working
    directory, a temporary folder here)::

        ecos simulate --path SYSTEM.ssp --stepSize H --startTime T0 --stopTime T0+(N+1/2)H \\
             --parameterSet initialValues --csvConfig cfg.xml -l warn

    Semantics: the ecos engine's (see :func:`run_ecospy`: Jacobi, rates ignored, accumulated
    time). The tool stops when ``t + h > stopTime`` with the accumulated ``t``, which loses the
    last step for e.g. ``h = 0.1`` (``1.9000000000000004 + 0.1 > 2``), hence the half step
    added to the stop time. Samples: after initialisation and after every step
    (``t0 .. tN``); the CSV writes values with ``std::to_string`` (6 decimals, an absolute
    rounding error up to 5e-7) and the time with 6 significant digits, so the time returned is
    ``t0 + iterations*h`` from the CSV's iteration counter. ecos 0.7.2 needs at least
    :data:`ECOS_CLI_MIN_STEPS` steps (its progress report divides by ``N // 10``).
    """
    exp = _experiment(ssp_path, step, stop, outputs, "ecos_cli")
    _single_rate(exp, "ecos_cli")
    _zero_start(exp, "ecos_cli")
    if exp.n_steps < ECOS_CLI_MIN_STEPS:
        raise ValueError(f"ecos_cli: {exp.n_steps} steps; the ecos 0.7.2 command-line tool needs at least "
                         f"{ECOS_CLI_MIN_STEPS} (it crashes with SIGFPE below)")
    ecos = ecos_executable()
    env = dict(os.environ)
    env.update(host_environment() if environment is None else environment)
    ssp_path = Path(ssp_path).resolve()
    work = Path(tempfile.mkdtemp(prefix="eppo_ecos_cli_"))
    try:
        config = work / "csv_config.xml"
        config.write_bytes(_ecos_csv_config(exp.outputs))
        command = [str(ecos), "simulate", "--path", str(ssp_path), "--stepSize", repr(float(step)),
                   "--startTime", repr(float(exp.start)),
                   "--stopTime", repr(exp.start + (exp.n_steps + 0.5) * step),
                   "--parameterSet", PARAMETER_SET, "--csvConfig", str(config), "-l", "warn"]
        try:
            done = subprocess.run(command, cwd=work, env=env, capture_output=True, text=True, timeout=timeout,
                                  stdin=subprocess.DEVNULL)
        except subprocess.TimeoutExpired as exc:
            raise EngineError(f"ecos_cli: no result after {timeout:g} s: {shlex.join(command)}") from exc
        if done.returncode != 0:
            hint = (" (a pythonfmu FMU in a non-Python host needs LD_PRELOAD=<libpython> and PYTHONPATH: "
                    "see `eppo env`)" if done.returncode in (-11, 139) else "")
            tail = "\n  ".join((done.stdout + done.stderr).strip().splitlines()[-10:])
            raise EngineError(f"ecos_cli: exit status {done.returncode}{hint}: {shlex.join(command)}\n  {tail}")
        result = work / f"{ssp_path.stem}.csv"
        if not result.is_file():
            raise EngineError(f"ecos_cli: the tool wrote no {result.name}: {done.stdout[-500:]}")
        return _read_ecos_csv(result, exp, step)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _ecos_csv_config(outputs) -> bytes:
    """The ``--csvConfig`` file: log only the requested variables (ecos' ``ecos:CsvConfig``)."""
    root = ET.Element("ecos:CsvConfig", {"xmlns:ecos": "urn:ecos:csv-config"})
    comps = ET.SubElement(root, "ecos:components")
    by_comp: dict[str, list[str]] = {}
    for comp, var, _ in outputs:
        by_comp.setdefault(comp, []).append(var)
    for comp, variables in by_comp.items():
        c_el = ET.SubElement(comps, "ecos:component", name=comp)
        for var in variables:
            ET.SubElement(c_el, "ecos:variable", name=var)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _read_ecos_csv(path: Path, exp: _Experiment, step: float) -> Signals:
    with path.open(newline="") as handle:
        reader = csv.reader(handle, skipinitialspace=True)
        header = next(reader)
        body = [row for row in reader if row]
    columns = {name.rsplit("[", 1)[0]: j for j, name in enumerate(header)}
    try:
        picks = [columns[f"{c}::{v}"] for c, v, _ in exp.outputs]
    except KeyError as exc:
        raise EngineError(f"ecos_cli: {path.name} has no column {exc.args[0]!r} (header: {header})") from None
    rows = [[float(row[j]) for j in picks] for row in body]
    times = [exp.start + int(row[0]) * step for row in body]
    if len(rows) != exp.n_steps + 1:
        raise EngineError(f"ecos_cli: {len(rows) - 1} steps in {path.name} instead of {exp.n_steps}")
    return _table(exp, rows, times)


def ecos_executable() -> Path:
    """The ``ecos`` tool of the installed ecospy wheel (found without importing ecospy)."""
    spec = importlib.util.find_spec("ecospy")
    if spec is None or not spec.submodule_search_locations:
        raise EngineUnavailable("ecospy is not installed (pip install 'eppo-cosim[interop]'); "
                                "it ships the ecos tool")
    tool = Path(list(spec.submodule_search_locations)[0]) / "binaries" / "ecos"
    if not tool.is_file():
        raise EngineUnavailable(f"the ecospy wheel has no {tool}")
    if not os.access(tool, os.X_OK):
        raise EngineUnavailable(f"{tool} is not executable (the wheel ships it without the execute bit): "
                                f"chmod +x it and its proxyfmu, or run `python -c 'from orchestrator.interop "
                                f"import make_ecos_executable as m; m()'`")
    return tool


def make_ecos_executable() -> list[Path]:
    """Set the execute bit on the ``ecos`` and ``proxyfmu`` binaries of the ecospy wheel (an
    install step: ``make`` runs it after ``pip install``); returns the files changed."""
    spec = importlib.util.find_spec("ecospy")
    if spec is None or not spec.submodule_search_locations:
        raise EngineUnavailable("ecospy is not installed")
    changed = []
    for name in ECOS_BINARIES:
        tool = Path(list(spec.submodule_search_locations)[0]) / "binaries" / name
        if tool.is_file() and not os.access(tool, os.X_OK):
            tool.chmod(tool.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
            changed.append(tool)
    return changed


# -- what a non-Python host needs ------------------------------------------------------------------

def host_environment() -> dict[str, str]:
    """Environment variables with which a non-Python host (the ``ecos`` tool, a C++ or Java
    co-simulation engine) can load this project's pythonfmu FMUs on this machine (Linux):

    - ``LD_PRELOAD``: the shared libpython of this interpreter. pythonfmu's binary does not
      link libpython; it expects the host to provide Python's symbols;
    - ``PYTHONPATH``: the site-packages holding numpy and the other packages the FMUs import
      (the embedded interpreter does not see an activated venv). The FMUs carry
      ``eppo_blocks`` and ``pythonfmu`` in their resources.

    The host must use this same Python version (3.x of ``LD_PRELOAD``).
    """
    if not sys.platform.startswith("linux"):
        raise EngineUnavailable(f"host_environment covers Linux (LD_PRELOAD); this is {sys.platform}")
    return {"LD_PRELOAD": str(libpython_path()), "PYTHONPATH": os.pathsep.join(_site_packages())}


def environment_lines(environment: Mapping[str, str] | None = None) -> list[str]:
    """``export NAME=value`` lines (shell-quoted) for :func:`host_environment`."""
    env = host_environment() if environment is None else environment
    return [f"export {name}={shlex.quote(value)}" for name, value in env.items()]


def libpython_path() -> Path:
    """The shared libpython of the running interpreter (e.g. ``.../libpython3.11.so.1.0``)."""
    soname = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY")
    candidates = [Path(d) / soname for d in (sysconfig.get_config_var("LIBDIR"), Path(sys.base_prefix) / "lib",
                                              sysconfig.get_config_var("LIBPL")) if d and soname]
    for path in candidates:
        if path.is_file() and ".so" in path.name:
            return path
    raise EngineUnavailable(f"no shared libpython for {sys.executable} (looked for {soname!r} in "
                            f"{', '.join(str(p.parent) for p in candidates)}): this Python was built without "
                            f"--enable-shared, so no non-Python host can run pythonfmu FMUs with it")


def _site_packages() -> list[str]:
    paths = [sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"],
             str(Path(np.__file__).resolve().parent.parent)]
    out: list[str] = []
    for p in paths:
        if p not in out and Path(p).is_dir():
            out.append(p)
    return out


# -- our master with another engine's initialisation ---------------------------------------------

INITIALISATIONS = ("ours", "exchange", "none")
ENGINE_INITIALISATION = {"ecospy": "exchange", "libcosim": "exchange", "ecos_cli": "exchange", "fmpy_ssp": "none"}
EXCHANGE_ROUNDS = 10


def simulate_like(system: System, initialisation: str, base_dir: Path | str | None = None) -> Signals:
    """Run ``system`` with our master (:func:`orchestrator.cosim.master.run` on the FMUs) but with the
    initialisation of another engine; the stepping is our master's, unchanged.

    The engines step like our Jacobi master; they initialise differently, and a closed loop
    carries that difference on: the controller's outputs after initialisation are the commands
    the plant flies during the first step, and the controller starts its references from the
    inputs of its first step. ``initialisation`` is one of:

    - ``"ours"``: :func:`orchestrator.cosim.master.run` as it is: every component enters
      initialisation mode; then one after the other in Gauss-Seidel order each input is fed,
      before ``exitInitializationMode``, from its source: the outputs after exit of a source
      already initialised, the outputs read in initialisation mode of one that comes later;
    - ``"exchange"`` (ecos, libcosim): every component enters initialisation mode with its
      parameters and start values; then, until nothing changes (at most
      :data:`EXCHANGE_ROUNDS` rounds), every connection copies its source's output *as read in
      initialisation mode* to its input; then every component exits. For FMUs whose outputs
      are valid in initialisation mode (ours) this gives what ``"ours"`` gives; for FMUs that
      compute them only in ``exitInitializationMode`` an output read there is its start value;
    - ``"none"`` (fmpy's SSP runner): no value is exchanged at initialisation (inputs keep
      their start values) and the first step gives 0.0 to every connected input (fmpy's
      connectors start at 0.0 and are written only after a step).

    In all three the first step's inputs are otherwise the outputs after initialisation, and
    every step is Jacobi or Gauss-Seidel as ``system.method`` says.
    """
    if initialisation not in INITIALISATIONS:
        raise ValueError(f"initialisation {initialisation!r} is not one of {', '.join(INITIALISATIONS)}")
    with fmu_runtimes(system, base_dir) as (runtimes, interfaces):
        if initialisation != "ours":
            coordinator = _Coordinator(system, runtimes, initialisation)
            runtimes = {name: _LikeRuntime(rt, coordinator) for name, rt in runtimes.items()}
        return signals_of(master.run(system, runtimes, interfaces))


class _Coordinator:
    """Enters every component into initialisation mode at once and exchanges values there."""

    def __init__(self, system: System, runtimes, initialisation: str):
        self.system, self.runtimes, self.initialisation = system, runtimes, initialisation
        self.entered = False

    def enter_all(self, start_time: float, stop_time: float) -> None:
        for comp in self.system.components:
            self.runtimes[comp.name].enter_initialization(start_time, stop_time, dict(comp.parameters))
        self.entered = True
        if self.initialisation != "exchange":
            return
        current: dict[tuple[str, str], float] = {}
        for _ in range(EXCHANGE_ROUNDS):
            changed = False
            for c in self.system.connections:
                value = self.runtimes[c.start].get([c.start_var], start_time)[0]
                if current.get((c.end, c.end_var)) != value:
                    self.runtimes[c.end].set_values({c.end_var: value}, start_time)
                    current[(c.end, c.end_var)] = value
                    changed = True
            if not changed:
                return
        raise EngineError(f"initialisation by exchange: the inputs still change after {EXCHANGE_ROUNDS} rounds")


class _LikeRuntime:
    """A runtime of :mod:`orchestrator.cosim.runtime` whose initialisation is the coordinator's."""

    def __init__(self, runtime, coordinator: _Coordinator):
        self.runtime, self.coordinator = runtime, coordinator
        self.first_step = True

    def wire(self, inputs, outputs) -> None:
        self.runtime.wire(inputs, outputs)

    def enter_initialization(self, start_time: float, stop_time: float, start_values) -> None:
        if not self.coordinator.entered:
            self.coordinator.enter_all(start_time, stop_time)

    def set_values(self, values, time: float) -> None:
        """Inputs fed by our master from initialised sources: the engines mimicked do not."""

    def exit_initialization(self, start_time: float) -> None:
        self.runtime.exit_initialization(start_time)

    def set_inputs(self, signals: np.ndarray, time: float) -> None:
        if self.first_step and self.coordinator.initialisation == "none":
            signals = np.zeros_like(signals)
        self.first_step = False
        self.runtime.set_inputs(signals, time)

    def step(self, time: float, step: float) -> None:
        self.runtime.step(time, step)

    def read_outputs(self, signals: np.ndarray, time: float) -> None:
        self.runtime.read_outputs(signals, time)

    def get(self, names, time: float) -> list[float]:
        return self.runtime.get(names, time)

    def close(self) -> None:
        self.runtime.close()


# -- availability and comparison -------------------------------------------------------------------

def check_engine(name: str) -> None:
    """Raise :class:`EngineUnavailable` (saying what to install) unless engine ``name`` can run."""
    if name == "ecospy":
        _import_ecospy()
    elif name == "libcosim":
        _import_libcosim()
    elif name == "fmpy_ssp":
        try:
            import fmpy.ssp.simulation  # noqa: F401
            import lxml  # noqa: F401   (fmpy validates the SSD with lxml)
        except ImportError as exc:
            raise EngineUnavailable(f"fmpy's SSP runner does not import: {exc}") from exc
    elif name == "ecos_cli":
        tool = ecos_executable()
        env = dict(os.environ, **host_environment())
        done = subprocess.run([str(tool), "--version"], env=env, capture_output=True, text=True, timeout=60,
                              stdin=subprocess.DEVNULL)
        if done.returncode != 0:
            output = (done.stdout + done.stderr).strip()[-300:]
            raise EngineUnavailable(f"{tool} --version failed ({done.returncode}): {output} "
                                    f"(on Debian it needs: apt-get install libtbb12)")
    else:
        raise ValueError(f"unknown engine {name!r}; known: {', '.join(ENGINES)}")


RUNNERS: dict[str, Callable[..., Signals]] = {"ecospy": run_ecospy, "libcosim": run_libcosim,
                                              "fmpy_ssp": run_fmpy_ssp, "ecos_cli": run_ecos_cli}


def signals_of(results) -> Signals:
    """Our master's :class:`~orchestrator.cosim.master.Results` as a ``{"time": ..., column: ...}`` dict."""
    out: Signals = {"time": np.asarray(results.time, dtype=float)}
    for j, column in enumerate(results.columns):
        out[column] = np.asarray(results.data[:, j], dtype=float)
    return out


def on_grid(signals: Mapping[str, np.ndarray], start: float, step: float) -> dict[int, int]:
    """``{n: row}`` for the rows of ``signals`` at communication points ``t_n = start + n*step``."""
    n = np.rint((np.asarray(signals["time"]) - start) / step).astype(int)
    off = np.abs(np.asarray(signals["time"]) - (start + n * step))
    bad = np.flatnonzero(off > 1e-6 * step)
    if bad.size:
        raise ValueError(f"sample at t={signals['time'][bad[0]]!r} is not on the grid {start!r} + n*{step!r}")
    return {int(k): row for row, k in enumerate(n)}


def max_differences(reference: Mapping[str, np.ndarray], other: Mapping[str, np.ndarray], start: float,
                    step: float, columns: Sequence[str] | None = None,
                    from_step: int = 0) -> tuple[dict[str, float], list[int]]:
    """Largest absolute difference per column over the communication points both have
    (``n >= from_step``), and those points' indices ``n``."""
    ref_rows, other_rows = on_grid(reference, start, step), on_grid(other, start, step)
    common = sorted(k for k in ref_rows.keys() & other_rows.keys() if k >= from_step)
    if not common:
        raise ValueError("the two runs have no communication point in common")
    columns = [c for c in other if c != "time"] if columns is None else list(columns)
    ia = [ref_rows[k] for k in common]
    ib = [other_rows[k] for k in common]
    diffs = {}
    for col in columns:
        if col not in reference or col not in other:
            where = "the reference" if col not in reference else "the other run"
            raise KeyError(f"column {col!r} is missing from {where}")
        diffs[col] = float(np.max(np.abs(np.asarray(reference[col])[ia] - np.asarray(other[col])[ib])))
    return diffs, common


# -- the comparison, as a command ---------------------------------------------------------------

@dataclass(frozen=True)
class EngineComparison:
    """One engine against our master: with the engine's initialisation and with ours."""
    engine: str
    initialisation: str
    wall_time_s: float
    like: dict[str, float]          # column -> max |engine - ours with the engine's initialisation|
    ours: dict[str, float]          # column -> max |engine - ours as it is|
    points: int                     # communication points compared


def compare(ssp_path: Path | str, stop: float | None = None, step: float | None = None,
            engines: Sequence[str] = ENGINES) -> list[EngineComparison]:
    """Run the SSP in each engine and in our master (Jacobi at the same step, every step
    recorded, with ours and with each engine's initialisation); every output our master
    records is compared."""
    import dataclasses
    import time as wallclock
    folder = Path(tempfile.mkdtemp(prefix="eppo_compare_"))
    try:
        system, _ = read_ssp(ssp_path, folder)
        changes = {"method": "jacobi", "record_interval": None}
        if stop is not None:
            changes["stop_time"] = stop
        if step is not None:
            changes["step"] = step
        system = dataclasses.replace(system, **changes)
        ours = {init: simulate_like(system, init) for init in {"ours", *(ENGINE_INITIALISATION[e] for e in engines)}}
        columns = [c for c in ours["ours"] if c != "time"]
        out = []
        for name in engines:
            check_engine(name)
            started = wallclock.perf_counter()
            theirs = RUNNERS[name](ssp_path, system.step, system.stop_time, columns)
            wall = wallclock.perf_counter() - started
            init = ENGINE_INITIALISATION[name]
            like, common = max_differences(ours[init], theirs, system.start_time, system.step, columns)
            plain, _ = max_differences(ours["ours"], theirs, system.start_time, system.step, columns)
            out.append(EngineComparison(name, init, wall, like, plain, len(common)))
        return out
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _worst(diffs: Mapping[str, float]) -> str:
    column = max(diffs, key=diffs.get)
    return f"{diffs[column]:.3g} ({column})"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m orchestrator.interop SYSTEM.ssp [--stop S] [--step H] [--engine NAME ...]``:
    print, per engine, the largest difference from our master with that engine's
    initialisation and with ours."""
    import argparse
    # The FMUs then use this process's eppo_blocks and models (pythonfmu shares one
    # interpreter): pythonfmu 0.7 re-executes an FMU's script at every instantiation, and a
    # script re-executed after an earlier engine deleted its extracted resources would find
    # cached packages that point at the deleted folder (README, "Using the FMUs in other tools").
    import eppo_blocks.plant.dynamics  # noqa: F401
    import models  # noqa: F401
    parser = argparse.ArgumentParser(prog="python -m orchestrator.interop", description=main.__doc__)
    parser.add_argument("ssp", help="SSP archive (e.g. from `eppo export-ssp`)")
    parser.add_argument("--stop", type=float, help="stop time, s (default: the SSP's)")
    parser.add_argument("--step", type=float, help="communication step, s (default: the SSP's)")
    parser.add_argument("--engine", action="append", choices=ENGINES, help="engine (repeatable; default: all)")
    args = parser.parse_args(argv)
    rows = compare(args.ssp, args.stop, args.step, args.engine or ENGINES)
    print(f"{'engine':9s} {'initialisation':14s} {'points':>6s} {'wall s':>6s}  "
          f"{'max |engine - ours with its initialisation|':44s} max |engine - ours|")
    for r in rows:
        path = ", ".join(f"{c.split('.')[1]} {r.ours[c]:.3g} m"
                         for c in ("Plant.x", "Plant.y", "Plant.h") if c in r.ours)
        print(f"{r.engine:9s} {r.initialisation:14s} {r.points:6d} {r.wall_time_s:6.1f}  "
              f"{_worst(r.like):44s} {_worst(r.ours)}; {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

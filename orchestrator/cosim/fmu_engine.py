"""Engines: run a system on FMUs through fmpy (``fmu``); the blocks engine lives in
:mod:`orchestrator.cosim.blocks_engine`."""
from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from orchestrator.cosim import extraction, master
from orchestrator.cosim.runtime import FmuRuntime
from orchestrator.cosim.system import System


def resolve_source(system: System, base_dir: Path | str | None, name: str) -> Path:
    comp = system.component(name)
    path = Path(comp.source)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    if not path.is_file():
        raise FileNotFoundError(f"component {name!r}: FMU file {path} not found")
    return path


def fmu_interfaces(system: System, base_dir: Path | str | None = None) -> dict[str, dict]:
    """``{component: interface}`` from the FMU files' model descriptions (no instance, nothing
    extracted; each file read once per process while unchanged: orchestrator/cosim/extraction.py);
    a missing or unreadable file is an error naming the component."""
    out = {}
    for comp in system.components:
        path = resolve_source(system, base_dir, comp.name)
        out[comp.name] = extraction.description(path, comp.name)[1]
    return out


@contextmanager
def fmu_runtimes(system: System, base_dir: Path | str | None = None,
                 interfaces: dict | None = None) -> Iterator[tuple[dict, dict]]:
    """Instantiate every component of ``system`` from its FMU.

    Each FMU file is extracted once per process while it is unchanged, and the folder kept for
    the next run (orchestrator/cosim/extraction.py, design.md section 11). On the way out every
    instance is ended with what FMI allows in its state and freed (see
    :meth:`~orchestrator.cosim.fmu_instance.FmuInstance.close`), each even if another's close
    fails."""
    interfaces = interfaces if interfaces is not None else fmu_interfaces(system, base_dir)
    runtimes = {}
    try:
        for comp in system.components:
            path = resolve_source(system, base_dir, comp.name)
            entry = extraction.extracted(path, comp.name)
            runtimes[comp.name] = FmuRuntime(comp.name, path, interfaces[comp.name], entry.folder)
        yield runtimes, interfaces
    finally:
        errors = []
        for rt in runtimes.values():
            try:
                rt.close()
            except Exception as exc:                    # noqa: BLE001 - the others are freed first
                errors.append(exc)
    if errors:                                          # only when nothing else went wrong first
        raise errors[0]


def simulate_fmus(system: System, base_dir: Path | str | None = None,
                  progress: master.Progress | None = None) -> master.Results:
    """Run ``system`` on its FMUs; see :func:`orchestrator.cosim.master.run` for the semantics.
    The system is checked on the FMUs' interfaces before any FMU is instantiated."""
    interfaces = fmu_interfaces(system, base_dir)
    master.check(system, interfaces)
    with fmu_runtimes(system, base_dir, interfaces) as (runtimes, interfaces):
        return master.run(system, runtimes, interfaces, progress)

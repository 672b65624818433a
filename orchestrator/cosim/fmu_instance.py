"""A thin typed wrapper around one fmpy ``FMU2Slave``: variables by name, one error path.

Every failing FMI call raises :class:`FmuError`, which names the FMU instance, the call,
the simulation time and the FMU's own log lines, so that nothing is lost on the way up.
"""
from __future__ import annotations

import re
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

from fmpy import extract, read_model_description
from ctypes import byref

from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)
from fmpy.logging import addLoggerProxy


FMI2_DISCARD, FMI2_ERROR, FMI2_FATAL = 2, 3, 4
FMI2_TERMINATED = 3                     # fmi2StatusKind fmi2Terminated
FMI2_LAST_SUCCESSFUL_TIME = 2           # fmi2StatusKind fmi2LastSuccessfulTime

# FMI 2.0 co-simulation states this wrapper tracks (FMI 2.0 section 4.2.4, the state machine):
INSTANTIATED, INITIALISATION, SLAVE_INITIALISED, FAILED, DEAD, TERMINATED = (
    "instantiated", "initialisation mode", "slave initialised", "error", "fatal", "terminated")


class FmuLoadError(ValueError):
    """An FMU file cannot be read or instantiated; names the component and the file."""


def _route_log_line(component, instance_name, status, category, message) -> None:
    """The one logger of the process: fmpy's native proxy keeps only the logger registered
    last, so every instance's lines come here and are routed by instance name."""
    name = instance_name.decode(errors="replace") if instance_name else ""
    category = category.decode(errors="replace") if category else ""
    _LOG_LINES.setdefault(name, []).append(f"[{category}] {message.decode(errors='replace')}")


_LOG_LINES: dict[str, list[str]] = {}           # instance name -> its log lines (names unique per process)
_ROUTING_LOGGER = fmi2CallbackLoggerTYPE(_route_log_line)


class FmuError(RuntimeError):
    """An FMI call failed; carries the instance, the call, the time and the FMU's log."""

    def __init__(self, instance: str, call: str, time: float | None, status_text: str, log: list[str],
                 status: int | None = None):
        self.instance, self.call, self.time, self.log = instance, call, time, list(log)
        self.status = status
        when = f" at t={time:.6g} s" if time is not None else ""
        detail = "\n  ".join(log[-10:]) if log else "(the FMU logged nothing)"
        super().__init__(f"FMU {instance!r}: {call} failed{when}: {status_text}\n  {detail}")


@dataclass
class FmuInstance:
    """One instantiated co-simulation FMU with name-based access to its variables."""
    path: Path
    name: str
    slave: FMU2Slave
    model_description: object
    unzip_dir: Path
    log_lines: list
    state: str = INSTANTIATED     # FMI 2.0 state, for close(): what may still be called

    @property
    def dead(self) -> bool:
        """A call returned fmi2Fatal: nothing may be called any more (see close())."""
        return self.state == DEAD

    @classmethod
    def load(cls, path: Path | str, name: str, unzip_dir: Path | None = None,
             model_description=None) -> "FmuInstance":
        """Instantiate the FMU file ``path`` (extracted into ``unzip_dir`` if given, else into a
        folder of its own, removed by :meth:`close`); ``model_description``: fmpy's, if read
        (else read once per unchanged file and process, orchestrator/cosim/extraction.py)."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"component {name!r}: FMU file {path} not found (run 'eppo build' first)")
        if model_description is None:                  # read once per unchanged file and process
            from orchestrator.cosim.extraction import model_description as cached_description
            model_description = cached_description(path, name)
        md = model_description
        if md.coSimulation is None:
            raise FmuLoadError(f"component {name!r}: FMU {path} has no co-simulation interface")
        slave_class = FMU2Slave
        if str(md.fmiVersion).startswith("3."):            # FMI 3.0: orchestrator/cosim/fmi3.py
            from orchestrator.cosim.fmi3 import FMU3Slave, Fmu3Instance
            cls, slave_class = Fmu3Instance, FMU3Slave
        unzip = Path(unzip_dir) if unzip_dir else Path(extract(str(path)))
        try:
            slave = slave_class(guid=md.guid, unzipDirectory=str(unzip),
                              modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        except Exception as exc:            # noqa: BLE001 - the shared library does not load
            if not unzip_dir:
                shutil.rmtree(unzip, ignore_errors=True)
            raise FmuLoadError(f"component {name!r}: the binary of FMU {path} does not load: {exc}") from None
        inst = cls(path, name, slave, md, unzip, [])
        try:
            inst._instantiate()
        except Exception:
            if not unzip_dir:
                shutil.rmtree(unzip, ignore_errors=True)
            raise
        return inst

    def _instantiate(self) -> None:
        _LOG_LINES[self.name] = self.log_lines
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = _ROUTING_LOGGER
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(callbacks))       # formats the FMU's printf-style messages
        self._callbacks = callbacks            # ctypes callbacks must outlive the instance
        try:
            self.slave.instantiate(loggingOn=True, callbacks=callbacks)
        except Exception as exc:            # noqa: BLE001 - fmpy raises a plain Exception on NULL
            del _LOG_LINES[self.name]
            self.state = DEAD               # no instance: nothing to free
            raise FmuError(self.name, "instantiate", None, str(exc), self.log_lines) from None
        self.variables = {v.name: v for v in self.model_description.modelVariables}

    def call(self, what: str, time: float | None, fn):
        try:
            return fn()
        except FMICallException as exc:
            if exc.status >= FMI2_FATAL:
                self.state = DEAD
            elif exc.status >= FMI2_ERROR:
                self.state = FAILED
            raise FmuError(self.name, what, time, str(exc), self.log_lines, exc.status) from exc

    def enter(self, start_time: float, stop_time: float | None) -> None:
        """setupExperiment and enterInitializationMode."""
        self.call("setupExperiment", start_time,
                  lambda: self.slave.setupExperiment(startTime=start_time, stopTime=stop_time))
        self.call("enterInitializationMode", start_time, self.slave.enterInitializationMode)
        self.state = INITIALISATION

    def exit(self, start_time: float) -> None:
        self.call("exitInitializationMode", start_time, self.slave.exitInitializationMode)
        self.state = SLAVE_INITIALISED

    def reset(self) -> None:
        """fmi2Reset: back to the instantiated state (for reuse across runs)."""
        self.call("reset", None, self.slave.reset)
        self.state = INSTANTIATED

    def terminate_requested(self) -> tuple[bool, float | None]:
        """After a doStep that returned fmi2Discard: did the FMU ask to end the simulation
        (fmi2GetBooleanStatus(fmi2Terminated)), and up to which time did it compute
        (fmi2GetRealStatus(fmi2LastSuccessfulTime), None if it does not say)?"""
        from ctypes import byref, c_double, c_int
        flag, last = c_int(0), c_double(0.0)
        try:
            if self.slave.fmi2GetBooleanStatus(self.slave.component, FMI2_TERMINATED, byref(flag)) > 1:
                return False, None
        except FMICallException:
            return False, None
        try:
            ok = self.slave.fmi2GetRealStatus(self.slave.component, FMI2_LAST_SUCCESSFUL_TIME, byref(last)) <= 1
        except FMICallException:
            ok = False
        return bool(flag.value), (last.value if ok else None)

    def vr(self, name: str) -> int:
        try:
            return self.variables[name].valueReference
        except KeyError:
            raise KeyError(f"FMU {self.name!r} ({self.path.name}) has no variable {name!r}") from None

    def set(self, values: Mapping[str, float], time: float | None = None) -> None:
        """Set ``values`` by name: one fmi2SetXXX call per FMI type with all its references (a
        paper flight's commander has over a thousand parameters; a call each was a fifth of the
        FMU engine's set-up, design.md section 11). Every name is checked before any call. A
        failing call is not repeated variable by variable (after fmi2Error, FMI 2.0 allows only
        fmi2Reset or fmi2FreeInstance): its :class:`FmuError` names the variable when the call
        had one, else those of the call's variables that the FMU's log lines of the call name
        (:func:`set_call_name`)."""
        groups: dict[str, tuple[list[str], list[int], list]] = {}
        for name, value in values.items():
            var = self.variables.get(name)
            if var is None:
                raise KeyError(f"FMU {self.name!r} ({self.path.name}) has no variable {name!r}")
            kind = _SETTER_KIND[var.type]
            if kind == "String":                 # fmpy encodes the str itself
                value = value.decode() if isinstance(value, bytes) else str(value)
            names, vrs, numbers = groups.setdefault(kind, ([], [], []))
            names.append(name)
            vrs.append(var.valueReference)
            numbers.append(value)
        for kind, (names, vrs, numbers) in groups.items():
            setter = getattr(self.slave, f"set{kind}")
            logged = len(self.log_lines)
            try:
                setter(vrs, numbers)
            except FMICallException as exc:
                self.call(set_call_name(kind, names, self.log_lines[logged:]), time, lambda: _raise(exc))

    def get_reals(self, names: Sequence[str], time: float | None = None) -> list[float]:
        vrs = [self.vr(n) for n in names]
        return self.call("getReal", time, lambda: self.slave.getReal(vrs))

    def setup(self, start_time: float = 0.0, stop_time: float | None = None,
              start_values: Mapping[str, float] | None = None) -> None:
        """setupExperiment, start values, enter and exit initialisation mode."""
        self.enter(start_time, stop_time)
        self.set(dict(start_values or {}), start_time)
        self.exit(start_time)

    def step(self, time: float, step: float) -> None:
        self.call("doStep", time, lambda: self.slave.doStep(currentCommunicationPoint=time,
                                                            communicationStepSize=step))

    def close(self, remove: bool = True) -> None:
        """End the instance with only the calls FMI 2.0 allows in its state, and free it;
        remove its extracted files.

        fmi2Terminate only once initialised (not after fmi2Error, not on an instance that never
        left initialisation); fmi2FreeInstance unless a call returned fmi2Fatal: then the FMU is
        left allocated (FMI 2.0 allows no further call; a plain pythonfmu 0.7 FMU crashes the
        process in fmi2FreeInstance after one), the lesser harm. Never raises for a failing
        terminate: the instance is freed all the same."""
        try:
            if self.state == SLAVE_INITIALISED:
                try:
                    self.slave.terminate()
                    self.state = TERMINATED
                except FMICallException as exc:
                    self.state = DEAD if exc.status >= FMI2_FATAL else FAILED
            if self.state != DEAD:
                self.slave.freeInstance()
                self.state = DEAD
        finally:
            if _LOG_LINES.get(self.name) is self.log_lines:
                del _LOG_LINES[self.name]
            if remove:
                shutil.rmtree(self.unzip_dir, ignore_errors=True)


_SETTER_KIND = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean",
                "String": "String"}          # fmpy's set<kind>: an enumeration is set as an Integer


def _raise(exc: BaseException):
    raise exc


def set_call_name(kind: str, names: Sequence[str], log: Sequence[str]) -> str:
    """How an error names a failed set of ``names`` in one call: ``set <name>`` for one variable;
    else those of them that the FMU's log lines of the call name, or the first few and how many."""
    if len(names) == 1:
        return f"set {names[0]}"
    named = [n for n in names if any(re.search(rf"(?<![\w.]){re.escape(n)}(?![\w.])", line) for line in log)]
    if named:
        return f"set {', '.join(named)} (in one set{kind} call of {len(names)} values)"
    shown = ", ".join(names[:5]) + (", ..." if len(names) > 5 else "")
    return f"set{kind} of {len(names)} values ({shown}; the FMU's log names none of them)"


def read_description(path: Path, component: str):
    """fmpy's model description of an FMU file; an unreadable file is an :class:`FmuLoadError`
    that names the component and the file."""
    try:
        return read_model_description(str(path))
    except Exception as exc:                # noqa: BLE001 - zip, XML or fmpy's own errors
        raise FmuLoadError(f"component {component!r}: {path} is not a readable FMU "
                           f"({type(exc).__name__}: {exc})") from None

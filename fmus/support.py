"""Plumbing shared by the FMU wrappers: the variable table and a table-driven slave base.

A table is a tuple of :class:`Var` (name, causality, unit, start, description). The base
class :class:`TableSlave` registers every row with pythonfmu, keeps the values in one dict,
and owns every callback pythonfmu makes, so that **no Python exception ever leaves one**
(pythonfmu 0.7 turns one into fmi2Fatal, after which fmi2FreeInstance crashes the host; see
fmus/fmi2_guard.c and docs/design.md section 5). A problem is logged with its FMI status
(category ``logStatusError``) and the callback returns normally; the FMU's binary
(fmi2_guard.c) returns the worst status logged during a call, so the host sees fmi2Error and
the instance stays safe to free.
:meth:`TableSlave.reject` is the subclasses' one error path. The base also keeps the FMI
call order (no doStep before initialisation, no fixed parameter set after it) and gives
valid outputs in initialisation mode (:meth:`TableSlave.preview`). FMU state (get/set)
holds the table's values plus whatever the subclass returns from :meth:`TableSlave.internal_state`.
"""
from __future__ import annotations

import math
import operator
import os
import sys
import threading
import weakref
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

OUR_PACKAGES = ("eppo_blocks", "models", "fmus")


def forget_vanished_modules(packages: Sequence[str] = OUR_PACKAGES) -> list[str]:
    """Drop cached modules of our packages whose source file no longer exists; return their names.

    pythonfmu 0.7 runs an FMU's script again at every instantiation, in the one interpreter of
    the process. A host that runs an FMU twice (fmpy's simulate_fmu extracts, runs and deletes
    it) would otherwise reuse ``models`` and ``eppo_blocks`` cached from the deleted folder of
    the first run: reading a parameter file then fails inside fmi2Instantiate and the process
    dies. Each FMU script calls this before importing them, so they load from its own resources.
    """
    gone = [name for name, module in list(sys.modules.items())
            if name.partition(".")[0] in packages
            and not os.path.isfile(getattr(module, "__file__", None) or "")]
    for name in gone:
        del sys.modules[name]
    return gone


_ONCE: dict[str, object] = {}


def once(key: str, compute, *args):
    """``compute(*args)``, computed once per process and ``key`` while this module stays loaded.

    pythonfmu 0.7's fmi2Instantiate executes the FMU script's whole text again (in the imported
    module's namespace) at every instantiation; the script's module-level work (its parameter
    files read, its variable table) goes through here so that it is not repeated for nothing
    (design.md section 11). ``forget_vanished_modules`` drops this module with the others of a
    deleted extraction, and with it these values. ``compute`` and ``args`` are the script's own
    names, passed in: a lambda in the executed text would see the first import's globals, not
    the names the text has just imported again."""
    if key not in _ONCE:
        _ONCE[key] = compute(*args)
    return _ONCE[key]


CAUSALITIES = ("parameter", "input", "output", "local")


@dataclass(frozen=True)
class Var:
    """One row of an FMU's variable table. The FMI type follows ``start``'s Python type."""
    name: str
    causality: str
    unit: str
    start: float | int | bool | str
    description: str

    def __post_init__(self):
        if self.causality not in CAUSALITIES:
            raise ValueError(f"variable {self.name!r}: causality {self.causality!r} not in {CAUSALITIES}")
        if not self.description:
            raise ValueError(f"variable {self.name!r} has no description")

    @property
    def fmi_type(self) -> str:
        if isinstance(self.start, bool):
            return "Boolean"
        if isinstance(self.start, int):
            return "Integer"
        if isinstance(self.start, float):
            return "Real"
        if isinstance(self.start, str):
            return "String"
        raise TypeError(f"variable {self.name!r}: start {self.start!r} has no FMI type")


def check_table(table: Sequence[Var]) -> None:
    """Names are unique and every Real has a unit (FMI quality)."""
    seen: set[str] = set()
    for var in table:
        if var.name in seen:
            raise ValueError(f"variable {var.name!r} declared twice")
        seen.add(var.name)
        if var.fmi_type == "Real" and not var.unit:
            raise ValueError(f"Real variable {var.name!r} has no unit")


def parameter_rows(described: Iterable[tuple[str, str, str]], defaults: dict[str, float],
                   note: str = "") -> list[Var]:
    """Parameter rows from ``(name, unit, description)`` triples (see eppo_blocks.paramfile.describe)."""
    return [Var(name, "parameter", unit, float(defaults[name]), description + note)
            for name, unit, description in described]


_CLASSES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
_CAUSALITY = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
              "output": Fmi2Causality.output, "local": Fmi2Causality.local}


def values_getter(names: Sequence[str]):
    """``values -> tuple`` of the named entries of a dict (operator.itemgetter, always a tuple)."""
    names = list(names)
    if len(names) == 1:
        name = names[0]
        return lambda values: (values[name],)
    if not names:
        return lambda values: ()
    return operator.itemgetter(*names)


# The slave each thread created last, for the FMU binary (fmus/guard_python.h): right after
# pythonfmu's fmi2Instantiate (or fmi2Reset) returns, fmi2_guard.c calls claim_for_guard on the
# same thread and, if it gets the methods, calls get_real/set_real/do_step itself (design.md section 11,
# "The FMI path"). Weak references: a slave run without that binary (the blocks engine, the
# FMI 3.0 edition) is not kept alive by this table, which holds one entry per thread.
_UNCLAIMED: dict[int, weakref.ref] = {}
CLAIMED = 0                  # slaves handed to the binary in this process (for the tests)


def offer_to_guard(slave) -> None:
    """Record ``slave`` as the one this thread has just created (see :func:`claim_for_guard`)."""
    _UNCLAIMED[threading.get_ident()] = weakref.ref(slave)


def claim_for_guard(instance_name: str, protocol: int = 1):
    """The methods of the slave this thread created last if it is named ``instance_name`` (else
    None); taken once. Called by fmi2_guard.c only (fmus/guard_python.h). ``protocol`` is what the
    binary knows: 1, ``(get_real, set_real, do_step, log_queue)``; 2 (this tree's binary), the
    same with a get_real that gives a tuple (:meth:`TableSlave.get_real_tuple`) and ``get_integer``
    fifth. A binary built before protocol 2 passes the name only.
    ``EPPO_GUARD_DIRECT=0`` offers nothing: every call then goes through pythonfmu."""
    global CLAIMED
    ref = _UNCLAIMED.pop(threading.get_ident(), None)
    slave = ref() if ref is not None else None
    if slave is None or slave.instance_name != instance_name or os.environ.get("EPPO_GUARD_DIRECT", "1") == "0":
        return None
    CLAIMED += 1
    if protocol == 2:
        return slave.get_real_tuple, slave.set_real, slave.do_step, slave.log_queue, slave.get_integer
    return slave.get_real, slave.set_real, slave.do_step, slave.log_queue


class Rejected(Exception):
    """Raised by :meth:`TableSlave.reject` after the problem is logged; the callback guard
    catches it, so it never reaches pythonfmu."""


# Life cycle of an instance (FMI 2.0 co-simulation state machine, reduced to what we check).
INSTANTIATED, INITIALISATION, STEPPING, FAILED, TERMINATED = (
    "instantiated", "initialisation mode", "stepping", "failed", "terminated")


class TableSlave(Fmi2Slave):
    """pythonfmu slave whose variables are the rows of ``TABLE``; values live in ``self.values``.

    Subclasses implement :meth:`initialise` (exitInitializationMode: validate, build the
    block, publish the first outputs), :meth:`advance` (doStep: return False to discard the
    step) and, for outputs valid in initialisation mode, :meth:`preview`. They report a
    problem with :meth:`reject`: the call returns fmi2Error. (A bad input is an error, not
    fmi2Discard: pythonfmu sets fmi2Terminated with every discarded step, and fmi2Discard +
    fmi2Terminated is FMI's request to end the simulation normally, which ``advance``
    returning False without a logged error still makes.)"""

    TABLE: tuple[Var, ...] = ()
    # How messages name the FMI calls and types: the FMI 3.0 edition (fmus/fmi3_edition.py)
    # sets "fmi3" and its type names on the instance it wraps.
    fmi = "fmi2"
    type_names: dict[str, str] = {}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.values: dict[str, Any] = {}
        for var in self.TABLE:
            self.values[var.name] = var.start
            self.register_variable(self._fmi_variable(var), nested=False)
        # value reference -> name of the Real variables, for the fast get_real/set_real below
        self._real_names = {vr: v.name for vr, v in self.vars.items() if isinstance(v, Real)}
        causality = {var.name: var.causality for var in self.TABLE}
        # what may be set once initialised: inputs only (parameters are fixed, FMI 2.0 sec. 2.2.7)
        self._real_inputs = {vr: n for vr, n in self._real_names.items() if causality[n] == "input"}
        self._get_cache: dict[tuple, Any] = {}     # see get_real
        self._settable = self._real_names
        self.mode = INSTANTIATED
        self.failure: str | None = None          # why initialisation failed, for later calls
        self._preview_stale = True
        from eppo_blocks import compiled          # a kernel that runs its Python source says why (design.md section 11)
        for line in compiled.MESSAGES:
            self.log(line, Fmi2Status.warning)
        offer_to_guard(self)

    def _fmi_variable(self, var: Var):
        values, name = self.values, var.name
        kwargs = dict(causality=_CAUSALITY[var.causality], description=var.description,
                      getter=lambda: values[name], setter=lambda value: values.__setitem__(name, value))
        if var.causality == "parameter":
            kwargs["variability"] = Fmi2Variability.fixed
        elif var.causality == "output":
            kwargs["initial"] = Fmi2Initial.exact
            if var.fmi_type != "Real":
                kwargs["variability"] = Fmi2Variability.discrete
        elif var.fmi_type != "Real":
            kwargs["variability"] = Fmi2Variability.discrete
        return _CLASSES[var.fmi_type](name, start=var.start, **kwargs)

    # -- the subclass's hooks ----------------------------------------------------------------
    def initialise(self) -> None:
        """exitInitializationMode: validate, build the block, publish the outputs."""

    def advance(self, current_time: float, step_size: float) -> bool:
        """doStep; False asks the host to end the simulation (fmi2Discard + fmi2Terminated)."""
        raise NotImplementedError

    def preview(self) -> None:
        """Publish the outputs the current parameters, initial state and inputs give, without
        changing any state (FMI 2.0: outputs may be read in initialisation mode). A problem
        with the values is left to :meth:`initialise` to report."""

    # -- one error path ----------------------------------------------------------------------
    def reject(self, message: str) -> None:
        """Log ``message`` with status fmi2Error and abandon the callback (the call returns fmi2Error)."""
        self.log(message, Fmi2Status.error)
        raise Rejected(message)

    def _unexpected(self, call: str, exc: BaseException) -> None:
        """A bug, not a rejected value: logged as an fmi2Error naming the call and the exception."""
        self.log(f"{type(self).__name__} {self.instance_name!r}: {call} failed: {type(exc).__name__}: {exc}",
                 Fmi2Status.error)

    # -- pythonfmu's callbacks, guarded: none lets an exception out ---------------------------
    def setup_experiment(self, start_time, stop_time, tolerance):
        if self.mode != INSTANTIATED:
            self.log(f"{type(self).__name__} {self.instance_name!r}: {self.fmi}SetupExperiment is allowed only "
                     f"after instantiation, not in {self.mode}", Fmi2Status.error)

    def enter_initialization_mode(self):
        if self.mode != INSTANTIATED:
            self.log(f"{type(self).__name__} {self.instance_name!r}: {self.fmi}EnterInitializationMode is allowed "
                     f"only after instantiation, not in {self.mode}", Fmi2Status.error)
            return
        self.mode = INITIALISATION
        self._preview_stale = True

    def exit_initialization_mode(self):
        if self.mode != INITIALISATION:
            self.log(f"{type(self).__name__} {self.instance_name!r}: {self.fmi}ExitInitializationMode called in "
                     f"{self.mode}, not in initialisation mode", Fmi2Status.error)
            return
        try:
            self.initialise()
        except Rejected as exc:
            self.mode, self.failure = FAILED, str(exc)
            return
        except Exception as exc:                      # noqa: BLE001 - must not reach pythonfmu
            self._unexpected("exitInitializationMode", exc)
            self.mode, self.failure = FAILED, f"{type(exc).__name__}: {exc}"
            return
        self.mode = STEPPING
        self._settable = self._real_inputs

    def do_step(self, current_time, step_size):
        if self.mode != STEPPING:
            why = f" (initialisation failed: {self.failure})" if self.failure else ""
            self.log(f"{type(self).__name__} {self.instance_name!r}: {self.fmi}DoStep at t={current_time:.6g} s "
                     f"refused: the instance is in {self.mode}, not initialised{why}", Fmi2Status.error)
            return False
        if not (math.isfinite(step_size) and step_size > 0.0):
            self.log(f"{type(self).__name__} {self.instance_name!r}: {self.fmi}DoStep at t={current_time:.6g} s "
                     f"refused: communication step {step_size!r} s is not positive and finite", Fmi2Status.error)
            return False
        try:
            return bool(self.advance(current_time, step_size))
        except Rejected:
            return False
        except Exception as exc:                      # noqa: BLE001 - must not reach pythonfmu
            self._unexpected(f"doStep at t={current_time:.6g} s", exc)
            return False

    def terminate(self):
        self.mode = TERMINATED

    def read(self, names: Sequence[str]) -> list[float]:
        values = self.values
        return [values[name] for name in names]

    def reader(self, names: Sequence[str]):
        """``() -> tuple`` of the named values (for the step: one C-level call, no list)."""
        get, values = values_getter(names), self.values
        return lambda: get(values)

    def write(self, names: Sequence[str], numbers: Iterable[float]) -> None:
        self.values.update(zip(names, map(float, numbers)))

    # -- value transport ----------------------------------------------------------------------
    # get_real/set_real: pythonfmu's without the per-variable overhead (the table's values live
    # in one dict, so a Real is read or written by name directly). Anything unusual (a value
    # reference that is not a Real, a parameter set after initialisation) goes to the slow
    # path, which logs an fmi2Error naming the variable and never raises.
    # A host asks for the same lists of references at every step (pythonfmu passes a new list
    # each time), so the names of a list are looked up once and kept per tuple of references:
    # one C-level itemgetter call per get, one dict update per set, instead of two dict
    # lookups per value. The caches hold only lists whose every reference is valid (a Real;
    # for a set, settable now); they are bounded and emptied when what may be set changes.
    _CACHE_LIMIT = 64

    def get_real(self, vrs):
        if self.mode == INITIALISATION:
            self._refresh_preview()
        key = tuple(vrs)
        getter = self._get_cache.get(key)
        if getter is None:
            names = self._real_names
            if not all(vr in names for vr in key):
                return self._get_slow(vrs, Real, float, math.nan)
            getter = self._cache(self._get_cache, key, values_getter([names[vr] for vr in key]))
        return list(map(float, getter(self.values)))

    def get_real_tuple(self, vrs):
        """:meth:`get_real` as a tuple, for fmi2_guard.c (which reads each value as a C double, as
        pythonfmu reads get_real's floats): no list and no float() per value on the cached path."""
        if self.mode == INITIALISATION:
            self._refresh_preview()
        getter = self._get_cache.get(vrs)
        if getter is None:
            return tuple(self.get_real(vrs))
        return getter(self.values)

    def set_real(self, vrs, values):
        key = tuple(vrs)
        names = self._set_cache.get(key)
        if names is None:
            settable = self._settable
            if not all(vr in settable for vr in key):
                self._set_slow(vrs, values, Real, float)
                self._preview_stale = True
                return
            names = self._cache(self._set_cache, key, tuple(settable[vr] for vr in key))
        self.values.update(zip(names, values))
        self._preview_stale = True

    def _cache(self, cache: dict, key: tuple, entry):
        if len(cache) >= self._CACHE_LIMIT:
            cache.clear()
        cache[key] = entry
        return entry

    @property
    def _settable(self) -> dict[int, str]:
        """Value reference -> name of the Reals that may be set now (all before
        exitInitializationMode, the inputs after it)."""
        return self.__settable

    @_settable.setter
    def _settable(self, mapping: dict[int, str]) -> None:
        self.__settable = mapping
        self._set_cache = {}

    def get_integer(self, vrs):
        if self.mode == INITIALISATION:
            self._refresh_preview()
        return self._get_slow(vrs, Integer, int, 0)

    def get_boolean(self, vrs):
        if self.mode == INITIALISATION:
            self._refresh_preview()
        return self._get_slow(vrs, Boolean, bool, False)

    def get_string(self, vrs):
        return self._get_slow(vrs, String, str, "")

    def set_integer(self, vrs, values):
        self._set_slow(vrs, values, Integer, int)

    def set_boolean(self, vrs, values):
        self._set_slow(vrs, values, Boolean, bool)

    def set_string(self, vrs, values):
        self._set_slow(vrs, values, String, str)

    def _get_slow(self, vrs, cls, convert, missing) -> list:
        out = []
        for vr in vrs:
            var = self.vars.get(vr)
            if not isinstance(var, cls):
                self._bad_reference(vr, cls, "get")
                out.append(missing)
            else:
                out.append(convert(self.values[var.name]))
        return out

    def _set_slow(self, vrs, values, cls, convert) -> None:
        for vr, value in zip(vrs, values):
            var = self.vars.get(vr)
            if not isinstance(var, cls):
                self._bad_reference(vr, cls, "set")
            elif self.mode not in (INSTANTIATED, INITIALISATION) and var.causality != Fmi2Causality.input:
                self.log(f"{type(self).__name__} {self.instance_name!r}: {var.causality.name} {var.name!r} "
                         f"cannot be set in {self.mode} (a fixed parameter is set before "
                         f"exitInitializationMode only); value {value!r} refused", Fmi2Status.error)
            else:
                self.values[var.name] = convert(value)
                self._preview_stale = True

    def _bad_reference(self, vr, cls, what: str) -> None:
        var = self.vars.get(vr)
        names = self.type_names
        found = (f"is the {names.get(type(var).__name__, type(var).__name__)} {var.name!r}" if var is not None
                 else "does not exist")
        self.log(f"{type(self).__name__} {self.instance_name!r}: cannot {what} value reference {vr} as "
                 f"{names.get(cls.__name__, cls.__name__)}: it {found}", Fmi2Status.error)

    def _refresh_preview(self) -> None:
        if self._preview_stale:
            self._preview_stale = False
            logged = len(self.log_queue)
            try:
                self.preview()
            except Exception:                         # noqa: BLE001 - reported by exitInitializationMode
                del self.log_queue[logged:]           # not this get's error: the values' (same list object)

    def non_finite(self, names: Sequence[str], numbers: Sequence[float]) -> str | None:
        """Name of the first value that is not finite, or None."""
        for name, number in zip(names, numbers):
            if not math.isfinite(number):
                return name
        return None

    # -- FMU state: the table's values plus the subclass's internal state ------------------
    def internal_state(self) -> dict[str, Any]:
        """JSON-serialisable internal state (integrator, estimates); override when there is one."""
        return {}

    def restore_internal_state(self, state: dict[str, Any]) -> None:
        """Inverse of :meth:`internal_state`."""

    def _get_fmu_state(self) -> dict[str, Any]:
        try:
            return {"values": dict(self.values), "internal": self.internal_state(), "mode": self.mode}
        except Exception as exc:                      # noqa: BLE001 - must not reach pythonfmu
            self._unexpected(f"{self.fmi}GetFMUstate", exc)
            return {}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        try:
            self.values.update(state["values"])
            self.restore_internal_state(state["internal"])
            self.mode = state.get("mode", self.mode)
            self._settable = self._real_inputs if self.mode == STEPPING else self._real_names
        except Exception as exc:                      # noqa: BLE001 - must not reach pythonfmu
            self._unexpected(f"{self.fmi}SetFMUstate", exc)

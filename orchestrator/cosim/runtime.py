"""Runtimes: what the master steps. One backed by an FMU through fmpy (the FMU engine);
the blocks engine supplies in-process runtimes with the same five methods.

The FMU runtime exchanges values through pre-allocated ctypes buffers and calls the FMI
functions directly (one get and one set per FMU and step for each variable type, and one
get per type for the recorded extras), because fmpy's high-level ``getReal``/``setReal``
build new arrays on every call.
"""
from __future__ import annotations

import ctypes
import weakref
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from fmpy.fmi1 import FMICallException

from orchestrator.cosim.checks import value_kind
from orchestrator.cosim.fmu_instance import FmuInstance
from orchestrator.cosim.interface import VarInfo
from orchestrator.cosim.master import TerminateRequest

_CTYPES = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int,
           "Enumeration": ctypes.c_int}
_SET_NAME = {"Real": "fmi2SetReal", "Integer": "fmi2SetInteger", "Boolean": "fmi2SetBoolean",
             "Enumeration": "fmi2SetInteger"}
_GET_NAME = {t: name.replace("Set", "Get") for t, name in _SET_NAME.items()}
_FMI2_WARNING = 1                  # statuses above it (discard, error, fatal, pending) are failures
_FMI2_DISCARD = 2


class _TypedPort:
    """The variables of one FMI type on one side (inputs, outputs or watched) of a runtime."""

    def __init__(self, fmi_type: str, vrs: Sequence[int], signal_index: Sequence[int]):
        self.type = fmi_type
        self.n = len(vrs)
        self.vrs = (ctypes.c_uint * self.n)(*vrs)
        self.values = (_CTYPES[fmi_type] * self.n)()
        self.view = np.ctypeslib.as_array(self.values)
        self.count = ctypes.c_size_t(self.n)            # the call's nvr, converted once
        self.index = np.array(signal_index, dtype=np.intp)
        self.scratch = np.zeros(self.n)
        # The call's arguments as ctypes "cparam" objects, made once: ctypes passes a cparam as
        # it is, where each ctypes instance would cost it a new cparam (about 300 instructions)
        # at every call. byref keeps the arrays alive; from_param converts nvr once.
        self.args = (ctypes.byref(self.vrs), ctypes.c_size_t.from_param(self.n), ctypes.byref(self.values))
        self.typed_args = (self.vrs, self.count, self.values)     # for functions that declare argtypes


class FmuRuntime:
    """A component instance of an FMU file, stepped by the master.

    The hot path (set_inputs, step, read_outputs, read_watched) calls the FMI functions of
    the shared library directly (fmpy's ctypes function objects, whose argument types fmpy
    has set), with buffers allocated at wiring time, and checks the status itself; only a
    failing call goes through :meth:`FmuInstance.call` to raise its :class:`FmuError`."""

    def __new__(cls, name: str, path: Path | str, interface: Mapping[str, VarInfo] | None = None,
                unzip_dir: Path | None = None):
        if cls is FmuRuntime and fmi_version(path).startswith("3."):     # orchestrator/cosim/fmi3.py
            from orchestrator.cosim.fmi3 import Fmu3Runtime
            return super().__new__(Fmu3Runtime)          # Python then runs Fmu3Runtime.__init__
        return super().__new__(cls)

    def __init__(self, name: str, path: Path | str, interface: Mapping[str, VarInfo],
                 unzip_dir: Path | None = None):
        self.name = name
        self.instance = FmuInstance.load(path, name, unzip_dir)
        self.interface = interface
        self._inputs: list[_TypedPort] = []
        self._outputs: list[_TypedPort] = []
        self._watched: list[_TypedPort] = []
        slave = self.instance.slave
        self._component = ctypes.c_void_p(slave.component)
        self._component_arg = ctypes.c_void_p.from_param(slave.component)  # a cparam: see _TypedPort.args
        self._time = ctypes.c_double()             # doStep's time, set per call
        self._step_value, self._step_arg = None, None    # its step and the step's cparam, kept while it repeats
        raw = getattr(slave, "_functions", None) or {}      # fmpy's ctypes functions, if it has them
        if raw:
            raw = hot_path_functions(slave, [*_SET_NAME.values(), *_GET_NAME.values(), "fmi2DoStep"],
                                     keep_gil=is_python_fmu(self.instance.unzip_dir))

        def fn(name):
            if name in raw:
                return raw[name]
            bound = getattr(slave, name)           # fmpy's checked method: give its status back

            def checked(*args):
                try:
                    return bound(*args)
                except FMICallException as exc:
                    return exc.status
            return checked
        self._set = {t: fn(name) for t, name in _SET_NAME.items()}
        self._get = {t: fn(name) for t, name in _GET_NAME.items()}
        self._do_step = fn("fmi2DoStep")
        if not raw:                      # fmpy's checked methods convert by their argtypes: ctypes objects
            self._component_arg = self._component

    # -- wiring -----------------------------------------------------------------------------
    def wire(self, inputs: Mapping[str, int], outputs: Mapping[str, int]) -> None:
        """Bind input and output variable names to slots of the master's signal vector.

        With a single port of Real inputs (outputs: of any one type), as our FMUs have, the step's
        ``set_inputs`` (``read_outputs``) is a closure over that port's buffers and function: the
        same calls without the loop and the attribute look-ups (about 0.2 us a call)."""
        self._inputs = self._ports(inputs, self._set)
        self._outputs = self._ports(outputs, self._get)
        for name in ("set_inputs", "read_outputs"):          # a wiring before may have bound them
            self.__dict__.pop(name, None)
        if type(self)._ports is not FmuRuntime._ports:       # another edition's ports (FMI 3.0)
            return
        failed = weakref.WeakMethod(self._failed)              # no cycle through the closures
        if len(self._inputs) == 1 and self._inputs[0][0].type == "Real":
            self.set_inputs = _real_setter(*self._inputs[0], failed)
        if len(self._outputs) == 1:
            self.read_outputs = _getter(*self._outputs[0], failed, "get outputs")

    def watch(self, names: Sequence[str]) -> None:
        """Declare the variables :meth:`read_watched` reads (the recorder's probes), in order."""
        self._watched = self._ports({name: i for i, name in enumerate(names)}, self._get)

    def _ports(self, names: Mapping[str, int], functions) -> list[tuple]:
        groups: dict[str, tuple[list[int], list[int]]] = {}
        for name, slot in names.items():
            info = self.interface[name]
            vrs, slots = groups.setdefault(info.type, ([], []))
            vrs.append(self.instance.vr(name))
            slots.append(slot)
        ports = []
        for fmi_type, (vrs, slots) in groups.items():
            port = _TypedPort(fmi_type, vrs, slots)
            if self._component_arg is self._component:
                port.args = port.typed_args
            port.call = (self._component_arg, *port.args)      # the whole argument tuple, passed as is
            ports.append((port, functions[fmi_type]))
        return ports

    def _failed(self, call: str, function: str, status: int, time: float) -> None:
        """Raise the FmuError of FMI ``function`` that returned ``status`` (> fmi2Warning)."""
        def fail():
            raise FMICallException(function=function, status=status)
        self.instance.call(call, time, fail)

    # -- the calls the master makes ----------------------------------------------------------
    def enter_initialization(self, start_time: float, stop_time: float, start_values: Mapping) -> None:
        self.instance.enter(start_time, stop_time)
        self.instance.set(dict(start_values), start_time)

    def exit_initialization(self, start_time: float) -> None:
        self.instance.exit(start_time)

    def set_inputs(self, signals: np.ndarray, time: float) -> None:
        for port, setter in self._inputs:
            # take(..., out, "clip") copies straight into the buffer: half the time of
            # view[:] = signals[index] (which makes a new array), a third of take's default mode
            # (which buffers out= for its bounds check); the slots are the plan's, all in range
            if port.type == "Real":
                signals.take(port.index, None, port.view, "clip")
            else:
                signals.take(port.index, None, port.scratch, "clip")
                port.view[:] = np.rint(port.scratch) if port.type != "Boolean" else port.scratch != 0
            status = setter(*port.call)
            if status > _FMI2_WARNING:
                self._failed(f"set inputs ({port.type})", _SET_NAME[port.type], status, time)

    def step(self, time: float, step: float) -> None:
        if step != self._step_value:         # a component's step is the same at every call
            self._step_value = step
            self._step_arg = (ctypes.c_double.from_param(step) if self._component_arg is not self._component
                              else ctypes.c_double(step))
        self._time.value = time
        status = self._do_step(self._component_arg, self._time, self._step_arg, 1)
        if status > _FMI2_WARNING:
            if status == _FMI2_DISCARD:
                asked, last = self.instance.terminate_requested()
                if asked:
                    lines = self.instance.log_lines
                    raise TerminateRequest(self.name, time, last, lines[-1] if lines else "")
            self._failed("doStep", "fmi2DoStep", status, time)

    def read_outputs(self, signals: np.ndarray, time: float) -> None:
        self._get_into(self._outputs, signals, "get outputs", time)

    def read_watched(self, out: np.ndarray, time: float) -> None:
        """The watched variables (:meth:`watch`) into ``out``, one get per FMI type."""
        self._get_into(self._watched, out, "get recorded variables", time)

    def _get_into(self, ports, dest: np.ndarray, what: str, time: float) -> None:
        for port, getter in ports:
            status = getter(*port.call)
            if status > _FMI2_WARNING:
                self._failed(f"{what} ({port.type})", _GET_NAME[port.type], status, time)
            dest[port.index] = port.view

    def get(self, names: Sequence[str], time: float) -> list[float]:
        """Slow path for single values: values by name as floats."""
        out = []
        for name in names:
            info = self.interface[name]
            vr = [self.instance.vr(name)]
            getter = {"Real": self.instance.slave.getReal, "Integer": self.instance.slave.getInteger,
                      "Enumeration": self.instance.slave.getInteger,
                      "Boolean": self.instance.slave.getBoolean}[info.type]
            out.append(float(self.instance.call(f"get {name}", time, lambda: getter(vr))[0]))
        return out

    def set_values(self, values: Mapping[str, float], time: float) -> None:
        """Slow path used during initialisation (inputs fed from initialised components)."""
        typed = {}
        for name, value in values.items():
            info = self.interface[name]
            typed[name] = (float(value) if value_kind(info.type) == "real" else bool(value) if info.type == "Boolean"
                           else int(round(value)))
        self.instance.set(typed, time)

    def close(self) -> None:
        self.instance.close(remove=False)


def _real_setter(port: _TypedPort, setter, failed):
    """:meth:`FmuRuntime.set_inputs` for one port of Real inputs."""
    index, view, call = port.index, port.view, port.call

    def set_inputs(signals: np.ndarray, time: float) -> None:
        signals.take(index, None, view, "clip")                # see FmuRuntime.set_inputs
        status = setter(*call)
        if status > _FMI2_WARNING:
            failed()("set inputs (Real)", _SET_NAME["Real"], status, time)
    return set_inputs


def _getter(port: _TypedPort, getter, failed, what: str):
    """:meth:`FmuRuntime.read_outputs` for one port."""
    index, view, call, fmi_type = port.index, port.view, port.call, port.type

    def read_outputs(dest: np.ndarray, time: float) -> None:
        status = getter(*call)
        if status > _FMI2_WARNING:
            failed()(f"{what} ({fmi_type})", _GET_NAME[fmi_type], status, time)
        dest[index] = view
    return read_outputs


def is_python_fmu(unzip_dir: Path | str) -> bool:
    """Whether an extracted FMU is a pythonfmu one (its resources name the slave module)."""
    return (Path(unzip_dir) / "resources" / "slavemodule.txt").is_file()


def hot_path_functions(slave, names: Sequence[str], keep_gil: bool) -> dict[str, object]:
    """The FMI functions ``names`` of ``slave``'s library as bare ctypes functions for the step.

    fmpy's functions declare ``argtypes``, so ctypes converts every argument with a Python-level
    ``from_param`` call (four per get or set: about 4 300 instructions per FMI call, 60 000 per
    step of a paper flight, callgrind). These take no declared argument types: the runtime
    passes arguments that are ctypes objects of the right type already (the component as a
    ``c_void_p``, the buffers made at wiring time, ``c_size_t`` counts, ``c_double`` times),
    which ctypes passes as they are; the result is ``fmi2Status`` (C int).

    ``keep_gil`` (pythonfmu FMUs): through ``ctypes.PyDLL`` on the same library handle the call
    keeps the GIL. fmpy's ``CDLL`` releases it for the call and a pythonfmu FMU takes it back at
    once (``PyGILState_Ensure`` in each FMI function of its C++ wrapper). ``PyDLL`` also raises
    a Python error the call left set, which pythonfmu never does (it clears what it reports).
    Not for other FMUs: a C FMU's doStep may take long, and other Python threads should run."""
    dll = slave.dll
    library = (ctypes.PyDLL if keep_gil else ctypes.CDLL)(dll._name, handle=dll._handle)
    functions = {}
    for name in names:
        function = getattr(library, name)
        function.argtypes, function.restype = None, ctypes.c_int
        functions[name] = function
    return functions


def fmi_version(path: Path | str) -> str:
    """The fmiVersion attribute of an FMU file's modelDescription.xml ("" if unreadable: the
    FMI 2.0 path then reports the problem); from the description already read in this process
    if there is one (orchestrator/cosim/extraction.py), else from the archive's first bytes."""
    import re
    import zipfile

    from orchestrator.cosim.extraction import known_description
    md = known_description(path)
    if md is not None:
        return str(md.fmiVersion)
    try:
        with zipfile.ZipFile(path) as archive, archive.open("modelDescription.xml") as xml:
            head = xml.read(4096).decode("utf-8", errors="replace")
    except (OSError, KeyError, zipfile.BadZipFile):
        return ""
    found = re.search(r'fmiVersion\s*=\s*"([^"]*)"', head)
    return found.group(1) if found else ""

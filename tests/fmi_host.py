"""A plain FMI host in a subprocess, shared by the FMI 2.0 and 3.0 error tests: the test's
``scenario`` code runs inside a host program, once per instantiate/free cycle, so that a crash
is a failing test, not a dead pytest."""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap

FMI_OK, FMI_WARNING, FMI_DISCARD, FMI_ERROR, FMI_FATAL = range(5)

# Bad parameter values every FMU must refuse with an error naming them: (FMU, parameter, value,
# words the message must hold).
BAD_PARAMETERS = [
    ("HelicopterPlant", "mass_empty", -1.0, "below"),
    ("BacksteppingController", "K1_phi", -2.0, "K1_phi"),
    ("AvoidanceCommander", "cruise_speed", -3.0, "cruise_speed"),
    ("WindSource", "turbulence_W20", -4.0, "turbulence_W20"),     # was fmi2Fatal (its own exit override)
]


# An FMI 2.0 host: instantiate with debug logging off and our own logger callback; the test's
# `scenario` code runs with `s` (the slave), `vr` (name -> value reference), `call` (status of
# an FMI call, never raising) and `log` (the messages the host's logger received); `after`
# (lines indented by four spaces) adds to each cycle's `out` once the scenario has run.
_FMI2_HOST = r'''
import json, sys, math
from fmpy import read_model_description, extract
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE,
                       fmi2CallbackFreeMemoryTYPE, calloc, free)
path, cycles = sys.argv[1], int(sys.argv[2])
md = read_model_description(path)
unzip = extract(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
log = []
def logger(env, name, status, category, message):
    log.append([status, (category or b"").decode(), message.decode()])
callbacks = fmi2CallbackFunctions()
callbacks.logger = fmi2CallbackLoggerTYPE(logger)
callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
def call(fn, *args):
    try:
        fn(*args)
        return 0
    except FMICallException as exc:
        return exc.status
results = []
for cycle in range(cycles):
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=f"host{cycle}")
    s.instantiate(loggingOn=False, callbacks=callbacks)
    del log[:]
    out = {}
@SCENARIO@
    out["log"] = list(log)
@AFTER@    results.append(out)
    s.freeInstance()
print("RESULT " + json.dumps(results))
'''


def fmi2_host_program(after: str = "") -> str:
    """The FMI 2.0 host program for :func:`run_host` (its ``%s`` is the scenario)."""
    return _FMI2_HOST.replace("@SCENARIO@", "%s").replace("@AFTER@", after.replace("%", "%%"))


def run_host(program: str, fmu, scenario: str, cycles: int = 1) -> list[dict]:
    """Run ``scenario`` inside ``program`` (its ``%s`` is the per-cycle body, indented by four
    spaces) in a fresh process on ``fmu``; the process must exit cleanly. Returns the list of the
    cycles' ``out`` dictionaries (the program prints them after ``RESULT ``)."""
    code = program % textwrap.indent(textwrap.dedent(scenario), "    ")
    done = subprocess.run([sys.executable, "-c", code, str(fmu), str(cycles)], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, f"host process died (rc {done.returncode}):\n{done.stderr[-3000:]}"
    line = [ln for ln in done.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT "):])


def errors(out: dict) -> list[str]:
    """The messages the host's logger received with status error."""
    return [message for status, category, message in out["log"] if status == FMI_ERROR]

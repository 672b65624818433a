"""AvoidanceCommander FMU: thin pythonfmu wrapper of :mod:`eppo_blocks.commander.avoidance` (design.md sections 3 and 5).

Inputs are the plant's measured outputs (same names, so connections go by name): x, y, h,
vx, vy, vh, psi. Outputs: psi_cmd, vh_cmd, speed_cmd, side_speed_cmd, spray_cmd and the diagnostics of
:class:`eppo_blocks.commander.avoidance.AvoidanceCommanderBlock`. Parameters: method, cruise speed,
spraying height, every field constant, the route as ``waypoint[i].x/.y/.spray`` (i < 256), the spray logic (``spray_logic``, ``spray.*``) and the
obstacles as ``obstacle[i].shape/.x/.y/.height/.radius/.alpha/.width/.length/.heading``
(i < 32); defaults are the paper's scenario (models/scenario_paper.toml and
models/avoidance.toml, shipped in the FMU's resources). Equations and ports:
fmus/README-AvoidanceCommander.md.

Timing: ``doStep(t, dt)`` computes the outputs from the inputs held at t (the block's
``step``) and publishes them. ``exitInitializationMode`` validates the parameters (a bad
one fails the call, with an fmi2Error log line naming it) and publishes the block's
``evaluate`` of the inputs held then, without changing its state. A non-finite input fails
``doStep`` with fmi2Discard and a log line naming the input and the time.
"""
from __future__ import annotations

from fmus.support import forget_vanished_modules

forget_vanished_modules()     # before our packages: see its docstring

import pythonfmu

from eppo_blocks import paramfile
from eppo_blocks.commander import avoidance
from eppo_blocks.commander.avoidance import INPUT_NAMES, INTEGER_OUTPUTS, OUTPUT_NAMES, measurements_tuple
from eppo_blocks.commander.params import flat_parameter_table, from_flat
from eppo_blocks.scenario import load_scenario
from fmus import support
from fmus.support import check_table, once
from eppo_blocks import defaults



def _shipped_defaults(load):
    """Defaults: the paper's scenario, flown by the shipped commander (safety layer on, design.md
    section 3b); ``load`` is passed in, the name this text has just imported (see support.once)."""
    return load("scenario_paper").with_changes(method="shipped").commander_parameter_values()


_DEFAULTS = once(f"{__name__} defaults", _shipped_defaults, load_scenario)

INPUTS = (
    support.Var("x", "input", "m", 0.0, "measured position north"),
    support.Var("y", "input", "m", 0.0, "measured position east"),
    support.Var("h", "input", "m", 0.0, "measured altitude above ground (up-positive)"),
    support.Var("vx", "input", "m/s", 0.0, "measured velocity north"),
    support.Var("vy", "input", "m/s", 0.0, "measured velocity east"),
    support.Var("vh", "input", "m/s", 0.0, "measured vertical speed (up-positive; checked, not used by the laws)"),
    support.Var("psi", "input", "rad", 0.0, "measured yaw (checked, not used by the laws)"),
)
_OUTPUT_ROWS = {
    "psi_cmd": ("rad", 0.0, "yaw command from north towards east, wrapped to [-pi, pi)"),
    "vh_cmd": ("m/s", 0.0, "vertical-speed command (up-positive), within [-vh_down_max, vh_up_max]"),
    "speed_cmd": ("m/s", 0.0, "horizontal-speed command along psi_cmd: cruise, slowing to 0 at the goal"),
    "side_speed_cmd": ("m/s", 0.0, "side-speed command across psi_cmd, right-positive: the shipped commander's "
                                   "position hold at the goal and on a mission's resume leg after a turn round "
                                   "(design.md section 3c); 0 for the paper's fields"),
    "spray_cmd": ("1", 0.0, "nozzle command, fraction of the nominal flow: 1 while flying the route, 0 once the goal "
                            "is reached; with spray_logic = 1 the mission's rules (design.md section 9)"),
    "dominant_index": ("", -1, "index of the obstacle with the largest acting force, -1 if none acts"),
    "dominant_class": ("", 0, "class of the dominant obstacle: 0 none, 1 low (climb over), 2 tall (go round)"),
    "clearance": ("m", 0.0, "signed distance to the nearest minimum safety area (negative inside; +inf without "
                            "obstacles)"),
    "violation": ("", 0, "1 while inside any minimum safety area"),
    "force_x": ("m/s", 0.0, "summed repulsive force (velocity change), north"),
    "force_y": ("m/s", 0.0, "summed repulsive force (velocity change), east"),
    "force_h": ("m/s", 0.0, "summed repulsive force (velocity change), up"),
    "goal_distance": ("m", 0.0, "horizontal distance to the goal (last waypoint)"),
    "goal_reached": ("", 0, "1 once the goal has been reached (stays 1)"),
    "segment": ("", 0, "index of the route segment being followed (waypoint[i] -> waypoint[i+1])"),
    "cross_track": ("m", 0.0, "cross-track error to the current segment, positive to the right"),
}
OUTPUTS = tuple(support.Var(name, "output", *_OUTPUT_ROWS[name]) for name in OUTPUT_NAMES)


def _parameter_rows(var, values, table):
    """The parameter rows (over a thousand: pythonfmu executes this text again at every
    fmi2Instantiate, so they are built once per process, see support.once); ``var``, ``values``
    and ``table`` are passed in from this text."""
    return tuple(var(name, "parameter", unit, int(values[name]) if fmi_type == "Integer" else float(values[name]),
                     description)
                 for name, fmi_type, unit, description in table())


PARAMETERS = once(f"{__name__} parameters", _parameter_rows, support.Var, _DEFAULTS, flat_parameter_table)
TABLE = INPUTS + OUTPUTS + PARAMETERS
check_table(TABLE)

_INPUT_NAMES = tuple(v.name for v in INPUTS)
_PARAMETER_NAMES = tuple(v.name for v in PARAMETERS)
assert _INPUT_NAMES == INPUT_NAMES
_PUBLISHED = tuple((name, int if name in INTEGER_OUTPUTS else float) for name in OUTPUT_NAMES)
assert all((v.fmi_type == "Integer") == (v.name in INTEGER_OUTPUTS) for v in OUTPUTS)


class AvoidanceCommander(support.TableSlave):
    """Avoidance-command generator: improved / traditional potential field plus route guidance."""

    TABLE = TABLE
    description = ("EPPO avoidance-command generator: improved (Morse, closing-speed factor) and traditional "
                   "(spherical) potential fields with line-of-sight route guidance (design.md section 3)")
    author = "eppo-cosim"
    version = "0.1.0"
    default_experiment = pythonfmu.DefaultExperiment(start_time=0.0, stop_time=defaults.STOP_TIME, step_size=defaults.STEP)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.block: avoidance.AvoidanceCommanderBlock | None = None
        self._inputs = self.reader(_INPUT_NAMES)

    def initialise(self):
        self.block = self._block()
        self._publish(self._evaluate(self.block, "at initialisation"))

    def preview(self):
        self._publish(self._evaluate(self._block(), "in initialisation mode"))

    def _block(self) -> avoidance.AvoidanceCommanderBlock:
        origin = f"AvoidanceCommander {self.instance_name!r}: parameter"
        try:
            params = from_flat({name: self.values[name] for name in _PARAMETER_NAMES}, origin)
        except paramfile.ParameterError as exc:
            self.reject(f"{origin} {exc.key!r}: {exc.problem}" if exc.key else str(exc))
        return avoidance.AvoidanceCommanderBlock(params, origin)

    def _evaluate(self, block, when: str):
        """The block's outputs for the inputs held now, without changing its state."""
        try:
            return block.evaluate(measurements_tuple(self.read(_INPUT_NAMES)))
        except avoidance.CommanderInputError as exc:
            self.reject(f"AvoidanceCommander {self.instance_name!r} {when}: {exc}")

    def advance(self, current_time, step_size):
        try:
            outputs = self.block.step(measurements_tuple(self._inputs()), step_size)
        except avoidance.CommanderInputError as exc:
            self.reject(f"AvoidanceCommander {self.instance_name!r} at t={current_time:.6g} s: {exc}")
        self._publish(outputs)
        return True

    def _publish(self, outputs):
        self.values.update({name: convert(outputs[name]) for name, convert in _PUBLISHED})

    def internal_state(self):
        return self.block.get_state() if self.block is not None else {}

    def restore_internal_state(self, state):
        if state and self.block is not None:
            self.block.set_state(state)

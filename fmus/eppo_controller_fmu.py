"""BacksteppingController FMU: thin pythonfmu wrapper of :class:`eppo_blocks.controller.law.ControllerBlock`.

Adaptive backstepping flight controller of design.md section 4 (see fmus/README-BacksteppingController.md).
Inputs: the avoidance layer's commands psi_cmd, vh_cmd, speed_cmd, the nozzle command spray_on,
the plant's measured outputs (same names as the HelicopterPlant's) and the side-speed command
side_speed_cmd (start 0: a host that does not connect it flies the law as before). Outputs: the plant's
inputs Tm, Tt, delta_lon, delta_lat, the estimates Lambda_hat, tracking errors and a saturation
flag. Parameters: the nominal airframe model (the plant's keys, defaults from models/ as shipped
in the FMU's resources) and every gain, initial estimate and bound of models/controller_gains.toml.

``do_step(t, h)`` computes the commands from the inputs held at t and the internal state,
publishes them and advances the state over h. The state starts bumpless from the inputs of
the first step. FMU get/set state includes the internal state (references, integrals,
estimates). Bad parameters fail ``fmi2ExitInitializationMode``; a non-finite input fails
``fmi2DoStep`` (fmi2Discard); each with a log line naming the variable.
"""
from __future__ import annotations

from fmus.support import forget_vanished_modules

forget_vanished_modules()     # before our packages: see its docstring

import pythonfmu

from eppo_blocks import paramfile
from eppo_blocks.controller import law
from eppo_blocks.controller.law import UC_NAMES, YC_NAMES
from eppo_blocks.controller import params as controller_params
from eppo_blocks.controller.params import SCHEMAS, load_controller_params
from fmus import support
from fmus.support import check_table, once, parameter_rows
from eppo_blocks import defaults

_DEFAULTS = once(f"{__name__} defaults", load_controller_params).flat()

INPUTS = (
    support.Var("psi_cmd", "input", "rad", 0.0, "heading command from north towards east, wrapped to [-pi, pi)"),
    support.Var("vh_cmd", "input", "m/s", 0.0, "vertical-speed command (up-positive)"),
    support.Var("speed_cmd", "input", "m/s", 0.0, "cruise (horizontal) speed command along the heading"),
    support.Var("spray_on", "input", "1", 0.0, "nozzle command (> 0.5 open): feeds the known spray flow into m_hat"),
    support.Var("x", "input", "m", 0.0, "measured position north (accepted, not used by the law)"),
    support.Var("y", "input", "m", 0.0, "measured position east (accepted, not used by the law)"),
    support.Var("h", "input", "m", 0.0, "measured altitude above ground (up-positive)"),
    support.Var("vx", "input", "m/s", 0.0, "measured velocity north"),
    support.Var("vy", "input", "m/s", 0.0, "measured velocity east"),
    support.Var("vh", "input", "m/s", 0.0, "measured vertical speed (up-positive)"),
    support.Var("phi", "input", "rad", 0.0, "measured roll angle (ZYX Euler)"),
    support.Var("theta", "input", "rad", 0.0, "measured pitch angle (ZYX Euler)"),
    support.Var("psi", "input", "rad", 0.0, "measured yaw from north towards east, integrated (not wrapped)"),
    support.Var("p", "input", "rad/s", 0.0, "measured body roll rate"),
    support.Var("q", "input", "rad/s", 0.0, "measured body pitch rate"),
    support.Var("r", "input", "rad/s", 0.0, "measured body yaw rate"),
    support.Var("side_speed_cmd", "input", "m/s", 0.0, "side-speed command across the heading reference, right-positive "
                                               "(the commander's position hold at the goal; 0, the start value, leaves "
                                               "the law as without it)"),
)
OUTPUTS = (
    support.Var("Tm", "output", "N", 0.0, "main-rotor thrust command"),
    support.Var("Tt", "output", "N", 0.0, "tail-rotor thrust command"),
    support.Var("delta_lon", "output", "rad", 0.0, "longitudinal cyclic command"),
    support.Var("delta_lat", "output", "rad", 0.0, "lateral cyclic command"),
    support.Var("Ixx_hat", "output", "kg.m2", 0.0, "estimate of the roll inertia Ixx"),
    support.Var("Iyy_hat", "output", "kg.m2", 0.0, "estimate of the pitch inertia Iyy"),
    support.Var("Izz_hat", "output", "kg.m2", 0.0, "estimate of the yaw inertia Izz"),
    support.Var("Ixz_hat", "output", "kg.m2", 0.0, "estimate of the product of inertia Ixz"),
    support.Var("m_hat", "output", "kg", 0.0, "estimate of the mass m"),
    support.Var("e_phi", "output", "rad", 0.0, "roll tracking error phi - phi_d (against the internal reference)"),
    support.Var("e_theta", "output", "rad", 0.0, "pitch tracking error theta - theta_d (against the internal reference)"),
    support.Var("e_psi", "output", "rad", 0.0, "heading tracking error wrap(psi - psi_d) (against the internal reference)"),
    support.Var("e_z", "output", "m", 0.0, "height tracking error h - z_d (against the internal reference)"),
    support.Var("e_vh", "output", "m/s", 0.0, "vertical-speed error vh - vh_cmd (against the raw command)"),
    support.Var("e_speed", "output", "m/s", 0.0, "speed error |v_xy| - speed_cmd (against the raw command)"),
    support.Var("e_heading", "output", "rad", 0.0, "heading error wrap(psi - psi_cmd) (against the raw command)"),
    support.Var("saturated", "output", "1", 0, "1 when a thrust, cyclic or flapping limit acted in this step, else 0"),
)
PARAMETERS = tuple(row for schema in SCHEMAS for row in parameter_rows(paramfile.describe(schema), _DEFAULTS))
TABLE = INPUTS + OUTPUTS + PARAMETERS
check_table(TABLE)

_INPUT_NAMES = tuple(v.name for v in INPUTS)
_OUTPUT_NAMES = tuple(v.name for v in OUTPUTS)
_PARAMETER_NAMES = tuple(v.name for v in PARAMETERS)
assert _INPUT_NAMES == UC_NAMES and _OUTPUT_NAMES == YC_NAMES


class BacksteppingController(support.TableSlave):
    """Adaptive backstepping flight controller with on-line mass and inertia estimation."""

    TABLE = TABLE
    description = ("EPPO adaptive backstepping flight controller: outer loop, backstepping on "
                   "[phi, theta, psi, z], estimation of [Ixx, Iyy, Izz, Ixz, m] (design.md section 4)")
    author = "eppo-cosim"
    version = "0.1.0"
    default_experiment = pythonfmu.DefaultExperiment(start_time=0.0, stop_time=defaults.STOP_TIME, step_size=defaults.STEP)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.block: law.ControllerBlock | None = None
        self._inputs = self.reader(_INPUT_NAMES)

    def initialise(self):
        self.block = self._block()
        inputs = self.read(_INPUT_NAMES)
        if self.non_finite(_INPUT_NAMES, inputs) is None:
            self._publish(self.block.outputs(inputs))   # the commands the first step will give

    def preview(self):
        inputs = self.read(_INPUT_NAMES)
        if self.non_finite(_INPUT_NAMES, inputs) is None:
            self._publish(self._block().outputs(inputs))

    def _block(self) -> law.ControllerBlock:
        origin = f"BacksteppingController {self.instance_name!r}: parameter"
        try:
            params = controller_params.ControllerParams.from_flat({name: self.values[name] for name in _PARAMETER_NAMES}, origin)
        except paramfile.ParameterError as exc:
            self.reject(f"{origin} {exc.key!r}: {exc.problem}" if exc.key else str(exc))
        return law.ControllerBlock(params)

    def advance(self, current_time, step_size):
        if step_size > self.block.params.gains.step_max:
            self.reject(f"BacksteppingController {self.instance_name!r} at t={current_time:.6g} s: communication "
                        f"step {step_size:g} s is above step_max = {self.block.params.gains.step_max:g} s")
        try:
            outputs = self.block.step_values(self._inputs(), step_size)
        except law.ControllerInputError as exc:
            self.reject(f"BacksteppingController {self.instance_name!r} at t={current_time:.6g} s: {exc}")
        self.values.update(zip(_OUTPUT_NAMES, outputs))
        return True

    def _publish(self, outputs):
        values = self.values
        for name in _OUTPUT_NAMES:
            values[name] = outputs[name]

    def internal_state(self):
        return self.block.internal_state() if self.block is not None else {}

    def restore_internal_state(self, state):
        if self.block is not None and state:
            self.block.restore_internal_state(state)

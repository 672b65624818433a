"""HelicopterPlant FMU: thin pythonfmu wrapper of :mod:`eppo_blocks.plant.dynamics` (design.md sections 2 and 5).

Ports (design.md section 1: x north, y east, h up, SI, rad): inputs Tm, Tt, delta_lon,
delta_lat, spray_on, wind_x/y/h; outputs position, velocity, attitude, rates, flapping,
mass and payload. Every value of the plant's parameter sets is a parameter (defaults from
models/ as shipped in the FMU's resources), and so is the initial state. Bad parameters
fail ``fmi2ExitInitializationMode``; a non-finite input fails ``fmi2DoStep`` (fmi2Discard),
each with a log line naming the variable.
"""
from __future__ import annotations

import math

from fmus.support import forget_vanished_modules

forget_vanished_modules()     # before our packages: see its docstring

import pythonfmu
from pythonfmu import enums as fmi2_enums

from eppo_blocks import paramfile
from eppo_blocks.plant import dynamics
from eppo_blocks.plant.dynamics import INITIAL_STATE_NAMES, INPUT_NAMES, OUTPUT_NAMES, advance_floats, initial_state, output_values
from eppo_blocks.plant import params as plant_params
from eppo_blocks.plant.params import SCHEMAS, load_plant_params
from fmus import support
from fmus.support import check_table, once, parameter_rows
from eppo_blocks import defaults

_DEFAULTS = once(f"{__name__} defaults", load_plant_params, defaults.PAYLOAD).flat()

INPUTS = (
    support.Var("Tm", "input", "N", 0.0, "main-rotor thrust"),
    support.Var("Tt", "input", "N", 0.0, "tail-rotor thrust (positive to the right for a counter-clockwise main rotor)"),
    support.Var("delta_lon", "input", "rad", 0.0, "longitudinal cyclic"),
    support.Var("delta_lat", "input", "rad", 0.0, "lateral cyclic"),
    support.Var("spray_on", "input", "1", 0.0, "nozzle flow as a fraction of the nominal flow, clipped to [0, 1] (0 closed)"),
    support.Var("wind_x", "input", "m/s", 0.0, "wind velocity towards north"),
    support.Var("wind_y", "input", "m/s", 0.0, "wind velocity towards east"),
    support.Var("wind_h", "input", "m/s", 0.0, "wind velocity upwards"),
)
OUTPUTS = (
    support.Var("x", "output", "m", 0.0, "position north"),
    support.Var("y", "output", "m", 0.0, "position east"),
    support.Var("h", "output", "m", 0.0, "altitude above ground (up-positive)"),
    support.Var("vx", "output", "m/s", 0.0, "velocity north"),
    support.Var("vy", "output", "m/s", 0.0, "velocity east"),
    support.Var("vh", "output", "m/s", 0.0, "vertical speed (up-positive)"),
    support.Var("phi", "output", "rad", 0.0, "roll angle (ZYX Euler)"),
    support.Var("theta", "output", "rad", 0.0, "pitch angle (ZYX Euler)"),
    support.Var("psi", "output", "rad", 0.0, "yaw from north towards east, integrated (not wrapped)"),
    support.Var("p", "output", "rad/s", 0.0, "body roll rate"),
    support.Var("q", "output", "rad/s", 0.0, "body pitch rate"),
    support.Var("r", "output", "rad/s", 0.0, "body yaw rate"),
    support.Var("a_flap", "output", "rad", 0.0, "longitudinal main-rotor flapping angle"),
    support.Var("b_flap", "output", "rad", 0.0, "lateral main-rotor flapping angle"),
    support.Var("mass", "output", "kg", 0.0, "total mass (airframe + payload)"),
    support.Var("payload", "output", "kg", 0.0, "pesticide left in the tank"),
)
INITIAL_STATE = (
    support.Var("x0", "parameter", "m", 0.0, "initial position north"),
    support.Var("y0", "parameter", "m", 0.0, "initial position east"),
    support.Var("h0", "parameter", "m", 0.0, "initial altitude above ground"),
    support.Var("vx0", "parameter", "m/s", 0.0, "initial velocity north"),
    support.Var("vy0", "parameter", "m/s", 0.0, "initial velocity east"),
    support.Var("vh0", "parameter", "m/s", 0.0, "initial vertical speed (up-positive)"),
    support.Var("phi0", "parameter", "rad", 0.0, "initial roll angle"),
    support.Var("theta0", "parameter", "rad", 0.0, "initial pitch angle"),
    support.Var("psi0", "parameter", "rad", 0.0, "initial yaw angle"),
    support.Var("p0", "parameter", "rad/s", 0.0, "initial roll rate"),
    support.Var("q0", "parameter", "rad/s", 0.0, "initial pitch rate"),
    support.Var("r0", "parameter", "rad/s", 0.0, "initial yaw rate"),
    support.Var("a_flap0", "parameter", "rad", 0.0, "initial longitudinal flapping angle"),
    support.Var("b_flap0", "parameter", "rad", 0.0, "initial lateral flapping angle"),
)
# Finite admissible range of the initial state, by unit (far beyond any flight of this plant).
INITIAL_BOUNDS = {"m": 1e6, "m/s": 1e3, "rad": 1e3, "rad/s": 1e3}
PARAMETERS = tuple(row for schema in SCHEMAS
                   for row in parameter_rows(paramfile.describe(schema), _DEFAULTS))
TABLE = INPUTS + OUTPUTS + PARAMETERS + INITIAL_STATE
check_table(TABLE)

_INPUT_NAMES = tuple(v.name for v in INPUTS)
_OUTPUT_NAMES = tuple(v.name for v in OUTPUTS)
_INITIAL_NAMES = tuple(v.name for v in INITIAL_STATE)
assert _INPUT_NAMES == INPUT_NAMES and _OUTPUT_NAMES == OUTPUT_NAMES and _INITIAL_NAMES == INITIAL_STATE_NAMES


class HelicopterPlant(support.TableSlave):
    """Single-rotor helicopter with rotor flapping and a spraying payload (eppo_blocks.plant.dynamics)."""

    TABLE = TABLE
    description = "EPPO helicopter plant: rigid body, first-order flapping, spraying payload (design.md section 2)"
    author = "eppo-cosim"
    version = "0.1.0"
    default_experiment = pythonfmu.DefaultExperiment(start_time=0.0, stop_time=defaults.STOP_TIME, step_size=defaults.STEP)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.params: plant_params.PlantParams | None = None
        self.state = None
        self._inputs = self.reader(_INPUT_NAMES)

    def initialise(self):
        self.params, self.state = self._start()
        self._publish()

    def preview(self):
        params, state = self._start()
        self.write(_OUTPUT_NAMES, output_values(state, params))

    def _start(self):
        """The parameters and the initial state the table's values give (rejects bad ones)."""
        origin = f"HelicopterPlant {self.instance_name!r}: parameter"
        try:
            params = plant_params.PlantParams.from_flat({row.name: self.values[row.name] for row in PARAMETERS}, origin)
        except paramfile.ParameterError as exc:
            self.reject(f"{origin} {exc.key!r}: {exc.problem}" if exc.key else str(exc))
        initial = self.read(_INITIAL_NAMES)
        for row, value in zip(INITIAL_STATE, initial):
            bound = INITIAL_BOUNDS[row.unit]
            if not (math.isfinite(value) and abs(value) <= bound):
                self.reject(f"{origin} {row.name!r}: initial state must be finite and within +-{bound:g} "
                            f"{row.unit}, got {value!r}")
        x0, y0, h0, vx0, vy0, vh0, phi0, theta0, psi0, p0, q0, r0, a0, b0 = initial
        state = initial_state(params, x=x0, y=y0, h=h0, vx=vx0, vy=vy0, vh=vh0, phi=phi0,
                              theta=theta0, psi=psi0, p_rate=p0, q_rate=q0, r_rate=r0,
                              a_flap=a0, b_flap=b0).tolist()
        return params, state

    def advance(self, current_time, step_size):
        u = self._inputs()
        try:
            self.state = advance_floats(self.state, u, step_size, self.params)
        except dynamics.PlantInputError as exc:
            self.reject(f"HelicopterPlant {self.instance_name!r} at t={current_time:.6g} s: {exc}")
        self._publish()
        if self.values["h"] < 0.0:
            # Ground contact: the model has no ground reaction, so the flight ends here, as an
            # event (fmi2Discard + fmi2Terminated: FMI's request to end the simulation).
            self.log(f"HelicopterPlant {self.instance_name!r}: ground contact at t={current_time + step_size:.6g} s "
                     f"(h = {self.values['h']:.4g} m, vh = {self.values['vh']:.4g} m/s): the simulation ends here",
                     fmi2_enums.Fmi2Status.warning)
            return False
        return True

    def _publish(self):
        self.write(_OUTPUT_NAMES, output_values(self.state, self.params))

    def internal_state(self):
        return {"state": [float(v) for v in self.state]} if self.state is not None else {}

    def restore_internal_state(self, state):
        self.state = [float(v) for v in state["state"]] if state else None


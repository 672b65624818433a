"""Wind FMU: steady wind, 1-cosine gusts and Dryden turbulence (design.md section 8), a thin
pythonfmu wrapper of :class:`eppo_blocks.wind.field.WindField`.

No inputs. Outputs wind_x (towards north), wind_y (towards east), wind_h (upwards), m/s: the
HelicopterPlant's wind inputs. Parameters: the steady wind (speed, direction it blows FROM,
vertical), the Dryden settings (W20, altitude, airspeed), an integer ``seed``, ``max_gusts``
gust slots and the model's floors and sample time (models/wind.toml). ``do_step(t, h)`` steps
the turbulence h / sample_time times and publishes the wind at t + h (a source: under
Gauss-Seidel the plant holds it over [t, t + h]). The same seed gives the same series bit for
bit; FMU get/set state includes the filters and the generator. Bad parameters fail
``fmi2ExitInitializationMode``, a step that is not a multiple of sample_time fails
``fmi2DoStep``, each with a log line naming the variable.
"""
from __future__ import annotations

from fmus.support import forget_vanished_modules

forget_vanished_modules()     # before our packages: see its docstring

import pythonfmu
from pythonfmu import enums as fmi2_enums

from eppo_blocks import defaults, paramfile
from eppo_blocks.wind import field as wind_field
from eppo_blocks.wind import params as wind_params
from eppo_blocks.wind.params import load_wind_model
from fmus import support
from fmus.support import check_table, once

_MODEL = once(f"{__name__} model", load_wind_model)
N_GUSTS = int(_MODEL.max_gusts)
_STEADY_DEFAULTS = {"wind_speed": 0.0, "wind_from": 0.0, "wind_up": 0.0, "turbulence_W20": 0.0,
                    "turbulence_altitude": 3.0, "turbulence_airspeed": 3.0}


def _rows(schema, defaults_, prefix=""):
    return tuple(support.Var(prefix + name, "parameter", unit, float(defaults_[name]), description)
                 for name, unit, description in paramfile.describe(schema))


OUTPUTS = (
    support.Var("wind_x", "output", "m/s", 0.0, "wind velocity towards north (steady + gusts + turbulence)"),
    support.Var("wind_y", "output", "m/s", 0.0, "wind velocity towards east (steady + gusts + turbulence)"),
    support.Var("wind_h", "output", "m/s", 0.0, "wind velocity upwards (steady + gusts + turbulence)"),
)
STEADY = _rows(wind_params.SteadyWind, _STEADY_DEFAULTS)
SEED = (support.Var("seed", "parameter", "", 0, "seed of the turbulence's random numbers (integer >= 0; "
                                       "numpy SeedSequence -> PCG64)"),)
MODEL = tuple(row for row in _rows(wind_params.WindModel, paramfile.flatten((_MODEL,))) if row.name != "max_gusts")
GUSTS = tuple(row for k in range(1, N_GUSTS + 1)
              for row in _rows(wind_params.GustSlot, dict(start=0.0, duration=0.0, north=0.0, east=0.0, up=0.0), f"gust{k}_"))
TABLE = OUTPUTS + STEADY + SEED + MODEL + GUSTS
check_table(TABLE)

_OUTPUT_NAMES = tuple(v.name for v in OUTPUTS)
_GUST_FIELDS = ("start", "duration", "north", "east", "up")


class WindSource(support.TableSlave):
    """Steady wind, 1-cosine gusts and seeded Dryden turbulence (eppo_blocks.wind)."""

    TABLE = TABLE
    description = ("EPPO wind: steady wind, MIL-F-8785C 1-cosine gusts and low-altitude Dryden turbulence, "
                   "seeded (design.md section 8)")
    author = "eppo-cosim"
    version = "0.1.0"
    default_experiment = pythonfmu.DefaultExperiment(start_time=0.0, stop_time=defaults.STOP_TIME, step_size=defaults.STEP)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.field: wind_field.WindField | None = None
        self.start_time = 0.0
        self.sample_time = _MODEL.sample_time

    def setup_experiment(self, start_time, stop_time, tolerance):
        super().setup_experiment(start_time, stop_time, tolerance)
        self.start_time = float(start_time)

    def initialise(self):
        origin = f"WindSource {self.instance_name!r}: parameter"
        values = self.values
        try:
            steady = paramfile.from_mapping(wind_params.SteadyWind, {v.name: values[v.name] for v in STEADY}, origin)
            model = paramfile.from_mapping(wind_params.WindModel, {"max_gusts": N_GUSTS, **{v.name: values[v.name] for v in MODEL}},
                                           origin)
            gusts = []
            for k in range(1, N_GUSTS + 1):
                slot = paramfile.from_mapping(wind_params.GustSlot, {f: values[f"gust{k}_{f}"] for f in _GUST_FIELDS},
                                              f"{origin} gust{k}_")
                if slot.duration > 0.0:
                    gusts.append(wind_field.Gust(slot.start, slot.duration, slot.north, slot.east, slot.up))
        except paramfile.ParameterError as exc:
            self.reject(f"{exc.origin} {exc.key!r}: {exc.problem}" if exc.key else str(exc))
        seed = values["seed"]
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            self.reject(f"{origin} 'seed': must be an integer >= 0, got {seed!r}")
        turbulence = wind_field.Turbulence(steady.turbulence_W20, steady.turbulence_altitude, steady.turbulence_airspeed, seed)
        self.sample_time = model.sample_time
        self.field = wind_field.WindField(steady.wind_speed, steady.wind_from, steady.wind_up, tuple(gusts), turbulence,
                               dt=model.sample_time, speed_floor=model.speed_floor,
                               altitude_floor=model.altitude_floor)
        self.write(_OUTPUT_NAMES, self.field.at(self.start_time))

    def advance(self, current_time, step_size):
        n = round(step_size / self.sample_time)
        if n < 1 or abs(n * self.sample_time - step_size) > 1e-9 * step_size:
            self.log(f"WindSource {self.instance_name!r} at t={current_time:.6g} s: communication step "
                     f"{step_size!r} s is not a multiple of parameter 'sample_time' ({self.sample_time} s)",
                     fmi2_enums.Fmi2Status.error)
            return False
        turbulence = self.field.turbulence
        if turbulence is not None:
            for _ in range(n):
                turbulence.step()
        self.write(_OUTPUT_NAMES, self.field.at(current_time + step_size))
        return True

    def internal_state(self):
        if self.field is None or self.field.turbulence is None:
            return {}
        return {"turbulence": self.field.turbulence.get_state()}

    def restore_internal_state(self, state):
        if state and self.field is not None and self.field.turbulence is not None:
            self.field.turbulence.set_state(state["turbulence"])

"""The paper's system as a co-simulation system: plant, avoidance commander, controller (and wind).

:func:`scenario_system` turns a scenario (``models/scenario_paper.toml`` or any file in its
format) into a :class:`~orchestrator.cosim.system.System` over the three FMUs: the connections by
port name (design.md section 5), the commander's parameters from the scenario, the plant's initial
state at hover trim at the start point (in the scenario's steady wind), the payload of the
scenario. A scenario with a ``[wind]`` table gains the fourth FMU, WindSource (design.md
section 8), whose wind_x, wind_y, wind_h drive the plant's wind inputs; its turbulence is
evaluated at the spray height and at the airspeed of the first route leg at cruise speed.
"""
from __future__ import annotations

from pathlib import Path

import math

from eppo_blocks.airframes import airframe_set
from eppo_blocks.scenario import Scenario
from eppo_blocks.plant.trim import trim

from orchestrator.cosim.system import Component, Connection, Probe, System
from eppo_blocks import defaults

PLANT, COMMANDER, CONTROLLER, WIND = "Plant", "Commander", "Controller", "Wind"
FMU_FILES = {PLANT: "HelicopterPlant.fmu", COMMANDER: "AvoidanceCommander.fmu",
             CONTROLLER: "BacksteppingController.fmu", WIND: "WindSource.fmu"}
WIND_TO_PLANT = ("wind_x", "wind_y", "wind_h")

PLANT_TO_COMMANDER = ("x", "y", "h", "vx", "vy", "vh", "psi")
PLANT_TO_CONTROLLER = ("x", "y", "h", "vx", "vy", "vh", "phi", "theta", "psi", "p", "q", "r")
COMMANDER_TO_CONTROLLER = (("psi_cmd", "psi_cmd"), ("vh_cmd", "vh_cmd"), ("speed_cmd", "speed_cmd"),
                           ("side_speed_cmd", "side_speed_cmd"), ("spray_cmd", "spray_on"))
CONTROLLER_TO_PLANT = ("Tm", "Tt", "delta_lon", "delta_lat")
PROBES = {
    PLANT: ("a_flap", "b_flap", "mass", "payload"),
    COMMANDER: ("dominant_index", "dominant_class", "clearance", "violation", "force_x", "force_y", "force_h",
                "goal_distance", "goal_reached"),
    CONTROLLER: ("Ixx_hat", "Iyy_hat", "Izz_hat", "Ixz_hat", "m_hat", "e_phi", "e_theta", "e_psi", "e_z",
                 "e_vh", "e_speed", "e_heading", "saturated"),
}


def connections() -> tuple[Connection, ...]:
    out = [Connection(PLANT, v, COMMANDER, v) for v in PLANT_TO_COMMANDER]
    out += [Connection(PLANT, v, CONTROLLER, v) for v in PLANT_TO_CONTROLLER]
    out += [Connection(COMMANDER, a, CONTROLLER, b) for a, b in COMMANDER_TO_CONTROLLER]
    out += [Connection(CONTROLLER, v, PLANT, v) for v in CONTROLLER_TO_PLANT]
    out.append(Connection(COMMANDER, "spray_cmd", PLANT, "spray_on"))
    return tuple(out)


def plant_start_values(scenario: Scenario) -> dict[str, float]:
    """Payload and initial state: hover trim at the start point in the scenario's steady wind,
    heading ``initial_yaw``, with the scenario's initial vertical speed (the wind itself comes
    from the WindSource FMU)."""
    x0, y0, h0 = scenario.start
    steady = scenario.wind.steady if scenario.wind is not None else (0.0, 0.0, 0.0)
    point = trim(airframe_set(scenario.airframe).plant_params(scenario.payload), h=h0, heading=scenario.initial_yaw,
                 wind=steady)
    values = point.start_values(inputs=False)
    values.update(x0=x0, y0=y0, vh0=scenario.initial_vertical_speed)
    return values


def airframe_plant_values(scenario: Scenario) -> dict[str, float]:
    """The plant FMU's parameters of the scenario's airframe set (design.md section 2.7): none for
    the default set (the FMU's own defaults are it), every value of the set otherwise."""
    if scenario.airframe is None:
        return {}
    return airframe_set(scenario.airframe).plant_params(scenario.payload).flat()


def airframe_controller_values(scenario: Scenario) -> dict[str, float]:
    """The controller FMU's parameters (nominal model, gains) of the scenario's airframe set."""
    if scenario.airframe is None:
        return {}
    return airframe_set(scenario.airframe).controller_params().flat()


def wind_parameters(scenario: Scenario) -> dict[str, float | int]:
    """The WindSource FMU's parameters for ``scenario`` (which has a ``[wind]`` table)."""
    (n0, e0), (n1, e1) = scenario.route[0], scenario.route[1]
    leg = math.hypot(n1 - n0, e1 - e0) or 1.0
    ground = (scenario.cruise_speed * (n1 - n0) / leg, scenario.cruise_speed * (e1 - e0) / leg)
    return scenario.wind.fmu_parameters(scenario.spray_height, scenario.wind.mean_airspeed(ground))


def scenario_system(scenario: Scenario, fmu_dir: Path | str = defaults.FMU_DIR, *, method: str = "gauss-seidel",
                    step: float | None = None, record_interval: float | None = 0.1) -> System:
    """The three-FMU system of ``scenario``; FMU files are looked up in ``fmu_dir``."""
    fmu_dir = Path(fmu_dir)
    step = scenario.step if step is None else step
    if record_interval is not None and record_interval < step:
        record_interval = step
    # Declared in signal-flow order; Gauss-Seidel order comes from the graph (ties: this order).
    components = (
        Component(COMMANDER, str(fmu_dir / FMU_FILES[COMMANDER]), scenario.commander_parameter_values()),
        Component(CONTROLLER, str(fmu_dir / FMU_FILES[CONTROLLER]), airframe_controller_values(scenario)),
        Component(PLANT, str(fmu_dir / FMU_FILES[PLANT]),
                  {**airframe_plant_values(scenario), **plant_start_values(scenario)}),
    )
    links = connections()
    if scenario.wind is not None:
        # A source: declared first, so that Gauss-Seidel steps it before the plant reads it.
        components = (Component(WIND, str(fmu_dir / FMU_FILES[WIND]), wind_parameters(scenario)),) + components
        links += tuple(Connection(WIND, v, PLANT, v) for v in WIND_TO_PLANT)
    probes = tuple(Probe(comp, var) for comp, names in PROBES.items() for var in names)
    return System(name=f"{scenario.name}_{scenario.method}", description=scenario.description,
                  components=components, connections=links, step=step, stop_time=scenario.stop_time,
                  method=method, probes=probes, record_interval=record_interval)

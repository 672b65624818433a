"""One spraying mission: field -> coverage route -> scenario -> closed-loop flight -> coverage
(design.md section 9). Shared by ``eppo mission`` and the studies that fly missions.

The coverage route becomes the commander's waypoints with one spray flag per segment; the
commander's spray logic gets the field's tolerances, flow mode and resume rule; the plant
starts in hover trim at the route's first point with the field's payload. After the flight the
coverage is counted from the plant's recorded track, the nozzle command and the swath width.
"""
from __future__ import annotations

import math
import time as wallclock
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from eppo_blocks import defaults
from eppo_blocks.commander.params import MAX_WAYPOINTS
from eppo_blocks.commander.spray_logic import FLOW_CODES, RESUME_CODES, SprayLogicParams
from eppo_blocks.mission.coverage import CoverageResult, coverage, planned_track
from eppo_blocks.mission.field import Field, load_mission_defaults, obstacle_footprints
from eppo_blocks.mission.planner import CoverageRoute, plan_coverage
from eppo_blocks.paramfile import ParameterError
from eppo_blocks.scenario import Scenario, scenario_from_mapping

from orchestrator.flight.run import Run, run_scenario
from orchestrator.flight.system import COMMANDER, PLANT

#: Simulated time allowed: STOP_FACTOR x (sprayed length / spraying speed + the rest / turn speed)
#: + STOP_MARGIN_S.
STOP_FACTOR, STOP_MARGIN_S = 1.5, 120.0


@dataclass
class Mission:
    """A flown mission: the field, its route, the flight and the coverage."""
    field: Field
    route: CoverageRoute
    run: Run
    coverage: CoverageResult
    summary: dict


def mission_scenario(field: Field, route: CoverageRoute, method: str = "shipped", *,
                     step: float = defaults.STEP, stop_time: float | None = None) -> Scenario:
    """The scenario that flies ``route`` over ``field`` with the commander ``method``."""
    s = field.spraying
    if len(route.waypoints) > MAX_WAYPOINTS:
        raise ParameterError(field.origin, "spraying.swath_width",
                             f"the coverage route has {len(route.waypoints)} waypoints, the commander takes at most "
                             f"{MAX_WAYPOINTS}: a wider swath or a smaller field")
    if stop_time is None:
        stop_time = (route.spray_length / s.speed + (route.length - route.spray_length) / s.turn_speed) * STOP_FACTOR \
            + STOP_MARGIN_S
    stop_time = math.ceil(stop_time / step) * step
    obstacles = []
    for ob, name in zip(field.obstacles, field.obstacle_names):
        entry = {"name": name, "shape": ob.shape_name, "x": ob.x, "y": ob.y, "height": ob.height}
        if ob.shape_name == "cylinder":
            entry["radius"] = ob.radius
        elif ob.shape_name == "cone":
            entry["alpha"] = ob.alpha
        else:
            entry.update(width=ob.width, length=ob.length, heading=ob.heading)
        obstacles.append(entry)
    (n0, e0), (n1, e1) = route.waypoints[0], route.waypoints[1]
    doc = {"name": f"{field.name}", "description": f"coverage route of {field.origin}",
           "stop_time": round(stop_time, 9), "step": step, "method": method, "payload": field.payload,
           "cruise_speed": s.speed, "spray_height": s.height, "initial_yaw": math.atan2(e1 - e0, n1 - n0),
           "route": [list(p) for p in route.waypoints], "obstacles": obstacles,
           "field": {"lookahead": s.lookahead},
           # the shipped commander keeps the spray lines (design.md section 9; no effect on the paper's fields)
           "safety": {"plan_keep_line": float(s.keep_line)}}
    scenario = scenario_from_mapping(doc, field.origin)
    logic = SprayLogicParams(segment_spray=route.spray, line_tolerance=s.line_tolerance,
                             heading_tolerance=s.heading_tolerance, min_speed=s.min_speed,
                             flow_mode=FLOW_CODES[s.flow_mode], resume=RESUME_CODES[s.resume],
                             turn_speed=s.turn_speed, turn_decel=s.turn_decel, lookahead_time=s.lookahead_time,
                             lookahead_min=s.lookahead_min, skip_clearance=s.skip_clearance,
                             return_clearance=s.return_clearance)
    try:
        return scenario.with_changes(spray_logic=logic)
    except ParameterError as exc:
        raise ParameterError(field.origin, f"spraying.{exc.key}" if exc.key and exc.key.startswith("spray") else exc.key,
                             exc.problem) from None


def field_coverage(field: Field, x, y, nozzle, *, flow=None, speed=None) -> CoverageResult:
    """Coverage of a track over ``field`` (cell from models/mission.toml)."""
    cell = load_mission_defaults().coverage_cell
    return coverage(field.sprayable(), x, y, nozzle, field.spraying.swath_width, cell, flow=flow, speed=speed,
                    field_area=field.polygon().area, footprints=obstacle_footprints(field),
                    footprint_names=field.obstacle_names)


def planned_coverage(field: Field, route: CoverageRoute | None = None) -> CoverageResult:
    """Coverage of the perfectly flown route (every spray segment exactly on its line)."""
    route = route or plan_coverage(field)
    x, y, on = planned_track(route.waypoints, route.spray)
    return field_coverage(field, x, y, on)


def fly_mission(field: Field, method: str = "shipped", *, engine: str = "blocks",
                fmu_dir: Path | str = defaults.FMU_DIR, step: float | None = None,
                stop_time: float | None = None, name: str | None = None) -> Mission:
    """Plan, fly and count one mission; ``summary`` holds the figures of design.md section 9."""
    route = plan_coverage(field)
    scenario = mission_scenario(field, route, method, step=step or defaults.STEP, stop_time=stop_time)
    name = name or f"{method}_{field.spraying.resume}"
    started = wallclock.perf_counter()
    run = run_scenario(scenario, engine=engine, fmu_dir=fmu_dir, name=name)
    wall = wallclock.perf_counter() - started
    cov, figures = flown_coverage(field, scenario, run.results)
    summary = {
        "name": name, "field": field.name, "apf": method, "resume": field.spraying.resume,
        "flow_mode": field.spraying.flow_mode, "engine": engine,
        "route_waypoints": len(route.waypoints), "route_length_m": route.length,
        "swaths": route.swath_count, "swath_pieces": route.piece_count, "headland_passes": route.headland_passes,
        "row_angle_deg": math.degrees(route.row_angle), **figures,
        "min_clearance_m": run.summary["min_clearance_m"], "violation": run.summary["violation"],
        **cov.summary(), "wall_time_s": wall,
    }
    return Mission(field, route, run, cov, summary)


def flown_coverage(field: Field, scenario: Scenario, res) -> tuple[CoverageResult, dict]:
    """The coverage of a flown mission and its figures (design.md section 9) from the recorded
    results ``res`` of ``scenario`` over ``field``: completed, job time, distance, spraying time,
    chemical used, tank dry, simulated time."""
    t = res.time
    x, y = res[f"{PLANT}.x"], res[f"{PLANT}.y"]
    nozzle = res[f"{COMMANDER}.spray_cmd"]
    vx, vy = res[f"{PLANT}.vx"], res[f"{PLANT}.vy"]
    flow_nominal = _nominal_flow(scenario)
    flow = np.clip(nozzle, 0.0, 1.0) * flow_nominal
    payload = res[f"{PLANT}.payload"]
    # The nozzle command at sample i holds until sample i+1 (recorded at the same instants):
    # each sample's strip runs to the next sample.
    cov = field_coverage(field, x, y, nozzle > 0.0, flow=flow, speed=np.hypot(vx, vy))
    reached = res[f"{COMMANDER}.goal_reached"] > 0.5
    i_end = int(np.argmax(reached)) if reached.any() else len(t) - 1
    empty = np.flatnonzero(payload <= 0.0)
    figures = {
        "completed": bool(reached.any()), "job_time_s": float(t[i_end]) if reached.any() else None,
        "flown_distance_m": float(np.sum(np.hypot(np.diff(x[:i_end + 1]), np.diff(y[:i_end + 1])))),
        "spraying_time_s": float(np.sum(np.diff(t[:i_end + 1]) * (nozzle[:i_end] > 0.0))),
        "chemical_used_L": float((payload[0] - payload[i_end]) / _density(scenario) * 1e3),
        "tank_empty": bool(empty.size > 0), "tank_empty_at_s": float(t[empty[0]]) if empty.size else None,
        "simulated_s": float(t[-1] - t[0]),
    }
    return cov, figures


def _nominal_flow(scenario: Scenario) -> float:
    from eppo_blocks.plant.params import load_plant_params
    return load_plant_params(scenario.payload).spray.spray_flow


def _density(scenario: Scenario) -> float:
    from eppo_blocks.plant.params import load_plant_params
    return load_plant_params(scenario.payload).spray.liquid_density

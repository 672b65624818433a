"""Constants of the shipped commander's safety layer (design.md section 3b, [S1]-[S6]); data in models/safety.toml.

The layer itself is :mod:`eppo_blocks.commander.safety_layer` (route planner :mod:`eppo_blocks.commander.route_planner`,
barrier filter :mod:`eppo_blocks.commander.safety_filter`); docs/design.md section 3c gives the argument.
The FMU exposes every constant as ``safety.<name>`` next to the switch ``safety_layer``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from models import model_path

from eppo_blocks import paramfile
from eppo_blocks.paramfile import ParameterError, param

FLAT_PREFIX = "safety."


@dataclass(frozen=True)
class SafetyConstants:
    """Constants of the safety layer (units and sources in models/safety.toml)."""
    margin: float = param("m", "[S1] barrier margin: the filter keeps clearance - margin >= 0 (the stated "
                          "margin; what the closed loop loses to model mismatch comes off it)",
                          min=0.0, min_open=True, max=20.0)
    tau_lag: float = param("s", "[S1] lag allowance of the barrier psi = clearance - margin + tau_lag * "
                           "d(clearance)/dt (the closed loop's velocity lag)", min=0.0, max=10.0)
    alpha: float = param("1/s", "[S1] barrier rate: the filter keeps d(psi)/dt >= -alpha * psi", min=0.0,
                         min_open=True, max=20.0)
    observer_time: float = param("s", "[S1][S5] time constant of the disturbance observer: the low-pass of the "
                                 "residual of the lag model v' = (u - v) / tau_lag + d (wind, model mismatch)",
                                 min=0.0, min_open=True, max=100.0)
    barrier_curvature: float = param("1", "[S1] 1: the barriers count the exactly known curvature term of d psi/dt "
                                     "(a tangential pass beside a round side or vertical edge; design.md section 3c); "
                                     "0: the term's lower bound 0", min=0.0, max=1.0, integer=True)
    barrier_model: float = param("1", "[S1] 1: the barriers' lag allowance on the commander's model state v_hat of "
                                 "the lag model (v_hat' = (u - v_hat) / tau_lag + d_hat, u the filter's output), "
                                 "not on the measured velocity; 0: on the measured velocity (the default); "
                                 "design.md section 3c", min=0.0, max=1.0, integer=True)
    plan_buffer: float = param("m", "[S3] route planner: inflation of the tall obstacles' safety areas beyond "
                               "the margin, plus plan_time * cruise_speed", min=0.0, max=100.0)
    plan_time: float = param("s", "[S3][S5] route planner: speed-aware part of the inflation (times the "
                             "cruise speed)", min=0.0, max=20.0)
    plan_keep_line: float = param("1", "[S3] 1: each route leg stays on its spray line with a detour round each "
                                  "blocked stretch (left and rejoined); 0: each leg is the shortest path between its "
                                  "waypoints", min=0.0, max=1.0, integer=True)
    plan_circle_vertices: float = param("1", "[S3] vertices of the polygon circumscribing an inflated round "
                                        "area", min=6.0, max=64.0, integer=True)
    plan_corner_vertices: float = param("1", "[S3] vertices per rounded corner of an inflated cuboid area",
                                        min=1.0, max=8.0, integer=True)
    plan_altitude_band: float = param("m", "[S3] a tall cone is planned with its radius this far below the "
                                      "spraying height (altitude tolerance)", min=0.0, max=100.0)
    yaw_rate_max: float = param("rad/s", "[S4] largest rate of change of the yaw command", min=0.0,
                                min_open=True, max=10.0)
    turn_speed: float = param("m/s", "[S4] the yaw command turns at its full rate only while the filtered "
                              "velocity is at least this fast; slower, the rate scales with |u| / turn_speed",
                              min=0.0, min_open=True, max=10.0)
    lateral_accel: float = param("m/s2", "[S4][S5] lateral acceleration of a turn: the yaw command also "
                                 "turns at most lateral_accel / speed", min=0.0, min_open=True, max=20.0)
    decel: float = param("m/s2", "[S5] deceleration of the speed ramp-downs before route corners",
                         min=0.0, min_open=True, max=20.0)
    goal_decel: float = param("m/s2", "[S5] deceleration of the speed ramp-down to the goal (a stop to hover: "
                              "gentler than decel, so that the heading loop follows the controller's torque "
                              "feed-forward, computed from the ground speed, while it changes; design.md section 3c)",
                              min=0.0, min_open=True, max=20.0)
    approach_time: float = param("s", "[S5] last part of the goal approach: speed <= remaining distance / "
                                 "approach_time", min=0.0, min_open=True, max=100.0)
    ramp_lag: float = param("s", "[S5] the ramps brake for the distance left after the lag, d - ramp_lag * |v| "
                            "(the velocity follows its command about this late)", min=0.0, max=10.0)
    corner_overshoot: float = param("m", "[S5] outward overshoot allowed in a route corner of turn angle "
                                    "theta, beyond plan_time * cruise_speed: corner speed sqrt(lateral_accel * "
                                    "(corner_overshoot + plan_time * cruise_speed) / (1 - cos theta))",
                                    min=0.0, min_open=True, max=100.0)
    min_speed: float = param("m/s", "[S5] least nominal speed of the ramps and of the heading-error slow-down "
                             "(the barrier filter may still command less)", min=0.0, min_open=True, max=10.0)
    reversal_angle: float = param("rad", "[S4] turn round (stop, yaw, go): once the course the layer steers for lies at "
                                  "least this far from the nose (a route that reverses), the speed ahead is held at 0 "
                                  "until the nose is within align_band of the course (design.md section 3c)",
                                  min=0.0, min_open=True, max=3.1416)
    align_band: float = param("rad", "[S4] turn round: the nose within this of the course ends the hold (0: the "
                              "course exactly)", min=0.0, max=1.5708)
    reversal_side_hold: float = param("1", "[S5] 1: after a turn round (reversal_angle) onto a mission's resume leg, "
                                      "to the leg's end, side_speed_cmd holds the helicopter on the leg's line (the goal "
                                      "hold's side_hold_time and side_speed_max, within the barriers, never away from the "
                                      "line); 0: the line of sight alone", min=0.0, max=1.0, integer=True)
    reactive_reach: float = param("m", "[S2] reach (beyond the minimum safety distance) of the improved field "
                                  "of tall obstacles under the layer (the route keeps clear of it)",
                                  min=0.0, min_open=True, max=1e3)
    goal_distance_scale: float = param("m", "[S2] goal-aware repulsion (Ge & Cui 2000): the repulsion is "
                                       "scaled by min(1, goal_distance / goal_distance_scale)^2",
                                       min=0.0, min_open=True, max=1e3)
    capture_lookahead: float = param("m", "[S5] goal capture: least look-ahead of the line of sight to the last leg's "
                                     "line (the heading stays along the leg at the goal)", min=0.0, min_open=True,
                                     max=1e3)
    side_hold_time: float = param("s", "[S5] position hold across the heading at the goal: side speed = the goal's "
                                  "offset to the right of the commanded heading / side_hold_time", min=0.0,
                                  min_open=True, max=100.0)
    side_speed_max: float = param("m/s", "[S5] largest side speed of the position hold at the goal (0: no side "
                                  "speed, the hold acts along the heading only)", min=0.0, max=10.0)


SAFETY_NAMES = tuple(f.name for f in paramfile.fields_of(SafetyConstants))
SAFETY_INTEGER = frozenset(f.name for f in paramfile.fields_of(SafetyConstants) if f.metadata["integer"])


def load_safety_constants(path: str | Path = "safety") -> SafetyConstants:
    """The safety-layer constants from a parameter file (default: models/safety.toml)."""
    path = Path(path) if isinstance(path, Path) or "/" in str(path) else model_path(str(path))
    return paramfile.load(SafetyConstants, path)


def safety_from_mapping(values: dict, origin: str, key_format: str = "{name}") -> SafetyConstants:
    """Constants from ``{name: value}`` (every name present), errors naming ``key_format``."""
    try:
        return paramfile.from_mapping(SafetyConstants, values, origin)
    except ParameterError as exc:
        raise ParameterError(origin, key_format.format(name=exc.key) if exc.key else None, exc.problem) from None


def flat_name(name: str) -> str:
    """FMU parameter name of a safety constant: ``safety.<name>``."""
    return FLAT_PREFIX + name

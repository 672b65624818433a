"""Kinematic check of the avoidance commands, without the helicopter ("Must show").

A point follows the commands exactly, first order: over each co-simulation step of length
dt the commands computed from the measurements at the step's start are held, and

    x' = speed_cmd cos(psi_cmd) - side_speed_cmd sin(psi_cmd),
    y' = speed_cmd sin(psi_cmd) + side_speed_cmd cos(psi_cmd),  h' = vh_cmd

integrated by one Euler step; the measured velocity is the velocity of the previous step
(0 at the start). Time is t_k = t0 + k dt. This checks the fields and the guidance alone.

Avoidance metrics (design.md section 7, per obstacle): the episode runs from the first step at
which the obstacle's field acts until the point is back on the nominal path (the field no
longer acts, |cross-track| < 0.5 m and |h - zd| < 0.1 m); avoidance time = its duration;
avoidance path = distance flown (3-D) minus along-track progress over the episode; peak
lateral and vertical deviations; minimum clearance over the whole flight.

``python -m eppo_blocks.commander.kinematic_check [scenario] [--set NAME=VALUE ...]`` prints the table for
both fields; ``--set`` overrides field constants of models/avoidance.toml (e.g. ``--set V_source=0``:
with the default measured closing speed, V_source = 1, a point without lag dithers from step to
step while sliding along a wall, see fmus/README-AvoidanceCommander.md).
"""
from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass

import numpy as np

from eppo_blocks import paramfile
from eppo_blocks.commander.avoidance import AvoidanceCommanderBlock
from eppo_blocks.commander.params import FieldConstants
from eppo_blocks.scenario import Scenario, load_scenario

ON_PATH_LATERAL = 0.5     # m, design.md section 7
ON_PATH_VERTICAL = 0.1    # m, design.md section 7


@dataclass(frozen=True)
class PointFlight:
    """Recorded flight of the kinematic point: arrays over the steps k = 0 .. K."""
    t: np.ndarray
    pos: np.ndarray          # (K+1, 3): x, y, h
    psi_cmd: np.ndarray
    vh_cmd: np.ndarray
    speed_cmd: np.ndarray
    cross_track: np.ndarray
    along: np.ndarray        # along-track distance from the start of the route (m)
    acting: np.ndarray       # (K+1, n_obstacles) bool
    clearances: np.ndarray   # (K+1, n_obstacles)
    violation: np.ndarray
    goal_reached_time: float | None


def fly_point(scenario: Scenario, method: str | None = None, stop_time: float | None = None,
              step: float | None = None) -> PointFlight:
    """Fly the kinematic point through ``scenario`` (optionally with another method/step/stop)."""
    if method is not None and method != scenario.method:
        scenario = scenario.with_changes(method=method)
    dt = scenario.step if step is None else step
    stop = scenario.stop_time if stop_time is None else stop_time
    block = AvoidanceCommanderBlock(scenario.commander_params(), scenario.origin)
    segments = block.safety_layer.segments if block.safety_layer is not None else block.segments   # planned route
    offsets = np.concatenate([[0.0], np.cumsum([s.length for s in segments])])
    x, y, h = scenario.start
    vx = vy = 0.0
    vh = scenario.initial_vertical_speed
    psi = scenario.initial_yaw
    n_steps = int(round(stop / dt))
    rows, acting, clear = [], [], []
    reached_time = None
    for k in range(n_steps + 1):
        t = k * dt
        detail = block.evaluate_detail((x, y, h, vx, vy, vh, psi), dt)
        block.state = detail.state
        out = detail.outputs
        rows.append((t, x, y, h, out["psi_cmd"], out["vh_cmd"], out["speed_cmd"], out["cross_track"],
                     offsets[out["segment"]] + detail.guidance.along, out["violation"]))
        acting.append([f.acting for f in detail.forces])
        clear.append(detail.clearances)
        if out["goal_reached"] and reached_time is None:
            reached_time = t
            break
        if k == n_steps:
            break
        speed, psi, side = out["speed_cmd"], out["psi_cmd"], out["side_speed_cmd"]
        vx, vy, vh = speed * math.cos(psi), speed * math.sin(psi), out["vh_cmd"]
        if side != 0.0:                                  # the side speed across the heading (design.md 3c)
            vx, vy = vx - side * math.sin(psi), vy + side * math.cos(psi)
        x, y, h = x + dt * vx, y + dt * vy, h + dt * vh
    data = np.array(rows)
    n_ob = len(scenario.obstacles)
    return PointFlight(t=data[:, 0], pos=data[:, 1:4], psi_cmd=data[:, 4], vh_cmd=data[:, 5], speed_cmd=data[:, 6],
                       cross_track=data[:, 7], along=data[:, 8],
                       acting=np.array(acting, dtype=bool).reshape(len(rows), n_ob),
                       clearances=np.array(clear, dtype=float).reshape(len(rows), n_ob),
                       violation=data[:, 9].astype(int), goal_reached_time=reached_time)


@dataclass(frozen=True)
class AvoidanceMetrics:
    """design.md section 7 metrics of one obstacle in one flight (see the module docstring)."""
    start: float | None        # s, first time the field acts (None: never)
    end: float | None          # s, back on the nominal path (None: not within the flight)
    time: float | None         # s
    path: float | None         # m, extra distance flown
    peak_lateral: float        # m
    peak_vertical: float       # m
    min_clearance: float       # m, over the whole flight


def avoidance_metrics(flight: PointFlight, index: int, spray_height: float) -> AvoidanceMetrics:
    acting = flight.acting[:, index]
    min_clearance = float(flight.clearances[:, index].min())
    if not acting.any():
        return AvoidanceMetrics(None, None, None, None, 0.0, 0.0, min_clearance)
    k0 = int(np.argmax(acting))
    back = ((~acting) & (np.abs(flight.cross_track) < ON_PATH_LATERAL)
            & (np.abs(flight.pos[:, 2] - spray_height) < ON_PATH_VERTICAL))
    back[:k0 + 1] = False
    k1 = int(np.argmax(back)) if back.any() else None
    last = k1 if k1 is not None else len(flight.t) - 1
    steps = np.diff(flight.pos[k0:last + 1], axis=0)
    flown = float(np.sum(np.sqrt(np.sum(steps * steps, axis=1))))
    progress = float(flight.along[last] - flight.along[k0])
    window = slice(k0, last + 1)
    return AvoidanceMetrics(
        start=float(flight.t[k0]), end=float(flight.t[k1]) if k1 is not None else None,
        time=float(flight.t[k1] - flight.t[k0]) if k1 is not None else None,
        path=flown - progress if k1 is not None else None,
        peak_lateral=float(np.max(np.abs(flight.cross_track[window]))),
        peak_vertical=float(np.max(np.abs(flight.pos[window, 2] - spray_height))),
        min_clearance=min_clearance)


def heading_dither(flight: PointFlight, threshold: float = math.radians(1.0)) -> tuple[float, int]:
    """(largest step-to-step change of psi_cmd in rad, number of reversals of the turn direction
    between changes larger than ``threshold``): a measure of heading dither."""
    dpsi = np.angle(np.exp(1j * np.diff(flight.psi_cmd)))
    big = dpsi[np.abs(dpsi) > threshold]
    reversals = int(np.sum(np.sign(big[1:]) != np.sign(big[:-1]))) if big.size > 1 else 0
    return float(np.max(np.abs(dpsi))) if dpsi.size else 0.0, reversals


def report(scenario: Scenario, methods=("improved", "traditional")) -> str:
    """The metrics table of both fields on a scenario, as text."""
    lines = [f"kinematic check of scenario {scenario.name!r} ({scenario.origin}), step {scenario.step} s, "
             f"stop {scenario.stop_time} s"]
    metrics = {}
    for method in methods:
        flight = fly_point(scenario, method)
        metrics[method] = [avoidance_metrics(flight, i, scenario.spray_height) for i in range(len(scenario.obstacles))]
        max_dpsi, reversals = heading_dither(flight)
        reached = (f"goal reached at t = {flight.goal_reached_time:.2f} s" if flight.goal_reached_time is not None
                   else "goal NOT reached")
        lines.append(f"\n{method}: {reached}; violation steps {int(flight.violation.sum())}; "
                     f"max |d psi_cmd| per step {math.degrees(max_dpsi):.2f} deg; turn reversals > 1 deg: {reversals}")
        lines.append(f"  {'obstacle':32s} {'start s':>8s} {'time s':>8s} {'path m':>8s} {'lat m':>7s} "
                     f"{'vert m':>7s} {'min clear m':>11s}")
        for i, name in enumerate(scenario.obstacle_names):
            m = metrics[method][i]
            fmt = lambda v, w=8, p=2: f"{v:{w}.{p}f}" if v is not None else f"{'-':>{w}s}"
            lines.append(f"  {name:32s} {fmt(m.start)} {fmt(m.time)} {fmt(m.path)} {fmt(m.peak_lateral, 7)} "
                         f"{fmt(m.peak_vertical, 7)} {fmt(m.min_clearance, 11, 3)}")
    if len(methods) == 2:
        a, b = methods
        lines.append(f"\n{a} vs {b} (change of avoidance path and time)")
        for i, name in enumerate(scenario.obstacle_names):
            ma, mb = metrics[a][i], metrics[b][i]
            if None in (ma.path, mb.path, ma.time, mb.time):
                lines.append(f"  {name:32s} (an episode is incomplete)")
                continue
            lines.append(f"  {name:32s} path {ma.path:6.2f} vs {mb.path:6.2f} m ({_change(ma.path, mb.path)}), "
                         f"time {ma.time:6.2f} vs {mb.time:6.2f} s ({_change(ma.time, mb.time)})")
    return "\n".join(lines)


def _change(new: float, old: float) -> str:
    return f"{100.0 * (new - old) / old:+.0f} %" if old > 0 else "n/a"


def with_field_overrides(scenario: Scenario, assignments: list[str]) -> Scenario:
    """``scenario`` with field constants replaced by ``NAME=VALUE`` assignments (checked by the schema)."""
    values = {f.name: getattr(scenario.field, f.name) for f in paramfile.fields_of(FieldConstants)}
    for item in assignments:
        name, sep, text = item.partition("=")
        if not sep:
            raise paramfile.ParameterError("--set", item, "expected NAME=VALUE")
        if name.strip() not in values:
            raise paramfile.ParameterError("--set", name.strip(), "unknown field constant")
        try:
            values[name.strip()] = float(text)
        except ValueError:
            raise paramfile.ParameterError("--set", name.strip(), f"not a number: {text!r}") from None
    return scenario.with_changes(field=paramfile.from_mapping(FieldConstants, values, "--set"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m eppo_blocks.commander.kinematic_check", description=__doc__.split("\n")[0])
    parser.add_argument("scenario", nargs="?", default="scenario_paper", help="scenario file or models/ name")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="override a field constant of models/avoidance.toml (repeatable)")
    args = parser.parse_args(argv)
    print(report(with_field_overrides(load_scenario(args.scenario), args.set)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

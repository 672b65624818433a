"""The safety layer in wind: disturbance observer, robust barrier and goal capture (design.md section 3c).

* Mechanism of the wind entries: a disturbance the lag model v' = (u - v) / tau does not know
  (wind acting while the velocity loop's integral re-settles after a turn) pushes a point towards
  a wall. The barrier without the observer lets the point settle inside the margin
  (equilibrium psi = -tau g.d / alpha < 0); with the observer's estimate added (robust barrier)
  the margin holds. Kinematic point, exact lag model plus a constant push, no route layer.
* The observer recovers a constant disturbance of the lag model.
* Closed loop (plant + controller, blocks engine): goal capture in 8 m/s head-, cross- and
  tailwind at 1-7 m/s stays within 1 m of the goal after reaching it.
"""
import math

import numpy as np
import pytest

from eppo_blocks.commander.avoidance import AvoidanceCommanderBlock
from eppo_blocks.commander.obstacles import signed_clearance
import eppo_blocks.commander.safety_layer as safety_layer

from test_safety_layer import COMMANDER, PLANT, cuboid, fly, scenario, without_route_layer

TAU = 2.0          # models/safety.toml tau_lag (the point's loop is exactly the barrier's lag model)
DT = 0.02


def fly_point(s, push, steps):
    """A point with v' = (speed_cmd e(psi_cmd) - v) / TAU + push, Euler at DT; returns the clearances."""
    block = AvoidanceCommanderBlock(s.commander_params())
    assert block.params.safety_constants().tau_lag == TAU
    x, y, vx, vy = 0.0, 0.0, 0.0, 0.0
    clear = []
    for _ in range(steps):
        out = block.step(dict(x=x, y=y, h=s.spray_height, vx=vx, vy=vy, vh=0.0, psi=block.state.psi_cmd
                              if math.isfinite(block.state.psi_cmd) else 0.0), DT)
        psi = out["psi_cmd"]
        ux, uy = out["speed_cmd"] * math.cos(psi), out["speed_cmd"] * math.sin(psi)
        x, y = x + DT * vx, y + DT * vy
        vx, vy = vx + DT * ((ux - vx) / TAU + push[0]), vy + DT * ((uy - vy) / TAU + push[1])
        clear.append(min(signed_clearance(ob, x, y, s.spray_height) for ob in s.obstacles))
    return np.array(clear)


# wall along the route, its area 5 m to the right (east) of the line; the push (0.8 m/s2) is towards it
WALL = [cuboid(60, 5 + 1.5, 100, 3)]            # 3 m thick: its near face 5 m from the line


@pytest.fixture
def wall_scenario():
    s = scenario(((0, 0), (120, 0)), WALL, 3.0, stop_time=60.0)
    ob = s.obstacles[0]
    assert abs(signed_clearance(ob, 60.0, 0.0, s.spray_height) - 5.0) < 0.5      # the geometry stated above
    return s


def test_robust_barrier_holds_the_margin_against_an_unmodelled_push(monkeypatch, wall_scenario):
    without_route_layer(monkeypatch)
    margin = wall_scenario.commander_params().safety_constants().margin
    clear = fly_point(wall_scenario, (0.0, 0.8), 2500)
    assert clear.min() >= margin - 0.05, clear.min()
    # the same flight without the observer (estimate held at zero) settles inside the margin
    monkeypatch.setattr(safety_layer.SafetyLayer, "disturbance", lambda self, *args: (0.0, 0.0))
    clear_blind = fly_point(wall_scenario, (0.0, 0.8), 2500)
    assert clear_blind.min() < margin - 1.0, clear_blind.min()


def test_observer_recovers_a_constant_disturbance_of_the_lag_model(wall_scenario):
    block = AvoidanceCommanderBlock(wall_scenario.commander_params())
    layer = block.safety_layer
    d_true = (0.3, -0.7)
    vx, vy, ux, uy = 1.0, 0.5, 2.0, -1.0
    memory = (vx, vy, ux, uy, math.nan, math.nan)
    for _ in range(1000):                                  # 20 s, 20 observer time constants
        vx1 = vx + DT * ((ux - vx) / TAU + d_true[0])
        vy1 = vy + DT * ((uy - vy) / TAU + d_true[1])
        d = layer.disturbance(memory, vx1, vy1, DT)
        vx, vy = vx1, vy1
        memory = (vx, vy, ux, uy) + d
    assert d == pytest.approx(d_true, abs=1e-6)
    assert layer.disturbance(memory, vx, vy, None) == (0.0, 0.0)       # no step length: no estimate


HEADWIND, CROSSWIND, TAILWIND = (-8.0, 0.0), (0.0, 8.0), (8.0, 0.0)
CASES = [pytest.param(speed, wind, id=f"{name}-{speed:g}") for name, wind in
         (("headwind", HEADWIND), ("crosswind", CROSSWIND), ("tailwind", TAILWIND)) for speed in (1.0, 3.0, 5.0, 7.0)]


@pytest.mark.parametrize("speed, wind", CASES)
def test_goal_capture_in_strong_wind(speed, wind):
    length = min(120.0, 40.0 * speed)
    s = scenario(((0, 0), (length, 0)), [], speed, stop_time=round(1.6 * length / speed + 40.0))
    r = fly(s, wind)
    reached = r[f"{COMMANDER}.goal_reached"] > 0.5
    assert reached.any()
    x, y = r[f"{PLANT}.x"][reached], r[f"{PLANT}.y"][reached]
    after = float(np.max(np.hypot(x - length, y)))
    assert after < 1.0, after

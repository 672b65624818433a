"""The shipped commander's turn round (design.md section 3c, "Turn round (stop, yaw, go)"): where the
course lies reversal_angle or more from the nose, no speed ahead until the nose is within align_band of
the course (a latch: once set it holds below reversal_angle too), and the line hold across a resume
leg, w = (foot - p) . r(psi_cmd) / side_hold_time - tau_lag d_hat . r(psi_cmd), 0 where the compensation
would reverse the position term."""
import dataclasses
import math

import pytest

from eppo_blocks.commander.avoidance import AvoidanceCommanderBlock
from eppo_blocks.commander.guidance import make_segments
from eppo_blocks.scenario import scenario_from_mapping

# north 30 m, back south (a reversal of 178 deg), then east to the goal far away
ROUTE = [[0.0, 0.0], [30.0, 0.0], [0.0, 1.0], [0.0, 60.0]]
DT = 0.02


def _block(safety=None):
    doc = dict(name="turn", stop_time=60.0, payload="payload_10kg", cruise_speed=4.0, spray_height=3.0,
               route=ROUTE, obstacles=[], method="shipped", safety={"plan_keep_line": 0.0, **(safety or {})})
    return AvoidanceCommanderBlock(scenario_from_mapping(doc, "test_safety_turn_round").commander_params())


def _step(block, psi, turning=False, x=28.0, y=0.1):
    """One step on the reversed segment (index 1) from hover, nose at ``psi`` (the yaw command there too)."""
    block.state = dataclasses.replace(block.state, segment=1, psi_cmd=psi, turning=turning)
    out = block.step({"x": x, "y": y, "h": 3.0, "vx": 0.0, "vy": 0.0, "vh": 0.0, "psi": psi}, DT)
    return out, block.state


def test_the_constants_are_the_model_files():
    k = _block().params.safety_constants()
    assert k.reversal_angle == pytest.approx(math.radians(145.0)) and k.align_band == pytest.approx(math.radians(5.0))
    assert k.reversal_side_hold == 1.0


def test_a_reversal_holds_the_speed_ahead_until_the_nose_is_on_the_course():
    block = _block()
    course = make_segments(ROUTE)[1].bearing                    # ~ 178 deg from north
    out, state = _step(block, 0.0)                                # nose north, course south: a turn round
    assert state.turning and out["speed_cmd"] <= 0.0 and out["side_speed_cmd"] == 0.0
    assert abs(out["psi_cmd"]) > 0.0                              # the nose turns meanwhile
    # 30 deg short of the course: below reversal_angle, but the latch holds ...
    out, state = _step(block, course - math.radians(30.0), turning=True)
    assert state.turning and out["speed_cmd"] == 0.0
    # ... where a flight that never reversed flies on (the projection of u on the nose, ~ cruise cos 30 deg)
    out, state = _step(block, course - math.radians(30.0), turning=False)
    assert not state.turning and out["speed_cmd"] > 2.0
    # within align_band (the course is the line of sight, a little off the bearing): the hold ends
    out, state = _step(block, course - math.radians(30.0), turning=True)
    for _ in range(400):                                          # the nose follows the yaw command
        out, state = _step(block, state.psi_cmd, turning=state.turning)
        if not state.turning:
            break
    assert not state.turning and out["speed_cmd"] > 2.0


def test_a_larger_reversal_angle_leaves_the_turn_to_the_projection():
    block = _block({"reversal_angle": 3.1416})                   # never: the nose is at most pi from the course
    out, state = _step(block, 0.0)
    assert not state.turning and out["speed_cmd"] < 0.0          # backwards at most min_speed, as before


def test_the_line_hold_closes_the_cross_track_error_of_the_leg():
    layer = _block().safety_layer
    leg = make_segments([(0.0, 0.0), (50.0, 0.0)])[0]          # north; right of it is east
    k = layer.s
    w = layer._line_side_speed(leg, 10.0, 0.6, 0.0, 0.0, 3.0, [], (0.0, 0.0))
    assert w == pytest.approx(-0.6 / k.side_hold_time)          # back left onto the line
    w = layer._line_side_speed(leg, 10.0, -0.3, 0.1, 0.1, 3.0, [], (0.02, 0.05))
    right = (-math.sin(0.1), math.cos(0.1))
    expected = (0.3 * right[1]) / k.side_hold_time - k.tau_lag * (0.02 * right[0] + 0.05 * right[1])
    assert 0.05 < w == pytest.approx(expected, rel=1e-12)        # the observer's push across made up
    # a compensation that would reverse the position term (away from the line) gives no side speed
    assert -0.6 / k.side_hold_time + k.tau_lag * 0.5 > 0.0        # (the hold alone would push away)
    assert layer._line_side_speed(leg, 10.0, 0.6, 0.0, 0.0, 3.0, [], (0.0, -0.5)) == 0.0
    assert layer._line_side_speed(leg, 10.0, -9.0, 0.0, 0.0, 3.0, [], (0.0, 0.0)) == pytest.approx(k.side_speed_max)


def test_the_turn_round_never_stands_still_where_standing_still_breaks_a_barrier():
    """Closing on a tall area at speed, u = 0 is outside its half-plane (g . u >= b > 0): the turn
    round's hold must not override the barrier there ([S1] before [S4]); the speed along a nose that
    points away from the area is kept (a helicopter braking in a turn beside a wall drifted into its
    safety area with the hold: hard mission 197, 0.46 m)."""
    doc = dict(name="turn", stop_time=60.0, payload="payload_10kg", cruise_speed=4.0, spray_height=3.0,
               route=ROUTE, method="shipped", safety={"plan_keep_line": 0.0},
               obstacles=[dict(name="pole", shape="cylinder", x=15.0, y=-14.0, height=10.0, radius=1.0)])
    block = AvoidanceCommanderBlock(scenario_from_mapping(doc, "test_safety_turn_round").commander_params())
    psi = math.radians(60.0)                                   # nose north-east, away from the pole (west)
    block.state = dataclasses.replace(block.state, segment=1, psi_cmd=psi, turning=True)
    y = {"x": 15.0, "y": -10.5, "h": 3.0, "vx": 0.0, "vy": -2.5, "vh": 0.0, "psi": psi}   # closing at 2.5 m/s
    layer = block.safety_layer
    constraints = layer.constraints(y["x"], y["y"], y["h"], y["vx"], y["vy"], y["vh"])
    assert max(b for _, _, b in constraints) > 0.0             # standing still is outside the barrier
    out = block.step(y, DT)
    assert block.state.turning                                 # still turning round (the nose is far off)
    assert out["speed_cmd"] > 0.5                              # the barrier's escape along the nose is kept
    # far from the pole the same turn round holds the speed ahead at 0
    block.state = dataclasses.replace(block.state, segment=1, psi_cmd=psi, turning=True)
    out = block.step(dict(y, y=-5.0, vy=0.0), DT)
    assert block.state.turning and out["speed_cmd"] <= 0.0

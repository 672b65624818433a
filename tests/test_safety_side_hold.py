"""The side-speed command: the shipped commander's position hold across the heading at the goal
(design.md section 3c) and the controller's side-speed input (design.md section 4).

* Controller: side_speed_cmd = 0 leaves the velocity error bit for bit as the law without it (the
  expression before the input was added is written out here), a mapping without the input is
  accepted (an older host), a non-zero side speed enters v_d across the heading reference, and in
  the closed loop (plant + controller) the helicopter flies it sideways.
* Commander: after the goal, an offset across the held heading gives a side speed towards the goal
  (offset / side_hold_time, the estimate's part across times tau_lag removed), capped by
  side_speed_max; a point with the commander's lag model closes a 1.5 m offset with the hold and keeps it
  without (side_speed_max = 0: the hold along the heading alone cannot); the paper's fields command
  none; near an obstacle the side speed never leaves a barrier's half-plane.
* Closed loop in seeded Dryden turbulence (W20 = 30, 5 m/s headwind), hovering 60 s at the goal, one
  seed: within 1 m of the goal with the hold; more than 2 m across the heading without it (other seeds
  exceed 1 m: design.md section 3c, Known limits).
* Point model with a known constant push d (v' = (u - v) / tau_lag + d): the side speed's compensation
  -tau_lag d_hat . r, the observer's memory of the side speed, and the compensation both ways along
  the heading at rest after the goal each remove the offset tau_lag d T a P hold alone would keep.
"""
import dataclasses
import math

import numpy as np
import pytest

import orchestrator as eppo
from eppo_blocks.commander.avoidance import AvoidanceCommanderBlock
from eppo_blocks.commander.params import SCENARIO_METHODS
from eppo_blocks.commander.safety_layer import _within_barriers
from eppo_blocks.controller.closed_loop import constant_commands, simulate
from eppo_blocks.controller.law import (IUC, UC_NAMES, ControllerBlock, ControllerInputError, control_law,
                                        initial_controller_state, input_vector)
from eppo_blocks.controller.outer_loop import heading_frame_velocity_error
from eppo_blocks.controller.params import load_controller_params
from eppo_blocks.plant.params import load_plant_params
from eppo_blocks.scenario import scenario_from_mapping

GOAL = (50.0, 0.0)


def _old_velocity_error(psi_d, speed_cmd, vx, vy, psi):
    """The velocity error as the law computed it before the side-speed input (outer_loop, design.md 4)."""
    ex = speed_cmd * math.cos(psi_d) - vx
    ey = speed_cmd * math.sin(psi_d) - vy
    c, s = math.cos(psi), math.sin(psi)
    return c * ex + s * ey, -s * ex + c * ey


def _same_bits(a, b):
    return all(x == y and math.copysign(1.0, x) == math.copysign(1.0, y) for x, y in zip(a, b))


def test_side_speed_zero_leaves_the_velocity_error_bit_for_bit():
    rng = np.random.default_rng(20161343)
    cases = [(0.0, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0, -0.0, 0.0, 0.0), (1.0, 0.0, 0.0, -0.0, 3.0)]
    cases += [tuple(rng.uniform(-4.0, 4.0, 5)) for _ in range(200)]
    for psi_d, speed, vx, vy, psi in cases:
        old = _old_velocity_error(psi_d, speed, vx, vy, psi)
        assert _same_bits(heading_frame_velocity_error(psi_d, speed, vx, vy, psi, 0.0), old)
        assert _same_bits(heading_frame_velocity_error(psi_d, speed, vx, vy, psi), old)


def test_side_speed_enters_the_desired_velocity_across_the_heading_reference():
    psi_d, psi, w = 0.3, 0.5, 0.7
    base = heading_frame_velocity_error(psi_d, 2.0, 0.4, -0.3, psi, 0.0)
    side = heading_frame_velocity_error(psi_d, 2.0, 0.4, -0.3, psi, w)
    # w (-sin psi_d, cos psi_d) seen from the heading psi: forward w sin(psi - psi_d), right w cos(psi - psi_d)
    assert side[0] - base[0] == pytest.approx(w * math.sin(psi - psi_d), abs=1e-12)
    assert side[1] - base[1] == pytest.approx(w * math.cos(psi - psi_d), abs=1e-12)


def test_the_controller_without_the_input_is_the_controller_with_it_at_zero():
    cp = load_controller_params()
    named = dict(psi_cmd=0.3, vh_cmd=0.5, speed_cmd=3.0, spray_on=1.0, x=0.0, y=0.0, h=3.0, vx=0.1, vy=0.2, vh=0.0,
                 phi=0.01, theta=-0.02, psi=0.2, p=0.0, q=0.0, r=0.0)
    assert "side_speed_cmd" not in named                     # what an older host gives
    u = input_vector(named)
    assert u[IUC["side_speed_cmd"]] == 0.0 and len(u) == len(UC_NAMES)
    with pytest.raises(ControllerInputError, match=r"17 inputs .*side_speed_cmd.*got 16"):
        input_vector(u[:16])                                 # only a mapping may leave it out
    a, b = ControllerBlock(cp), ControllerBlock(cp)
    for _ in range(20):
        assert a.step(named, 0.02) == b.step(u, 0.02)
    xc = initial_controller_state(u, cp)
    side = list(u)
    side[IUC["side_speed_cmd"]] = 0.6
    zero, moved = control_law(xc, u, cp), control_law(xc, side, cp)
    assert moved.phi_c > zero.phi_c + 0.01               # a right side speed rolls right (design.md 4)


def test_the_closed_loop_flies_the_side_speed_sideways():
    plant, cp = load_plant_params("payload_10kg"), load_controller_params()
    run = simulate(plant, cp, constant_commands(side_speed_cmd=0.5), 20.0)
    still = simulate(plant, cp, constant_commands(), 20.0)
    late = run.t >= 15.0
    # heading north: right is east (+y)
    assert np.all(np.abs(run.plant["vy"][late] - 0.5) < 0.1), run.plant["vy"][late].min()
    assert np.all(np.abs(run.plant["vx"][late]) < 0.1)
    assert np.all(np.abs(still.plant["vy"][late]) < 0.02)


def _scenario(method="shipped", safety=None, obstacles=()):
    doc = dict(name="side", stop_time=60.0, payload="payload_10kg", cruise_speed=3.0, spray_height=3.0,
               route=[[0.0, 0.0], list(GOAL)], obstacles=list(obstacles), method=method)
    if safety:
        doc["safety"] = safety
    return scenario_from_mapping(doc, "test_safety_side_hold")


def _at_goal(s):
    """The commander of ``s`` after reaching the goal, heading held north."""
    block = AvoidanceCommanderBlock(s.commander_params())
    block.state = dataclasses.replace(block.state, goal_reached=True, segment=len(block.segments) - 1, psi_cmd=0.0)
    return block


def test_after_the_goal_an_offset_across_the_heading_gives_a_side_speed_to_the_goal():
    s = _scenario()
    k = s.commander_params().safety_constants()
    assert (k.side_hold_time, k.side_speed_max) == (1.5, 2.0)        # models/safety.toml
    out = _at_goal(s).evaluate((GOAL[0], GOAL[1] + 1.2, 3.0, 0.0, 0.0, 0.0, 0.0))
    assert out["side_speed_cmd"] == pytest.approx(-1.2 / 1.5)          # goal on the left: fly left
    far = _at_goal(s).evaluate((GOAL[0], GOAL[1] - 4.0, 3.0, 0.0, 0.0, 0.0, 0.0))
    assert far["side_speed_cmd"] == pytest.approx(2.0)                  # capped at side_speed_max
    slow = _at_goal(_scenario(safety={"side_hold_time": 3.0, "side_speed_max": 0.25}))
    assert slow.evaluate((GOAL[0], GOAL[1] + 0.6, 3.0, 0.0, 0.0, 0.0, 0.0))["side_speed_cmd"] == pytest.approx(-0.2)
    off = _at_goal(_scenario(safety={"side_speed_max": 0.0}))
    assert off.evaluate((GOAL[0], GOAL[1] + 1.2, 3.0, 0.0, 0.0, 0.0, 0.0))["side_speed_cmd"] == 0.0
    for method in ("improved", "traditional"):
        assert method in SCENARIO_METHODS
        paper = _at_goal(_scenario(method))
        assert paper.evaluate((GOAL[0], GOAL[1] + 1.2, 3.0, 0.0, 0.0, 0.0, 0.0))["side_speed_cmd"] == 0.0


def _point_hold(s, offset, seconds=15.0, dt=0.02):
    """A point with the commander's own model of the closed loop, v' = (u - v) / tau_lag (design.md 3c),
    u = speed_cmd e(psi_cmd) + side_speed_cmd r(psi_cmd), its heading the command, from rest at
    ``offset`` (m, east) from the goal, the goal already reached; its distance from the goal at the end."""
    (north, east), _, _ = _point_in_disturbance(s, (0.0, 0.0), seconds, dt, offset)
    return math.hypot(north, east)


def test_a_lateral_offset_at_the_goal_closes_with_the_hold_and_stays_without_it():
    assert _point_hold(_scenario(), 1.5) < 0.05
    assert _point_hold(_scenario(), -1.5) < 0.05
    assert _point_hold(_scenario(safety={"side_speed_max": 0.0}), 1.5) > 1.4


def _point_in_disturbance(s, d, seconds=40.0, dt=0.02, offset=0.0):
    """A point at rest ``offset`` (m) east of the goal (goal reached, heading held north) with the
    commander's lag model and a known constant disturbance d (m/s^2, north and east): v' = (u - v) /
    tau_lag + d (design.md 3c), u as in :func:`_point_hold`. Returns its offset from the goal (north,
    east) at the end, the observer's estimate d_hat and the last outputs."""
    block = _at_goal(s)
    tau = s.commander_params().safety_constants().tau_lag
    x, y, vx, vy, psi = GOAL[0], GOAL[1] + offset, 0.0, 0.0, 0.0
    for _ in range(int(round(seconds / dt))):
        detail = block.evaluate_detail((x, y, 3.0, vx, vy, 0.0, psi), dt)
        block.state = detail.state
        out = detail.outputs
        speed, side, psi = out["speed_cmd"], out["side_speed_cmd"], out["psi_cmd"]
        ux = speed * math.cos(psi) - side * math.sin(psi)
        uy = speed * math.sin(psi) + side * math.cos(psi)
        x, y = x + dt * vx, y + dt * vy
        vx, vy = vx + dt * ((ux - vx) / tau + d[0]), vy + dt * ((uy - vy) / tau + d[1])
    return (x - GOAL[0], y - GOAL[1]), tuple(block.state.observer[4:6]), out


# Without the observer's compensation the P holds settle where the command balances the push: the offset
# gain / position gain, tau_lag d T (T = side_hold_time across, approach_time along; 2 * 0.3 * 1.5 = 0.9 m).
PUSH = 0.3


def test_a_constant_push_across_the_heading_is_made_up_by_the_side_speed():
    s = _scenario()
    k = s.commander_params().safety_constants()
    uncompensated = k.tau_lag * PUSH * k.side_hold_time
    assert uncompensated == pytest.approx(0.9)
    (north, east), d_hat, out = _point_in_disturbance(s, (0.0, PUSH))
    assert out["goal_reached"] == 1 and out["psi_cmd"] == 0.0          # heading held north: east is right
    assert abs(east) < 0.05 * uncompensated, east                       # -tau_lag d_hat . r in the side speed
    assert abs(north) < 0.02
    assert out["side_speed_cmd"] == pytest.approx(-k.tau_lag * PUSH, rel=0.02)


def test_the_observer_counts_the_side_speed_in_the_velocity_it_commanded():
    # the estimate is the push itself: had the observer's memory left the side speed out of the
    # commanded velocity, the side speed would count as a push (and the steady estimate would be 0)
    (_, east), d_hat, out = _point_in_disturbance(_scenario(), (0.0, PUSH))
    assert abs(out["side_speed_cmd"]) > 0.5                             # the side speed is acting
    assert d_hat == pytest.approx((0.0, PUSH), abs=0.01 * PUSH)


def test_at_rest_after_the_goal_a_push_along_the_heading_is_made_up_both_ways():
    s = _scenario()
    k = s.commander_params().safety_constants()
    uncompensated = k.tau_lag * PUSH * k.approach_time
    assert uncompensated == pytest.approx(0.9)
    for sign in (1.0, -1.0):            # pushed forwards (past the goal) and backwards
        (north, east), d_hat, out = _point_in_disturbance(s, (sign * PUSH, 0.0))
        assert d_hat == pytest.approx((sign * PUSH, 0.0), abs=0.01 * PUSH)
        # while braking only a push that carries on is made up: the point would drift on until the capture's
        # command towards the goal (distance / approach_time) balances the push; holding makes it up
        assert abs(north) < 0.05 * uncompensated, (sign, north)
        assert out["speed_cmd"] == pytest.approx(-sign * k.tau_lag * PUSH, rel=0.02)
        assert abs(east) < 0.02


def test_the_side_speed_never_leaves_a_barrier_half_plane_near_an_obstacle():
    # a tall cylinder east of the goal (its area 3.2 m from it, outside the 3 m waypoint margin): near the goal the barrier binds for
    # motion towards it
    tree = dict(shape="cylinder", x=GOAL[0], y=GOAL[1] + 5.2, height=15.0, radius=2.0)
    s = _scenario(obstacles=[tree])
    rng = np.random.default_rng(7)
    cut = 0
    for _ in range(300):
        block = _at_goal(s)
        layer = block.safety_layer
        x, y = GOAL[0] + rng.uniform(-1.5, 1.5), GOAL[1] + rng.uniform(-3.0, 2.0)
        vx, vy = rng.uniform(-1.0, 1.0), rng.uniform(-0.5, 1.5)
        psi = rng.uniform(-0.3, 0.3)
        out = block.evaluate((x, y, 3.0, vx, vy, 0.0, psi))
        constraints = layer.constraints(x, y, 3.0, vx, vy, 0.0)
        w, speed, psi_cmd = out["side_speed_cmd"], out["speed_cmd"], out["psi_cmd"]
        assert _within_barriers(constraints, psi, psi_cmd, speed, w) or w == 0.0
        for phi in (psi, psi_cmd):        # the realised velocity meets each half-plane speed_cmd alone met
            ux, uy = speed * math.cos(phi) - w * math.sin(phi), speed * math.sin(phi) + w * math.cos(phi)
            for gx, gy, b in constraints:
                if gx * speed * math.cos(phi) + gy * speed * math.sin(phi) >= b:
                    assert gx * ux + gy * uy >= b - 1e-9
        free = -math.sin(psi_cmd) * (GOAL[0] - x) + math.cos(psi_cmd) * (GOAL[1] - y)
        cut += abs(w) < min(2.0, abs(free) / 1.5) - 1e-6
    assert cut > 0                      # the barrier did cut the side speed somewhere (the check can fail)


def _turbulent_hover(safety=None):
    doc = dict(name="turbulent_hover", stop_time=98.0, payload="payload_10kg", cruise_speed=3.0, spray_height=3.0,
               route=[[0.0, 0.0], [40.0, 0.0]], method="shipped", step=0.02,
               wind=dict(speed=5.0, from_deg=0.0, turbulence=dict(W20=30.0, seed=7)))
    if safety:
        doc["safety"] = safety
    f = eppo.fly(scenario_from_mapping(doc, "test_safety_side_hold"), engine="blocks")
    reached = f["Commander.goal_reached"] > 0.5
    assert reached.any() and f.time[-1] - f.time[np.argmax(reached)] > 60.0
    dx, dy = f["Plant.x"][reached] - 40.0, f["Plant.y"][reached]
    return float(np.max(np.hypot(dx, dy))), float(np.max(np.abs(dy)))


def test_turbulent_hover_at_the_goal_one_seed_stays_within_a_metre_with_the_hold():
    """One seed (7, wind from the north): 0.75 m with the hold, 3.7 m across without. Not a bound for every
    seed: design.md section 3c, Known limits, reports four seeds and wind directions at 0.66, 0.75, 1.50 and
    1.09 m (two over 1 m; the excursions left are single gusts along the heading)."""
    held, _ = _turbulent_hover()
    _, across = _turbulent_hover({"side_speed_max": 0.0})
    assert held < 1.0, held
    assert across > 2.0, across


def test_the_side_speed_is_declared_once_in_each_fmu_table_and_wired_by_name():
    from fmus.eppo_commander_fmu import TABLE as COMMANDER_TABLE
    from fmus.eppo_controller_fmu import TABLE as CONTROLLER_TABLE
    from orchestrator.cosim.system import Connection
    from orchestrator.flight.system import COMMANDER, CONTROLLER, connections
    out = [v for v in COMMANDER_TABLE if v.name == "side_speed_cmd"]
    inp = [v for v in CONTROLLER_TABLE if v.name == "side_speed_cmd"]
    assert [(v.causality, v.unit, v.start) for v in out] == [("output", "m/s", 0.0)]
    assert [(v.causality, v.unit, v.start) for v in inp] == [("input", "m/s", 0.0)]
    assert CONTROLLER_TABLE.index(inp[0]) == len(UC_NAMES) - 1          # after the 16 inputs of before
    wired = [c for c in connections() if "side_speed_cmd" in (c.start_var, c.end_var)]
    assert wired == [Connection(COMMANDER, "side_speed_cmd", CONTROLLER, "side_speed_cmd")]

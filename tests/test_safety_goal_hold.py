"""Goal capture and hold in wind, closed loop (design.md sections 3c [S5] and 4).

* Tailwind goal approach: a straight 150 m at 7 m/s in 8 m/s tailwind reaches the goal about as
  fast as the same route in calm air (within 15 %; the goal ramp and the capture are the same).
  The velocity loop's integral held in the heading frame turned with the nose settling back after
  braking and drifted the helicopter off the goal: it reached it 31 s late (62.4 s against 31.5 s).
* The windy hold (within 1 m of the goal after reaching it, also in wind: the dense field of 32
  in 5 m/s wind went 1.23 m off before) is asserted for every class of tests/test_safety_layer.py.
The reference is the same commander flown over the same route, not figures of the code.
"""
import numpy as np

from test_safety_layer import COMMANDER, GOAL_HOLD_M, PLANT, fly, scenario

ROUTE = ((0.0, 0.0), (150.0, 0.0))
SPEED = 7.0
TAILWIND = (8.0, 0.0)          # m/s towards north: along the route
TIME_SLACK = 1.15


def time_to_goal(r) -> float:
    reached = r[f"{COMMANDER}.goal_reached"] > 0.5
    assert reached.any(), "goal not reached"
    return float(r.time[np.argmax(reached)])


def distance_after_goal(s, r) -> float:
    reached = r[f"{COMMANDER}.goal_reached"] > 0.5
    gx, gy = s.goal
    return float(np.max(np.hypot(r[f"{PLANT}.x"][reached] - gx, r[f"{PLANT}.y"][reached] - gy)))


def test_tailwind_goal_approach_is_not_slower_than_in_calm_air():
    s = scenario(ROUTE, [], SPEED)
    calm, tail = fly(s, (0.0, 0.0)), fly(s, TAILWIND)
    t_calm, t_tail = time_to_goal(calm), time_to_goal(tail)
    assert t_calm < 1.5 * 150.0 / SPEED, t_calm                  # the calm reference itself is not slow
    assert t_tail <= TIME_SLACK * t_calm, (t_tail, t_calm)
    assert distance_after_goal(s, tail) < GOAL_HOLD_M


"""The barrier filter and the route planner of the safety layer, checked numerically (docs/design.md section 3c).

* the clearance gradient is the gradient of signed_clearance (finite differences);
* filter_velocity is the minimal change that meets the half-planes (brute force on a grid);
* heading_speed_limit holds on every heading of the arc (sampled);
* forward invariance with lag: a point with the first-order velocity lag of the argument,
  flown at varied random fields with the filter in the loop, keeps psi_i >= 0 and
  c_i >= margin at every step; without the filter the same flights enter the areas;
* the planned route keeps the inflation from every tall area, goes round a U group and is
  deterministic.
"""
import math

import numpy as np
import pytest

from eppo_blocks.commander.obstacles import SHAPE_CONE, SHAPE_CUBOID, SHAPE_CYLINDER, Obstacle, signed_clearance
from eppo_blocks.commander.route_planner import Footprint, footprint, plan_route, point_clearance, segment_clearance
from eppo_blocks.commander.safety_filter import (arc_min_cos, clearance_gradient,
                                       filter_velocity, heading_speed_limit)

from barrier_points import point_constraints


def random_obstacle(rng, cx=0.0, cy=0.0, spread=30.0):
    shape = int(rng.integers(0, 3))
    x, y = cx + rng.uniform(-spread, spread), cy + rng.uniform(-spread, spread)
    if shape == SHAPE_CONE:
        return Obstacle(SHAPE_CONE, x, y, rng.uniform(2, 20), alpha=rng.uniform(0.3, 1.3))
    if shape == SHAPE_CYLINDER:
        return Obstacle(SHAPE_CYLINDER, x, y, rng.uniform(8, 20), radius=rng.uniform(0.5, 6))
    return Obstacle(SHAPE_CUBOID, x, y, rng.uniform(8, 20), width=rng.uniform(1, 30), length=rng.uniform(1, 30),
                    heading=rng.uniform(-math.pi, math.pi))


def test_clearance_gradient_is_the_gradient_of_signed_clearance():
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(300):
        ob = random_obstacle(rng)
        p = np.array([rng.uniform(-60, 60), rng.uniform(-60, 60), rng.uniform(0, 25)])
        c, *g = clearance_gradient(ob, *p)
        assert c == pytest.approx(signed_clearance(ob, *p), abs=1e-12)
        if abs(c) < 1e-3:
            continue
        eps = 1e-6
        fd = [(signed_clearance(ob, *(p + eps * e)) - signed_clearance(ob, *(p - eps * e))) / (2 * eps)
              for e in np.eye(3)]
        if c > 0.0:                                      # outside: smooth, unit gradient
            assert np.allclose(g, fd, atol=1e-5), (ob, p, g, fd)
            assert math.isclose(math.hypot(*g), 1.0, abs_tol=1e-9)
            checked += 1
    assert checked > 150


def test_filter_is_the_minimal_change_meeting_every_half_plane():
    rng = np.random.default_rng(2)
    grid = np.stack(np.meshgrid(np.linspace(-8, 8, 321), np.linspace(-8, 8, 321)), -1).reshape(-1, 2)
    for _ in range(40):
        n = int(rng.integers(1, 4))
        angles = rng.uniform(-math.pi, math.pi, n)
        cons = [(math.cos(a), math.sin(a), rng.uniform(-3.0, 0.0)) for a in angles]   # 0 feasible: safe set
        u_nom = rng.uniform(-5, 5, 2)
        ux, uy, feasible = filter_velocity(*u_nom, cons)
        assert feasible
        assert all(gx * ux + gy * uy >= b - 1e-9 for gx, gy, b in cons)
        ok = np.all([grid @ np.array([gx, gy]) >= b for gx, gy, b in cons], axis=0)
        best = np.min(np.sum((grid[ok] - u_nom) ** 2, axis=1))
        assert (ux - u_nom[0]) ** 2 + (uy - u_nom[1]) ** 2 <= best + 1e-9
        assert math.hypot(ux, uy) <= math.hypot(*u_nom) + 1e-9          # non-expansive in the safe set


def test_a_feasible_nominal_command_passes_unchanged():
    assert filter_velocity(3.0, 0.5, [(1.0, 0.0, -1.0), (0.0, -1.0, -2.0)]) == (3.0, 0.5, True)


def test_heading_speed_limit_holds_on_every_heading_of_the_arc():
    rng = np.random.default_rng(3)
    for _ in range(200):
        cons = [(math.cos(a), math.sin(a), rng.uniform(-4.0, 1.0)) for a in rng.uniform(-math.pi, math.pi, 3)]
        a, b = rng.uniform(-math.pi, math.pi, 2)
        s = heading_speed_limit(cons, a, b)
        span = math.remainder(b - a, 2 * math.pi)
        for t in np.linspace(0.0, 1.0, 101):
            psi = a + t * span
            e = (math.cos(psi), math.sin(psi))
            for gx, gy, bb in cons:
                if gx * e[0] + gy * e[1] < 0.0 and math.isfinite(s):
                    assert s * (gx * e[0] + gy * e[1]) >= bb - 1e-9 or s == 0.0
        assert arc_min_cos(0.0, a, b) <= min(math.cos(a), math.cos(b)) + 1e-12


MARGIN, TAU, ALPHA, DT = 1.0, 2.0, 0.6, 0.01


def lag_flight(obstacles, start, goal, speed, filtered=True, steps=4000, curvature=False):
    """A point with v' = (u - v) / TAU (the argument's model) flown at the goal; returns the least
    barrier value, the least clearance and the largest violation of g . u >= b."""
    p, v = np.array(start, float), np.zeros(2)
    worst_psi, worst_c, worst_cbf = math.inf, math.inf, 0.0
    for _ in range(steps):
        d = np.array(goal) - p
        u = speed * d / max(np.linalg.norm(d), 1e-9)
        cons, least_psi, least_c = point_constraints(obstacles, p, v, curvature, MARGIN, TAU, ALPHA)
        worst_psi, worst_c = min(worst_psi, least_psi), min(worst_c, least_c)
        if filtered:
            ux, uy, _ = filter_velocity(u[0], u[1], cons)
            u = np.array([ux, uy])
            worst_cbf = max(worst_cbf, max((b - gx * u[0] - gy * u[1] for gx, gy, b in cons), default=0.0))
        v = v + DT * (u - v) / TAU
        p = p + DT * v
    return worst_psi, worst_c, worst_cbf


def random_field(seed):
    rng = np.random.default_rng(seed)
    obstacles = [random_obstacle(rng, 40.0, 0.0, 15.0) for _ in range(int(rng.integers(1, 6)))]
    obstacles = [Obstacle(o.shape, o.x, o.y, max(o.height, 12.0), o.radius, max(o.alpha, 0.9), o.width,
                          o.length, o.heading) for o in obstacles]          # tall at 3 m (cones steep)
    start = (-30.0, float(rng.uniform(-5, 5)))
    assert all(signed_clearance(o, *start, 3.0) > MARGIN + TAU * 7.0 for o in obstacles)
    return obstacles, start, (110.0, float(rng.uniform(-5, 5))), float(rng.choice([1.0, 3.0, 5.0, 7.0]))


@pytest.mark.parametrize("curvature", (False, True))     # with and without the curvature term kappa
@pytest.mark.parametrize("seed", range(12))
def test_forward_invariance_with_lag_on_random_fields(seed, curvature):
    obstacles, start, goal, speed = random_field(seed)
    worst_psi, worst_c, worst_cbf = lag_flight(obstacles, start, goal, speed, curvature=curvature)
    assert worst_cbf <= 1e-9                        # the filtered command meets every half-plane
    assert worst_psi >= -1e-3, worst_psi            # psi_i >= 0 along the flight (Euler error only)
    assert worst_c >= MARGIN - 1e-3, worst_c        # hence the margin is never crossed


def test_without_the_filter_the_same_flights_enter_the_areas():
    entered = 0
    for seed in range(12):
        obstacles, start, goal, speed = random_field(seed)
        _, worst_c, _ = lag_flight(obstacles, start, goal, speed, filtered=False)
        entered += worst_c < 0.0
    assert entered >= 6, entered                    # the check above can fail


# -- route planner ------------------------------------------------------------------------------

def test_segment_clearance_matches_sampled_distance():
    rng = np.random.default_rng(4)
    for _ in range(100):
        fp = Footprint(rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-3, 3), rng.uniform(0.5, 10),
                       rng.uniform(0.5, 10), bool(rng.integers(0, 2)))
        a, b = rng.uniform(-30, 30, 2), rng.uniform(-30, 30, 2)
        t = np.linspace(0, 1, 4001)[:, None]
        pts = a + t * (b - a)
        sampled = max(0.0, float(np.min(point_clearance(fp, pts[:, 0], pts[:, 1]))))
        exact = float(segment_clearance(fp, np.array([a[0]]), np.array([a[1]]), np.array([b[0]]),
                                        np.array([b[1]]))[0])
        if not fp.rectangle:
            exact = max(exact, 0.0) if sampled > 0.0 else exact
        assert exact == pytest.approx(sampled, abs=0.02) or (sampled == 0.0 and exact <= 0.0)


def u_group():
    return [Obstacle(SHAPE_CUBOID, 90.0, 0.0, 10.0, width=4.0, length=60.0),
            Obstacle(SHAPE_CUBOID, 70.0, 30.0, 10.0, width=40.0, length=4.0),
            Obstacle(SHAPE_CUBOID, 70.0, -30.0, 10.0, width=40.0, length=4.0)]


def test_planned_route_keeps_the_inflation_from_every_area_and_flies_round_a_u_group():
    obstacles = u_group()
    r = 6.0
    plan = plan_route([(0.0, 0.0), (160.0, 0.0)], [footprint(o, 3.0, 1.0) for o in obstacles], r, 16, 2)
    pts = np.array(plan.waypoints)
    assert plan.legs_planned == (True,) and len(pts) > 2
    for fp in (footprint(o, 3.0, 1.0) for o in obstacles):
        d = segment_clearance(fp, pts[:-1, 0], pts[:-1, 1], pts[1:, 0], pts[1:, 1])
        assert np.all(d >= r - 1e-6), d
    assert np.max(np.abs(pts[:, 1])) > 32.0          # round the outside of an arm, not into the U
    length = np.sum(np.hypot(*np.diff(pts, axis=0).T))
    assert length < 160.0 + 2 * 40.0                 # a short detour, not a wander
    again = plan_route([(0.0, 0.0), (160.0, 0.0)], [footprint(o, 3.0, 1.0) for o in obstacles], r, 16, 2)
    assert again == plan                             # deterministic


def test_a_goal_near_an_area_is_still_reached_by_the_plan():
    wall = Obstacle(SHAPE_CUBOID, 100.0, 4.0, 10.0, width=40.0, length=3.0)   # goal 2.5 m from its face
    plan = plan_route([(0.0, 0.0), (100.0, 0.0)], [footprint(wall, 3.0, 1.0)], 6.0, 16, 2)
    assert plan.waypoints[-1] == (100.0, 0.0)
    pts = np.array(plan.waypoints)
    d = segment_clearance(footprint(wall, 3.0, 1.0), pts[:-1, 0], pts[:-1, 1], pts[1:, 0], pts[1:, 1])
    assert np.all(d >= 0.9 * 2.5 - 1e-6)


def test_keep_line_detours_only_round_the_blocked_stretches():
    """plan_keep_line = 1 on the paper's scenario: every planned waypoint off the spray line x = y lies
    next to the cylinder or the house (the detours), and the route rejoins the line after each."""
    from eppo_blocks.scenario import load_scenario
    paper = load_scenario("scenario_paper")
    tall = [o for o in paper.obstacles if o.height > paper.field.kL * paper.spray_height]
    fps = [footprint(o, 3.0, 1.0) for o in tall]
    plan = plan_route(paper.route, fps, 6.0, 16, 2, keep_line=True)
    pts = np.array(plan.waypoints)
    off = np.abs(pts[:, 1] - pts[:, 0]) / math.sqrt(2.0) > 1e-6
    near = np.min([point_clearance(fp, pts[:, 0], pts[:, 1]) for fp in fps], axis=0) < 6.0 * 1.1
    assert off.any() and np.all(near[off]), pts
    d = [segment_clearance(fp, pts[:-1, 0], pts[:-1, 1], pts[1:, 0], pts[1:, 1]) for fp in fps]
    assert np.all(np.array(d) >= 6.0 - 1e-6)
    cut = plan_route(paper.route, fps, 6.0, 16, 2, keep_line=False)
    assert np.max(np.abs(np.diff(np.array(cut.waypoints), axis=1))) > 50.0      # the shortest path leaves it

"""The curvature term of the barrier (docs/design.md section 3c): kappa = v . Hess c . v where it is known.

* clearance_curvature is the second derivative of signed_clearance along the horizontal velocity
  (finite differences) beside round sides, cone sides and vertical edges, and never more than it
  elsewhere (a lower bound: Hess c >= 0 outside a convex area);
* a point with the argument's velocity lag v' = (u - v) / tau flown straight through a gap between two
  cylinders whose straight line keeps 4 m beyond the margin: without the term the barriers halve the
  speed (the closing speed of a passing flight counted as if it went on); with it the least speed is
  higher by a third, and psi_i >= 0 and c_i >= margin hold at every step in both;
* the shipped layer hands the term to its constraints (safety_layer's barrier_curvature = 1).
"""
import math
from dataclasses import replace

import numpy as np

from eppo_blocks.commander.avoidance import AvoidanceCommanderBlock
from eppo_blocks.commander.obstacles import SHAPE_CONE, SHAPE_CUBOID, SHAPE_CYLINDER, Obstacle, signed_clearance
from eppo_blocks.commander.safety_filter import clearance_curvature, filter_velocity
from eppo_blocks.scenario import load_scenario
from models import model_path

from barrier_points import point_constraints

MARGIN, TAU, ALPHA, DT = 1.0, 2.0, 0.6, 0.02


def second_derivative(ob, x, y, h, vx, vy, step=1e-3):
    f = lambda s: signed_clearance(ob, x + s * vx, y + s * vy, h)
    return (f(step) - 2.0 * f(0.0) + f(-step)) / (step * step)


def test_curvature_is_the_clearance_second_derivative_where_known_and_a_lower_bound_elsewhere():
    rng = np.random.default_rng(7)
    exact = {SHAPE_CYLINDER: 0, SHAPE_CONE: 0, SHAPE_CUBOID: 0}
    for _ in range(3000):
        shape = int(rng.integers(0, 3))
        if shape == SHAPE_CYLINDER:
            ob = Obstacle(SHAPE_CYLINDER, 1.5, -2.0, rng.uniform(8, 20), radius=rng.uniform(0.5, 6))
        elif shape == SHAPE_CONE:
            ob = Obstacle(SHAPE_CONE, 1.5, -2.0, rng.uniform(4, 20), alpha=rng.uniform(0.3, 1.3))
        else:
            ob = Obstacle(SHAPE_CUBOID, 1.5, -2.0, rng.uniform(8, 20), width=rng.uniform(1, 20),
                          length=rng.uniform(1, 20), heading=rng.uniform(-math.pi, math.pi))
        x, y, h = rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(0, 25)
        vx, vy = rng.uniform(-7, 7), rng.uniform(-7, 7)
        if signed_clearance(ob, x, y, h) < 0.2:
            continue
        kappa = clearance_curvature(ob, x, y, h, vx, vy)
        fd = second_derivative(ob, x, y, h, vx, vy)
        assert kappa >= 0.0
        if kappa > 1e-3:
            assert abs(kappa - fd) <= 1e-3 * (1.0 + fd), (ob, x, y, h, vx, vy, kappa, fd)
            exact[shape] += 1
        else:
            assert kappa <= fd + 1e-3
    assert min(exact.values()) > 100, exact          # every shape's exact region was exercised


GAP = (Obstacle(SHAPE_CYLINDER, 0.0, 7.0, 15.0, radius=2.0),      # straight line y = 0 keeps 5 m,
       Obstacle(SHAPE_CYLINDER, 0.0, -7.0, 15.0, radius=2.0))     # 4 m beyond the margin, from both


def fly_gap(curvature: bool, speed=6.0, start=-40.0, end=40.0):
    """Straight through the gap at ``speed`` with the filter and the lag model; returns the least speed,
    the time, the least barrier value and the least clearance."""
    p, v = np.array([start, 0.0]), np.array([speed, 0.0])
    least_v, worst_psi, worst_c, n = math.inf, math.inf, math.inf, 0
    while p[0] < end and n < 100000:
        cons, least_psi, least_c = point_constraints(GAP, p, v, curvature, MARGIN, TAU, ALPHA)
        worst_psi, worst_c = min(worst_psi, least_psi), min(worst_c, least_c)
        ux, uy, ok = filter_velocity(speed, 0.0, cons)
        assert ok
        v = v + DT * (np.array([ux, uy]) - v) / TAU
        p = p + DT * v
        least_v = min(least_v, float(np.hypot(*v)))
        n += 1
    return least_v, n * DT, worst_psi, worst_c


def test_a_tangential_pass_through_a_gap_keeps_its_speed_with_the_curvature_term():
    slow, t_slow, psi_slow, c_slow = fly_gap(False)
    fast, t_fast, psi_fast, c_fast = fly_gap(True)
    # measured: least speed 2.84 m/s without the term, 3.85 m/s with it; 15.9 s against 14.7 s over 80 m
    assert slow < 0.5 * 6.0            # the mechanism: without the term, half the speed beside 4 m of clearance
    assert fast > slow + 0.8, (slow, fast)
    assert t_fast < 0.95 * t_slow
    for psi, c in ((psi_slow, c_slow), (psi_fast, c_fast)):
        assert psi >= -1e-6 and c >= MARGIN


def test_the_shipped_layer_hands_the_curvature_term_to_its_barriers():
    block = AvoidanceCommanderBlock(load_scenario(model_path("scenarios/dense_16_a")).commander_params())
    layer = block.safety_layer
    assert layer.s.barrier_curvature == 1
    flat = replace(layer.s, barrier_curvature=0)
    rng = np.random.default_rng(3)
    relaxed = 0
    for ob in block.params.obstacles:
        angle = rng.uniform(0.0, 2.0 * math.pi)
        r = 4.0 + max(ob.radius, 0.5 * math.hypot(ob.width, ob.length))
        x, y = ob.x + r * math.cos(angle), ob.y + r * math.sin(angle)
        vx, vy = -3.0 * math.sin(angle), 3.0 * math.cos(angle)          # tangential
        with_term = layer.constraints(x, y, 3.0, vx, vy, 0.0)
        layer.s, kept = flat, layer.s
        without = layer.constraints(x, y, 3.0, vx, vy, 0.0)
        layer.s = kept
        assert len(with_term) == len(without)
        for (gx, gy, b), (gx0, gy0, b0), ob_i in zip(with_term, without, _binding(layer, x, y, vx, vy)):
            assert (gx, gy) == (gx0, gy0)
            kappa = clearance_curvature(ob_i, x, y, 3.0, vx, vy)
            assert b == b0 - layer.s.tau_lag * kappa or math.isclose(b, b0 - layer.s.tau_lag * kappa, abs_tol=1e-12)
            relaxed += kappa > 0.0
    assert relaxed > 5


def _binding(layer, x, y, vx, vy):
    """The obstacles the layer's constraints belong to, in order (its reach test at rest above, h = 3 m)."""
    p, s = layer.block.params, layer.s
    out = []
    speed = math.hypot(vx, vy)
    for ob, bound, margin in zip(p.obstacles, layer.bounds, layer.margins):
        lower = math.hypot(x - ob.x, y - ob.y) - bound
        if s.alpha * (lower - margin - s.tau_lag * speed) >= p.cruise_speed:
            continue
        out.append(ob)
    return out

"""The barrier on the commander's model state (barrier_model = 1, docs/design.md section 3c), checked numerically.

* the model state is the exact zero-order-hold solution of v_hat' = (u - v_hat) / tau_lag + d_hat;
* the cross curvature term v . Hess c . w: equal to the one-velocity term for w = v, and a lower bound of
  the finite-difference v . Hess c . w at random points round random areas;
* forward invariance with the heading's lag (the mismatch the first-order model leaves out): a point
  whose heading follows psi_cmd through a critically damped filter (omega_psi = 2 rad/s, the controller's
  heading filter) and whose velocity follows speed_cmd along that heading through the lag tau_lag, flown
  by the commander (filter alone, no route layer) at the random fields of the invariance test, keeps the
  stated margin with both forms; without the filter the same flights enter the areas;
* the switch: the half-plane beside a cylinder, by hand, on the measured velocity (the former form) and on the
  model state (the cross curvature term).
"""
import math
from dataclasses import replace

import numpy as np
import pytest

from eppo_blocks.commander.avoidance import AvoidanceCommanderBlock
from eppo_blocks.commander.obstacles import SHAPE_CONE, SHAPE_CYLINDER, signed_clearance
from eppo_blocks.commander.safety_filter import clearance_curvature

from test_safety_filter import random_field, random_obstacle
from test_safety_layer import scenario, without_route_layer

TAU = 2.0            # models/safety.toml tau_lag
OMEGA_PSI = 2.0      # rad/s, models/controller_gains.toml heading filter
DT = 0.02
STATED_MARGIN_M = 0.5


def test_model_state_is_the_exact_solution_of_the_lag_model():
    s = scenario(((0, 0), (100, 0)), [], 3.0)
    layer = AvoidanceCommanderBlock(s.commander_params()).safety_layer
    tau = layer.s.tau_lag
    assert tau == TAU
    u, d, v0 = (2.0, -1.0), (0.3, 0.2), (0.5, 1.5)
    memory = (0.0, 0.0, 9.0, 9.0, 0.0, 0.0, v0[0], v0[1], u[0], u[1])    # the realised command (9) does not drive it
    vh = v0
    for _ in range(250):
        vh = layer.model_velocity(memory, 0.0, 0.0, d, DT)
        memory = memory[:6] + vh + u
    t = 250 * DT
    exact = [ui + tau * di + (vi - ui - tau * di) * math.exp(-t / tau) for ui, di, vi in zip(u, d, v0)]
    assert vh == pytest.approx(exact, abs=1e-12)
    # before the first step and without a step length
    assert layer.model_velocity((math.nan,) * 6, 1.0, 2.0, d, DT) == (1.0, 2.0)
    assert layer.model_velocity(memory, 1.0, 2.0, d, None) == (memory[6], memory[7])


def _hessian_form(ob, p, v, w, eps=1e-4):
    """v . Hess c . w of the signed clearance by central differences (3-D, v and w horizontal)."""
    v3, w3 = np.array([v[0], v[1], 0.0]), np.array([w[0], w[1], 0.0])
    f = lambda q: signed_clearance(ob, *q)
    return (f(p + eps * (v3 + w3)) - f(p + eps * (v3 - w3)) - f(p - eps * (v3 - w3)) + f(p - eps * (v3 + w3))) / (
        4 * eps * eps)


def test_cross_curvature_term_is_exact_or_a_lower_bound():
    rng = np.random.default_rng(11)
    exact = bounded = 0
    for _ in range(600):
        ob = random_obstacle(rng, spread=5.0)
        p = np.array([rng.uniform(-25, 25), rng.uniform(-25, 25), rng.uniform(0, 25)])
        c = signed_clearance(ob, *p)
        if c < 0.3:
            continue
        v, w = rng.uniform(-5, 5, 2), rng.uniform(-5, 5, 2)
        k = clearance_curvature(ob, *p, v[0], v[1], w[0], w[1])
        assert clearance_curvature(ob, *p, v[0], v[1], v[0], v[1]) == pytest.approx(
            clearance_curvature(ob, *p, v[0], v[1]), rel=1e-12, abs=1e-15)
        fd = _hessian_form(ob, p, v, w)
        assert k <= fd + 1e-3 * (1 + abs(fd)), (ob, p, v, w, k, fd)
        if k != 0.0 and k > -((v - w) @ (v - w)) / (4 * c) + 1e-12:
            assert k == pytest.approx(fd, rel=2e-3, abs=1e-3)              # where known, the exact term
            exact += 1
        elif k < 0.0:
            bounded += 1
    assert exact > 50 and bounded > 20, (exact, bounded)


def as_dict(ob):
    """A scenario's obstacle entry of an Obstacle (test_safety_filter's random areas)."""
    if ob.shape == SHAPE_CONE:
        return dict(shape="cone", x=ob.x, y=ob.y, height=ob.height, alpha_deg=math.degrees(ob.alpha))
    if ob.shape == SHAPE_CYLINDER:
        return dict(shape="cylinder", x=ob.x, y=ob.y, height=ob.height, radius=ob.radius)
    return dict(shape="cuboid", x=ob.x, y=ob.y, height=ob.height, width=ob.width, length=ob.length,
                heading_deg=math.degrees(ob.heading))


def fly_with_heading_lag(obstacles, start, goal, speed, form, filtered=True, steps=6000):
    """The commander (route layer removed) flying a point whose heading follows psi_cmd through a critically
    damped filter and whose velocity follows speed_cmd along the heading through the lag TAU; least clearance."""
    s = scenario((start, goal), [as_dict(ob) for ob in obstacles], speed, stop_time=steps * DT)
    block = AvoidanceCommanderBlock(s.commander_params())
    layer = block.safety_layer
    layer.s = replace(layer.s, barrier_model=form)
    if not filtered:
        layer.constraints = lambda *args, **kwargs: []
    x, y = start
    vx = vy = 0.0
    psi = psi_cmd = math.atan2(goal[1] - y, goal[0] - x)
    rate = 0.0
    worst = math.inf
    for _ in range(steps):
        out = block.step(dict(x=x, y=y, h=s.spray_height, vx=vx, vy=vy, vh=0.0, psi=psi), DT)
        psi_cmd = psi + math.remainder(out["psi_cmd"] - psi, 2 * math.pi)
        acc = OMEGA_PSI ** 2 * (psi_cmd - psi) - 2.0 * OMEGA_PSI * rate       # critically damped heading
        ux, uy = out["speed_cmd"] * math.cos(psi), out["speed_cmd"] * math.sin(psi)
        w = out["side_speed_cmd"]
        ux, uy = ux - w * math.sin(psi), uy + w * math.cos(psi)
        x, y = x + DT * vx, y + DT * vy
        vx, vy = vx + DT * (ux - vx) / TAU, vy + DT * (uy - vy) / TAU
        psi, rate = psi + DT * rate, rate + DT * acc
        worst = min(worst, min(signed_clearance(ob, x, y, s.spray_height) for ob in obstacles))
        if out["goal_reached"]:
            break
    return worst


@pytest.mark.parametrize("form", (0, 1))
@pytest.mark.parametrize("seed", range(8))
def test_forward_invariance_with_heading_lag_on_random_fields(monkeypatch, seed, form):
    without_route_layer(monkeypatch)
    obstacles, start, goal, speed = random_field(seed)
    worst = fly_with_heading_lag(obstacles, start, goal, speed, form)
    assert worst >= STATED_MARGIN_M, worst


def test_without_the_filter_the_heading_lag_flights_enter_the_areas(monkeypatch):
    without_route_layer(monkeypatch)
    entered = 0
    for seed in range(8):
        obstacles, start, goal, speed = random_field(seed)
        entered += fly_with_heading_lag(obstacles, start, goal, speed, 1, filtered=False, steps=3000) < 0.0
    assert entered >= 3, entered


def test_the_form_switch_selects_the_velocity_of_the_lag_allowance():
    """barrier_model = 0: psi = c - margin + tau g . v with the measured v and kappa = |v_t|^2 / r (the former
    half-plane); the model form: psi on v_hat and kappa = v_t w_t / r. Beside a cylinder's side, by hand."""
    s = scenario(((0, 0), (100, 0)), [dict(shape="cylinder", x=50.0, y=0.0, radius=4.0, height=15.0)], 3.0)
    layer = AvoidanceCommanderBlock(s.commander_params()).safety_layer
    c = layer.s
    x, y, h, vh = 41.0, -3.0, 3.0, 0.2
    v, w, dist = (2.5, 0.7), (1.9, 1.6), (0.3, 0.4)
    r = math.hypot(x - 50.0, y)
    ex, ey = (x - 50.0) / r, y / r
    margin = layer.margins[0]

    def by_hand(vel, tangential):
        psi = r - 4.0 - margin + c.tau_lag * (ex * vel[0] + ey * vel[1])
        b = -c.alpha * psi - c.tau_lag * tangential / r + c.tau_lag * max(0.0, -(ex * dist[0] + ey * dist[1]))
        return [ex, ey, b]

    vt, wt = -ey * v[0] + ex * v[1], -ey * w[0] + ex * w[1]
    measured = layer.constraints(x, y, h, v[0], v[1], vh, dist)
    assert len(measured) == 1 and list(measured[0]) == pytest.approx(by_hand(v, vt * vt), rel=1e-12)
    assert layer.constraints(x, y, h, v[0], v[1], vh, dist, model=v) == measured
    model = layer.constraints(x, y, h, v[0], v[1], vh, dist, model=w)
    assert list(model[0]) == pytest.approx(by_hand(w, vt * wt), rel=1e-12)
    assert model[0][2] != pytest.approx(measured[0][2], rel=1e-3)

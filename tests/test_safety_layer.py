"""The shipped commander's safety layer in the closed loop (design.md sections 3b [S1]-[S6] and 3c).

Short flights of the commander + adaptive backstepping controller + helicopter (blocks engine,
Gauss-Seidel 0.02 s, every step recorded) over each failure class of the safety requirements (design.md section 3b). Each run must:

* keep >= 0.5 m from every minimum safety area, from the plant's state at every step [S1];
* reach the goal [S2][S3] within 1.5 x its obstacle-free time (the same commander over the same
  route without obstacles, same wind) plus the planned detour at cruise speed [S5];
* stay within 1 m of the goal once it has reached it, in calm air and in wind (the dense field of
  32 in 5 m/s wind went 1.23 m off before the velocity integral was held in the earth frame) [S5];
* never step the yaw command by more than 30 deg while the summed force is below 0.1 m/s [S4].

Also: the filter alone (route layer removed) holds the margin in front of a wall, and without
the filter the helicopter enters the wall's area (the checks can fail); the layer off is the
paper's field (the layer is never called); the FMU's parameters of the layer.
"""
import dataclasses
import math

import numpy as np
import pytest

import eppo_blocks.commander.safety_layer as safety_layer
from eppo_blocks.commander.avoidance import AvoidanceCommanderBlock
from eppo_blocks.commander.params import SCENARIO_METHODS, from_flat
from eppo_blocks.commander.obstacles import signed_clearance
from eppo_blocks.paramfile import ParameterError
from eppo_blocks.commander.route_planner import PlannedRoute
from eppo_blocks.scenario import load_scenario, scenario_from_mapping
from orchestrator.flight.system import COMMANDER, PLANT, scenario_system
from orchestrator.flight.run import simulate

STATED_MARGIN_M = 0.5
YAW_JUMP_DEG, LOW_FORCE = 30.0, 0.1
GOAL_HOLD_M = 1.0
TIME_FACTOR = 1.5


def cuboid(x, y, width, length, heading_deg=0.0, height=10.0):
    return dict(shape="cuboid", x=x, y=y, width=width, length=length, heading_deg=heading_deg, height=height)


def cylinder(x, y, radius, height=15.0):
    return dict(shape="cylinder", x=x, y=y, radius=radius, height=height)


def cone(x, y, height=6.0, alpha_deg=45.0):
    return dict(shape="cone", x=x, y=y, height=height, alpha_deg=alpha_deg)


def scenario(route, obstacles, speed=3.0, method="shipped", stop_time=None):
    length = sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(route[:-1], route[1:]))
    doc = dict(name="safety", stop_time=float(stop_time or round(2.2 * length / speed + 30.0)), payload="payload_10kg",
               cruise_speed=speed, spray_height=3.0, route=[list(p) for p in route], obstacles=obstacles)
    if method is not None:
        doc["method"] = method
    return scenario_from_mapping(doc, "test_safety_layer")


def fly(s, wind=(0.0, 0.0)):
    system = scenario_system(s, "build/fmus")
    comps = tuple(dataclasses.replace(c, parameters={**c.parameters, "wind_x": wind[0], "wind_y": wind[1]})
                  if c.name == PLANT else c for c in system.components)
    return simulate(dataclasses.replace(system, components=comps, record_interval=system.step), "blocks")


def obstacle_free_time(route, speed, wind):
    """The time the shipped commander takes over the same route without obstacles, same wind."""
    s = scenario(route, [], speed)
    r = fly(s, wind)
    reached = r[f"{COMMANDER}.goal_reached"] > 0.5
    assert reached.any()
    return float(r.time[np.argmax(reached)])


def figures(s, r, free_time=None):
    x, y, h = r[f"{PLANT}.x"], r[f"{PLANT}.y"], r[f"{PLANT}.h"]
    clearance = min(min(signed_clearance(ob, a, b, c) for a, b, c in zip(x, y, h)) for ob in s.obstacles)
    reached = r[f"{COMMANDER}.goal_reached"] > 0.5
    gx, gy = s.goal
    psi = r[f"{COMMANDER}.psi_cmd"]
    force = np.hypot(r[f"{COMMANDER}.force_x"], r[f"{COMMANDER}.force_y"])
    jumps = np.degrees(np.abs(np.angle(np.exp(1j * np.diff(psi)))))
    plan = AvoidanceCommanderBlock(s.commander_params()).safety_layer.plan.waypoints
    planned = sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(plan[:-1], plan[1:]))
    length = sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(s.route[:-1], s.route[1:]))
    detour_time = (planned - length) / s.cruise_speed
    return dict(clearance=clearance, reached=bool(reached.any()),
                time=float(r.time[np.argmax(reached)]) if reached.any() else math.inf,
                allowed_time=TIME_FACTOR * (free_time or length / s.cruise_speed) + detour_time,
                after_goal=float(np.max(np.hypot(x[reached] - gx, y[reached] - gy))) if reached.any() else math.inf,
                low_force_jump=float(np.max(jumps[force[1:] < LOW_FORCE], initial=0.0)))


CLASSES = {
    # name: (route, obstacles, cruise speed, wind north/east m/s)
    "thin wall square to the route": (((0, 0), (150, 0)), [cuboid(70, 0, 3, 120)], 3.0, (0.0, 0.0)),
    "thin wall oblique, 7 m/s": (((0, 0), (150, 0)), [cuboid(70, 5, 2, 140, heading_deg=30)], 7.0, (0.0, 0.0)),
    "U group opening to the start": (((0, 0), (160, 0)), [cuboid(90, 0, 4, 60), cuboid(70, 30, 40, 4),
                                                          cuboid(70, -30, 40, 4)], 5.0, (0.0, 0.0)),
    "goal near obstacles": (((0, 0), (120, 0)), [cylinder(132, 0, 3), cuboid(120, 18, 20, 20)], 3.0, (0.0, 0.0)),
    "low cuboid before a tall cylinder, 5 m/s": (((0, 0), (150, 0)), [cuboid(60, 0, 10, 30, height=7.0),
                                                                      cylinder(80, 0, 5)], 5.0, (0.0, 0.0)),
    "V group, 8 m/s tailwind": (((0, 0), (150, 0)), [cuboid(70, 15, 3, 40, heading_deg=30),
                                                     cuboid(70, -15, 3, 40, heading_deg=-30)], 7.0, (8.0, 0.0)),
    "wall along the route, 8 m/s wind towards it": (((0, 0), (150, 0)), [cuboid(75, 12, 120, 3)], 5.0, (0.0, 8.0)),
    "cone and cylinder on a turning route, 1 m/s": (((0, 0), (40, 0), (40, 15), (0, 15)),
                                                    [cylinder(25, 7, 2), cone(20, 0, height=5.0)], 1.0, (0.0, 0.0)),
}


def dense_field(seed, n):
    rng = np.random.default_rng(np.random.SeedSequence([13, seed]))
    obstacles = []
    while len(obstacles) < n:
        x, y = float(rng.uniform(30, 130)), float(rng.uniform(-30, 30))
        if rng.random() < 0.5:
            obstacles.append(cylinder(x, y, float(rng.uniform(1, 3))))
        else:
            obstacles.append(cuboid(x, y, float(rng.uniform(2, 8)), float(rng.uniform(2, 12)),
                                    float(rng.uniform(0, 180))))
    return obstacles


CLASSES["dense field of 16, 3 m/s"] = (((0, 0), (160, 0)), dense_field(1, 16), 3.0, (0.0, 0.0))
CLASSES["dense field of 32, 5 m/s, 5 m/s wind"] = (((0, 0), (160, 0)), dense_field(2, 32), 5.0, (-3.0, 4.0))


@pytest.mark.parametrize("name", list(CLASSES))
def test_shipped_commander_on_each_failure_class(name):
    route, obstacles, speed, wind = CLASSES[name]
    s = scenario(route, obstacles, speed)
    f = figures(s, fly(s, wind), obstacle_free_time(route, speed, wind))
    assert f["clearance"] >= STATED_MARGIN_M, f
    assert f["reached"] and f["time"] <= f["allowed_time"], f
    assert f["low_force_jump"] <= YAW_JUMP_DEG, f
    assert f["after_goal"] < GOAL_HOLD_M, f


def test_the_paper_field_fails_where_the_layer_holds():
    """The comparison: the improved field as published on the thin wall enters its area or misses the goal."""
    route, obstacles, speed, _ = CLASSES["thin wall square to the route"]
    s = scenario(route, obstacles, speed, method="improved")
    f = figures(s.with_changes(method="shipped"), fly(s))
    assert f["clearance"] < STATED_MARGIN_M or not f["reached"], f


def without_route_layer(monkeypatch):
    monkeypatch.setattr(safety_layer, "plan_route",
                        lambda route, fps, r, a, b, keep_line=True: PlannedRoute(tuple(map(tuple, route)), (), r))


@pytest.mark.parametrize("speed, wind", [(7.0, (0.0, 0.0)), (5.0, (6.0, 0.0))])
def test_the_filter_alone_holds_the_margin_in_front_of_a_wall(monkeypatch, speed, wind):
    without_route_layer(monkeypatch)
    s = scenario(((0, 0), (150, 0)), [cuboid(70, 0, 3, 120)], speed, stop_time=40.0)
    f = figures(s, fly(s, wind))
    assert f["clearance"] >= STATED_MARGIN_M, f


def test_without_the_filter_the_helicopter_enters_the_wall(monkeypatch):
    without_route_layer(monkeypatch)
    monkeypatch.setattr(safety_layer.SafetyLayer, "constraints", lambda self, *args: [])
    s = scenario(((0, 0), (150, 0)), [cuboid(70, 0, 3, 120)], 7.0, stop_time=30.0)
    f = figures(s, fly(s))
    assert f["clearance"] < 0.0, f


# -- the layer off is the paper's field; the contract's names ------------------------------------

def test_layer_off_never_calls_the_layer_and_ignores_the_step(monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("the safety layer was called with the layer off")
    monkeypatch.setattr(safety_layer.SafetyLayer, "evaluate", boom)
    monkeypatch.setattr(safety_layer.SafetyLayer, "__init__", boom)
    paper = load_scenario("scenario_paper")
    for method in ("improved", "traditional"):
        a = AvoidanceCommanderBlock(paper.with_changes(method=method).commander_params())
        b = AvoidanceCommanderBlock(paper.with_changes(method=method).commander_params())
        assert a.safety_layer is None
        x, y = 200.0, 200.0
        for _ in range(400):
            m = (x, y, 3.0, 2.1, 2.1, 0.0, 0.78)
            out_a, out_b = a.step(m), b.step(m, 0.02)
            assert out_a == out_b
            x, y = x + 0.02 * out_a["speed_cmd"] * math.cos(out_a["psi_cmd"]), \
                y + 0.02 * out_a["speed_cmd"] * math.sin(out_a["psi_cmd"])


def test_scenario_methods_and_default():
    assert SCENARIO_METHODS == {"shipped": (0, True), "improved": (0, False), "traditional": (1, False)}
    s = scenario(((0, 0), (100, 0)), [], method=None)
    assert s.method == "shipped" and s.commander_params().safety_layer
    assert load_scenario("scenario_paper").commander_params().safety_layer is False
    flat = s.commander_parameter_values()
    assert flat["safety_layer"] == 1 and flat["method"] == 0 and flat["safety.margin"] > 0.0
    assert from_flat(flat, "test") == s.commander_params()


def test_scenario_safety_overrides_are_checked_and_named():
    base = dict(name="x", stop_time=10.0, payload="payload_10kg", cruise_speed=3.0, spray_height=3.0,
                route=[[0, 0], [50, 0]])
    s = scenario_from_mapping({**base, "safety": {"margin": 2.0}}, "f.toml")
    assert s.commander_params().safety_constants().margin == 2.0
    with pytest.raises(ParameterError, match=r"f.toml: key 'safety.margin'.*below"):
        scenario_from_mapping({**base, "safety": {"margin": -1.0}}, "f.toml")
    with pytest.raises(ParameterError, match=r"'safety.bogus'.*unknown safety-layer constant"):
        scenario_from_mapping({**base, "safety": {"bogus": 1.0}}, "f.toml")
    with pytest.raises(ParameterError, match=r"'method'.*unknown method 'safe'"):
        scenario_from_mapping({**base, "method": "safe"}, "f.toml")


def test_flat_parameters_of_the_layer_are_validated_by_name():
    flat = scenario(((0, 0), (100, 0)), []).commander_parameter_values()
    with pytest.raises(ParameterError, match=r"'safety_layer'.*0 \(off\) or 1 \(on\)"):
        from_flat({**flat, "safety_layer": 2}, "fmu")
    with pytest.raises(ParameterError, match=r"'safety.alpha'.*below"):
        from_flat({**flat, "safety.alpha": 0.0}, "fmu")
    with pytest.raises(ParameterError, match=r"'safety.plan_circle_vertices'.*whole number"):
        from_flat({**flat, "safety.plan_circle_vertices": 12.5}, "fmu")
    old = {k: v for k, v in flat.items() if not k.startswith("safety")}
    assert from_flat(old, "an SSP written before the layer").safety_layer is False

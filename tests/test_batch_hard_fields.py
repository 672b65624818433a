"""hard Monte-Carlo missions: deterministic by seed, every class drawn, valid geometry,
the study's seeding discipline and paired design."""
import json
import math
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

from eppo_blocks.commander.footprints import footprint_gap
from eppo_blocks.commander.obstacles import SHAPE_CUBOID, signed_clearance
from eppo_blocks.paramfile import ParameterError
from eppo_blocks.scenario import load_scenario_rules
from orchestrator.studies.batch.fields import route_length
from orchestrator.studies.batch.fields_hard import FEATURES, ROUTE_KINDS, draw_mission, load_hard_ranges
from orchestrator.studies.batch.study import load_study, plan_study

STUDY = """
name = "hard"
scenario = "scenario_paper"
seed = {seed}
[grid]
method = ["shipped", "improved", "traditional"]
[random]
samples = {samples}
[random.field]
ranges = "batch_hard_ranges"
[random.wind]
speed = {{ dist = "uniform", low = 0.0, high = 8.0 }}
"""


def study(tmp_path, seed=5, samples=4, name="s.toml", extra=""):
    path = tmp_path / name
    path.write_text(textwrap.dedent(STUDY.format(seed=seed, samples=samples)) + extra)
    return plan_study(load_study(path))


def test_a_mission_is_a_pure_function_of_its_generator():
    r = load_hard_ranges()
    a = draw_mission(np.random.default_rng(123), r, 3.0)
    b = draw_mission(np.random.default_rng(123), r, 3.0)
    c = draw_mission(np.random.default_rng(124), r, 3.0)
    assert a == b and a != c


def test_every_class_is_drawn_and_every_field_is_valid():
    r = load_hard_ranges()
    margin = load_scenario_rules().waypoint_margin
    features, kinds, speeds, lengths = set(), set(), [], []
    for seed in range(80):
        m = draw_mission(np.random.default_rng(seed), r, 3.0)
        features |= set(m.features)
        kinds.add(m.route_kind)
        speeds.append(m.cruise_speed)
        lengths.append(route_length(m.route))
        assert len(m.route) == {"straight": 2, "turn": 3}.get(m.route_kind, len(m.route))
        assert m.stop_time == math.ceil(r.stop_time_factor * lengths[-1] / m.cruise_speed + r.stop_time_pad)
        for i, ob in enumerate(m.obstacles):
            for x, y in m.route:                                   # every route point keeps the margin
                assert signed_clearance(ob, x, y, 3.0) >= margin
            for other in m.obstacles[:i]:                          # never overlapping
                assert footprint_gap(ob, other) >= r.cluster_gap
            if "(wall," in m.obstacle_names[i]:                    # walls: thin long cuboids
                assert ob.shape == SHAPE_CUBOID
                assert r.wall_thickness_min <= ob.width <= r.wall_thickness_max
                assert r.wall_length_min <= ob.length <= r.wall_length_max
        assert len(m.obstacles) <= 32
    assert features == set(FEATURES) and kinds == set(ROUTE_KINDS)
    assert r.speed_min <= min(speeds) < 2.0 and 6.0 < max(speeds) <= r.speed_max
    assert 100.0 <= min(lengths) and max(lengths) <= 400.0


def test_the_study_seeding_discipline_and_paired_design(tmp_path):
    small = study(tmp_path, samples=3, name="a.toml")
    again = study(tmp_path, samples=3, name="b.toml")
    big = study(tmp_path, samples=6, name="c.toml",
                extra="[random.gusts]\ncount = 1\namplitude = 1.0\nduration = 2.0\n")
    other = study(tmp_path, seed=6, samples=3, name="d.toml")
    assert small.digest() == again.digest() and small.digest() != other.digest()

    def mission(plan, s):
        run = next(r for r in plan.runs if r.sample == s)
        sc = run.scenario
        return sc.route, sc.obstacles, sc.cruise_speed, sc.stop_time, (run.wind.north, run.wind.east)
    # sample 2 does not change with the number of samples nor with an added gust part
    assert mission(small, 2) == mission(big, 2)
    assert mission(small, 1) != mission(small, 2)
    for s in range(3):                      # the three methods fly the very same mission and wind
        runs = [r for r in small.runs if r.sample == s]
        assert [r.factors["method"] for r in runs] == ["shipped", "improved", "traditional"]
        assert len({(r.scenario.route, r.scenario.obstacles, r.scenario.cruise_speed, r.wind) for r in runs}) == 1
        assert all(0.0 <= r.wind.speed <= 8.0 for r in runs)
        assert runs[0].columns["scenario_class"].startswith("hard_")
        features = runs[0].columns["features"].split("+") if runs[0].columns["features"] else []
        assert set(features) <= set(FEATURES)
        assert all(f in runs[0].scenario.description for f in features)


def test_the_shipped_hard_study_plans_500_by_3():
    with warnings.catch_warnings():
        warnings.simplefilter("error")                           # no overlap in any of the 500 fields
        plan = plan_study(load_study("batch_monte_carlo_hard"))
    assert len(plan.runs) == 1500 and len({r.sample for r in plan.runs}) == 500
    assert {r.factors["method"] for r in plan.runs} == {"shipped", "improved", "traditional"}
    speeds = [r.scenario.cruise_speed for r in plan.runs]
    assert 1.0 <= min(speeds) and max(speeds) <= 7.0
    assert max(r.wind.speed for r in plan.runs) <= 8.0 and max(r.wind.speed for r in plan.runs) > 7.0
    classes = {r.columns["scenario_class"] for r in plan.runs}
    assert classes == {"hard_straight", "hard_turn", "hard_serpentine"}


def test_random_field_and_random_obstacles_exclude_each_other(tmp_path):
    path = tmp_path / "x.toml"
    path.write_text(textwrap.dedent(STUDY.format(seed=1, samples=2))
                    + '[random.obstacles]\ncount = 2\n')
    with pytest.raises(ParameterError) as info:
        load_study(path)
    assert info.value.key == "random.field"


def test_two_hard_missions_run_through_eppo_batch_with_the_feature_table(built_fmus, tmp_path):
    from orchestrator.studies.batch.run import run_batch
    fmu_dir = Path(next(iter(built_fmus.values()))).parent
    path = tmp_path / "hard2.toml"
    path.write_text(textwrap.dedent(STUDY.format(seed=3, samples=2)).replace('"shipped", ', ""))
    result = run_batch(path, tmp_path / "out", workers=1, fmu_dir=fmu_dir, log=lambda *_: None)
    safety = json.loads((result.out / "stats.json").read_text())["safety"]
    features = {f for spec in result.plan.runs for f in spec.columns["features"].split("+") if f}
    assert features and set(safety["features"]) == features
    for f in features:                      # a run counts under each of its features
        n = sum(1 for spec in result.plan.runs if f in spec.columns["features"].split("+"))
        assert sum(s["runs"] for s in safety["per_feature"][f].values()) == n
    assert safety["per_method"]["improved"]["completed"] == 2
    assert "Per feature and method" in (result.out / "report.html").read_text()


def test_the_stop_time_of_a_hard_mission_includes_its_planned_detour(tmp_path):
    """A mission round tall obstacles gets stop_time_factor x its detour at cruise on top of the
    obstacle-free budget; one without tall obstacles in the way keeps that budget."""
    r = load_hard_ranges()
    plan = study(tmp_path, seed=5, samples=40)
    longer = 0
    for s in range(40):
        run = next(x for x in plan.runs if x.sample == s)
        sc = run.scenario
        basis = math.ceil(r.stop_time_factor * route_length(sc.route) / sc.cruise_speed + r.stop_time_pad)
        from orchestrator.studies.batch.fields_hard import planned_detour_length
        detour = planned_detour_length(sc)
        assert sc.stop_time == basis + math.ceil(r.stop_time_factor * detour / sc.cruise_speed)
        if "wall" in run.columns["features"].split("+") and detour > 0.0:
            # a wall at least wall_length_min long crossed by the route: going round its nearer
            # end is at least a few metres longer than the straight line
            longer += 1
            assert sc.stop_time > basis
    assert longer >= 5

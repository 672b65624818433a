"""The fair time criterion of the batch studies (orchestrator/studies/batch/free_time.py, design.md section 3b).

No flight here: the mission key (what an obstacle-free flight depends on), the obstacle-free
run derived from a run, the detour allowance and the fair ratio's arithmetic. The flights
themselves run in tests/test_batch_safety_library.py (free_times.json of a short study).
"""
import dataclasses
import math
import textwrap

import pytest

from models import MODELS_DIR
from orchestrator.studies.batch.free_time import (FREE_STOP_FACTOR, FREE_STOP_PAD, PLANNED_PREFIX, detour_time,
                                                 fair_columns, free_spec, mission_key, planned_free_spec, planned_key,
                                                 planned_route)
from orchestrator.studies.batch.study import load_study, plan_study

LIB = MODELS_DIR / "scenarios"


@pytest.fixture
def plan(tmp_path):
    path = tmp_path / "study.toml"
    path.write_text(textwrap.dedent(f"""
    name = "free_time"
    scenarios = ["{LIB}/thin_wall_2m_80m_centred.toml", "{LIB}/wind_8mps_from_west.toml"]
    [grid]
    method = ["shipped", "improved", "traditional"]
    """))
    return plan_study(load_study(path))


def test_one_obstacle_free_flight_per_mission(plan):
    keys = [mission_key(spec) for spec in plan.runs]
    by_sample = {}
    for spec, key in zip(plan.runs, keys):
        by_sample.setdefault(spec.sample, set()).add(key)
    assert all(len(k) == 1 for k in by_sample.values())           # the 3 methods share it
    assert len(set(keys)) == 2                                     # the two missions differ (wind)
    spec = plan.runs[1]                                            # an improved-field run
    free = free_spec(spec, 7)
    s = free.scenario
    assert free.index == 7 and free.run_id == f"free_{spec.run_id}" and free.trace_interval is None
    assert s.obstacles == () and s.method == "shipped" and s.route == spec.scenario.route
    assert s.cruise_speed == spec.scenario.cruise_speed and free.wind == spec.wind
    length = sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(s.route[:-1], s.route[1:]))
    assert s.stop_time >= FREE_STOP_FACTOR * length / s.cruise_speed + FREE_STOP_PAD - 1.0
    # a different wind is a different mission
    other = dataclasses.replace(spec, wind=dataclasses.replace(spec.wind, north=spec.wind.north + 1.0))
    assert mission_key(other) != mission_key(spec)


def test_detour_allowance_is_the_planned_route_s_extra_length(plan):
    wall = plan.runs[0]                                  # the thin wall square to the route: a detour
    detour = detour_time(wall)
    assert detour > 0.5
    assert detour_time(plan.runs[1]) == pytest.approx(detour)       # the same for every method


def test_fair_ratio(plan):
    """detour_s = planned-route flight - obstacle-free flight; both readings of the criterion."""
    wall = plan.runs[0]
    free = {mission_key(wall): {"free_time_s": 100.0, "reached": True},
            planned_key(wall): {"planned_time_s": 130.0, "reached": True, "detour_length_s": 12.0}}
    rows = [{"run_id": wall.run_id, "time_to_goal_s": 172.0},
            {"run_id": plan.runs[1].run_id, "time_to_goal_s": None},
            {"run_id": plan.runs[3].run_id, "time_to_goal_s": 90.0}]           # another mission: unknown
    fair_columns(plan, rows, free)
    assert rows[0]["fair_time_ratio"] == pytest.approx((172.0 - 30.0) / 100.0)
    assert rows[0]["allowance_time_ratio"] == pytest.approx(172.0 / 130.0)
    assert rows[0]["free_time_s"] == 100.0 and rows[0]["detour_s"] == pytest.approx(30.0)
    assert rows[0]["planned_free_time_s"] == 130.0 and rows[0]["detour_length_s"] == 12.0
    assert rows[1]["fair_time_ratio"] is None and rows[1]["detour_s"] == pytest.approx(30.0)   # same field
    assert rows[2]["fair_time_ratio"] is None and rows[2]["free_time_s"] is None
    # a planned flight that did not reach the goal: no allowance, no fair ratio (never a guess)
    free[planned_key(wall)] = {"reached": False, "run_id": "planned_x", "error": "boom"}
    rows = [{"run_id": wall.run_id, "time_to_goal_s": 172.0}]
    fair_columns(plan, rows, free)
    assert rows[0]["detour_s"] is None and rows[0]["fair_time_ratio"] is None
    # a planned flight faster than the obstacle-free one gives no negative allowance
    free[planned_key(wall)] = {"planned_time_s": 95.0, "reached": True, "detour_length_s": 12.0}
    rows = [{"run_id": wall.run_id, "time_to_goal_s": 160.0}]
    fair_columns(plan, rows, free)
    assert rows[0]["detour_s"] == 0.0 and rows[0]["fair_time_ratio"] == pytest.approx(1.6)


def test_planned_flight_flies_the_plan_without_obstacles(plan):
    wall = plan.runs[0]
    route = planned_route(wall)
    assert len(route) > len(wall.scenario.route)                  # the wall is flown round
    spec = planned_free_spec(wall, 4)
    s = spec.scenario
    assert spec.index == 4 and spec.run_id == f"planned_{wall.run_id}" and spec.trace_interval is None
    assert s.obstacles == () and s.method == "shipped" and s.route == route and spec.wind == wall.wind
    length = sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(route[:-1], route[1:]))
    assert s.stop_time >= FREE_STOP_FACTOR * length / s.cruise_speed + FREE_STOP_PAD - 1.0
    # the key is the field's, not the mission's: the same mission without its wall has another plan
    bare = dataclasses.replace(wall, scenario=wall.scenario.with_changes(obstacles=(), obstacle_names=()))
    assert mission_key(bare) == mission_key(wall)
    assert planned_key(bare) != planned_key(wall) and planned_key(wall).startswith(PLANNED_PREFIX)
    assert planned_key(plan.runs[1]) == planned_key(wall)         # every method of the field shares it


def test_planned_route_is_planned_with_the_run_s_commander_overrides(plan):
    """A study that overrides the AvoidanceCommander's planner parameters gets the plan its FMU flies."""
    from orchestrator.flight.system import COMMANDER
    wall = plan.runs[0]
    base = planned_route(wall)
    wide = dataclasses.replace(wall, overrides={COMMANDER: {"safety.plan_buffer": 9.0, "safety_layer": 1}})
    widened = planned_route(wide)
    assert widened != base and len(widened) >= len(wall.scenario.route)
    from eppo_blocks.commander.avoidance import AvoidanceCommanderBlock
    from eppo_blocks.commander.params import from_flat, to_flat
    s = wall.scenario.with_changes(method="shipped")
    own = from_flat({**to_flat(s.commander_params()), "safety.plan_buffer": 9.0}, "test")
    assert widened == tuple(tuple(map(float, w)) for w in AvoidanceCommanderBlock(own).safety_layer.plan.waypoints)
    assert planned_key(wide) != planned_key(wall)
    assert planned_route(wall) == base                                # the memo keeps them apart


class _FakeExecutor:
    """Stands in for the flights: every flight 'reaches' the goal at route length / cruise + 10 s."""

    def __init__(self):
        self.specs = []

    def run(self, specs, source):
        from types import SimpleNamespace
        self.specs += list(specs)
        for spec in specs:
            r, v = spec.scenario.route, spec.scenario.cruise_speed
            t = 10.0 + sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(r[:-1], r[1:])) / v
            yield SimpleNamespace(index=spec.index, run_id=spec.run_id,
                                  row={"status": "ok", "time_to_goal_s": t, "reached_goal": True})


def test_cached_detour_is_the_planned_route_s_flight(plan, tmp_path):
    """The allowance is the planned route's flight (with the wall's detour) less the obstacle-free
    flight; both flown without obstacles, once per mission and once per planned route."""
    from orchestrator.studies.batch.free_time import obstacle_free_times
    executor = _FakeExecutor()
    cache = obstacle_free_times(plan, tmp_path, executor, None, log=lambda *_: None)
    assert all(spec.scenario.obstacles == () for spec in executor.specs)
    wall = plan.runs[0]
    flown = {spec.run_id for spec in executor.specs}
    assert f"free_{wall.run_id}" in flown and f"planned_{wall.run_id}" in flown
    assert sum(1 for r in flown if r.startswith("planned_")) <= 2    # one per field, not per method
    rows = [{"run_id": spec.run_id, "time_to_goal_s": 100.0} for spec in plan.runs]
    fair_columns(plan, rows, cache)
    assert rows[0]["detour_s"] == pytest.approx(detour_time(wall)) and rows[0]["detour_s"] > 0.5
    assert rows[0]["detour_length_s"] == pytest.approx(detour_time(wall))
    # a second call flies nothing (the cache)
    again = _FakeExecutor()
    assert obstacle_free_times(plan, tmp_path, again, None, log=lambda *_: None) == cache and again.specs == []


def test_an_interrupted_reference_flight_batch_keeps_what_it_flew_and_shows_progress(plan, tmp_path, monkeypatch):
    """The cache is written every FLY_REPORT_EVERY flights: an executor that dies at its second
    flight leaves the first in free_times.json (written every flight here), and the log says how far."""
    from orchestrator.studies.batch import free_time
    monkeypatch.setattr(free_time, "FLY_REPORT_EVERY", 1)

    class Dies(_FakeExecutor):
        def run(self, specs, source):
            for count, outcome in enumerate(super().run(specs, source)):
                if count == 1:
                    raise RuntimeError("worker lost")
                yield outcome

    lines = []
    with pytest.raises(RuntimeError, match="worker lost"):
        free_time.obstacle_free_times(plan, tmp_path, Dies(), None, log=lines.append)
    kept = free_time.load_free_times(tmp_path)
    assert len(kept) == 1 and all("free_time_s" in v for v in kept.values()), kept
    assert any("1/2 obstacle-free flights" in line and "min left" in line for line in lines), lines
    # the rerun flies only what is missing
    again = _FakeExecutor()
    cache = free_time.obstacle_free_times(plan, tmp_path, again, None, log=lambda *_: None)
    assert {k: cache[k] for k in kept} == kept and len(again.specs) >= 1
    assert not any(spec.run_id in {v["run_id"] for v in kept.values()} for spec in again.specs)


def test_planned_segments_take_the_nozzle_flag_of_the_route_segment_they_detour():
    from orchestrator.studies.batch.free_time import planned_segment_flags
    route = ((0.0, 0.0), (100.0, 0.0), (100.0, 20.0), (0.0, 20.0))
    # two detour points on the first segment, one on the last
    planned = ((0.0, 0.0), (40.0, 8.0), (60.0, 8.0), (100.0, 0.0), (100.0, 20.0), (50.0, 28.0), (0.0, 20.0))
    assert planned_segment_flags(route, planned, (True, False, True)) == (True, True, True, False, True, True)
    assert planned_segment_flags(route, planned, (False, True, False)) == (False, False, False, True, False, False)
    assert planned_segment_flags(route, route, (True, False, True)) == (True, False, True)

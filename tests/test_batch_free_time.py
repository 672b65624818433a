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
from orchestrator.studies.batch.free_time import (FREE_STOP_FACTOR, FREE_STOP_PAD, detour_time, fair_columns,
                                                 free_spec, mission_key)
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
    free = {mission_key(plan.runs[0]): {"free_time_s": 100.0, "reached": True, "detour_s": 12.0}}
    rows = [{"run_id": plan.runs[0].run_id, "time_to_goal_s": 172.0},
            {"run_id": plan.runs[1].run_id, "time_to_goal_s": None},
            {"run_id": plan.runs[3].run_id, "time_to_goal_s": 90.0}]           # another mission: unknown
    fair_columns(plan, rows, free)
    assert rows[0]["fair_time_ratio"] == pytest.approx((172.0 - 12.0) / 100.0)
    assert rows[0]["free_time_s"] == 100.0 and rows[0]["detour_s"] == 12.0
    assert rows[1]["fair_time_ratio"] is None
    assert rows[2]["fair_time_ratio"] is None and rows[2]["free_time_s"] is None


class _FakeExecutor:
    """Stands in for the flights: every obstacle-free flight 'reaches' the goal at 50 s."""

    def __init__(self):
        self.specs = []

    def run(self, specs, source):
        from types import SimpleNamespace
        self.specs = list(specs)
        for spec in self.specs:
            yield SimpleNamespace(index=spec.index, run_id=spec.run_id,
                                  row={"status": "ok", "time_to_goal_s": 50.0, "reached_goal": True})


def test_cached_detour_is_the_mission_s_not_the_obstacle_free_flight_s(plan, tmp_path):
    """The cache's detour comes from the mission's field (a thin wall: > 0.5 s), although the flight
    it caches has no obstacles (whose own planned detour is 0)."""
    from orchestrator.studies.batch.free_time import obstacle_free_times
    executor = _FakeExecutor()
    cache = obstacle_free_times(plan, tmp_path, executor, None, log=lambda *_: None)
    assert all(spec.scenario.obstacles == () for spec in executor.specs)
    wall = plan.runs[0]
    entry = cache[mission_key(wall)]
    assert entry["detour_s"] == pytest.approx(detour_time(wall)) and entry["detour_s"] > 0.5
    assert detour_time(free_spec(wall, 0)) == 0.0

"""The bench's batch study (orchestrator/bench.py ``batch_study``): long enough that the pool's
start-up is a small part of it (the 2-worker scaling of design.md section 11 is measured on it),
the paper's four grid points under seeded random light winds, the same study every time."""
from __future__ import annotations

from orchestrator.bench import BATCH_SAMPLES, BATCH_WIND_MAX, Setup, batch_study
from orchestrator.studies.batch.study import plan_study


def _winds(plan):
    return [(round(r.wind.north, 12), round(r.wind.east, 12)) for r in plan.runs]


def test_bench_batch_study_has_16_seeded_runs_of_light_wind(tmp_path):
    setup = Setup("unused", "", 30.0)
    plan = plan_study(batch_study(setup, tmp_path / "a", "bench", BATCH_SAMPLES))
    assert BATCH_SAMPLES == 4 and len(plan.runs) == 16
    assert {r.scenario.stop_time for r in plan.runs} == {30.0}
    assert len({(r.scenario.method, str(r.scenario.payload)) for r in plan.runs}) == 4
    winds = _winds(plan)
    speeds = [(n * n + e * e) ** 0.5 for n, e in winds]
    assert len(set(winds)) == 4 and max(speeds) <= BATCH_WIND_MAX and max(speeds) > 0.0
    again = plan_study(batch_study(setup, tmp_path / "b", "bench", BATCH_SAMPLES))
    assert _winds(again) == winds
    assert len(plan_study(batch_study(setup, tmp_path / "c", "quick", 1)).runs) == 4


def test_bench_times_the_runs_without_the_obstacle_free_flights(tmp_path, built_fmus):
    from orchestrator.bench import bench_batch_runner
    from orchestrator.studies.batch.free_time import FREE_FILE
    fmu_dir = str(next(iter(built_fmus.values())).parent)
    got = bench_batch_runner(Setup(fmu_dir, "", 1.0), tmp_path, 1, False, samples=1)
    assert got["runs"] == 4 and got["failed_runs"] == 0 and got["workers_cpu_s"] > 0.0
    assert not (tmp_path / "batch" / "pool_1" / FREE_FILE).exists()

"""scenario library: every file loads and validates, the classes are covered, a study
lists scenario files, and a short library study runs through `eppo batch` with its safety report."""
import json
import math
import subprocess
import sys
import textwrap
import warnings
from collections import Counter
from pathlib import Path

import pytest

from eppo_blocks.paramfile import ParameterError
from eppo_blocks.scenario import load_scenario
from models import MODELS_DIR
from orchestrator.studies.batch.fields import route_length
from orchestrator.studies.batch.study import load_study, plan_study

LIBRARY = sorted((MODELS_DIR / "scenarios").glob("*.toml"))
REQUIRED_CLASSES = {"thin_wall", "thin_wall_oblique", "thick_wall", "long_wall", "gap_wide", "gap_narrow", "L_shape",
                    "U_shape", "V_shape", "rotated_cuboid", "low_before_tall", "near_start", "near_goal", "near_turn",
                    "dense_16", "dense_32", "speed", "wind"}


@pytest.mark.parametrize("path", LIBRARY, ids=[p.stem for p in LIBRARY])
def test_every_library_scenario_loads_and_validates(path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")                       # no overlap warning either
        s = load_scenario(path)
    assert s.name == path.stem and s.scenario_class in REQUIRED_CLASSES
    assert 100.0 <= route_length(s.route) <= 400.0           # short: a run of a few seconds
    assert s.stop_time == math.ceil(2.0 * route_length(s.route) / s.cruise_speed + 40.0)
    assert s.obstacles and s.method == "shipped"


def test_the_library_covers_the_issue_classes():
    scenarios = [load_scenario(p) for p in LIBRARY]
    assert len(scenarios) >= 40
    classes = Counter(s.scenario_class for s in scenarios)
    assert set(classes) == REQUIRED_CLASSES
    assert {len(s.obstacles) for s in scenarios if s.scenario_class == "dense_16"} == {16}
    assert {len(s.obstacles) for s in scenarios if s.scenario_class == "dense_32"} == {32}
    assert {1.0, 3.0, 5.0, 7.0} <= {s.cruise_speed for s in scenarios}
    # steady 8 m/s wind from every quarter (from_deg: where it blows from; the scenario stores towards)
    quarters = {round(math.degrees(math.atan2(-s.wind_east, -s.wind_north))) % 360 for s in scenarios
                if math.isclose(math.hypot(s.wind_north, s.wind_east), 8.0)}
    assert {0, 90, 180, 270} <= quarters
    assert any(len(s.route) > 3 for s in scenarios if s.scenario_class == "near_turn")     # a spraying route


def test_the_library_study_flies_every_scenario_with_the_three_methods():
    plan = plan_study(load_study(MODELS_DIR / "study_safety_library.toml"))
    assert len(plan.runs) == 3 * len(LIBRARY)
    for k, path in enumerate(LIBRARY):
        runs = [r for r in plan.runs if r.sample == k]
        assert [r.factors["method"] for r in runs] == ["shipped", "improved", "traditional"]
        assert {r.columns["scenario"] for r in runs} == {path.stem}
        assert len({(r.scenario.obstacles, r.scenario.route, r.wind) for r in runs}) == 1
    wind = next(r for r in plan.runs if r.columns["scenario"] == "wind_8mps_from_west")
    assert wind.wind.east == pytest.approx(8.0) and wind.columns["wind_east_mps"] == pytest.approx(8.0)


def write(tmp_path, text, name="study.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_library_study_errors_are_named(tmp_path):
    lib = MODELS_DIR / "scenarios"
    cases = [(f'name = "x"\nscenario = "scenario_paper"\nscenarios = ["{lib}/*.toml"]\n', "scenario", "exactly one"),
             (f'name = "x"\nscenarios = ["{lib}/thin_wall_*.toml", "{lib}/no_such_*.toml"]\n', "scenarios[1]",
              "matches no file"),
             (f'name = "x"\nscenarios = ["{lib}/thin_wall_*.toml", "{lib}/thin_wall_2m_80m_centred.toml"]\n',
              "scenarios[1]", "listed twice"),
             (f'name = "x"\nseed = 1\nscenarios = "{lib}/gap_*.toml"\n[random]\nsamples = 2\n', "random",
              "flown as it is")]
    for text, key, words in cases:
        with pytest.raises(ParameterError) as info:
            load_study(write(tmp_path, text))
        assert info.value.key == key and words in str(info.value), str(info.value)


def test_a_study_wind_replaces_the_scenario_wind(tmp_path):
    lib = MODELS_DIR / "scenarios"
    base = f'name = "x"\nscenarios = ["{lib}/wind_8mps_from_north.toml", "{lib}/gap_wide_100m.toml"]\n'
    calm, windy = plan_study(load_study(write(tmp_path, base))).runs
    assert calm.wind.north == pytest.approx(-8.0) and windy.wind.calm       # the scenarios' own
    both = plan_study(load_study(write(tmp_path, base + "[wind]\neast = 2.0\n"))).runs
    assert all(r.wind.east == 2.0 and r.wind.north == 0.0 for r in both)


@pytest.fixture(scope="module")
def fmu_dir(built_fmus):
    return Path(next(iter(built_fmus.values()))).parent


def test_a_short_library_study_runs_through_eppo_batch_with_the_safety_report(fmu_dir, tmp_path):
    lib = MODELS_DIR / "scenarios"
    study = write(tmp_path, f"""
    name = "short_library"
    scenarios = ["{lib}/thin_wall_2m_80m_centred.toml", "{lib}/near_goal_tree_before.toml",
                 "{lib}/wind_8mps_from_west.toml"]
    [set]
    stop_time = 12.0
    [grid]
    method = ["shipped", "improved"]
    [output]
    trace_interval = 0.5
    """)
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "orchestrator.cli", "batch", str(study), "--out", str(out),
                           "--fmus", str(fmu_dir), "--workers", "1"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    stats = json.loads((out / "stats.json").read_text())
    safety = stats["safety"]
    assert safety["classes"] == ["near_goal", "thin_wall", "wind"] and safety["methods"] == ["shipped", "improved"]
    improved = safety["per_method"]["improved"]
    assert improved["runs"] == improved["completed"] == 3
    # 12 s is far too short to reach a goal 250-300 m away: every improved run is a failure, drawn in plan view
    assert improved["reached_goal"] == 0 and improved["failures"] == 3
    assert all("goal missed" in f["reasons"] for f in safety["failures"] if f["method"] == "improved")
    assert improved["worst_clearance_m"] > 0.0                  # not yet near any obstacle after 12 s
    shipped = safety["per_method"]["shipped"]
    assert shipped["completed"] == 3 and shipped["errors"] == 0
    report = (out / "report.html").read_text()
    for text in ("Safety", "Per scenario class and method", "Failures (", "near_goal_tree_before",
                 "yaw reversals", "max fair time ratio", "max overshoot"):
        assert text in report
    # the fair time criterion's reference: one obstacle-free flight per mission (3 missions, 2 methods)
    free = json.loads((out / "free_times.json").read_text())
    missions = {k: v for k, v in free.items() if not k.startswith("planned:")}
    assert len(missions) == 3 and all(v["reached"] and v["free_time_s"] > 0.0 for v in missions.values())
    planned = [v for k, v in free.items() if k.startswith("planned:")]
    # one per field; each flown (with a detour: at least as long as the obstacle-free flight) or the route itself
    assert len(planned) == 3 and all(("same_as" in v) or (v["reached"] and v["planned_time_s"] > 0.0)
                                     for v in planned)
    plan_views = sorted(p.name for p in (out / "figures").glob("safety_sample_*.png"))
    worst = stats["worst_field"]["sample"]
    assert plan_views == [f"safety_sample_{s:04d}.png" for s in range(3) if s != worst]
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    for column in ("scenario", "scenario_class", "goal_overshoot_m", "yaw_cmd_jump_max_deg",
                   "yaw_cmd_jump_small_force_deg", "yaw_cmd_reversals", "nominal_time_s", "time_ratio"):
        assert column in header


def test_a_replay_scenario_keeps_the_class_and_the_steady_wind(tmp_path):
    from orchestrator.studies.batch.replay import scenario_toml
    original = load_scenario(MODELS_DIR / "scenarios" / "wind_5mps_from_northeast.toml")
    path = tmp_path / "replay.toml"
    path.write_text(scenario_toml(original))
    again = load_scenario(path)
    assert (again.scenario_class, again.wind_north, again.wind_east) == \
        (original.scenario_class, original.wind_north, original.wind_east)
    assert again.obstacles == original.obstacles and again.route == original.route

"""Spraying missions as the base of `eppo batch` studies (design.md section 9,
orchestrator/flight/mission_study.py): the field key, the resume factor, obstacles drawn inside the
field, the mission columns and the report's section; a tiny field flown end to end."""
from __future__ import annotations

import json
import re
import textwrap
from pathlib import Path

import pytest

from eppo_blocks.commander.spray_logic import RESUME_NEXT_SWATH, RESUME_PROJECTION
from eppo_blocks.mission.planner import inner_area
from eppo_blocks.mission.field import obstacle_footprints
from eppo_blocks.paramfile import ParameterError
from models import model_path
from orchestrator.flight.mission import fly_mission
from orchestrator.studies.batch.run import run_batch
from orchestrator.studies.batch.store import read_table
from orchestrator.studies.batch.study import load_study, plan_study
from orchestrator.flight.mission_study import MISSION_COLUMNS

TINY_FIELD = """
name = "tiny"
boundary = [[0.0, 0.0], [0.0, 60.0], [45.0, 60.0], [45.0, 0.0]]
payload = "payload_16kg"
[spraying]
swath_width = 8.0
headland_width = 8.0
height = 3.0
speed = 5.0
flow_mode = "speed"
"""

STUDY = """
name = "tiny_missions"
field = "tiny.toml"
engine = "blocks"
seed = 7
[grid]
method = ["improved", "traditional"]
resume = ["projection", "next_swath"]
[random]
samples = {samples}
[random.obstacles]
ranges = "{ranges}"
count = 1
[output]
traces = false
"""


def _files(tmp_path, samples=1, extra=""):
    (tmp_path / "tiny.toml").write_text(textwrap.dedent(TINY_FIELD))
    text = Path(model_path("mission_field_ranges")).read_text()
    text = re.sub(r"^edge_clearance *= { value = [0-9.]+", "edge_clearance = { value = 3.0", text, flags=re.M)
    ranges = tmp_path / "tiny_ranges.toml"
    ranges.write_text(text)
    study = tmp_path / "study.toml"
    study.write_text(textwrap.dedent(STUDY.format(samples=samples, ranges=ranges)) + textwrap.dedent(extra))
    return study


def test_a_field_base_plans_missions_with_obstacles_inside_the_field(tmp_path):
    plan = plan_study(load_study(_files(tmp_path, samples=4)))
    assert len(plan.runs) == 4 * 4
    field = plan.runs[0].mission
    room = inner_area(field).buffer(-3.0 + 1e-6)
    by_sample = {}
    for spec in plan.runs:
        assert spec.scenario.spray_logic is not None and len(spec.scenario.route) > 10     # the coverage route
        assert spec.scenario.spray_logic.resume == {"projection": RESUME_PROJECTION,
                                                    "next_swath": RESUME_NEXT_SWATH}[spec.factors["resume"]]
        assert len(spec.scenario.obstacles) == 1 and spec.scenario.obstacle_names == ("house",)
        assert spec.mission.obstacles == spec.scenario.obstacles                   # coverage counts the run's own
        assert all(room.contains(p) for p in obstacle_footprints(spec.mission))
        by_sample.setdefault(spec.sample, set()).add(spec.scenario.obstacles)
    assert all(len(v) == 1 for v in by_sample.values())                            # paired: one field per sample
    assert len({next(iter(v)) for v in by_sample.values()}) == 4                   # samples differ
    again = plan_study(load_study(tmp_path / "study.toml"))
    assert again.digest() == plan.digest()


@pytest.mark.parametrize("extra, key, words", [
    ('scenario = "scenario_paper"\n', "scenario", "exactly one of"),
    ("", "grid.resume[1]", "'rewind'"),
    ("[random.field]\nranges = \"batch_hard_ranges\"\n", "random.field", "keeps its field"),
])
def test_mission_study_errors_name_the_key(tmp_path, extra, key, words):
    path = _files(tmp_path, extra=extra)
    if key == "grid.resume[1]":
        path.write_text(path.read_text().replace('resume = ["projection", "next_swath"]',
                                                 'resume = ["projection", "rewind"]'))
    if key == "scenario":
        path.write_text(extra + path.read_text())
        extra = ""
    with pytest.raises(ParameterError) as info:
        load_study(path)
    assert info.value.key == key and words in str(info.value)


def test_resume_needs_a_field_and_a_bad_field_is_named(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('name = "x"\nscenario = "scenario_paper"\n[grid]\nresume = ["projection"]\n')
    with pytest.raises(ParameterError) as info:
        load_study(path)
    assert info.value.key == "grid.resume[0]" and "field" in info.value.problem
    (tmp_path / "bad.toml").write_text(TINY_FIELD.replace("swath_width = 8.0", "swath_width = -1.0"))
    path.write_text('name = "x"\nfield = "bad.toml"\n')
    with pytest.raises(ParameterError) as info:
        load_study(path)
    assert info.value.key == "field" and "swath_width" in str(info.value)


def test_a_tiny_field_flies_through_eppo_batch(tmp_path):
    path = _files(tmp_path)
    result = run_batch(path, tmp_path / "out", workers=1, log=lambda *_: None)
    header, rows = read_table(tmp_path / "out" / "results.csv", result.plan.factor_names)
    assert all(c in header for c in MISSION_COLUMNS)
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    for r in rows:
        assert isinstance(r["finished"], bool) and isinstance(r["tank_empty"], bool)
        assert 0.0 < r["sprayed_percent"] <= 100.0
        assert r["sprayed_percent"] + r["missed_percent"] == pytest.approx(100.0)
        assert (r["job_time_s"] is not None) == r["finished"]
        if r["finished"]:
            assert r["job_time_s"] == pytest.approx(r["time_to_goal_s"])
        assert r["chemical_used_L"] > 0.0
    # the batch's coverage is the one `eppo mission` counts for the same field, obstacles and method
    spec = next(s for s in result.plan.runs if s.factors == {"method": "improved", "resume": "next_swath"})
    row = next(r for r in rows if r["run_id"] == spec.run_id)
    alone = fly_mission(spec.mission.with_changes(resume="next_swath"), "improved").summary
    for key in ("sprayed_percent", "missed_area_m2", "double_sprayed_area_m2", "chemical_used_L"):
        assert row[key] == pytest.approx(alone[key], rel=1e-9), key
    assert row["finished"] == alone["completed"]
    stats = json.loads((tmp_path / "out" / "stats.json").read_text())["mission"]
    assert [g["factors"] for g in stats["groups"]] == [
        {"method": m, "resume": r} for m in ("improved", "traditional") for r in ("projection", "next_swath")]
    assert sorted(c["factors"]["resume"] for c in stats["paired"]) == ["next_swath", "projection"]
    assert all(c["pairs"] == 1 and c["missed_area_ratio"]["n"] <= 1 for c in stats["paired"])
    html = (tmp_path / "out" / "report.html").read_text()
    assert "Spraying missions" in html and "Paired mission ratios" in html

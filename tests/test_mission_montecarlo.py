"""The missions' Monte-Carlo study (design.md section 9): random fields as data, seeded per field,
obstacles inside the inner area; paired ratios; a two-mission run of the study."""
from __future__ import annotations

import json
import math

import pytest

from eppo_blocks.mission.planner import inner_area
from eppo_blocks.mission.field import obstacle_footprints
from eppo_blocks.paramfile import ParameterError
from orchestrator.studies.mission.montecarlo import load_ranges, paired_ratio, random_field, run_study, study_stats


def test_fields_are_seeded_per_field_and_obstacles_stand_inside():
    r = load_ranges()
    a, b = random_field(3), random_field(3)
    assert a.boundary == b.boundary and a.obstacles == b.obstacles
    assert random_field(4).boundary != a.boundary
    for f in range(12):
        field = random_field(f)
        assert r.area_min * 0.8 <= field.polygon().area <= r.area_max * 1.2     # corners jittered
        room = inner_area(field).buffer(-r.edge_clearance + 1e-6)
        prints = obstacle_footprints(field)
        assert all(room.contains(p) for p in prints)
        assert all(p.distance(q) >= r.obstacle_gap - 1e-9 for i, p in enumerate(prints) for q in prints[:i])


def test_paired_ratio_against_hand_values():
    q = paired_ratio([(2.0, 1.0), (1.0, 2.0), (4.0, 4.0)])
    assert q["geometric_mean"] == pytest.approx(1.0) and q["improved_smaller"] == 1
    # logs: ln 2, -ln 2, 0 -> std = ln 2, t(0.975, 2) = 4.3027, half = 4.3027 ln 2 / sqrt 3
    half = 4.302652729911275 * math.log(2.0) / math.sqrt(3.0)
    assert q["ci95"] == pytest.approx([math.exp(-half), math.exp(half)])
    assert paired_ratio([(1.0, 0.0), (None, 1.0)]) == {"n": 0}


def test_stats_pair_the_same_fields_only():
    rows = [{"field": 0, "apf": "improved", "resume": "projection", "missed_area_m2": 50.0, "job_time_s": 90.0,
             "completed": True, "violation": False, "missed_percent": 5.0, "error": ""},
            {"field": 0, "apf": "traditional", "resume": "projection", "missed_area_m2": 100.0, "job_time_s": 100.0,
             "completed": True, "violation": False, "missed_percent": 10.0, "error": ""},
            {"field": 1, "apf": "improved", "resume": "projection", "missed_area_m2": 10.0, "job_time_s": 100.0,
             "completed": True, "violation": False, "missed_percent": 1.0, "error": ""}]
    st = study_stats(rows)["projection"]
    assert st["pairs"] == 1 and st["missed_area_ratio"]["n"] == 1


def test_a_short_study_runs(tmp_path):
    small = tmp_path / "small_ranges.toml"
    text = open(load_ranges.__globals__["model_path"]("mission_field_ranges")).read()
    for key, value in (("area_min", 2600.0), ("area_max", 2800.0), ("aspect_max", 1.2), ("obstacles_max", 1.0),
                       ("edge_clearance", 8.0)):
        import re
        text = re.sub(rf"^{key} *= {{ value = [0-9.]+", f"{key} = {{ value = {value}", text, flags=re.M)
    small.write_text(text)
    stats = run_study(1, tmp_path / "out", ranges=small, log=lambda *_: None)
    rows = (tmp_path / "out" / "runs.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[1].startswith("0,improved") and rows[2].startswith("0,traditional")
    assert rows[1].endswith(",") and rows[2].endswith(","), rows              # the error column is empty
    assert stats["by_resume"]["projection"]["pairs"] == 1
    assert stats["by_resume"]["projection"]["missed_area_ratio"]["n"] == 1
    assert json.loads((tmp_path / "out" / "stats.json").read_text())["by_resume"]["projection"]["pairs"] == \
        stats["by_resume"]["projection"]["pairs"]
    assert "Paired ratios" in (tmp_path / "out" / "report.html").read_text()


def test_unfinished_missions_are_censored_at_the_stop_time_and_counted():
    def row(f, apf, done, t, stop, missed):
        return {"field": f, "apf": apf, "resume": "projection", "completed": done, "job_time_s": t if done else None,
                "simulated_s": stop, "missed_area_m2": missed, "missed_percent": 1.0, "violation": False, "error": ""}
    rows = [row(0, "improved", True, 500.0, 800.0, 10.0), row(0, "traditional", True, 400.0, 800.0, 20.0),
            row(1, "improved", True, 600.0, 900.0, 10.0), row(1, "traditional", False, None, 900.0, 40.0),
            row(2, "improved", False, None, 700.0, 30.0), row(2, "traditional", False, None, 700.0, 30.0),
            row(3, "improved", False, None, 650.0, 30.0), row(3, "traditional", True, 640.0, 650.0, 15.0)]
    st = study_stats(rows)["projection"]
    assert st["job_time_ratio"] == {"n": 1}                               # both finished: field 0 only
    c = st["job_time_ratio_censored"]
    # ratios 500/400, 600/900 (traditional censored at its stop time), 700/700, 650/640
    logs = [math.log(1.25), math.log(600.0 / 900.0), 0.0, math.log(650.0 / 640.0)]
    assert c["n"] == 4 and c["geometric_mean"] == pytest.approx(math.exp(sum(logs) / 4))
    f = st["finished"]
    assert (f["both"], f["improved_only"], f["traditional_only"], f["neither"]) == (1, 1, 1, 1)
    assert f["sign_test_p"] == pytest.approx(1.0)                            # 1 against 1 discordant pair
    assert st["missed_area_ratio"]["n"] == 4


@pytest.mark.parametrize("key, value, named, words", [
    ("pole_radius", 20.0, "pole_radius", "10"),              # above its range [0.1, 10]
    ("area_min", None, "area_min", "above area_max"),        # min above max: area_max + 1
    ("tree_width", "wide", "tree_width", ""),
])
def test_field_range_errors_name_the_file_and_the_key(tmp_path, key, value, named, words):
    import re
    text = open(load_ranges.__globals__["model_path"]("mission_field_ranges")).read()
    if key == "area_min":
        value = load_ranges().area_max + 1.0
    literal = f'"{value}"' if isinstance(value, str) else repr(value)
    text, n = re.subn(rf"^{key} *= {{ value = [0-9.e+]+", f"{key} = {{ value = {literal}", text, flags=re.M)
    assert n == 1
    bad = tmp_path / "bad_ranges.toml"
    bad.write_text(text)
    with pytest.raises(ParameterError) as info:
        load_ranges(bad)
    assert info.value.origin == str(bad) and info.value.key == named and words in str(info.value)


def test_the_command_line_offers_every_resume_rule_of_the_field_format(monkeypatch):
    from eppo_blocks.mission.field import RESUME_RULES
    from orchestrator.studies.mission import montecarlo
    seen = {}
    monkeypatch.setattr(montecarlo, "run_study", lambda fields, out, **kw: seen.update(kw))
    assert montecarlo.main(["--fields", "1", "--resume", *RESUME_RULES]) == 0
    assert seen["resumes"] == RESUME_RULES and "breakpoint" in RESUME_RULES

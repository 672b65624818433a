"""A short spraying mission in the closed loop (design.md section 9): the commander's nozzle logic,
the plant's payload following it, the coverage counted from the flown track."""
from __future__ import annotations

import json

import numpy as np
import pytest

from eppo_blocks.mission.field import field_from_mapping
from orchestrator import api
from orchestrator.flight.mission import fly_mission, planned_coverage

DOC = {"name": "strip", "boundary": [[0, 0], [0, 90], [24, 90], [24, 0]], "payload": 10.0,
       "spraying": {"swath_width": 8.0, "headland_width": 0.0, "height": 3.0, "speed": 4.0, "row_angle_deg": 90.0}}


@pytest.fixture(scope="module")
def flown():
    f = field_from_mapping(DOC, "<test>")
    return f, fly_mission(f, "shipped", engine="blocks")


def test_three_swaths_flown_sprayed_on_the_swaths_only(flown):
    f, m = flown
    s = m.summary
    assert s["swaths"] == 3 and s["completed"]
    assert planned_coverage(f).percent(planned_coverage(f).sprayed_area) >= 99.0
    res = m.run.results
    nozzle = res["Commander.spray_cmd"]
    assert set(np.unique(nozzle)) <= {0.0, 1.0} and nozzle.max() == 1.0 and nozzle.min() == 0.0
    # the payload falls only while the nozzle is open: 0.8 kg/min x the spraying time
    used = res["Plant.payload"][0] - res["Plant.payload"][-1]
    assert used == pytest.approx(s["spraying_time_s"] * 0.8 / 60.0, rel=0.02)
    assert s["chemical_used_L"] == pytest.approx(used, rel=1e-9)            # 1 kg/L
    # what the flight sprays is less than the perfect route (turns, convergence) but most of it
    assert 40.0 < s["sprayed_percent"] < 100.0
    assert s["sprayed_area_m2"] + s["missed_area_m2"] == pytest.approx(s["sprayable_area_m2"])


def test_cli_mission_writes_report(tmp_path):
    path = tmp_path / "strip.json"
    from eppo_blocks.mission.geo import field_to_geojson
    path.write_text(json.dumps(field_to_geojson(DOC, 11.0, 48.0)))
    from orchestrator.cli import main
    out = tmp_path / "out"
    rc = main(["mission", str(path).replace(".json", ".json"), "--apf", "improved", "--out", str(out)])
    assert rc in (0, 1)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["missions"][0]["apf"] == "improved"
    html = (out / "report.html").read_text()
    assert "Coverage maps" in html and "data:image/png;base64" in html


def test_the_fmus_fly_the_same_mission_as_the_blocks_engine(flown):
    # The spray logic's parameters travel as FMU parameters (spray_logic, spray.*, waypoint[i].spray):
    # through fmpy the first 40 s (the first swath and its turn) give the same nozzle and payload.
    f, _ = flown
    from orchestrator.api import ensure_fmus
    ensure_fmus()
    a = fly_mission(f, "improved", engine="blocks", stop_time=40.0).run.results
    b = fly_mission(f, "improved", engine="fmu", stop_time=40.0).run.results
    for name in ("Commander.spray_cmd", "Commander.speed_cmd", "Plant.payload", "Plant.x", "Plant.y"):
        assert np.max(np.abs(a[name] - b[name])) <= 1e-9, name
    assert a["Commander.spray_cmd"].max() == 1.0 and a["Commander.spray_cmd"].min() == 0.0


def strip_with_pole(resume: str):
    """Five swaths east along a 150 m x 40 m strip (8 m swaths, no headland), a pole (radius 1 m) on the
    third swath's line at north 20 m, east 75 m."""
    doc = {"name": "strip", "boundary": [[0, 0], [0, 150], [40, 150], [40, 0]], "payload": 10.0,
           "spraying": {"swath_width": 8.0, "headland_width": 0.0, "height": 3.0, "speed": 4.0,
                        "row_angle_deg": 90.0, "resume": resume},
           "obstacles": [{"name": "pole", "shape": "cylinder", "x": 20.0, "y": 75.0, "height": 10.0, "radius": 1.0}]}
    return field_from_mapping(doc, "<test>")


@pytest.mark.parametrize("method, saved_s, saved_m, same_percent", [
    ("improved", 10.0, 20.0, 5.0),        # measured: 249.4 s against 274.2 s, 808.9 m against 856.8 m
    ("shipped", 3.0, 10.0, 1.0),          # 267.5 s against 272.7 s, 832.5 m against 850.3 m
])
def test_next_swath_skips_the_dry_rest_of_the_swath_in_the_closed_loop(method, saved_s, saved_m, same_percent):
    # Five swaths east along a 150 m strip, a pole on the third swath's line (north 20 m, east 75 m): the
    # avoidance takes the helicopter off that swath. Under the next-swath rule the route skips to the
    # next swath's lead-in once the direct leg clears the pole by skip_clearance (the paper's fields fly
    # the leg themselves, the shipped commander's safety layer flies it and rejoins its plan); with a
    # clearance it never reaches (100 m) the guidance flies the dry rest of the swath as before.
    field = strip_with_pole("next_swath")
    skip = fly_mission(field.with_changes(skip_clearance=5.0), method).summary
    stay = fly_mission(field.with_changes(skip_clearance=100.0), method).summary
    assert skip["completed"] and stay["completed"]
    assert skip["job_time_s"] < stay["job_time_s"] - saved_s
    assert skip["flown_distance_m"] < stay["flown_distance_m"] - saved_m
    assert abs(skip["sprayed_percent"] - stay["sprayed_percent"]) < same_percent     # the same swath left dry
    assert skip["min_clearance_m"] > 0.0


def test_breakpoint_recovers_the_stretch_behind_the_obstacle_that_projection_leaves_dry():
    # Five swaths east along a 150 m strip, a pole on the third swath's line (north 20 m, east 75 m,
    # radius 1 m), flown by the shipped commander (its route detours round the pole close to the line).
    # By projection the third swath is on again only where the helicopter is back on its line (measured
    # 109 m east), the band behind the pole dry. By breakpoint the helicopter turns round there and
    # sprays the line back towards the breakpoint as far as B' = 75 + 1 + return_clearance (10 m) = 86 m
    # east. Hand figure: the band between B' and 109 m east, one swath wide: 8 m x 23 m = 184 m^2.
    runs = {rule: fly_mission(strip_with_pole(rule), "shipped") for rule in ("projection", "breakpoint")}

    def missed(m, y0, y1):
        g = m.coverage.grid
        cx, cy = g.centres()
        band = g.sprayable & (cx > 16.0) & (cx < 24.0) & (cy > y0) & (cy < y1)
        return float(band.sum()) * g.cell ** 2, float((band & (g.count == 0)).sum()) * g.cell ** 2

    proj = runs["projection"].run.results
    on_third = (np.abs(proj["Plant.x"] - 20.0) <= 1.0) & (proj["Commander.spray_cmd"] > 0.0) & (proj["Plant.y"] > 75.0)
    assert 105.0 <= proj["Plant.y"][on_third].min() <= 113.0                 # projection: on again at ~109 m east
    area, dry_proj = missed(runs["projection"], 86.0, 109.0)
    _, dry_bp = missed(runs["breakpoint"], 86.0, 109.0)
    assert area == pytest.approx(184.0)
    assert dry_proj >= 0.9 * area                                             # measured 179.4 m^2
    # 21.9 m^2 (the turn round: stop, yaw, go and the line hold on the return, design.md 3c; 115.2 without)
    assert dry_bp <= 0.5 * area
    # within return_clearance of the pole both leave the line dry (the return leg stops at B')
    near, near_proj = missed(runs["projection"], 76.0, 86.0)
    assert near_proj >= 0.9 * near and missed(runs["breakpoint"], 76.0, 86.0)[1] >= 0.9 * near
    a, b = runs["projection"].summary, runs["breakpoint"].summary
    assert a["completed"] and b["completed"] and b["min_clearance_m"] > 0.0
    assert b["missed_area_m2"] < a["missed_area_m2"] - 100.0                  # 267.1 against 405.2 m^2
    assert a["job_time_s"] < b["job_time_s"] < a["job_time_s"] + 60.0         # the return costs 302.2 against 272.7 s


"""The commander's spray logic (design.md section 9): off on turns, off while displaced from the
line, the resume rules, the flow modes, the turn speed ramp, the FMU's state and parameters."""
from __future__ import annotations

import math

import pytest

from eppo_blocks.commander.avoidance import AvoidanceCommanderBlock
from eppo_blocks.commander.params import from_flat, load_field_constants, to_flat, CommanderParams
from eppo_blocks.commander.obstacles import Obstacle, SHAPE_CUBOID, SHAPE_CYLINDER
from eppo_blocks.commander.guidance import make_segments
from eppo_blocks.commander.spray_logic import (BP_AWAY, BP_FORWARD, BP_NONE, BP_RETURN, FLOW_SPEED, RESUME_BREAKPOINT,
                                               RESUME_NEXT_SWATH, SprayLogic, SprayLogicParams, leg_clearance,
                                               nearest_planned_segment, route_indices)
from eppo_blocks.paramfile import ParameterError

# A swath east along x = 0 (0 -> 100 m), a turn north (100 m east -> 8 m north), the next swath back west.
ROUTE = ((0.0, 0.0), (0.0, 100.0), (8.0, 100.0), (8.0, 0.0))
FLAGS = (True, False, True)
EAST = math.pi / 2


def logic(**kw):
    return SprayLogic(ROUTE, 4.0, SprayLogicParams(segment_spray=FLAGS, line_tolerance=1.0,
                                                   heading_tolerance=math.radians(20.0), min_speed=1.0, **kw))


def test_on_along_the_swath_off_when_displaced_and_on_again_by_projection():
    s = logic()
    assert s.command(0.3, 10.0, 0.0, 4.0, False) == 1.0         # on the line, flying east
    assert s.command(1.5, 20.0, 0.0, 4.0, False) == 0.0         # 1.5 m off (tolerance 1 m): an avoidance
    assert s.command(-0.9, 40.0, 0.0, 4.0, False) == 1.0        # back within the tolerance: resumes there
    assert s.command(0.0, 50.0, 4.0, 0.0, False) == 0.0         # on the line but flying north: misaligned
    assert s.command(0.0, 50.0, 0.0, 4.0, True) == 0.0          # goal reached


def test_off_on_the_turn_and_on_the_next_swath_only_when_aligned():
    s = logic()
    s.command(0.0, 90.0, 0.0, 4.0, False)
    assert s.command(4.0, 100.5, 4.0, 0.0, False) == 0.0        # on the turn segment
    assert s.segment == 1
    assert s.command(8.0, 99.0, 0.0, -4.0, False) == 1.0        # the next swath, flying west
    assert s.segment == 2


def test_a_turn_cut_short_still_finds_the_next_swath():
    # From the swath straight onto the next one's line (the turn's end never reached): the
    # perpendicular rule alone would stay on the turn; on the line and aligned, the logic moves on.
    s = logic()
    s.command(0.0, 99.0, 0.0, 4.0, False)
    s.command(3.0, 100.2, 4.0, 0.0, False)                     # on the turn
    assert s.segment == 1
    assert s.command(7.5, 99.0, 0.0, -4.0, False) == 1.0        # 0.5 m short of the turn end, on the next line
    assert s.segment == 2
    t = logic()
    t.command(3.0, 100.2, 4.0, 0.0, False)                     # on the turn
    assert t.command(7.5, 99.0, 0.0, 4.0, False) == 0.0         # on the next line but flying east: not snapped
    assert t.segment == 1
    u = SprayLogic(((0.0, 0.0), (0.0, 50.0), (0.0, 100.0)), 4.0, SprayLogicParams(segment_spray=(True, False)))
    assert u.command(0.0, 60.0, 0.0, 4.0, False) == 0.0         # past the end: the perpendicular rule
    # a closed loop whose transit leaves along its first side: never snapped onto the transit
    loop = ((0.0, 0.0), (0.0, 50.0), (20.0, 50.0), (20.0, 0.0), (0.0, 0.0), (0.0, 10.0))
    w = SprayLogic(loop, 4.0, SprayLogicParams(segment_spray=(True, True, True, True, False)))
    assert w.command(0.0, 5.0, 0.0, 4.0, False) == 1.0 and w.segment == 0
    # from the loop's last side, left early, onto a later sprayed line
    z = SprayLogic(((0.0, 0.0), (0.0, 50.0), (20.0, 50.0), (20.0, 100.0)), 4.0,
                   SprayLogicParams(segment_spray=(True, True, True)))
    z.command(0.0, 45.0, 0.0, 4.0, False)
    assert z.command(19.5, 55.0, 0.0, 4.0, False) == 1.0 and z.segment == 2   # 0.5 m short of the corner


def test_next_swath_rule_leaves_the_rest_of_the_swath_dry():
    s = logic(resume=RESUME_NEXT_SWATH)
    assert s.command(0.0, 10.0, 0.0, 4.0, False) == 1.0
    assert s.command(2.0, 20.0, 0.0, 4.0, False) == 0.0         # displaced after spraying here
    assert s.command(0.0, 40.0, 0.0, 4.0, False) == 0.0         # back on the line: still dry
    assert s.command(4.0, 100.5, 4.0, 0.0, False) == 0.0        # the turn
    assert s.command(8.0, 99.0, 0.0, -4.0, False) == 1.0        # the next swath sprays


def test_next_swath_does_not_abandon_before_the_nozzle_ever_opened():
    s = logic(resume=RESUME_NEXT_SWATH)
    assert s.command(3.0, 2.0, 0.0, 4.0, False) == 0.0          # still converging onto the line
    assert s.command(0.2, 10.0, 0.0, 4.0, False) == 1.0


def test_flow_proportional_to_speed_with_a_minimum_speed():
    s = logic(flow_mode=FLOW_SPEED)
    assert s.command(0.0, 10.0, 0.0, 2.0, False) == pytest.approx(0.5)       # 2 of 4 m/s
    assert s.command(0.0, 11.0, 0.0, 0.9, False) == 0.0                      # below min_speed 1 m/s
    assert s.command(0.0, 12.0, 0.0, 6.0, False) == 1.0                      # capped at the nominal flow


def test_turn_speed_ramp():
    s = logic(turn_speed=1.5, turn_decel=0.8)
    # the nozzle has not opened yet: out of the turn at turn_decel, 10 m along the segment
    assert s.speed_limit(0.0, 10.0, 0.0, 4.0) == pytest.approx(math.sqrt(1.5 ** 2 + 2 * 0.8 * 10.0))
    s.command(0.0, 10.0, 0.0, 4.0, False)                                     # on the line: it opens
    # 90 m before the corner at 4 m/s: d = 90 - 1.5 s x 4 m/s (the lag allowance)
    assert s.speed_limit(0.0, 10.0, 0.0, 4.0) == pytest.approx(math.sqrt(1.5 ** 2 + 2 * 0.8 * (90.0 - 6.0)))
    assert s.speed_limit(0.0, 99.0, 0.0, 2.0) == pytest.approx(1.5)           # within the lag distance
    s.command(2.5, 20.0, 0.0, 4.0, False)                                     # displaced (an avoidance)
    assert s.speed_limit(2.5, 20.0, 0.0, 4.0) > 4.0                           # not slowed: only turns are
    s.command(4.0, 100.5, 4.0, 0.0, False)
    assert s.speed_limit(4.0, 100.5, 4.0, 0.0) == 1.5                         # on the (unsprayed) turn


def test_evaluate_does_not_move_the_state_and_state_round_trips():
    s = logic(resume=RESUME_NEXT_SWATH)
    s.command(0.0, 10.0, 0.0, 4.0, False)
    s.command(2.0, 20.0, 0.0, 4.0, False, update=False)
    assert s.abandoned == -1
    s.command(2.0, 20.0, 0.0, 4.0, False)
    saved = s.get_state()
    assert saved == {"segment": 0, "abandoned": 0, "sprayed": True, "skip_to": -1, "skip_from": [0.0, 0.0],
                     "bp_phase": 0, "bp_k": -1, "bp_s": 0.0, "bp_leg": [0.0, 0.0, 0.0, 0.0], "bp_open": 0.0,
                     "bp_opened": False, "bp_turn": 0.0}
    t = logic(resume=RESUME_NEXT_SWATH)
    t.set_state(saved)
    assert t.command(0.0, 40.0, 0.0, 4.0, False) == 0.0


def _params(spray_logic):
    return CommanderParams(method=0, route=ROUTE, cruise_speed=4.0, spray_height=3.0,
                           field=load_field_constants(), spray_logic=spray_logic)


def test_commander_block_uses_the_logic_and_flat_parameters_round_trip():
    p = _params(SprayLogicParams(segment_spray=FLAGS, line_tolerance=0.7, resume=RESUME_NEXT_SWATH,
                                 flow_mode=FLOW_SPEED, turn_speed=1.2))
    flat = to_flat(p)
    assert flat["spray_logic"] == 1 and flat["waypoint[1].spray"] == 0 and flat["waypoint[2].spray"] == 1
    back = from_flat(flat, "test")
    assert back.spray_logic == p.spray_logic
    block = AvoidanceCommanderBlock(back)
    out = block.step({"x": 0.0, "y": 10.0, "h": 3.0, "vx": 0.0, "vy": 2.0, "vh": 0.0, "psi": EAST}, 0.02)
    assert out["spray_cmd"] == pytest.approx(0.5)
    out = block.step({"x": 3.0, "y": 20.0, "h": 3.0, "vx": 0.0, "vy": 4.0, "vh": 0.0, "psi": EAST}, 0.02)
    assert out["spray_cmd"] == 0.0
    assert block.get_state()["spray_logic"]["abandoned"] == 0
    # without the logic: 1 on the route (the paper's behaviour, unchanged)
    plain = AvoidanceCommanderBlock(_params(None))
    out = plain.step({"x": 3.0, "y": 20.0, "h": 3.0, "vx": 4.0, "vy": 0.0, "vh": 0.0, "psi": 0.0}, 0.02)
    assert out["spray_cmd"] == 1.0 and "spray_logic" not in plain.get_state()


def test_bad_resume_code_and_flag_count_are_refused_with_the_parameter_named():
    with pytest.raises(ParameterError) as info:
        AvoidanceCommanderBlock(_params(SprayLogicParams(segment_spray=FLAGS, resume=3)))
    assert info.value.key == "spray.resume"
    with pytest.raises(ParameterError) as info:
        AvoidanceCommanderBlock(_params(SprayLogicParams(segment_spray=FLAGS, return_clearance=-1.0)))
    assert info.value.key == "spray.return_clearance"
    with pytest.raises(ParameterError) as info:
        AvoidanceCommanderBlock(_params(SprayLogicParams(segment_spray=FLAGS[:2])))
    assert info.value.key == "waypoint[i].spray"


# A swath east along x = 0 (0 -> 100 m) with its lead-out (to 104 m), the U-turn north (8 m), the next
# swath's lead-in (104 -> 100 m) and the next swath back west: the planner's layout (design.md 9).
PLANNED = ((0.0, 0.0), (0.0, 100.0), (0.0, 104.0), (8.0, 104.0), (8.0, 100.0), (8.0, 0.0))
PLANNED_FLAGS = (True, False, False, False, True)
POLE = Obstacle(SHAPE_CYLINDER, x=-4.0, y=60.0, height=10.0, radius=1.0)      # beside the swath, west of it


def test_leg_clearance_against_hand_values():
    pole = Obstacle(SHAPE_CYLINDER, x=3.0, y=5.0, height=10.0, radius=1.0)
    assert leg_clearance([pole], 0.0, 0.0, 0.0, 10.0) == pytest.approx(2.0)          # 3 m from the leg, radius 1
    assert leg_clearance([pole], 0.0, 0.0, 0.0, 2.0) == pytest.approx(math.hypot(3.0, 3.0) - 1.0)   # nearest: the end
    # a house 10 m (north) x 4 m (east) centred at (20, 0), turned by 90 deg: 4 m north x 10 m east
    house = Obstacle(SHAPE_CUBOID, x=20.0, y=0.0, height=8.0, width=10.0, length=4.0, heading=math.pi / 2)
    assert leg_clearance([house], 0.0, -20.0, 0.0, 20.0) == pytest.approx(18.0)       # its south side at x = 18
    assert leg_clearance([house], 25.0, -20.0, 25.0, 20.0) == pytest.approx(3.0)      # north side at x = 22
    assert leg_clearance([house], 10.0, 0.0, 30.0, 1.0) == 0.0                         # straight through it
    assert leg_clearance([house], 30.0, 10.0, 26.0, 6.0) == pytest.approx(math.hypot(4.0, 1.0))   # corner (22, 5)
    assert leg_clearance([pole, house], 0.0, 0.0, 0.0, 10.0) == pytest.approx(2.0)
    assert leg_clearance([], 0.0, 0.0, 1.0, 1.0) == math.inf


def _planned(obstacles, clearance=5.0):
    return SprayLogic(PLANNED, 5.0, SprayLogicParams(segment_spray=PLANNED_FLAGS, resume=RESUME_NEXT_SWATH,
                                                     turn_speed=1.0, turn_decel=0.5, skip_clearance=clearance),
                      obstacles=obstacles)


def test_next_swath_skips_to_the_next_lead_in_once_the_direct_leg_is_clear():
    s = _planned([POLE])
    assert s.resume_at[0] == 3                                      # the lead-in (8, 104) -> (8, 100)
    assert s.command(0.0, 40.0, 0.0, 5.0, False) == 1.0
    # displaced west round the pole: abandoned; the leg to (8, 104) passes the pole (-4, 60) at
    # 3.2 m (< 5 m): no skip yet
    assert s.command(-1.5, 50.0, 0.0, 5.0, False) == 0.0
    assert s.abandoned == 0 and s.skip_to == -1
    # past the pole: the leg from (-1.5, 66) clears it by more than 5 m: the skip starts here
    s.command(-1.5, 66.0, 0.0, 5.0, False)
    assert s.skip_to == 3 and s.skip_from == (-1.5, 66.0)
    leg = s.skip_leg(3.0, 80.0)
    assert (leg.bx, leg.by) == (8.0, 104.0) and leg.length == pytest.approx(math.hypot(9.5, 38.0))
    # held at the resume segment while flying the leg, nozzle off, slowed before its end
    assert s.current_segment(3.0, 80.0, 0.0, 5.0) == 3
    assert s.command(3.0, 80.0, 0.0, 5.0, False) == 0.0
    sl, _ = leg.along_cross(3.0, 80.0)
    assert s.speed_limit(3.0, 80.0, 0.0, 5.0) == pytest.approx(math.sqrt(1.0 + 2 * 0.5 * (leg.length - sl - 7.5)))
    # past the leg's end: the route again, from the lead-in; then the next swath sprays
    s.command(8.5, 105.0, 0.0, 1.0, False)
    assert s.skip_to == -1 and s.segment == 3
    assert s.command(8.0, 99.0, 0.0, -5.0, False) == 1.0 and s.segment == 4


def test_next_swath_without_obstacles_list_never_skips():
    s = SprayLogic(PLANNED, 5.0, SprayLogicParams(segment_spray=PLANNED_FLAGS, resume=RESUME_NEXT_SWATH))
    s.command(0.0, 40.0, 0.0, 5.0, False)
    s.command(2.0, 50.0, 0.0, 5.0, False)
    assert s.abandoned == 0 and s.skip_to == -1 and s.skip_leg(2.0, 50.0) is None
    t = _planned([POLE], clearance=100.0)                               # never clear enough
    t.command(0.0, 40.0, 0.0, 5.0, False)
    t.command(-1.5, 66.0, 0.0, 5.0, False)
    assert t.abandoned == 0 and t.skip_to == -1
    t.command(0.0, 101.0, 0.0, 5.0, False)                               # the lead-out as planned
    assert t.segment == 1


def _block(method=0, layer=False):
    return AvoidanceCommanderBlock(CommanderParams(
        method=method, route=PLANNED, cruise_speed=5.0, spray_height=3.0, field=load_field_constants(),
        obstacles=(POLE,), safety_layer=layer,
        spray_logic=SprayLogicParams(segment_spray=PLANNED_FLAGS, resume=RESUME_NEXT_SWATH, skip_clearance=5.0)))


def test_commander_flies_the_direct_leg_of_a_skip():
    block = _block()
    m = {"x": 0.0, "y": 40.0, "h": 3.0, "vx": 0.0, "vy": 5.0, "vh": 0.0, "psi": EAST}
    block.step(m, 0.02)
    block.step({**m, "x": -1.5, "y": 66.0}, 0.02)                    # displaced, the leg clear: the skip starts
    out = block.step({**m, "x": -1.0, "y": 68.0}, 0.02)
    assert out["segment"] == 3 and out["spray_cmd"] == 0.0
    leg = block.spray_logic.skip_leg(-1.0, 68.0)
    s, e = leg.along_cross(-1.0, 68.0)
    lookahead = block.guidance_lookahead(0.0, 5.0)
    # line of sight on the direct leg (the pole's field, 16 m behind, may add a force: compare the nominal heading)
    gd = block.evaluate_detail({**m, "x": -1.0, "y": 68.0}).guidance
    assert gd.psi == pytest.approx(leg.bearing + math.atan(-e / lookahead))
    assert block.get_state()["spray_logic"]["skip_to"] == 3


def test_shipped_commander_flies_the_direct_leg_of_a_skip_and_rejoins_its_plan():
    block = _block(layer=True)
    m = {"x": 0.0, "y": 40.0, "h": 3.0, "vx": 0.0, "vy": 5.0, "vh": 0.0, "psi": EAST}
    block.step(m, 0.02)
    block.step({**m, "x": -1.5, "y": 66.0}, 0.02)                    # displaced, the leg clear: the skip starts
    assert block.spray_logic.skip_to == 3
    out = block.step({**m, "x": -1.0, "y": 68.0}, 0.02)
    plan = block.safety_layer.segments
    # the layer's segment index: its planned segment that starts at T = (8, 104), the lead-in's start
    assert (plan[out["segment"]].ax, plan[out["segment"]].ay) == (8.0, 104.0) and out["spray_cmd"] == 0.0
    leg = block.spray_logic.skip_leg(-1.0, 68.0)
    _, e = leg.along_cross(-1.0, 68.0)
    gd = block.evaluate_detail({**m, "x": -1.0, "y": 68.0}, 0.02).guidance
    assert gd.psi == pytest.approx(leg.bearing + math.atan(-e / block.guidance_lookahead(0.0, 5.0)))
    # past T's perpendicular: the plan again, from that segment on
    out = block.step({**m, "x": 8.5, "y": 105.0, "vx": 1.0, "vy": 0.0}, 0.02)
    assert block.spray_logic.skip_to == -1 and (plan[out["segment"]].ax, plan[out["segment"]].ay) == (8.0, 104.0)


def test_route_indices_and_the_planned_segment_nearest_a_point():
    route = ((0.0, 0.0), (0.0, 100.0), (8.0, 100.0))
    plan = ((0.0, 0.0), (0.0, 40.0), (5.0, 50.0), (0.0, 60.0), (0.0, 100.0), (8.0, 100.0))   # a detour on leg 0
    assert route_indices(route, plan) == (0, 4, 5)
    segs = make_segments(plan)
    assert nearest_planned_segment(segs, (0, 4, 5), 0, 0.0, 30.0) == 0       # before the detour
    assert nearest_planned_segment(segs, (0, 4, 5), 0, 0.0, 80.0) == 3       # after it
    assert nearest_planned_segment(segs, (0, 4, 5), 0, 4.0, 48.0) == 1       # on its first side
    assert nearest_planned_segment(segs, (0, 4, 5), 0, 4.0, 51.0) == 2       # 0.45 m from the second, 1.41 m from the first
    assert nearest_planned_segment(segs, (0, 4, 5), 0, 5.0, 50.0) == 1       # the shared corner: the first of equals
    assert nearest_planned_segment(segs, (0, 4, 5), 1, 8.0, 100.0) == 4


# The breakpoint rule (design.md section 9) on ROUTE's first swath (east along x = 0) with a pole on
# the line at 50 m east (radius 1 m): with return_clearance 10 m the return leg may come back to
# B' = 50 + 1 + 10 = 61 m; turn_speed 1.5 m/s, turn_decel 1 m/s^2 (the defaults), TURN_LAG 1.5 s.
POLE_ON_LINE = Obstacle(SHAPE_CYLINDER, x=0.0, y=50.0, height=10.0, radius=1.0)


def _bp(obstacles=(POLE_ON_LINE,), field_reach=0.0, resume=RESUME_BREAKPOINT):
    return SprayLogic(ROUTE, 4.0, SprayLogicParams(segment_spray=FLAGS, resume=resume, return_clearance=10.0),
                      obstacles=obstacles, field_reach=field_reach)


def test_breakpoint_flies_back_towards_where_spraying_stopped_and_resumes_where_the_return_sprayed():
    s = _bp()
    assert s.command(0.0, 10.0, 0.0, 4.0, False) == 1.0
    assert s.command(1.5, 40.0, 0.0, 4.0, False) == 0.0                  # displaced: the breakpoint s_b = 40
    assert s.bp_phase == BP_AWAY and s.bp_s == 40.0
    assert s.command(2.5, 60.0, 0.0, 4.0, False) == 0.0                  # round the pole
    assert s.command(0.5, 80.0, 0.0, 4.0, False) == 0.0                  # back on the line at s_R = 80: turn round
    assert s.bp_phase == BP_RETURN
    ax, ay, bx, by = s.bp_leg
    assert (ax, ay, bx) == (0.0, 80.0, 0.0) and by == pytest.approx(61.0, abs=0.01)
    leg, held = s.active_leg(0.0, 81.0)
    assert held == 0 and s.current_segment(0.0, 81.0, 0.0, 4.0) == 0
    # the turn round at turn_speed (the leg's start ramp), later the ramp before its end
    assert s.speed_limit(0.0, 81.0, 0.0, 4.0) == pytest.approx(1.5)
    assert s.command(0.3, 78.0, 0.0, -2.0, False) == 1.0                 # on the reversed line, flying west
    assert s.bp_open == pytest.approx(78.0)
    assert s.speed_limit(0.3, 70.0, 0.0, -4.0) == pytest.approx(math.sqrt(1.5 ** 2 + 2.0 * (19.0 - 10.0 - 6.0)), abs=0.02)
    assert s.command(0.2, 70.0, 0.0, -4.0, False) == 1.0
    assert s.command(2.5, 66.0, 0.0, -4.0, False) == 0.0                 # pushed 2.5 m off (> 2 x 1 m): turn round
    assert s.bp_phase == BP_FORWARD and s.bp_turn == pytest.approx(66.0)
    assert s.speed_limit(0.0, 66.0, 0.0, 1.0) == pytest.approx(1.5)      # out of the second turn round gently
    assert s.command(0.0, 72.0, 0.0, 4.0, False) == 0.0                  # forwards over what the return sprayed
    assert s.command(0.0, 78.5, 0.0, 4.0, False) == 1.0 and s.bp_phase == BP_NONE
    # the same track by projection: on again at s_R = 80, and [66, 78] stays dry
    p = _bp(resume=0)
    for x, y, vx, vy in ((0.0, 10.0, 0.0, 4.0), (1.5, 40.0, 0.0, 4.0), (2.5, 60.0, 0.0, 4.0)):
        p.command(x, y, vx, vy, False)
    assert p.command(0.5, 80.0, 0.0, 4.0, False) == 1.0 and p.active_leg(0.0, 81.0) is None


def test_breakpoint_without_an_obstacle_goes_back_to_the_breakpoint_itself():
    s = _bp(obstacles=())
    s.command(0.0, 10.0, 0.0, 4.0, False)
    s.command(1.5, 40.0, 0.0, 4.0, False)                                 # an overshoot, a gust
    s.command(0.5, 80.0, 0.0, 4.0, False)
    assert s.bp_phase == BP_RETURN and s.bp_leg == (0.0, 80.0, 0.0, 40.0)
    t = _bp(obstacles=())                                                  # a gap shorter than return_clearance
    t.command(0.0, 10.0, 0.0, 4.0, False)
    t.command(1.5, 40.0, 0.0, 4.0, False)
    assert t.command(0.5, 49.0, 0.0, 4.0, False) == 1.0 and t.bp_phase == BP_NONE


def test_breakpoint_return_keeps_out_of_the_fields_reach_and_ends_with_the_segment():
    s = _bp(field_reach=40.0)                # the point s_R = 80 is 29 m from the pole's footprint: no return
    s.command(0.0, 10.0, 0.0, 4.0, False)
    s.command(1.5, 40.0, 0.0, 4.0, False)
    assert s.command(0.5, 80.0, 0.0, 4.0, False) == 1.0 and s.bp_phase == BP_NONE
    t = _bp(field_reach=20.0)                # clear by 20 m from 50 + 1 + 20 = 71 m on: a 9 m leg, too short
    t.command(0.0, 10.0, 0.0, 4.0, False)
    t.command(1.5, 40.0, 0.0, 4.0, False)
    assert t.command(0.5, 80.0, 0.0, 4.0, False) == 1.0
    u = _bp()
    u.command(0.0, 10.0, 0.0, 4.0, False)
    u.command(1.5, 96.0, 0.0, 4.0, False)                                 # displaced near the swath's end
    assert u.command(4.0, 100.5, 4.0, 0.0, False) == 0.0                  # on the turn: the breakpoint is dropped
    assert u.bp_phase == BP_NONE and u.segment == 1


def test_breakpoint_state_round_trips_mid_return():
    s = _bp()
    for x, y, vx, vy in ((0.0, 10.0, 0.0, 4.0), (1.5, 40.0, 0.0, 4.0), (0.5, 80.0, 0.0, 4.0), (0.3, 78.0, 0.0, -2.0)):
        s.command(x, y, vx, vy, False)
    t = _bp()
    t.set_state(s.get_state())
    assert t.get_state() == s.get_state()
    assert t.command(0.2, 70.0, 0.0, -4.0, False) == s.command(0.2, 70.0, 0.0, -4.0, False) == 1.0


def test_breakpoint_away_from_the_line_still_finds_the_next_swath():
    # The helicopter leaves the swath near its end (a corner cut short, an avoidance at the end) and
    # never passes the end's perpendicular: the snap onto the next sprayed line still moves it on
    # (measured on the example field: without it the shipped commander's logic stayed on a headland
    # side for the rest of the mission and sprayed 14.6 %).
    s = _bp(obstacles=())
    s.command(0.0, 90.0, 0.0, 4.0, False)
    assert s.command(1.5, 95.0, 1.0, 4.0, False) == 0.0 and s.bp_phase == BP_AWAY
    assert s.command(8.0, 99.0, 0.0, -4.0, False) == 1.0                  # on the next swath, flying west
    assert s.segment == 2 and s.bp_phase == BP_NONE

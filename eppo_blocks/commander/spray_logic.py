"""The nozzle command of a spraying mission (design.md section 9).

With the spray logic on (``spray_logic`` = 1), ``spray_cmd`` is no longer "1 on the route": each
route segment k carries a flag (``waypoint[k].spray``: 1 a swath or headland pass, 0 a turn,
transit or swath extension), and on the mission's own route (the waypoints as given, whatever
detour the shipped commander's route layer plans round them) with along-track s and cross-track
e of the current segment (design.md [R6]), ground speed V and track angle chi_g = atan2(vy, vx)::

    on_line = |e| <= line_tolerance  and  |wrap(chi_g - chi_k)| <= heading_tolerance
    nozzle  = flag_k and on_line and not abandoned_k and goal not reached

so the nozzle is off on turns, while an avoidance (or a turn's overshoot) displaces the
helicopter from its spray line by more than the tolerance, and on again when it is back
(aligned with the line: a turn onto the swath is not sprayed). The resume rule says what
happens after a displacement on a swath:

* ``projection`` (0): spraying resumes where the helicopter is back on the line, i.e. at the
  projection of its position onto the line once within the tolerance (the guidance's
  line-of-sight return, [R6]);
* ``next_swath`` (1): the rest of the swath is left dry (``abandoned_k``) and spraying resumes
  on the next sprayed segment j (the AGR A22's "next route" choice). The route skips there: once
  the straight leg from the helicopter H to T, the start of the segment r that leads into j (j's
  lead-in, the last unsprayed segment before j; j itself if there is none), passes every obstacle's
  ground footprint by at least ``skip_clearance`` (:func:`leg_clearance`), the guidance flies that
  direct leg (line of sight on the segment H_skip -> T, the commander's segment index held at r)
  and follows the route from r on once H has passed T's perpendicular. The paper's fields fly the
  leg themselves; the shipped commander's safety layer flies it as its nominal path and goes on
  along its planned route from the planned segment nearest T (:func:`route_indices`,
  :func:`nearest_planned_segment`); its reactive field and barriers stay on along the leg;
* ``breakpoint`` (2): back to where spraying stopped (the AGR A22's and DJI's breakpoint resume).
  The nozzle closes at along-track s_b when the helicopter leaves the line after spraying on it; the
  helicopter flies its avoidance and, once it is back on the line and aligned at s_R, turns round
  and flies the line backwards towards the breakpoint (the *return leg* R -> B', segment index held
  at k), spraying while on the reversed line and aligned with it (off while displaced beyond the
  tolerance, as by projection), as far as B' = max(s_b, s_c), s_c the least s for which the
  stretch [s, s_R] of the line still passes every obstacle's ground footprint by the stand-off
  (bisection on :func:`leg_clearance`): ``return_clearance`` for the shipped commander, and at
  least the field's reach rho0 for the paper's fields (within it their field pushes the
  helicopter off the reversed line at once), or until an avoidance takes it more than
  2 line_tolerance off the reversed line, or, if the nozzle has not opened on it, half way; then it turns once more, flies the line forwards (round the obstacle again, dry) and
  sprays again from s_open, the farthest point the return leg sprayed (the first it opened at;
  s_R if it never opened).
  With a static obstacle on the line the breakpoint itself is not reached (the way back meets the
  same obstacle): what the rule recovers is the stretch behind the obstacle that the projection
  rule leaves dry while the helicopter converges back onto its line; with a displacement that has
  no obstacle behind it (a turn's overshoot, a gust) B' = s_b and the whole gap is sprayed. No
  return leg when s_R - B' < ``return_clearance`` (too short to be worth the turn round and the
  convergence onto the reversed line): spraying resumes at s_R as by projection.

Flow (the value of ``spray_cmd``, the fraction of the nozzle's nominal flow, the plant's
``spray_on``): ``flow_mode`` 0 constant, 1 while open; 1 proportional to ground speed,
min(1, V / cruise_speed), and 0 below ``min_speed`` (ArduPilot's sprayer: pump off below a
minimum speed; the dose per area is then constant up to the spraying speed).

Turns (a guidance hook of the mission, since the line-of-sight guidance of [R6] flies a U-turn
between swaths a few metres apart far too wide at spraying speed): on a segment that is not
sprayed speed_cmd <= turn_speed, and on a sprayed one, until the nozzle has first opened on it,
speed_cmd <= sqrt(turn_speed^2 + 2 turn_decel s) (s along the segment: out of the turn gently); before a corner
over 30 deg speed_cmd <= sqrt(turn_speed^2 + 2 turn_decel d), d the distance left on the segment
less the distance flown in the speed lag TURN_LAG (the
constant-deceleration ramp of the shipped layer's corner speeds, design.md section 3c), and the
guidance's look-ahead is scheduled with the ground speed (:meth:`SprayLogic.lookahead`).

The logic's state (segment index on the mission route, the segment abandoned (-1 if none),
whether the nozzle was open on the current segment, the skip's and the breakpoint return's
legs) is part of the commander's FMU state.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from eppo_blocks.commander.footprints import footprint_radius, rectangle_corners, rectangle_distance
from eppo_blocks.commander.guidance import Segment, advance_segment, make_segments
from eppo_blocks.commander.obstacles import cuboid_local
from eppo_blocks.frames import wrap_angle
from eppo_blocks.paramfile import ParameterError

RESUME_PROJECTION, RESUME_NEXT_SWATH, RESUME_BREAKPOINT = 0, 1, 2
RESUME_CODES = {"projection": RESUME_PROJECTION, "next_swath": RESUME_NEXT_SWATH, "breakpoint": RESUME_BREAKPOINT}
FLOW_CONSTANT, FLOW_SPEED = 0, 1
FLOW_CODES = {"constant": FLOW_CONSTANT, "speed": FLOW_SPEED}
TURN_LAG = 1.5      # s: the closed loop's speed lag behind speed_cmd (measured: ~2 m/s behind a 1 m/s^2 ramp)
SNAP_WINDOW = 4     # segments: a swath's lead-out, the turn, the next lead-in and the next swath


@dataclass(frozen=True)
class SprayLogicParams:
    """The spray logic's parameters; ``segment_spray[k]`` flags route segment k."""
    segment_spray: tuple[bool, ...]
    line_tolerance: float = 1.0
    heading_tolerance: float = math.radians(20.0)
    min_speed: float = 1.0
    flow_mode: int = FLOW_CONSTANT
    resume: int = RESUME_PROJECTION
    turn_speed: float = 1.5
    turn_decel: float = 1.0
    lookahead_time: float = 0.0
    lookahead_min: float = 3.0
    skip_clearance: float = 25.0
    return_clearance: float = 10.0


# The real parameters' ranges (closed intervals), one table for the check and the FMU's descriptions.
SPRAY_RANGES = {"line_tolerance": (0.05, 20.0), "heading_tolerance": (0.01, math.pi / 2),
                "min_speed": (0.0, 15.0), "turn_speed": (0.2, 15.0), "turn_decel": (0.1, 10.0),
                "lookahead_time": (0.0, 60.0), "lookahead_min": (0.5, 1e3), "skip_clearance": (0.0, 100.0),
                "return_clearance": (0.0, 100.0)}


def spray_range_text(name: str) -> str:
    """``range [lo, hi]`` of a real spray-logic parameter, for its description."""
    lo, hi = SPRAY_RANGES[name]
    return f"range [{lo:g}, {'pi/2' if hi == math.pi / 2 else f'{hi:g}'}]"


def check_spray_ranges(p: SprayLogicParams, origin: str, prefix: str = "spray.") -> None:
    """The real parameters' ranges; checked while the logic is off too, so that a bad value is refused."""
    for name, (lo, hi) in SPRAY_RANGES.items():
        value = getattr(p, name)
        if not (math.isfinite(value) and lo <= value <= hi):
            raise ParameterError(origin, prefix + name, f"{value!r} is outside [{lo}, {hi}]")


def validate_spray_logic(p: SprayLogicParams, n_segments: int, origin: str, prefix: str = "spray.") -> None:
    """Ranges and codes; every problem names ``origin`` and the parameter."""
    if len(p.segment_spray) != n_segments:
        raise ParameterError(origin, "waypoint[i].spray", f"{len(p.segment_spray)} segment flags for "
                                                          f"{n_segments} segments")
    check_spray_ranges(p, origin, prefix)
    if p.flow_mode not in FLOW_CODES.values():
        raise ParameterError(origin, prefix + "flow_mode", f"must be 0 (constant) or 1 (proportional to speed), "
                                                           f"got {p.flow_mode}")
    if p.resume not in RESUME_CODES.values():
        raise ParameterError(origin, prefix + "resume", f"must be 0 (projection), 1 (next swath) or 2 "
                                                        f"(breakpoint), got {p.resume}")


def _point_segment(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    """Distance from P to the segment AB."""
    dx, dy = bx - ax, by - ay
    d2 = dx * dx + dy * dy
    t = 0.0 if d2 == 0.0 else min(1.0, max(0.0, ((px - ax) * dx + (py - ay) * dy) / d2))
    return math.hypot(px - ax - t * dx, py - ay - t * dy)


def _segment_crosses_box(ob, ax: float, ay: float, bx: float, by: float) -> bool:
    """Whether AB meets a cuboid's footprint rectangle: AB clipped to the box in the box's frame
    (Liang-Barsky slab test)."""
    u0, w0 = cuboid_local(ob, ax - ob.x, ay - ob.y)
    u1, w1 = cuboid_local(ob, bx - ob.x, by - ob.y)
    lo, hi = 0.0, 1.0
    for p0, p1, half in ((u0, u1, 0.5 * ob.width), (w0, w1, 0.5 * ob.length)):
        d = p1 - p0
        if d == 0.0:
            if abs(p0) > half:
                return False
            continue
        t0, t1 = sorted(((-half - p0) / d, (half - p0) / d))
        lo, hi = max(lo, t0), min(hi, t1)
        if lo > hi:
            return False
    return True


def leg_clearance(obstacles, ax: float, ay: float, bx: float, by: float) -> float:
    """Least distance from the straight leg AB to the obstacles' ground footprints (the widest
    cross-section of each minimum safety area, :mod:`eppo_blocks.commander.footprints`); 0 when
    the leg meets one; +inf without obstacles. A disc: the centre's distance to AB less the radius;
    a rectangle: disjoint convex sets are nearest at a vertex of one of them (Ericson 2005,
    section 5.1.9), so the least of the ends' distances to it and its corners' distances to AB."""
    best = math.inf
    for ob in obstacles:
        radius = footprint_radius(ob)
        if radius is not None:
            d = _point_segment(ob.x, ob.y, ax, ay, bx, by) - radius
        elif _segment_crosses_box(ob, ax, ay, bx, by):
            d = 0.0
        else:
            d = min([rectangle_distance(ob, ax, ay), rectangle_distance(ob, bx, by)]
                    + [_point_segment(cx, cy, ax, ay, bx, by) for cx, cy in rectangle_corners(ob)])
        best = min(best, max(0.0, d))
    return best


BP_NONE, BP_AWAY, BP_RETURN, BP_FORWARD = 0, 1, 2, 3   # breakpoint phases (module docstring)


def route_indices(route, waypoints) -> tuple[int, ...]:
    """Index in ``waypoints`` (a plan that passes through every route waypoint in order, detours
    inserted between them) of each route waypoint: the first exact match at or after the last."""
    out, j = [], 0
    for x, y in route:
        while j < len(waypoints) - 1 and math.hypot(waypoints[j][0] - x, waypoints[j][1] - y) > 1e-6:
            j += 1
        out.append(j)
    return tuple(out)


def nearest_planned_segment(segments, indices, r: int, tx: float, ty: float) -> int:
    """The planned segment, among those of route segment r (``indices[r]`` to ``indices[r + 1]``), that
    passes nearest T (the first of equals): where a resume leg ending at T joins the plan."""
    lo = min(indices[r], len(segments) - 1)
    hi = max(lo + 1, min(indices[r + 1] if r + 1 < len(indices) else len(segments), len(segments)))
    return min(range(lo, hi), key=lambda j: _point_segment(tx, ty, segments[j].ax, segments[j].ay,
                                                           segments[j].bx, segments[j].by))


class SprayLogic:
    """The nozzle command of design.md section 9 (module docstring) for one route.

    ``obstacles``: the obstacles the resume legs (next-swath skip, breakpoint return) keep clear of;
    None: the route is never skipped. ``field_reach``: the repulsive field's reach beyond a safety
    area (the paper's fields: rho0), which the breakpoint's return leg keeps out of as well (within
    it the field pushes the helicopter off the reversed line at once); 0: ``return_clearance`` alone."""

    def __init__(self, route, cruise_speed: float, p: SprayLogicParams, obstacles=None, field_reach: float = 0.0):
        self.segments = make_segments(route)
        self.return_standoff = max(p.return_clearance, field_reach)
        self.p = p
        self.cruise_speed = cruise_speed
        self.obstacles = None if obstacles is None else tuple(obstacles)
        # Per sprayed segment k: the segment r the next-swath skip resumes on (the lead-in of the
        # next sprayed segment j, else j itself); -1: no later sprayed segment.
        flags = p.segment_spray
        self.resume_at = [-1] * len(self.segments)
        for k in range(len(self.segments)):
            j = next((i for i in range(k + 1, len(flags)) if flags[i]), -1) if k < len(flags) else -1
            if j >= 0:
                self.resume_at[k] = j - 1 if j - 1 > k and not flags[j - 1] else j
        # Allowed speed^2 at each segment's end: turn_speed^2 before a corner over 30 deg, else +inf.
        segs = self.segments
        self.corner_v2 = [p.turn_speed ** 2 if k + 1 < len(segs) and abs(wrap_angle(segs[k + 1].bearing - segs[k].bearing))
                          > math.radians(30.0) else math.inf for k in range(len(segs))]
        self.reset()

    def current_segment(self, x: float, y: float, vx: float, vy: float) -> int:
        """The segment followed: moved on past each segment's end ([R6]), and on to one of the next
        SNAP_WINDOW *sprayed* segments when the helicopter is on that one's line (within
        line_tolerance, between its ends) and aligned with it: a commander that cuts a turn short
        (the shipped layer's acceptance circle, a line-of-sight corner) never reaches the turn's
        end. Never onto an unsprayed one: a closed headland loop starts where the transit after it
        starts, along the same line. Held while a resume leg is flown."""
        p, segs = self.p, self.segments
        active = self.active_leg(x, y)
        if active is not None:
            return active[1]                          # flying a resume leg: held at its segment
        k = advance_segment(segs, self.skip_to if self.skip_to >= 0 else self.segment, x, y)
        speed = math.hypot(vx, vy)
        if speed == 0.0:
            return k
        track = math.atan2(vy, vx)
        for j in range(k + 1, min(len(segs), k + 1 + SNAP_WINDOW)):
            s, e = segs[j].along_cross(x, y)
            if (p.segment_spray[j] and abs(e) <= p.line_tolerance and 0.0 <= s <= segs[j].length
                    and abs(wrap_angle(track - segs[j].bearing)) <= p.heading_tolerance):
                return j
        return k

    def speed_limit(self, x: float, y: float, vx: float, vy: float) -> float:
        """Speed allowed by the turns: turn_speed on a turn, transit or extension segment; on a
        sprayed segment, until the nozzle has opened on it (the helicopter on the line and aligned),
        v <= sqrt(turn_speed^2 + 2 turn_decel s), s the distance along it (out of the turn);
        before a corner over 30 deg, v <= sqrt(v_c^2 + 2 turn_decel d), d the distance left on the
        segment less what the helicopter flies in ``TURN_LAG`` at its speed (its speed lags the
        command). On a resume leg the same ramp before its end (a sharp turn follows) and, on the
        breakpoint's return leg until the nozzle opens and on the way forwards after it until the
        nozzle opens again, the ramp out of the turn round."""
        p = self.p
        speed = math.hypot(vx, vy)
        active = self.active_leg(x, y)
        if active is not None:                        # a resume leg: slow down before its end (a sharp turn)
            leg = active[0]
            s, _ = leg.along_cross(x, y)
            limit = math.sqrt(p.turn_speed ** 2 + 2.0 * p.turn_decel * max(0.0, leg.length - s - TURN_LAG * speed))
            if self.bp_phase == BP_RETURN and not self.bp_opened:
                limit = min(limit, math.sqrt(p.turn_speed ** 2 + 2.0 * p.turn_decel * max(0.0, s)))
            return limit
        k = self.current_segment(x, y, vx, vy)
        seg = self.segments[k]
        s, e = seg.along_cross(x, y)
        d = max(0.0, seg.length - s - TURN_LAG * speed)
        limit = math.sqrt(self.corner_v2[k] + 2.0 * p.turn_decel * d)
        if not p.segment_spray[k]:
            limit = min(limit, p.turn_speed)                      # a turn
        elif not (self.sprayed and k == self.segment):            # not yet on the line after a turn:
            limit = min(limit, math.sqrt(p.turn_speed ** 2 + 2.0 * p.turn_decel * max(0.0, s)))   # speed up gently
        if self.bp_phase == BP_FORWARD and k == self.bp_k:        # out of the turn round after the return leg
            limit = min(limit, math.sqrt(p.turn_speed ** 2 + 2.0 * p.turn_decel * max(0.0, s - self.bp_turn)))
        return limit

    def lookahead(self, vx: float, vy: float, lookahead_max: float) -> float:
        """Speed-scheduled look-ahead L = min(L_max, max(L_min, T |v|)) (``lookahead_time`` T > 0;
        T = 0: L_max). The line-of-sight loop's time constant L / |v| then stays T whatever the
        speed, so the slow turns between swaths are flown tight and the fast swaths without
        weaving (adaptive look-ahead of pure pursuit, L = k v: Snider, "Automatic steering methods
        for autonomous automobile path tracking", CMU-RI-TR-09-08, 2009, section 2.2)."""
        p = self.p
        if p.lookahead_time <= 0.0:
            return lookahead_max
        return min(lookahead_max, max(p.lookahead_min, p.lookahead_time * math.hypot(vx, vy)))

    def reset(self) -> None:
        self.segment, self.abandoned, self.sprayed = 0, -1, False
        self.skip_to, self.skip_from = -1, (0.0, 0.0)
        # breakpoint: phase, its segment, s_b, the return leg (R, B'), s_open, opened on it, s at the turn round
        self.bp_phase, self.bp_k, self.bp_s = BP_NONE, -1, 0.0
        self.bp_leg, self.bp_open, self.bp_opened, self.bp_turn = (0.0, 0.0, 0.0, 0.0), 0.0, False, 0.0

    _BP_KEYS = ("bp_phase", "bp_k", "bp_s", "bp_leg", "bp_open", "bp_opened", "bp_turn")

    def get_state(self) -> dict:
        state = {"segment": self.segment, "abandoned": self.abandoned, "sprayed": self.sprayed,
                 "skip_to": self.skip_to, "skip_from": list(self.skip_from)}
        state.update({key: list(v) if isinstance(v := getattr(self, key), tuple) else v for key in self._BP_KEYS})
        return state

    def set_state(self, state) -> None:
        self.segment, self.abandoned = int(state["segment"]), int(state["abandoned"])
        self.sprayed = bool(state["sprayed"])
        self.skip_to = int(state.get("skip_to", -1))
        self.skip_from = tuple(float(v) for v in state.get("skip_from", (0.0, 0.0)))
        self.bp_phase, self.bp_k = int(state.get("bp_phase", BP_NONE)), int(state.get("bp_k", -1))
        self.bp_s, self.bp_open = float(state.get("bp_s", 0.0)), float(state.get("bp_open", 0.0))
        self.bp_leg = tuple(float(v) for v in state.get("bp_leg", (0.0, 0.0, 0.0, 0.0)))
        self.bp_opened, self.bp_turn = bool(state.get("bp_opened", False)), float(state.get("bp_turn", 0.0))

    def skip_leg(self, x: float, y: float) -> Segment | None:
        """The direct leg of a next-swath skip while the helicopter has not yet passed its end
        (T's perpendicular); None otherwise (the route as planned)."""
        if self.skip_to < 0:
            return None
        (ax, ay), seg = self.skip_from, self.segments[self.skip_to]
        if math.hypot(seg.ax - ax, seg.ay - ay) < 1e-6:
            return None
        leg = make_segments(((ax, ay), (seg.ax, seg.ay)))[0]
        return leg if leg.along_cross(x, y)[0] < leg.length else None

    def return_leg(self) -> Segment | None:
        """The breakpoint's return leg R -> B' while it is flown, else None."""
        if self.bp_phase != BP_RETURN:
            return None
        ax, ay, bx, by = self.bp_leg
        return make_segments(((ax, ay), (bx, by)))[0]

    def active_leg(self, x: float, y: float) -> tuple[Segment, int] | None:
        """The resume leg the guidance flies instead of the route and the route segment held
        meanwhile: the next-swath skip's direct leg (held at r) or the breakpoint's return leg
        (held at k); None: the route. The leg's end point is where the route is rejoined."""
        leg = self.skip_leg(x, y)
        if leg is not None:
            return leg, self.skip_to
        leg = self.return_leg()
        return None if leg is None else (leg, self.bp_k)

    def _point(self, k: int, s: float) -> tuple[float, float]:
        seg = self.segments[k]
        return seg.ax + s * seg.ux, seg.ay + s * seg.uy

    def clear_start(self, k: int, s_b: float, s_r: float) -> float | None:
        """B' = max(s_b, s_c) of the breakpoint rule: s_c the least s in [s_b, s_r] for which the
        stretch [s, s_r] of segment k passes every footprint by the stand-off (the clearance of
        a stretch falls as it grows: bisection to 1 cm); None when the point s_r itself does not."""
        if not self.obstacles:
            return s_b
        rx, ry = self._point(k, s_r)

        def clear(s):
            return leg_clearance(self.obstacles, *self._point(k, s), rx, ry) >= self.return_standoff
        if not clear(s_r):
            return None
        if clear(s_b):
            return s_b
        lo, hi = s_b, s_r                             # clear(hi), not clear(lo)
        while hi - lo > 0.01:
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if clear(mid) else (mid, hi)
        return hi

    def _skip_now(self, k: int, x: float, y: float) -> bool:
        """Whether the abandoned segment k is left now: a next swath exists and the direct leg
        to its lead-in's start clears every obstacle by ``skip_clearance``."""
        r = self.resume_at[k]
        if self.obstacles is None or r < 0:
            return False
        t = self.segments[r]
        return leg_clearance(self.obstacles, x, y, t.ax, t.ay) >= self.p.skip_clearance

    def command(self, x: float, y: float, vx: float, vy: float, goal_reached: bool, update: bool = True) -> float:
        """spray_cmd for the measurements; ``update`` moves the state on (step) or not (evaluate)."""
        p = self.p
        k = self.current_segment(x, y, vx, vy)
        abandoned = self.abandoned
        nozzle = False
        speed = math.hypot(vx, vy)
        seg = self.segments[k]
        s, e = seg.along_cross(x, y)
        aligned = speed > 0.0 and abs(wrap_angle(math.atan2(vy, vx) - seg.bearing)) <= p.heading_tolerance
        on_line = abs(e) <= p.line_tolerance and aligned
        bp = {key: getattr(self, key) for key in self._BP_KEYS}
        if bp["bp_phase"] != BP_NONE and k != bp["bp_k"]:
            bp["bp_phase"] = BP_NONE                  # left the segment: what is left dry stays dry
        if not goal_reached and p.segment_spray[k] and abandoned != k:
            nozzle = on_line
            # A displacement after spraying on this segment: the next-swath rule leaves it dry.
            sprayed_here = self.sprayed and k == self.segment
            if not nozzle and p.resume == RESUME_NEXT_SWATH and abs(e) > p.line_tolerance and sprayed_here:
                abandoned = k
            if p.resume == RESUME_BREAKPOINT:
                nozzle = self._breakpoint(bp, k, s, e, on_line, sprayed_here, x, y, vx, vy)
        if update:
            if self.skip_to >= 0 and self.skip_leg(x, y) is None:
                self.skip_to = -1                     # the direct leg is flown: the route again from k
            elif (p.resume == RESUME_NEXT_SWATH and abandoned == k and self.skip_to < 0 and not goal_reached
                  and self._skip_now(k, x, y)):
                self.skip_to, self.skip_from = self.resume_at[k], (x, y)
            self.sprayed = nozzle or (self.sprayed and k == self.segment)
            self.segment, self.abandoned = k, abandoned
            for key, value in bp.items():
                setattr(self, key, value)
        if not nozzle:
            return 0.0
        if p.flow_mode == FLOW_SPEED:
            return 0.0 if speed < p.min_speed else min(1.0, speed / self.cruise_speed)
        return 1.0

    def _breakpoint(self, bp: dict, k: int, s: float, e: float, on_line: bool, sprayed_here: bool,
                    x: float, y: float, vx: float, vy: float) -> bool:
        """The nozzle under the breakpoint rule on the sprayed segment k; moves ``bp`` (the phase and
        its data, module docstring) on."""
        p, phase = self.p, bp["bp_phase"]
        if phase == BP_NONE:
            if not on_line and abs(e) > p.line_tolerance and sprayed_here:
                bp.update(bp_phase=BP_AWAY, bp_k=k, bp_s=s)   # the breakpoint: where the nozzle closed
                return False
            return on_line
        if phase == BP_AWAY:
            if not on_line or s <= bp["bp_s"]:
                return False
            start = self.clear_start(k, bp["bp_s"], s)
            if start is None or s - start < max(p.return_clearance, 2.0 * p.line_tolerance):
                bp["bp_phase"] = BP_NONE                       # nothing to go back for: resume here
                return True
            bp.update(bp_phase=BP_RETURN, bp_leg=self._point(k, s) + self._point(k, start), bp_open=s,
                      bp_opened=False)
            return False
        if phase == BP_RETURN:
            ax, ay, bx, by = bp["bp_leg"]
            leg = make_segments(((ax, ay), (bx, by)))[0]
            sl, el = leg.along_cross(x, y)
            speed = math.hypot(vx, vy)
            aligned = speed > 0.0 and abs(wrap_angle(math.atan2(vy, vx) - leg.bearing)) <= p.heading_tolerance
            nozzle = abs(el) <= p.line_tolerance and aligned and sl < leg.length
            if nozzle and not bp["bp_opened"]:
                bp.update(bp_opened=True, bp_open=s)           # the farthest point the return leg sprays
            if (sl >= leg.length or abs(el) > 2.0 * p.line_tolerance
                    or (not bp["bp_opened"] and sl > 0.5 * leg.length)):
                bp.update(bp_phase=BP_FORWARD, bp_turn=s)      # turn round: forwards, dry up to s_open
                return False
            return nozzle
        nozzle = on_line and s >= bp["bp_open"]                # BP_FORWARD
        if nozzle:
            bp["bp_phase"] = BP_NONE
        return nozzle

"""Nominal guidance along a route of waypoints at cruise speed and spraying height (design.md [R6]).

The route is a polyline of horizontal waypoints P0 (start) ... P(N-1) (goal). Segment k
joins Pk and Pk+1; for the helicopter at H, with u the segment's unit vector and
r = (-u_y, u_x) its right-hand normal (x north, y east)::

    s = (H - Pk) . u        along-track distance
    e = (H - Pk) . r        cross-track error, positive to the right of the segment

* Line-of-sight path following: psi_nom = chi + atan(-e / lookahead), chi the segment's
  bearing: the helicopter steers towards the point ``lookahead`` metres ahead of its
  projection on the spray line, so after an avoidance it returns to its line. On the last
  segment the aim point is clipped at the goal (psi_nom = bearing of the goal once
  s + lookahead >= segment length; the two headings agree at the switch).
* Segment switching: the segment index k (the guidance's state) moves on while s >= the
  segment's length (H has passed the perpendicular through Pk+1) and k is not the last.
* Speed: cruise, and on the last segment cruise * min(1, goal_distance / approach_distance),
  so that the helicopter slows down and stops at the goal (0 once the goal is reached).
* Altitude hold: vh_nom = k_h (zd - h), saturated to [-vh_down_max, vh_up_max].
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence


@dataclass(frozen=True)
class Segment:
    """Segment from (ax, ay) to (bx, by): length, unit vector and bearing (from north to east)."""
    ax: float
    ay: float
    bx: float
    by: float
    length: float
    ux: float
    uy: float
    bearing: float

    def along_cross(self, x: float, y: float) -> tuple[float, float]:
        """(s, e): along-track distance from the segment's start and signed cross-track error."""
        dx, dy = x - self.ax, y - self.ay
        return dx * self.ux + dy * self.uy, -dx * self.uy + dy * self.ux


def make_segments(route: Sequence[tuple[float, float]]) -> tuple[Segment, ...]:
    """The segments of a route (at least two distinct consecutive waypoints; checked upstream)."""
    out = []
    for (ax, ay), (bx, by) in zip(route[:-1], route[1:]):
        length = math.hypot(bx - ax, by - ay)
        ux, uy = (bx - ax) / length, (by - ay) / length
        out.append(Segment(ax, ay, bx, by, length, ux, uy, math.atan2(uy, ux)))
    return tuple(out)


def cross(ax: float, ay: float, bx: float, by: float) -> float:
    """a x b = ax*by - ay*bx: positive when b points to the right of a (x north, y east)."""
    return ax * by - ay * bx


def advance_segment(segments: Sequence[Segment], k: int, x: float, y: float) -> int:
    """The segment index after H = (x, y): moves on while H has passed the end of segment k."""
    last = len(segments) - 1
    while k < last and segments[k].along_cross(x, y)[0] >= segments[k].length:
        k += 1
    return k


class Guidance(NamedTuple):
    """Nominal commands and the route quantities they come from (a named tuple, made at every
    step: see :class:`~eppo_blocks.commander.potential.ObstacleForce`)."""
    psi: float            # nominal heading (rad, not wrapped)
    vh: float             # altitude-hold vertical speed (m/s, up)
    speed: float          # nominal horizontal speed (m/s)
    along: float          # s on the current segment (m)
    cross_track: float    # e on the current segment (m, positive right)
    goal_distance: float  # horizontal distance to the goal (m)


def altitude_hold(h: float, spray_height: float, k_h: float, vh_up_max: float, vh_down_max: float) -> float:
    """vh_nom = k_h (zd - h), saturated to [-vh_down_max, vh_up_max] ([R6])."""
    return min(max(k_h * (spray_height - h), -vh_down_max), vh_up_max)


def nominal_guidance(segments: Sequence[Segment], k: int, x: float, y: float, h: float, *,
                     cruise_speed: float, spray_height: float, lookahead: float, k_h: float,
                     vh_up_max: float, vh_down_max: float, approach_distance: float) -> Guidance:
    """Line-of-sight guidance on segment k (see the module docstring for the equations)."""
    seg = segments[k]
    s, e = seg.along_cross(x, y)
    goal = segments[-1]
    goal_distance = math.hypot(goal.bx - x, goal.by - y)
    last = k == len(segments) - 1
    if last and s + lookahead >= seg.length:
        psi = math.atan2(goal.by - y, goal.bx - x) if goal_distance > 0.0 else seg.bearing
    else:
        psi = seg.bearing + math.atan(-e / lookahead)
    speed = cruise_speed * min(1.0, goal_distance / approach_distance) if last else cruise_speed
    vh = altitude_hold(h, spray_height, k_h, vh_up_max, vh_down_max)
    return Guidance(psi, vh, speed, s, e, goal_distance)

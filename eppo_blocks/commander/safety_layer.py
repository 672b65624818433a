"""The safety layer of the shipped commander (design.md section 3b [S1]-[S6]); the argument: docs/design.md section 3c.

Switched on by ``safety_layer`` = 1 (scenario method "shipped": the improved field plus this
layer); off, the commander is the paper's field, bit for bit. Four parts, each with its own
parameters in models/safety.toml (:class:`~eppo_blocks.commander.safety_params.SafetyConstants`):

1. **Route layer** [S3] (:mod:`eppo_blocks.commander.route_planner`, once at initialisation): the route
   round the tall obstacles' areas inflated by margin + plan_buffer + plan_time * cruise becomes
   the guidance's waypoints (line-of-sight following of :mod:`eppo_blocks.commander.guidance`, with an
   acceptance circle of plan_buffer round intermediate waypoints; a route waypoint within
   margin + plan_buffer / 2 of a tall area is moved out first). It fixes the pass side of every
   group ([S4]) and flies round U-shaped groups and dense fields.
2. **Reactive field** [S2]: the improved field ([R1]-[R5], [R1b]); a tall obstacle's reach is
   ``reactive_reach`` (the planned route passes beyond most of it) and every repulsion is scaled
   by min(1, d_goal / goal_distance_scale)^2 (Ge & Cui 2000), so that a goal near an obstacle is
   reached. Vd = v_b + F (no [R7] terms: the route fixes the side); u_nom = Vd limited to the
   nominal speed (its magnitude, not only its direction, goes into the filter: a small Vd gives
   a slow command, not an arbitrary heading).
3. **Barrier filter** [S1] (:mod:`eppo_blocks.commander.safety_filter`): the least change of u_nom that
   keeps every psi_i = c_i - margin + tau_lag dc_i/dt decreasing no faster than -alpha psi_i,
   over all obstacles whose barrier could bind (the others provably cannot: skipped, O(N)).
4. **Continuity and speed** [S4][S5]: psi_cmd is the filtered velocity's direction, held when
   that velocity is below 1 mm/s, and rate-limited to min(yaw_rate_max, lateral_accel / speed);
   speed_cmd = the signed speed along the heading that realises u best (u's projection, at
   least min(min_speed, |u|) ahead, backwards at most min_speed), capped so that every heading
   between the measured yaw and psi_cmd meets the barriers; the nominal speed ramps down before
   route corners
   (v^2 <= v_c^2 + 2 decel d, v_c = sqrt(lateral_accel (corner_overshoot + plan_time cruise) / (1 - cos theta)))
   and
   before the goal (v <= min(sqrt(2 goal_decel d), d / approach_time), d the remaining route length),
   both distances taken after the lag (d - ramp_lag |v|). After the goal: heading held, a drift
   beyond goal_radius flown back at most min_speed. At the goal (the capture's last metres and
   after it) side_speed_cmd holds the position across the heading (:meth:`SafetyLayer._side_speed`).
   Where the course lies reversal_angle or more behind the nose the layer turns round: no speed ahead
   until the nose is within align_band of the course (stop, yaw, go), then, on a mission's resume leg,
   side_speed_cmd holds the helicopter on the leg's line (:meth:`SafetyLayer._turning_round`,
   :meth:`SafetyLayer._line_side_speed`; design.md section 3c).
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

from eppo_blocks.frames import wrap_angle
from eppo_blocks.commander.guidance import Segment, advance_segment, make_segments, nominal_guidance
from eppo_blocks.commander.obstacles import CLASS_NONE, CLASS_TALL, SHAPE_CONE, SHAPE_CUBOID, signed_clearance
from eppo_blocks.commander.potential import NO_FORCE, improved_force, traditional_force
from eppo_blocks.commander.route_planner import clear_waypoints, footprint, footprint_clearance, plan_route
from eppo_blocks.commander.spray_logic import nearest_planned_segment, route_indices
from eppo_blocks.commander.safety_filter import (barrier_constraint, clearance_curvature, clearance_gradient, filter_velocity,
                                                 heading_speed_limit)

if TYPE_CHECKING:
    from eppo_blocks.commander.avoidance import AvoidanceCommanderBlock

_HOLD_SPEED = 1e-3    # m/s: below it the filtered velocity has no usable direction; hold the yaw command
_SIDE_BISECTIONS = 12  # the side speed's fraction inside the barriers, to 1/4096 (_side_speed)


def _within_barriers(constraints, psi: float, psi_cmd: float, speed: float, side: float) -> bool:
    """[S1] whether speed e(phi) + side r(phi) meets every half-plane for phi on the arc psi -> psi_cmd:
    it is the speed hypot(speed, side) along phi + atan2(side, speed) (:func:`heading_speed_limit`)."""
    beta = math.atan2(side, speed)
    return math.hypot(speed, side) <= heading_speed_limit(constraints, psi + beta, psi_cmd + beta)


def _at_rest_within_barriers(constraints) -> bool:
    """[S1] whether u = 0 meets every half-plane g . u >= b (every b <= 0: the state is inside each
    barrier's safe set psi_i >= 0 and not closing faster than its lag allowance)."""
    for constraint in constraints:
        if constraint[2] > 0.0:
            return False
    return True


def _bounding_radius(ob) -> float:
    """Radius of a vertical cylinder round the obstacle's area (a lower bound of the clearance)."""
    if ob.shape == SHAPE_CONE:
        return ob.height / math.tan(ob.alpha)
    if ob.shape == SHAPE_CUBOID:
        return 0.5 * math.hypot(ob.width, ob.length)
    return ob.radius


class SafetyLayer:
    """Precomputed route and data of the layer for one commander (see the module docstring)."""

    def __init__(self, block: "AvoidanceCommanderBlock"):
        p = block.params
        s = p.safety_constants()
        self.block, self.s = block, s
        tall = [ob for ob, cls in zip(p.obstacles, block.classes) if cls == CLASS_TALL]
        self.inflation = s.margin + s.plan_buffer + s.plan_time * p.cruise_speed
        footprints = [footprint(ob, p.spray_height, s.plan_altitude_band) for ob in tall]
        route = clear_waypoints(p.route, footprints, s.margin + 0.5 * s.plan_buffer)
        # Fallback inflations for gaps narrower than the full one: without the speed allowance, then
        # the margin plus a quarter of the buffer (the barrier filter holds the margin in any case).
        inflations = (self.inflation, s.margin + s.plan_buffer, s.margin + 0.25 * s.plan_buffer)
        self.plan = plan_route(route, footprints, inflations, int(s.plan_circle_vertices),
                               int(s.plan_corner_vertices), keep_line=bool(s.plan_keep_line))
        self.segments = make_segments(self.plan.waypoints)
        self.route_index = route_indices(route, self.plan.waypoints)     # a mission's resume legs rejoin the plan
        n = len(self.segments)
        self.suffix = [0.0] * (n + 1)                     # remaining route length after segment j's end
        for j in range(n - 1, -1, -1):
            self.suffix[j] = self.suffix[j + 1] + self.segments[j].length
        self.corner_v2 = self._corner_speeds()
        self.bounds = tuple(_bounding_radius(ob) for ob in p.obstacles)
        # ... and round the traditional field's sphere too (a cone's radius max(z0, z0 / tan alpha), [R8])
        self.field_bounds = tuple(max(b, ob.height) if ob.shape == SHAPE_CONE else b
                                  for ob, b in zip(p.obstacles, self.bounds))
        self.low = tuple((ob, footprint(ob, 0.0, 0.0)) for ob, cls in zip(p.obstacles, block.classes)
                         if cls != CLASS_TALL)
        self.margins_low = s.margin + s.plan_buffer
        # Margin per obstacle: never more than half the start's or goal's clearance (else unreachable).
        ends = (p.route[0], p.route[-1])
        self.margins = tuple(min([s.margin] + [0.5 * max(0.0, signed_clearance(ob, e[0], e[1], p.spray_height))
                                               for e in ends]) for ob in p.obstacles)

    def _corner_speeds(self) -> list[float]:
        """Allowed v^2 at the end of each segment: the corner's v_c^2, and what the later corners
        allow after decelerating over the segments between (backward pass); +inf at the goal."""
        s, segs = self.s, self.segments
        # The outward overshoot a corner may cost: corner_overshoot plus the inflation's speed part
        # (plan_time * cruise), which the route keeps from the areas for that purpose.
        allowance = s.corner_overshoot + s.plan_time * self.block.params.cruise_speed
        out = [math.inf] * len(segs)
        for j in range(len(segs) - 2, -1, -1):
            a, b = segs[j], segs[j + 1]
            cos_turn = max(-1.0, min(1.0, a.ux * b.ux + a.uy * b.uy))
            vc2 = math.inf if cos_turn >= 1.0 - 1e-12 else s.lateral_accel * allowance / (1.0 - cos_turn)
            out[j] = min(vc2, out[j + 1] + 2.0 * s.decel * b.length)
        return out

    # -- one evaluation -------------------------------------------------------------------
    def evaluate(self, x, y, h, vx, vy, vh, psi, dt):
        from eppo_blocks.commander.avoidance import Evaluation                      # (circular import at module load)
        block, p, c, s = self.block, self.block.params, self.block.params.field, self.s
        state = block.state
        segs, last = self.segments, len(self.segments) - 1
        k = advance_segment(segs, state.segment, x, y)
        # Acceptance circle: an intermediate waypoint counts as passed within plan_buffer of it, so
        # a waypoint in a notch between areas (where the barriers slow the helicopter) is not orbited.
        while k < last and math.hypot(segs[k].bx - x, segs[k].by - y) <= s.plan_buffer:
            k = advance_segment(segs, k + 1, x, y)
        # A mission's resume leg (design.md section 9): flown as the nominal path, the plan rejoined at its end.
        active = block.spray_logic.active_leg(x, y) if block.spray_logic is not None else None
        if active is not None:
            leg = active[0]
            k = nearest_planned_segment(segs, self.route_index, active[1], leg.bx, leg.by)
            segs = (leg, self.segments[last])
        gd = nominal_guidance(segs, 0 if active else k, x, y, h, cruise_speed=p.cruise_speed, spray_height=p.spray_height,
                              lookahead=block.guidance_lookahead(vx, vy), k_h=c.k_h, vh_up_max=c.vh_up_max, vh_down_max=c.vh_down_max,
                              approach_distance=c.approach_distance)
        reached = state.goal_reached or (k == last and gd.goal_distance <= c.goal_radius)
        speed = math.hypot(vx, vy)
        goal = self.segments[last]
        # [S5] goal capture: on the last leg within the look-ahead of the goal, and after the goal
        capture = reached or (k == last and active is None and goal.length - gd.along <= c.lookahead)
        if capture:
            capture_psi = self._capture_heading(goal, gd)
            dgx, dgy = goal.bx - x, goal.by - y
            # the lag allowance counts the speed towards the goal only: a gust carrying the helicopter
            # away from (or past) the goal must not silence the hold (design.md section 3c)
            closing = max(0.0, (vx * dgx + vy * dgy) / gd.goal_distance) if gd.goal_distance > 0.0 else 0.0
            speed_nom = self._capture_speed(gd.goal_distance, closing)
            bx, by = ((dgx / gd.goal_distance, dgy / gd.goal_distance) if gd.goal_distance > 0.0
                      else (math.cos(capture_psi), math.sin(capture_psi)))
        else:                             # on a resume leg the spray logic ramps the speed down before its end
            speed_nom = p.cruise_speed if active is not None else self._nominal_speed(k, x, y, gd, speed)
            bx, by = math.cos(gd.psi), math.sin(gd.psi)
        # Horizontal distance from each obstacle's axis, once per step: the field's and the barriers'
        # reach tests read it (each was computing it again).
        centre = tuple(math.hypot(x - ob.x, y - ob.y) for ob in p.obstacles)
        forces = self._forces(x, y, h, vx, vy, (-bx, -by), gd.goal_distance, centre)
        clearances = tuple(signed_clearance(ob, x, y, h) for ob in p.obstacles)
        fx = sum(f.fx for f in forces)
        fy = sum(f.fy for f in forces)
        fh = sum(f.fh for f in forces)

        # Reactive layer: Vd = v_b + F, limited to the nominal speed (magnitude kept, [S4]).
        ux, uy = speed_nom * bx + fx, speed_nom * by + fy
        norm = math.hypot(ux, uy)
        if norm > speed_nom:
            ux, uy = (ux * speed_nom / norm, uy * speed_nom / norm) if speed_nom > 0.0 else (0.0, 0.0)
        dist = self.disturbance(state.observer, vx, vy, dt)
        model = self.model_velocity(state.observer, vx, vy, dist, dt) if s.barrier_model else (vx, vy)
        constraints = self.constraints(x, y, h, vx, vy, vh, dist, centre, model)
        ux_nom, uy_nom = ux, uy
        ux, uy, _ = filter_velocity(ux, uy, constraints)
        speed_u = math.hypot(ux, uy)
        # the capture's own heading only while no barrier binds; else the nose follows u as elsewhere
        capture_heading = capture and math.hypot(ux - ux_nom, uy - uy_nom) <= 1e-9

        psi_prev = state.psi_cmd if math.isfinite(state.psi_cmd) else psi
        unstalling = False
        if reached:             # [S5] after the goal the heading is held (a turn in hover drifts in wind)
            target = psi_prev
        elif capture_heading:
            target = self._unstall(goal, gd, x, y, speed, psi_prev, capture_psi)
            unstalling = target != capture_psi
        else:
            target = math.atan2(uy, ux) if speed_u > _HOLD_SPEED else psi_prev
        # [S4] rate limit; without a step length (evaluation at initialisation) the command holds.
        # The rate also scales with |u| / turn_speed: a near-zero filtered velocity (a force that
        # cancels the guidance, a barrier that stops the helicopter) hardly turns the nose; turning in
        # hover is also what upsets the hover most in wind. The capture's line of sight scales alike (a turn
        # in hover re-trims the tail rotor and the airframe-fixed part of the velocity loop's trim, which
        # drifts the helicopter off); only the unstall's turn to a goal abeam, at rest, has the full rate.
        rate = (min(s.yaw_rate_max, s.lateral_accel / max(speed, s.min_speed))
                * min(1.0, max(speed_u, s.turn_speed if unstalling else 0.0) / s.turn_speed) * (dt or 0.0))
        turn = max(-rate, min(rate, wrap_angle(target - psi_prev)))
        psi_cmd = wrap_angle(psi_prev + turn)

        side_speed_cmd = 0.0
        turning, turn_leg = False, -2
        if capture_heading or reached:
            # at rest after the goal the hold makes up the estimate both ways: no braking left to misjudge
            holding = reached and speed < s.turn_speed
            speed_cmd = self._capture_speed_along_heading(ux, uy, psi, psi_cmd, constraints, dist, holding)
            if reached or gd.goal_distance <= s.capture_lookahead:     # the line of sight steers before
                side_speed_cmd = self._side_speed(goal, x, y, psi, psi_cmd, speed_cmd, constraints, dist)
        else:
            speed_cmd = self._speed_along_heading(ux, uy, speed_u, psi, psi_cmd, constraints)
            turning = self._turning_round(state.turning, target, psi)
            # [S4] stop, yaw, go: no speed ahead until the nose is on the course, where standing still
            # meets every barrier ([S1] first: closing on an area, u = 0 may be outside a half-plane,
            # g.u >= b > 0, and the barrier's own speed along the heading is kept)
            if turning and _at_rest_within_barriers(constraints):
                speed_cmd = min(speed_cmd, 0.0)
            leg_id = -1 if active is not None else k
            turn_leg = leg_id if turning or state.turn_leg == leg_id else -2
            if turn_leg == -1 and not turning and s.reversal_side_hold:     # [S5] then held on the resume leg's line
                side_speed_cmd = self._line_side_speed(segs[0], x, y, psi, psi_cmd, speed_cmd, constraints, dist)
        vh_cmd = min(max(max(gd.vh + fh, self._climb(x, y, h, vx, vy)), -c.vh_down_max), c.vh_up_max)

        dominant = -1
        for i, f in enumerate(forces):
            if f.acting and (dominant < 0 or f.magnitude > forces[dominant].magnitude):
                dominant = i
        clearance = min(clearances) if clearances else math.inf
        outputs = {
            "psi_cmd": psi_cmd, "vh_cmd": vh_cmd, "speed_cmd": speed_cmd, "side_speed_cmd": side_speed_cmd,
            "spray_cmd": 0.0 if reached else 1.0,
            "dominant_index": dominant,
            "dominant_class": block.classes[dominant] if dominant >= 0 else CLASS_NONE,
            "clearance": clearance, "violation": int(clearance < 0.0), "force_x": fx, "force_y": fy,
            "force_h": fh, "goal_distance": gd.goal_distance, "goal_reached": int(reached), "segment": k,
            "cross_track": gd.cross_track,
        }
        # the observer's memory: this step's measured velocity, the velocity realised by the command
        # (speed_cmd along the heading, side_speed_cmd across it), the estimate, the barriers' model
        # state and the filtered command that drives it (model_velocity)
        cx, cy = speed_cmd * math.cos(psi), speed_cmd * math.sin(psi)
        if side_speed_cmd != 0.0:
            cx, cy = cx - side_speed_cmd * math.sin(psi), cy + side_speed_cmd * math.cos(psi)
        observer = (vx, vy, cx, cy) + dist + model + (ux, uy) if dt is not None else state.observer
        new_state = replace(state, segment=k, goal_reached=reached, side=0,
                            psi_cmd=psi_cmd if dt is not None else state.psi_cmd, observer=observer,
                            turning=turning if dt is not None else state.turning,
                            turn_leg=turn_leg if dt is not None else state.turn_leg)
        return Evaluation(outputs, new_state, gd, forces, clearances)

    def _turning_round(self, turning: bool, course: float, psi: float) -> bool:
        """[S4] whether the layer is turning round (design.md section 3c): from the step at which the course
        it steers for (u's direction) lies at least reversal_angle from the measured yaw (a route that
        reverses: a breakpoint's return leg, the way forwards after it, a planned pocket) until the nose is
        within align_band of the course. Meanwhile the speed ahead is held at 0 (braking backwards is
        kept): the nose turns in place, as a multirotor's stop-and-turn waypoint mode turns (stop, yaw,
        go), instead of accelerating along a nose still short of the new leg, which charges the
        controller's earth-frame velocity integral across the leg (design.md section 9)."""
        s = self.s
        error = abs(wrap_angle(course - psi))
        return (turning or error >= s.reversal_angle) and error > s.align_band

    def _line_side_speed(self, seg, x, y, psi, psi_cmd, speed_cmd, constraints, dist) -> float:
        """[S5] side speed that holds the helicopter on the line of ``seg`` (a resume leg) after a turn round:
        the goal hold of :meth:`_side_speed` aimed at the foot of the perpendicular from H on the line,
        F = H - e n (e the cross-track error, n = (-u_y, u_x) the line's right normal),

            w = sat((F - H) . r(psi_cmd) / side_hold_time - tau_lag d_hat . r(psi_cmd), side_speed_max),

        ~ -e / side_hold_time along the line: a proportional position-to-velocity loop across the line (as
        ArduPilot's AC_PosControl), the line of sight steering along it; cut to the barriers by the same
        bisection. 0 where the compensation would reverse the position term (w (F - H) . r < 0): just after
        the turn in place the estimate d_hat still holds the turn's own residual (the lag model does not
        model the yaw), and a side speed away from the line is never what the hold is for (design.md 3c)."""
        _, e = seg.along_cross(x, y)
        fx, fy = x + e * seg.uy, y - e * seg.ux
        foot = Segment(fx, fy, fx, fy, 0.0, seg.ux, seg.uy, seg.bearing)     # the aim point (_side_speed reads bx, by)
        w = self._side_speed(foot, x, y, psi, psi_cmd, speed_cmd, constraints, dist)
        towards = -math.sin(psi_cmd) * (fx - x) + math.cos(psi_cmd) * (fy - y)
        return 0.0 if w * towards < 0.0 else w

    def _capture_heading(self, goal, gd) -> float:
        """[S5] heading of the goal capture: line of sight to the last leg's line beyond the goal,
        psi = bearing + atan(-e / L), L = max(capture_lookahead, min(lookahead, d_along)) (d_along the
        distance left along the leg). Unlike the bearing of the goal it stays defined at the goal
        (|atan(e / L)| <= atan(e / capture_lookahead)): the nose does not swing round a goal it nearly
        reached, and after the goal it is held along the leg."""
        c, s = self.block.params.field, self.s
        look = max(s.capture_lookahead, min(c.lookahead, goal.length - gd.along))
        return goal.bearing + math.atan(-gd.cross_track / look)

    def _unstall(self, goal, gd, x, y, speed, psi_prev, capture_psi) -> float:
        """[S2][S5] the capture's heading, unless the helicopter has come almost to rest (below
        turn_speed) with a cross-track error |e| beyond the goal radius and the goal more abeam than
        along the leg (|d_along| < |e|): the line of sight closes e only while moving along the leg, so
        the nose turns to the goal's bearing or its reverse, whichever is nearer (at most 90 deg), and
        the signed speed along the axis flies it in; within the radius the capture's heading returns."""
        c, s = self.block.params.field, self.s
        e, d_along = gd.cross_track, goal.length - gd.along
        if speed >= 0.2 * s.turn_speed or abs(e) <= c.goal_radius or abs(d_along) >= abs(e):
            return capture_psi
        bearing = math.atan2(goal.by - y, goal.bx - x)
        off = wrap_angle(bearing - psi_prev)
        return bearing if abs(off) <= 0.5 * math.pi else wrap_angle(bearing + math.pi)

    def _capture_speed(self, goal_distance: float, speed: float) -> float:
        """[S5] magnitude of the capture velocity towards the goal: min(cruise, sqrt(2 goal_decel (d - ramp_lag |v|)),
        d / approach_time), d the distance to the goal: a proportional position hold (gain
        1 / approach_time) within the braking ramp, with no least speed (it is 0 at the goal)."""
        s = self.s
        braking = math.sqrt(2.0 * s.goal_decel * max(0.0, goal_distance - s.ramp_lag * speed))
        return min(self.block.params.cruise_speed, braking, goal_distance / s.approach_time)

    def _capture_speed_along_heading(self, ux, uy, psi, psi_cmd, constraints, dist, holding=False) -> float:
        """[S5] the signed speed along the heading of the capture: u's projection on the heading,
        less the disturbance estimate's part along it times tau_lag (the compensation of a
        disturbance observer: commanding u - tau_lag d makes the lag model v' = (u - v) / tau_lag + d
        follow u; design.md section 3c), forwards or backwards (no turn round in hover), inside the
        barriers for every heading the nose sweeps (forwards) or the reversed arc (backwards).
        While braking only a push that carries the helicopter on is made up (the lag model is slower
        than the loop, so its braking part would ask for more speed); ``holding`` (at rest after the
        goal, below turn_speed) makes up the estimate both ways, as across the heading (_side_speed)."""
        ex, ey = math.cos(psi), math.sin(psi)
        cap = self.block.params.cruise_speed
        along = ux * ex + uy * ey
        push = dist[0] * ex + dist[1] * ey          # the estimate's part along the heading, towards u's sense
        if holding or along * push > 0.0:           # braking, only a push that carries on (past the goal)
            along -= self.s.tau_lag * push
        along = max(-cap, min(cap, along))
        if along >= 0.0:
            return min(along, heading_speed_limit(constraints, psi, psi_cmd))
        return -min(-along, heading_speed_limit(constraints, psi + math.pi, psi_cmd + math.pi))

    def _side_speed(self, goal, x, y, psi, psi_cmd, speed_cmd, constraints, dist) -> float:
        """[S5] position hold across the heading at the goal (design.md section 3c): the goal's offset to
        the right of the commanded heading over side_hold_time, less the disturbance estimate's part
        across the heading times tau_lag (the observer's compensation, as along the heading, but both
        ways: across the heading there is no braking for the lag model to misjudge), limited to
        side_speed_max,

            w = sat(((goal - p) . r(psi_cmd)) / side_hold_time - tau_lag d_hat . r(psi_cmd), side_speed_max),
            r(psi) = (-sin psi, cos psi).

        It acts within capture_lookahead of the goal and after the goal (the caller's test): farther out
        the capture's heading points at the goal (the line of sight's look-ahead is the distance left) and
        flies a lateral offset out; closer, braking and at rest with the heading held, it no longer can. [S1] The realised velocity speed_cmd e(phi) + w r(phi), phi anywhere on the
        arc between the measured yaw and psi_cmd, is a speed m = hypot(speed_cmd, w) along phi + beta,
        beta = atan2(w, speed_cmd): w is cut (bisection on its fraction) until m is within the barriers'
        limit on that arc (:func:`heading_speed_limit`), which speed_cmd alone already meets, so the side
        speed never relaxes a barrier."""
        s = self.s
        if s.side_speed_max <= 0.0:
            return 0.0
        right = -math.sin(psi_cmd) * (goal.bx - x) + math.cos(psi_cmd) * (goal.by - y)
        push = -math.sin(psi_cmd) * dist[0] + math.cos(psi_cmd) * dist[1]      # the estimate's part across
        w = max(-s.side_speed_max, min(s.side_speed_max, right / s.side_hold_time - s.tau_lag * push))
        if w == 0.0 or not constraints or _within_barriers(constraints, psi, psi_cmd, speed_cmd, w):
            return w
        lo, hi = 0.0, 1.0
        for _ in range(_SIDE_BISECTIONS):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if _within_barriers(constraints, psi, psi_cmd, speed_cmd, mid * w) else (lo, mid)
        return lo * w

    def _speed_along_heading(self, ux, uy, speed_u, psi, psi_cmd, constraints) -> float:
        """[S1][S4] the signed speed along the heading that realises u best: u's projection on the
        heading (at least min(min_speed, |u|) while u is ahead; backwards at most min_speed when u points
        behind), kept inside the barriers for every heading the nose sweeps on its way to psi_cmd
        (forwards) or for the reversed arc (backwards): a helicopter pushed into a barrier backs off
        without first turning round."""
        along = ux * math.cos(psi) + uy * math.sin(psi)
        if along >= 0.0:
            forward = max(min(self.s.min_speed, speed_u), along)
            return min(forward, heading_speed_limit(constraints, psi, psi_cmd))
        back = heading_speed_limit(constraints, psi + math.pi, psi_cmd + math.pi)
        return -min(-along, self.s.min_speed, back)

    def _climb(self, x: float, y: float, h: float, vx: float, vy: float) -> float:
        """[S5] speed-aware climb over low obstacles: vh_up_max min(1, (top - h) / apex_margin), top = z0 +
        apex_margin + margin,
        for every low obstacle whose footprint is nearer than the distance flown while climbing there."""
        c, s = self.block.params.field, self.s
        speed = math.hypot(vx, vy)
        vh = -math.inf
        for ob, fp in self.low:
            top = ob.height + c.apex_margin + s.margin      # clear of the barrier's margin, too
            if top <= h:
                continue
            reach = self.margins_low + speed * ((top - h) / c.vh_up_max + s.tau_lag)
            if footprint_clearance(fp, x, y) <= reach:      # full climb rate up to the top, then linear
                vh = max(vh, c.vh_up_max * min(1.0, (top - h) / c.apex_margin))
        return vh

    def _nominal_speed(self, k: int, x: float, y: float, gd, speed: float) -> float:
        """[S5] cruise, ramped down before the next corners and before the goal (module docstring).

        The distances are those left after the lag: d - ramp_lag * |v| (the velocity follows the
        ramp about ramp_lag late), so that a helicopter faster than the ramp brakes harder."""
        s, seg = self.s, self.segments[k]
        lag = s.ramp_lag * speed
        remaining = max(0.0, math.hypot(seg.bx - x, seg.by - y) + self.suffix[k + 1] - lag)
        corner = math.sqrt(self.corner_v2[k] + 2.0 * s.decel * max(0.0, seg.length - gd.along - lag))
        v = min(self.block.params.cruise_speed, corner, math.sqrt(2.0 * s.goal_decel * remaining),
                remaining / s.approach_time)
        return max(v, s.min_speed)

    def _forces(self, x, y, h, vx, vy, fallback, goal_distance, centre=None):
        """[S2] the improved (or traditional) field with the layer's reach and goal-aware scaling;
        ``centre``: each obstacle's horizontal distance from H (computed here if not given)."""
        block, c, s = self.block, self.block.params.field, self.s
        scale = min(1.0, goal_distance / s.goal_distance_scale) ** 2
        obstacles = block.params.obstacles
        if centre is None:
            centre = tuple(math.hypot(x - ob.x, y - ob.y) for ob in obstacles)
        out = []
        for ob, cls, bound, r in zip(obstacles, block.classes, self.field_bounds, centre):
            reach = min(c.rho0, s.reactive_reach) if cls == CLASS_TALL else c.rho0
            if r - bound > reach:                                    # beyond its reach whatever the shape
                out.append(NO_FORCE)
                continue
            if block.params.method == 0:
                f = improved_force(ob, cls, x, y, h, vx, vy, c.g, c.n, reach, c.V_ref, fallback,
                                   apex_margin=c.apex_margin)
            else:
                f = traditional_force(ob, x, y, h, c.g, c.n, reach, fallback)
            if f.acting and scale < 1.0:
                f = type(f)(True, f.fx * scale, f.fy * scale, f.fh * scale, f.magnitude * scale, f.ux, f.uy,
                            f.horizontal * scale)
            out.append(f)
        return tuple(out)

    def disturbance(self, memory, vx, vy, dt) -> tuple[float, float]:
        """[S1][S5] disturbance observer of the lag model v' = (u - v) / tau_lag + d (design.md section 3c).

        The residual r = (v_k - v_{k-1}) / dt - (u_{k-1} - v_{k-1}) / tau_lag (u_{k-1} the velocity the
        last command asked for: u_k = speed_cmd_k e(psi_k) + side_speed_cmd_k r(psi_k), e(psi) = (cos psi,
        sin psi), r(psi) = (-sin psi, cos psi), psi the measured yaw) is what the model misses: wind acting
        while the velocity loop's integral re-settles (after a turn, a speed change), model mismatch.
        d_k = d_{k-1} + dt / (observer_time + dt) (r - d_{k-1}) (a first-order low-pass, backward Euler:
        a disturbance observer, Ohishi et al. 1987, Chen et al. 2016). (0, 0) before the first step or
        without a step length."""
        vx0, vy0, ux0, uy0, dx0, dy0 = memory[:6]
        if not dt or not math.isfinite(vx0):
            return (0.0, 0.0)
        tau, T = self.s.tau_lag, self.s.observer_time
        if not math.isfinite(dx0):
            dx0 = dy0 = 0.0
        if tau > 0.0:
            rx = (vx - vx0) / dt - (ux0 - vx0) / tau
            ry = (vy - vy0) / dt - (uy0 - vy0) / tau
        else:                                   # no lag model: nothing to estimate against
            rx = ry = 0.0
        k = dt / (T + dt)
        return (dx0 + k * (rx - dx0), dy0 + k * (ry - dy0))

    def model_velocity(self, memory, vx, vy, dist, dt) -> tuple[float, float]:
        """[S1] the commander's model state of the lag model (``barrier_model`` = 1, design.md section 3c):
        v_hat' = (u_{k-1} - v_hat) / tau_lag + d_hat, u_{k-1} the barrier filter's last output (held over
        the step), d_hat this step's disturbance estimate, integrated exactly over the step (zero-order
        hold): v_hat_k = w + (v_hat_{k-1} - w) exp(-dt / tau_lag), w = u_{k-1} + tau_lag d_hat. Driven by the
        filter's command, not by the measured velocity, so that the barriers do not feed the measured
        velocity back (round the nose's lag). The measured velocity before the first step or with
        tau_lag = 0 (no lag model); without a step length the state is held."""
        tau = self.s.tau_lag
        have = len(memory) >= 10 and math.isfinite(memory[6]) and math.isfinite(memory[8])
        if not have or tau <= 0.0:
            return (vx, vy)
        if not dt:
            return (memory[6], memory[7])
        decay = math.exp(-dt / tau)
        wx, wy = memory[8] + tau * dist[0], memory[9] + tau * dist[1]
        return (wx + (memory[6] - wx) * decay, wy + (memory[7] - wy) * decay)

    def constraints(self, x, y, h, vx, vy, vh, dist=(0.0, 0.0), centre=None, model=None):
        """The barrier half-planes of the obstacles whose barrier can bind (module docstring), with the
        disturbance estimate's push towards each area added (design.md section 3c: robust barrier).
        ``centre``: each obstacle's horizontal distance from H (computed here if not given). ``model``: the
        horizontal velocity the lag allowance is written on (:meth:`model_velocity`; None: the measured
        one), the curvature term then the cross term v . Hess c . v_hat."""
        p, s = self.block.params, self.s
        if centre is None:
            centre = tuple(math.hypot(x - ob.x, y - ob.y) for ob in p.obstacles)
        mx, my = model if model is not None else (vx, vy)
        cross = mx != vx or my != vy
        speed = math.sqrt(max(vx * vx + vy * vy, mx * mx + my * my) + vh * vh)
        push = s.tau_lag * math.hypot(dist[0], dist[1])
        u_cap = p.cruise_speed
        out = []
        for ob, bound, margin, r in zip(p.obstacles, self.bounds, self.margins, centre):
            lower = r - bound
            # b_i <= -alpha (c - margin - tau |v|) + |vh| + tau |d| <= -u_cap: no |u| <= u_cap can violate it.
            if s.alpha * (lower - margin - s.tau_lag * speed) - abs(vh) - push >= u_cap:
                continue
            cl, gx, gy, gz = clearance_gradient(ob, x, y, h)
            # the curvature term of d psi/dt (a tangential pass at speed; design.md section 3c), if switched on
            if cross:           # model form: v . Hess c . v_hat (its lower bound where not computed, switch off)
                kappa = clearance_curvature(ob, x, y, h, vx, vy, mx, my)
                if not s.barrier_curvature:
                    kappa = min(kappa, 0.0)
            else:
                kappa = clearance_curvature(ob, x, y, h, vx, vy) if s.barrier_curvature else 0.0
            _, (cx, cy, b) = barrier_constraint(cl, gx, gy, gz, mx, my, vh, margin, s.tau_lag, s.alpha, kappa)
            # d psi/dt >= g . u + tau g . d: a disturbance towards the area (g . d < 0) is made up by u;
            # one away from it is not counted on (the estimate lags).
            out.append((cx, cy, b + s.tau_lag * max(0.0, -(cx * dist[0] + cy * dist[1]))))
        return out

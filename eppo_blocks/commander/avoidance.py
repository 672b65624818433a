"""Avoidance-command generator: nominal guidance plus a repulsive field (design.md section 3).

:class:`AvoidanceCommanderBlock` turns the helicopter's measured position and velocity
into the outer-loop commands psi_cmd, vh_cmd and speed_cmd (and the spray command). The
AvoidanceCommander FMU and the orchestrator's in-process engine both call it; one
:meth:`~AvoidanceCommanderBlock.step` is one co-simulation step, computed from the
measurements at the step's start.

Commands ([R6], the paper's "velocity change" form Vd = V + F)::

    Vd_xy   = v_b + F + T + P               F = sum of the horizontal forces that act
    psi_cmd = atan2(Vd_y, Vd_x)             (psi_nom when no horizontal force acts), wrapped to [-pi, pi)
    vh_cmd  = sat(vh_nom + sum_i F_h,i, -vh_down_max, vh_up_max)
    speed_cmd = nominal speed (cruise; slowing to 0 at the goal), 0 once the goal is reached
    side_speed_cmd = 0 (the side speed across the heading is the safety layer's position hold at
                     the goal, design.md section 3c; the paper's fields never command one)

with psi_nom, vh_nom and the nominal speed from :mod:`eppo_blocks.commander.guidance`, and T, P the
[R7] terms below. Which forces act where: improved field, tall obstacles horizontally and
low ones vertically, scaled by [R1b] so that the climb stops ``apex_margin`` above the top;
traditional field [R8], every sphere's full 3-D force (:mod:`eppo_blocks.commander.potential`).

**[R6] base velocity (a deliberate deviation from the specification's "v_xy measured").** V in Vd = V + F
is the *nominal* guidance velocity v_b = speed_nom b, b = (cos psi_nom, sin psi_nom), not the
measured one. With the measured velocity, a vehicle that follows psi_cmd turns by
atan(F_perp/|v|) in every communication step, so the path depends on the step size, the
heading relaxes onto the force (flight straight away from the obstacle) and nothing inside
the reach restores the spray line: the same reason the specification (docs/design.md) gives for using vh_nom, not the
measured vh, in the vertical command. With v_b, psi_cmd is a function of the measurements
and the state below, and after the avoidance the line-of-sight term brings the helicopter
back to its spray line. The closing speed of [R3] uses the measured velocity by default
(``V_source`` = 1, the specification's literal reading: in the closed loop it damps the approach to a wall);
``V_source`` = 0 selects v_b (see :class:`~eppo_blocks.commander.params.FieldConstants`).

**[R7] symmetry breaking and local minima (beyond the paper).** A head-on approach (force
anti-parallel to v_b: obstacle 1 of the paper stands on the straight route) leaves Vd on the
line of flight, and where |F| > |v_b| the heading would flip by pi: a stall with heading
dither. Overlapping fields can likewise cancel sideways in front of a gap. With N = F/|F|,
the tangent T_N = side (N_y, -N_x) and the head-on weight W = max(0, -b . N) (1 head-on,
0 once the repulsion is abeam or behind)::

    T = k_t W |F| T_N                                             tangential term
    P = max(0, W min(progress_speed, |F|) - (v_b + F + T) . T_N) T_N    least progress

**No stall anywhere**: where W > 0, Vd . T_N >= W min(progress_speed, |F|) > 0; where W = 0,
Vd . N = v_b . N + |F| >= |F| > 0; so Vd never vanishes while a force acts. **Side rule**
(side = +1 passes the obstacles on their right, i.e. keeps them on the helicopter's left):
the side is chosen once, when a horizontal field starts acting (none acted at the previous
step), and kept until none acts. It is the side of the line of flight (through the
force-weighted centre of the obstacles that act, along b) on which H lies, if H is more
than ``tie_band`` off it; otherwise towards the next waypoint (the side the route turns to
after the current segment); otherwise ``default_side``. Overlapping fields are thus treated
as one group and passed on one side: in a symmetric gap the forces cancel sideways, the
summed force points back, T pushes the helicopter to the chosen side and round the group.
The price: a gap narrower than the fields' overlap (about 2 rho0 between the minimum safety
areas) is flown round, not through. The state is (segment index, goal reached, side); its
update is idempotent (stepping twice with the same measurements equals stepping once).

Outputs besides the commands: the dominant obstacle (largest force magnitude among those
acting; lowest index on ties; -1 if none) and its class (0 none, 1 low, 2 tall), the
clearance (signed distance to the nearest minimum safety area, +inf without obstacles),
the violation flag (clearance < 0), the summed repulsive force (without the [R7] term),
the goal distance and flag, the segment index and the cross-track error.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Mapping, Sequence

from eppo_blocks.commander.params import METHOD_IMPROVED, CommanderParams, validate_commander
from eppo_blocks.frames import wrap_angle
from eppo_blocks.commander.guidance import Guidance, advance_segment, cross, make_segments, nominal_guidance
from eppo_blocks.inputs import checked_inputs
from eppo_blocks.commander.obstacles import CLASS_NONE, CLASS_TALL, classify, signed_clearance
from eppo_blocks.commander.potential import ObstacleForce, improved_force, traditional_force

INPUT_NAMES = ("x", "y", "h", "vx", "vy", "vh", "psi")
OUTPUT_NAMES = ("psi_cmd", "vh_cmd", "speed_cmd", "side_speed_cmd", "spray_cmd", "dominant_index", "dominant_class", "clearance",
                "violation", "force_x", "force_y", "force_h", "goal_distance", "goal_reached", "segment",
                "cross_track")
INTEGER_OUTPUTS = frozenset({"dominant_index", "dominant_class", "violation", "goal_reached", "segment"})
SIDE_RIGHT, SIDE_LEFT, SIDE_NONE = 1, -1, 0
V_SOURCE_NOMINAL, V_SOURCE_MEASURED = 0, 1


class CommanderInputError(ValueError):
    """A measurement given to the commander is not a finite number."""


@dataclass(frozen=True)
class CommanderState:
    """Internal state: route segment index, goal reached (sticky), committed [R7] side, and the
    safety layer's last yaw command (rad; NaN before its first step; unused with the layer off) and
    its disturbance observer's memory (design.md section 3c: the last measured and commanded
    horizontal velocities, m/s, and the disturbance estimate, m/s2; NaN before the first step), and
    whether it is turning round (the speed hold of a reversal, design.md section 3c) and the leg the last
    turn round was onto (-2 none, -1 a mission's resume leg, else the planned segment)."""
    segment: int = 0
    goal_reached: bool = False
    side: int = SIDE_NONE
    psi_cmd: float = math.nan
    observer: tuple = (math.nan,) * 6     # (vx, vy, ux, uy, dx, dy)
    turning: bool = False
    turn_leg: int = -2

    def as_dict(self) -> dict:
        return {"segment": self.segment, "goal_reached": self.goal_reached, "side": self.side,
                "psi_cmd": self.psi_cmd, "observer": list(self.observer), "turning": self.turning,
                "turn_leg": self.turn_leg}

    @classmethod
    def from_dict(cls, state: Mapping) -> "CommanderState":
        return cls(int(state["segment"]), bool(state["goal_reached"]), int(state["side"]),
                   float(state.get("psi_cmd", math.nan)),
                   tuple(float(v) for v in state.get("observer", (math.nan,) * 6)),
                   bool(state.get("turning", False)), int(state.get("turn_leg", -2)))


@dataclass(frozen=True)
class Evaluation:
    """One evaluation: the outputs, the state they lead to and the per-obstacle details."""
    outputs: dict
    state: CommanderState
    guidance: Guidance
    forces: tuple[ObstacleForce, ...]
    clearances: tuple[float, ...]


def measurements_tuple(measurements: Mapping[str, float] | Sequence[float]) -> tuple[float, ...]:
    """(x, y, h, vx, vy, vh, psi) from a mapping by name or a sequence in INPUT_NAMES order.

    Raises :class:`CommanderInputError` naming the first missing or non-finite input."""
    return tuple(checked_inputs(measurements, INPUT_NAMES, "commander", CommanderInputError))


class AvoidanceCommanderBlock:
    """The avoidance-command generator of design.md section 3 (see the module docstring)."""

    def __init__(self, params: CommanderParams, origin: str = "commander parameters"):
        validate_commander(params, origin)
        self.params = params
        self.segments = make_segments(params.route)
        c = params.field
        self.classes = tuple(classify(ob, c.kL, params.spray_height) for ob in params.obstacles)
        self.state = CommanderState()
        self.spray_logic = None
        if params.spray_logic is not None:            # design.md section 9: the mission's nozzle logic
            from eppo_blocks.commander.spray_logic import SprayLogic
            # its resume legs keep clear of the obstacles (flown by the paper's fields and the safety layer)
            self.spray_logic = SprayLogic(params.route, params.cruise_speed, params.spray_logic,
                                          obstacles=params.obstacles,
                                          field_reach=0.0 if params.safety_layer else c.rho0)
        self.safety_layer = None
        if params.safety_layer:                       # design.md section 3b: the shipped commander's layer
            from eppo_blocks.commander.safety_layer import SafetyLayer
            self.safety_layer = SafetyLayer(self)

    # -- state (for FMU get/set state) ------------------------------------------------------
    def reset(self) -> None:
        self.state = CommanderState()
        if self.spray_logic is not None:
            self.spray_logic.reset()

    def get_state(self) -> dict:
        """JSON-serialisable internal state."""
        state = self.state.as_dict()
        if self.spray_logic is not None:
            state["spray_logic"] = self.spray_logic.get_state()
        return state

    def set_state(self, state: Mapping) -> None:
        self.state = CommanderState.from_dict(state)
        if self.spray_logic is not None and "spray_logic" in state:
            self.spray_logic.set_state(state["spray_logic"])

    # -- evaluation -------------------------------------------------------------------------
    def step(self, measurements: Mapping[str, float] | Sequence[float], dt: float | None = None) -> dict:
        """Update the state from the measurements at the step's start and return the outputs.

        ``dt`` (s) is the step's length; only the safety layer uses it (its yaw-rate limit)."""
        result = self.evaluate_detail(measurements, dt)
        self.state = result.state
        if self.spray_logic is not None:
            self._spray(result.outputs, measurements, update=True)
        return result.outputs

    def evaluate(self, measurements: Mapping[str, float] | Sequence[float]) -> dict:
        """The outputs :meth:`step` would return, without changing the state."""
        outputs = self.evaluate_detail(measurements).outputs
        if self.spray_logic is not None:
            self._spray(outputs, measurements, update=False)
        return outputs

    def guidance_lookahead(self, vx: float, vy: float) -> float:
        """The line-of-sight look-ahead: the field constant, or a mission's speed-scheduled one (design.md 9)."""
        lookahead = self.params.field.lookahead
        return lookahead if self.spray_logic is None else self.spray_logic.lookahead(vx, vy, lookahead)

    def _spray(self, outputs: dict, measurements, update: bool) -> None:
        """design.md section 9: the mission's nozzle command replaces "1 on the route"."""
        x, y, _h, vx, vy, _vh, _psi = measurements_tuple(measurements)
        outputs["speed_cmd"] = min(outputs["speed_cmd"], self.spray_logic.speed_limit(x, y, vx, vy))
        outputs["spray_cmd"] = self.spray_logic.command(x, y, vx, vy, bool(outputs["goal_reached"]), update)

    def evaluate_detail(self, measurements: Mapping[str, float] | Sequence[float],
                        dt: float | None = None) -> Evaluation:
        """Outputs, next state, guidance and per-obstacle forces and clearances."""
        x, y, h, vx, vy, _vh, _psi = measurements_tuple(measurements)
        if self.safety_layer is not None:
            return self.safety_layer.evaluate(x, y, h, vx, vy, _vh, _psi, dt)
        p, c, state = self.params, self.params.field, self.state
        last = len(self.segments) - 1
        active = self.spray_logic.active_leg(x, y) if self.spray_logic is not None else None
        leg = None if active is None else active[0]
        if leg is None:
            k = advance_segment(self.segments, state.segment, x, y)
            route = self.segments
        else:                   # a mission's resume leg (design.md section 9): the leg, the route's index held
            k, route = active[1], (leg, self.segments[last])
        gd = nominal_guidance(route, k if leg is None else 0, x, y, h, cruise_speed=p.cruise_speed,
                              spray_height=p.spray_height, lookahead=self.guidance_lookahead(vx, vy), k_h=c.k_h,
                              vh_up_max=c.vh_up_max, vh_down_max=c.vh_down_max, approach_distance=c.approach_distance)
        reached = state.goal_reached or (k == last and gd.goal_distance <= c.goal_radius)
        bx, by = math.cos(gd.psi), math.sin(gd.psi)
        if self.params.field.V_source == V_SOURCE_NOMINAL:
            vx, vy = gd.speed * bx, gd.speed * by
        forces = self._forces(x, y, h, vx, vy, (-bx, -by))
        clearances = tuple(signed_clearance(ob, x, y, h) for ob in p.obstacles)

        horizontal = [i for i, f in enumerate(forces) if f.acting and self._acts_horizontally(i)]
        side = SIDE_NONE
        if horizontal:
            side = state.side if state.side != SIDE_NONE else self._choose_side(horizontal, forces, k, x, y, bx, by)
        fx = sum(f.fx for f in forces)
        fy = sum(f.fy for f in forces)
        fh = sum(f.fh for f in forces)

        if reached:
            psi_cmd = self.segments[last].bearing
        elif horizontal:
            hx = sum(forces[i].fx for i in horizontal)
            hy = sum(forces[i].fy for i in horizontal)
            vdx, vdy = self._steering(hx, hy, bx, by, gd.speed, side)
            psi_cmd = math.atan2(vdy, vdx) if (vdx != 0.0 or vdy != 0.0) else gd.psi
        else:
            psi_cmd = gd.psi
        vh_cmd = min(max(gd.vh + fh, -c.vh_down_max), c.vh_up_max)

        dominant = -1
        for i, f in enumerate(forces):
            if f.acting and (dominant < 0 or f.magnitude > forces[dominant].magnitude):
                dominant = i
        clearance = min(clearances) if clearances else math.inf
        outputs = {
            "psi_cmd": wrap_angle(psi_cmd), "vh_cmd": vh_cmd, "speed_cmd": 0.0 if reached else gd.speed,
            "side_speed_cmd": 0.0,                        # the paper's fields command no side speed
            "spray_cmd": 0.0 if reached else 1.0, "dominant_index": dominant,
            "dominant_class": self.classes[dominant] if dominant >= 0 else CLASS_NONE,
            "clearance": clearance, "violation": int(clearance < 0.0), "force_x": fx, "force_y": fy,
            "force_h": fh, "goal_distance": gd.goal_distance, "goal_reached": int(reached), "segment": k,
            "cross_track": gd.cross_track,
        }
        new_state = replace(state, segment=k, goal_reached=reached, side=side)
        return Evaluation(outputs, new_state, gd, forces, clearances)

    # -- pieces -----------------------------------------------------------------------------
    def _acts_horizontally(self, i: int) -> bool:
        return self.params.method != METHOD_IMPROVED or self.classes[i] == CLASS_TALL

    def _forces(self, x: float, y: float, h: float, vx: float, vy: float,
                fallback: tuple[float, float]) -> tuple[ObstacleForce, ...]:
        c = self.params.field
        if self.params.method == METHOD_IMPROVED:
            return tuple(improved_force(ob, cls, x, y, h, vx, vy, c.g, c.n, c.rho0, c.V_ref, fallback,
                                        apex_margin=c.apex_margin)
                         for ob, cls in zip(self.params.obstacles, self.classes))
        return tuple(traditional_force(ob, x, y, h, c.g, c.n, c.rho0, fallback) for ob in self.params.obstacles)

    def _choose_side(self, horizontal: list[int], forces: Sequence[ObstacleForce], k: int, x: float, y: float,
                     bx: float, by: float) -> int:
        """[R7] side rule (module docstring): the side of the group's line of flight on which H
        lies, else towards the next waypoint, else ``default_side``."""
        weight = sum(forces[i].horizontal for i in horizontal)
        obstacles = self.params.obstacles
        cx = sum(forces[i].horizontal * obstacles[i].x for i in horizontal) / weight
        cy = sum(forces[i].horizontal * obstacles[i].y for i in horizontal) / weight
        offset = cross(bx, by, x - cx, y - cy)      # lateral offset of H from the group's line of flight
        band = self.params.field.tie_band
        if offset > band:
            return SIDE_RIGHT
        if offset < -band:
            return SIDE_LEFT
        if k + 1 < len(self.segments):
            seg, nxt = self.segments[k], self.segments[k + 1]
            turn = cross(seg.ux, seg.uy, nxt.ux, nxt.uy)
            if turn != 0.0:
                return SIDE_RIGHT if turn > 0.0 else SIDE_LEFT
        return int(self.params.field.default_side)

    def _steering(self, fx: float, fy: float, bx: float, by: float, speed_b: float, side: int
                  ) -> tuple[float, float]:
        """[R7] Vd_xy = v_b + F + T + P for the summed horizontal force F (module docstring)."""
        c = self.params.field
        vdx, vdy = speed_b * bx + fx, speed_b * by + fy
        F = math.hypot(fx, fy)
        if F == 0.0:
            return vdx, vdy
        nx, ny = fx / F, fy / F
        tnx, tny = side * ny, -side * nx                  # tangent: side * leftperp(N)
        W = max(0.0, -(bx * nx + by * ny))                # 1 head-on, 0 once abeam or behind
        T = c.k_t * W * F
        along = speed_b * (bx * tnx + by * tny) + T       # (v_b + F + T) . T_N  (F is normal to T_N)
        P = max(0.0, W * min(c.progress_speed, F) - along)
        return vdx + (T + P) * tnx, vdy + (T + P) * tny


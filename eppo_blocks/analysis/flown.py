"""The loop as a co-simulation master flies it: exchange delays and the commander's guidance loop.

design.md section 10a. Two additions to the plain sampled loop of :mod:`eppo_blocks.analysis.linear`:

* **Exchange delays** (:class:`ExchangeDelays`): whole steps z^-k on the edges of the linear
  loop, from the master's reads (:mod:`eppo_blocks.analysis.exchange`): on the plant's
  measurements read by the controller (``measured``) and by the commander (``commander_in``),
  on the commands the controller reads from the commander (``commands``) and on the actuators
  (``actuators``). Gauss-Seidel (any order of the three components) gives none; Jacobi z^-1 at
  the actuators and another z^-1 on the commands.
* **Guidance loop** (:func:`guidance_components`): the commander's path following and altitude
  hold linearised at the operating point, a static gain G from the plant's outputs to the
  commands (design.md [R6]: psi_cmd = chi + atan(-e / lookahead), vh_cmd = k_h (zd - h), the
  speed command constant away from the goal), closes the outer loop: the controller's command
  inputs become c = G y. The loop then contains the reference filters and, in level flight, the
  cross-track position; :func:`guidance_components` re-sorts the states of this larger loop with
  :func:`eppo_blocks.analysis.linear.structure` and keeps the loop block exactly.

The loop broken at actuator j is ``L_j = -(v_j / r_j)`` of ``K P_aug`` with the augmented plant
``P_aug: u -> [z^-m y_m ; z^-c G z^-i y_c] z^-a`` (:func:`flown_plant`): a scalar delay on a
cycle is part of every loop transfer broken on that cycle.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np

from eppo_blocks.analysis.linear import (ACTUATORS, CL_STATES, COMMANDS, N_PLANT, LinearLoop, discrete_controller,
                                         pade_delay, sample_delay, sampled_components, split_delay, structure)
from eppo_blocks.controller.law import UC_NAMES, XC_NAMES
from eppo_blocks.plant.dynamics import INPUT_NAMES, OUTPUT_NAMES, STATE_NAMES

LOOP_COMMANDS = COMMANDS[:3]           # psi_cmd, vh_cmd, speed_cmd (spray_on: nozzle shut, not in the loop)
# side_speed_cmd is not a loop command here: the commander sets it only at the goal (design.md 3c), so on
# the route it is 0 with zero derivative and the controller's input stays at its start value.


@dataclass(frozen=True)
class ExchangeDelays:
    """Whole-step delays of a master on the edges of the linear loop, and where they come from."""
    master: str
    measured: int = 0          # plant -> controller (measurements)
    actuators: int = 0         # controller -> plant
    commander_in: int = 0      # plant -> commander
    commands: int = 0          # commander -> controller
    order: tuple[str, ...] = ()
    reads: dict = field(default_factory=dict)          # "source->target": "current" | "previous"
    cycles: dict = field(default_factory=dict)         # "a->b b->a": extra steps

    @property
    def inner_steps(self) -> int:
        """Extra steps on the plant-controller cycle."""
        return self.measured + self.actuators

    @property
    def outer_steps(self) -> int:
        """Extra steps on the plant-commander-controller cycle."""
        return self.commander_in + self.commands + self.actuators

    def as_dict(self) -> dict:
        return {"master": self.master, "order": list(self.order), "reads": dict(self.reads),
                "cycle_extra_steps": dict(self.cycles),
                "edge_steps": {"measured": self.measured, "actuators": self.actuators,
                               "commander_in": self.commander_in, "commands": self.commands},
                "inner_cycle_steps": self.inner_steps, "outer_cycle_steps": self.outer_steps}


PLAIN = ExchangeDelays("plain sampled loop")


def _delay_outputs(G: control.StateSpace, k: int) -> control.StateSpace:
    return G if k == 0 else sample_delay(k, G.noutputs, G.dt) * G


def _delay_inputs(G: control.StateSpace, k: int) -> control.StateSpace:
    return G if k == 0 else G * sample_delay(k, G.ninputs, G.dt)


def stack_outputs(*systems: control.StateSpace) -> control.StateSpace:
    """Systems with one common input, their outputs stacked (states block-diagonal)."""
    As = [np.asarray(g.A, dtype=float).reshape(g.nstates, g.nstates) for g in systems]
    n = sum(a.shape[0] for a in As)
    A = np.zeros((n, n))
    k = 0
    for a in As:
        A[k:k + a.shape[0], k:k + a.shape[0]] = a
        k += a.shape[0]
    B = np.vstack([np.asarray(g.B, dtype=float).reshape(g.nstates, g.ninputs) for g in systems])
    C = np.zeros((sum(g.noutputs for g in systems), n))
    r = k = 0
    for g in systems:
        C[r:r + g.noutputs, k:k + g.nstates] = np.asarray(g.C, dtype=float).reshape(g.noutputs, g.nstates)
        r, k = r + g.noutputs, k + g.nstates
    D = np.vstack([np.asarray(g.D, dtype=float) for g in systems])
    return control.ss(A, B, C, D, systems[0].dt)


def flown_plant(P: control.StateSpace, ex: ExchangeDelays, measured_rows, commander: np.ndarray | None = None,
                commander_rows=None) -> control.StateSpace:
    """``P_aug`` (module docstring) from the sampled plant ``P`` (actuators -> plant outputs).

    ``measured_rows``: rows of P the controller reads; with ``commander`` (gain matrix, commands x
    ``commander_rows``) the commands c = G y_c are appended to the outputs (the controller's
    command inputs), else P_aug has the measured outputs only."""
    rows = list(measured_rows)
    n = P.noutputs
    select = lambda r: control.ss([], [], [], np.eye(n)[list(r)], P.dt)
    if commander is None:
        return _delay_inputs(_delay_outputs(select(rows), ex.measured) * P, ex.actuators)
    Gs = control.ss([], [], [], np.asarray(commander, dtype=float), P.dt)
    to_commands = _delay_outputs(Gs * _delay_outputs(select(commander_rows), ex.commander_in), ex.commands)
    # one copy of the plant's states; the delay lines of each connection after it
    post = stack_outputs(_delay_outputs(select(rows), ex.measured), to_commands)
    return _delay_inputs(post * P, ex.actuators)


def sampled_inner(loop: LinearLoop, dt: float, delay: float, pade_order: int,
                  ex: ExchangeDelays) -> tuple[control.StateSpace, control.StateSpace]:
    """The inner loop (commands held) as flown: (P_aug, K) of the reduced loop, discrete."""
    P, K = sampled_components(loop.plant, loop.controller, dt, delay, pade_order)
    return flown_plant(P, ex, range(P.noutputs)), K


def continuous_inner(loop: LinearLoop, dt: float, delay: float, pade_order: int,
                     ex: ExchangeDelays) -> tuple[control.StateSpace, control.StateSpace]:
    """Continuous comparison model: Pade of exp(-s (T/2 + delay + (exchange steps) T)) at the actuators."""
    tau = 0.5 * dt + delay + ex.inner_steps * dt
    return loop.plant * pade_delay(tau, pade_order, loop.plant.ninputs), loop.controller


# --- the guidance loop ------------------------------------------------------------------------------

@dataclass
class GuidanceLoop:
    """Plant, controller and commander gain of the loop with the guidance closed (continuous, reduced)."""
    plant: control.StateSpace           # ACTUATORS -> plant outputs ``outputs``
    controller: control.StateSpace      # [measured..., LOOP_COMMANDS] -> ACTUATORS
    gain: np.ndarray                    # LOOP_COMMANDS x commander inputs
    outputs: tuple[str, ...]
    measured: tuple[str, ...]
    commander_inputs: tuple[str, ...]
    loop_states: tuple[str, ...]
    poles: np.ndarray                   # continuous closed loop (guidance closed), loop block


def guidance_components(loop: LinearLoop, gain: np.ndarray, commander_inputs) -> GuidanceLoop:
    """The loop with the commander's guidance closed, c = ``gain`` y[commander_inputs] (module docstring).

    Built from the components' full linearisations (``loop.plant_full``, ``loop.controller_full``),
    the commander as a static gain; the states are sorted as in :func:`~eppo_blocks.analysis.linear.structure`
    on the closed loop's A and only the loop block is kept (constants, reference-free and
    downstream states drop out exactly)."""
    commander_inputs = tuple(commander_inputs)
    G = np.asarray(gain, dtype=float)
    iu = [INPUT_NAMES.index(n) for n in ACTUATORS]
    P, K = loop.plant_full, loop.controller_full
    Ap, Bp, Cp, Dp = (np.asarray(m, dtype=float) for m in (P.A, P.B, P.C, P.D))
    if np.any(Dp[:, iu]):
        raise ValueError("guidance loop: the plant has direct feed-through from the actuators (not modelled)")
    Bp = Bp[:, iu]
    Ak, Bk, Ck, Dk = (np.asarray(m, dtype=float) for m in (K.A, K.B, K.C, K.D))
    Ck, Dk = Ck[:len(ACTUATORS)], Dk[:len(ACTUATORS)]
    meas = [n for n in UC_NAMES if n in OUTPUT_NAMES]
    im = [UC_NAMES.index(n) for n in meas]
    ic = [UC_NAMES.index(n) for n in LOOP_COMMANDS]
    # controller input as a function of the plant state: y_m = Cm xp, c = G Cc xp
    Cm = Cp[[OUTPUT_NAMES.index(n) for n in meas]]
    Cc = Cp[[OUTPUT_NAMES.index(n) for n in commander_inputs]]
    Yk = Bk[:, im] @ Cm + Bk[:, ic] @ G @ Cc
    Yu = Dk[:, im] @ Cm + Dk[:, ic] @ G @ Cc
    A = np.block([[Ap + Bp @ Yu, Bp @ Ck], [Yk, Ak]])
    st = structure(A)
    lp = [i for i in st.loop if i < N_PLANT]
    lc = [i - N_PLANT for i in st.loop if i >= N_PLANT]
    used_m = [n for n, c in zip(meas, im) if Bk[lc, c].any() or Dk[:, c].any()]
    used_c = [n for n, c in zip(LOOP_COMMANDS, ic) if Bk[lc, c].any() or Dk[:, c].any()]
    if used_c != list(LOOP_COMMANDS):
        raise ValueError(f"guidance loop: the controller's loop does not read every command ({used_c})")
    outputs = tuple(dict.fromkeys(used_m + list(commander_inputs)))
    iy = [OUTPUT_NAMES.index(n) for n in outputs]
    plant = control.ss(Ap[np.ix_(lp, lp)], Bp[lp], Cp[np.ix_(iy, lp)], np.zeros((len(iy), len(iu))),
                       inputs=list(ACTUATORS), outputs=list(outputs), states=[STATE_NAMES[i] for i in lp])
    kin = [UC_NAMES.index(n) for n in used_m] + ic
    ctrl = control.ss(Ak[np.ix_(lc, lc)], Bk[np.ix_(lc, kin)], Ck[:, lc], Dk[:, kin],
                      inputs=used_m + list(LOOP_COMMANDS), outputs=list(ACTUATORS), states=[XC_NAMES[i] for i in lc])
    idx = np.array(st.loop)
    return GuidanceLoop(plant, ctrl, G, outputs, tuple(used_m), commander_inputs,
                        tuple(CL_STATES[i] for i in st.loop), np.linalg.eigvals(A[np.ix_(idx, idx)]))


def sampled_guidance(g: GuidanceLoop, dt: float, delay: float, pade_order: int,
                     ex: ExchangeDelays) -> tuple[control.StateSpace, control.StateSpace]:
    """(P_aug, K) of the guidance-closed loop as flown, discrete: plant ZOH (with the extra transport
    delay), controller Euler, commander static."""
    k, r = split_delay(delay, dt)
    P = control.sample_system(g.plant * pade_delay(r, pade_order, g.plant.ninputs), dt, method="zoh")
    P = _delay_inputs(P, k)
    rows_m = [g.outputs.index(n) for n in g.measured]
    rows_c = [g.outputs.index(n) for n in g.commander_inputs]
    return flown_plant(P, ex, rows_m, g.gain, rows_c), discrete_controller(g.controller, dt)


# --- the commander linearised at the operating point ---------------------------------------------

def straight_route_commander(base, point, *, behind: float = 500.0, ahead: float = 1000.0):
    """(commander parameters, state) of the operating point's guidance: ``base``'s field constants
    on a straight route along ``point.heading`` through the origin (where the helicopter is), no
    obstacles, cruise speed the point's speed, spraying height its altitude.

    In level flight the helicopter is mid-route (``behind`` metres flown, ``ahead`` to go): line-of-sight
    path following and altitude hold act. In hover it hovers at the goal (route ending at the
    origin, goal reached): heading and speed commands are held (last bearing, 0) and only the
    altitude hold acts; the commander's cruise speed is then the base's (it must be positive)."""
    import dataclasses
    import math
    from eppo_blocks.commander.avoidance import CommanderState
    c, s = math.cos(point.heading), math.sin(point.heading)
    if point.speed_mps > 0.0:
        route = ((-behind * c, -behind * s), (ahead * c, ahead * s))
        params = dataclasses.replace(base, route=route, cruise_speed=point.speed_mps, spray_height=point.altitude,
                                     obstacles=())
        return params, CommanderState()
    route = ((-behind * c, -behind * s), (0.0, 0.0))
    params = dataclasses.replace(base, route=route, spray_height=point.altitude, obstacles=())
    return params, CommanderState(segment=0, goal_reached=True)


def commander_gain(params, state, measurements, offsets) -> np.ndarray:
    """d(psi_cmd, vh_cmd, speed_cmd) / d(x, y, h, vx, vy, vh, psi) of the commander block at
    ``measurements`` (its inputs, by name) with ``state``, by central differences of
    ``offsets`` (per input, same order): exact for the piecewise-smooth guidance of design.md
    [R6] while the offsets stay inside one smooth piece (no segment switch, no saturation)."""
    from eppo_blocks.commander.avoidance import INPUT_NAMES as CMD_INPUTS, AvoidanceCommanderBlock
    block = AvoidanceCommanderBlock(params, "guidance linearisation")
    base = [float(measurements[n]) for n in CMD_INPUTS]
    G = np.zeros((len(LOOP_COMMANDS), len(CMD_INPUTS)))
    for j, step in enumerate(offsets):
        plus, minus = list(base), list(base)
        plus[j] += step
        minus[j] -= step
        block.state = state
        hi = block.evaluate(plus)
        block.state = state
        lo = block.evaluate(minus)
        G[:, j] = [(hi[n] - lo[n]) / (2.0 * step) for n in LOOP_COMMANDS]
    block.state = state
    at = block.evaluate(base)
    if at["goal_reached"] != int(state.goal_reached) or at["segment"] != state.segment:
        raise ValueError(f"guidance linearisation: the commander's state changed at the operating point "
                         f"(segment {at['segment']}, goal reached {at['goal_reached']})")
    return G

"""Adaptive backstepping flight controller (design.md section 4): the whole law, three ways.

* :func:`control_law` -- the static law: actuator commands, outputs and the state
  derivative from the controller state ``xc``, the commands and the measurements ``uc``.
* :func:`controller_update` / :func:`controller_output` -- python-control's
  ``f(t, x, u, params)`` convention (``control.nlsys``), with ``params`` a
  :class:`~eppo_blocks.controller.params.ControllerParams` or ``{"controller": ..., "adapt": 0/1}``
  (``adapt`` overrides the gain file's switch, e.g. to freeze the estimates for a linearisation).
* :class:`ControllerBlock` -- the sampled controller of the co-simulation (the FMU wraps it):
  ``step(uc, h)`` computes the commands from the inputs held at t and the state, returns them
  and advances the state over h by one forward-Euler step, estimates clipped into their box.

Controller state ``xc`` (:data:`XC_NAMES`)::

    [phi_d, phi_d', theta_d, theta_d', psi_d, psi_d', z_d, vh_d,     reference filters (outer_loop)
     xi_phi, xi_theta, xi_psi, xi_z,                                 integrals of delta1 (step 1)
     eta_x, eta_y,                                                   velocity-error integrals, earth frame (outer loop)
     Ixx_hat, Iyy_hat, Izz_hat, Ixz_hat, m_hat]                      estimates Lambda_hat (step 2)

Inputs ``uc`` (:data:`UC_NAMES`): psi_cmd (rad, wrapped), vh_cmd (m/s, up), speed_cmd (m/s),
spray_on (0/1), then the plant's measured outputs x, y, h, vx, vy, vh, phi, theta, psi
(integrated, not wrapped), p, q, r, then side_speed_cmd (m/s, right-positive across the heading
reference; the commander's position hold at the goal, design.md section 3c; default 0, which
leaves the law bit for bit as without it: :data:`OPTIONAL_INPUTS`). Positions x, y are accepted
and not used (the avoidance layer closes the position loop through its commands).

Outputs (:data:`YC_NAMES`): Tm, Tt, delta_lon, delta_lat; the estimates; the tracking errors
e_phi = phi - phi_d, e_theta = theta - theta_d, e_psi = wrap(psi - psi_d), e_z = h - z_d
(delta1, against the internal references), e_vh = vh - vh_cmd, e_speed = |v_xy| - speed_cmd
(side_speed_cmd is not in it, and speed_cmd is signed, negative backwards: the speed error only for
forward flight without side speed; hypot(speed_cmd, side_speed_cmd) would change it for a negative
speed_cmd), e_heading = wrap(psi - psi_cmd) (against the raw commands); saturated (1 when a limit of
step 3 acted).

State derivative: the reference filters and velocity integrals of :mod:`eppo_blocks.controller.outer_loop`;
xi' = delta1; Lambda_hat' = adapt * Proj(-Theta Y^T delta2) (:mod:`eppo_blocks.controller.backstepping`)
plus, while spray_on > 0 and spray_feedforward = 1, m_hat' gets -rho_l Q min(spray_on, 1) (the known flow of
design.md section 2); the feed-forward stops at m_min. Steps 1-3: :mod:`eppo_blocks.controller.backstepping`
and :mod:`eppo_blocks.controller.rotor_inversion`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from eppo_blocks.inputs import checked_inputs
from eppo_blocks.controller.backstepping import BacksteppingTerms, adaptation_rate_values, backstepping_values
from eppo_blocks.controller.params import ControllerParams
from eppo_blocks.frames import wrap_angle
from eppo_blocks.controller.outer_loop import (earth_to_heading, heading_filter_acceleration, heading_frame_velocity_error,
                         heading_to_earth, loaded_hub_heights, second_order_filter_acceleration, tilt_demands,
                         vertical_filter_acceleration)
from eppo_blocks.controller.rotor_inversion import RotorCommands, body_velocity, inversion_rates, rotor_commands

XC_NAMES = ("phi_d", "phi_d_rate", "theta_d", "theta_d_rate", "psi_d", "psi_d_rate", "z_d", "vh_d",
            "xi_phi", "xi_theta", "xi_psi", "xi_z", "eta_x", "eta_y",
            "Ixx_hat", "Iyy_hat", "Izz_hat", "Ixz_hat", "m_hat")
COMMAND_NAMES = ("psi_cmd", "vh_cmd", "speed_cmd", "spray_on")
MEASURED_NAMES = ("x", "y", "h", "vx", "vy", "vh", "phi", "theta", "psi", "p", "q", "r")
#: Inputs added after the first sixteen, each with the value that leaves the law as it was (the FMU's
#: start value): a host or a caller that does not give one gets it.
OPTIONAL_INPUTS = {"side_speed_cmd": 0.0}
UC_NAMES = COMMAND_NAMES + MEASURED_NAMES + tuple(OPTIONAL_INPUTS)
YC_NAMES = ("Tm", "Tt", "delta_lon", "delta_lat", "Ixx_hat", "Iyy_hat", "Izz_hat", "Ixz_hat", "m_hat",
            "e_phi", "e_theta", "e_psi", "e_z", "e_vh", "e_speed", "e_heading", "saturated")
IXC = {name: i for i, name in enumerate(XC_NAMES)}
IUC = {name: i for i, name in enumerate(UC_NAMES)}
LAMBDA_SLICE = slice(IXC["Ixx_hat"], IXC["m_hat"] + 1)


class ControllerInputError(ValueError):
    """An input of the controller is missing or not a finite number."""


@dataclass(frozen=True)
class ControlLawResult:
    """One evaluation of the law: commands, outputs, state derivative and the intermediate terms."""
    commands: RotorCommands
    outputs: np.ndarray
    xc_rate: np.ndarray
    terms: BacksteppingTerms
    phi_c: float
    theta_c: float
    tilt_limited: bool


def _controller_params(params: Any) -> tuple[ControllerParams, bool]:
    """(ControllerParams, adapt) from python-control's params (see the module docstring)."""
    if isinstance(params, ControllerParams):
        return params, params.gains.adapt > 0.5
    if isinstance(params, Mapping) and isinstance(params.get("controller"), ControllerParams):
        cp = params["controller"]
        adapt = params.get("adapt", cp.gains.adapt)
        return cp, float(adapt) > 0.5
    raise TypeError("params must be a ControllerParams or a mapping with key 'controller' holding one "
                    "(and optionally 'adapt': 0 or 1)")


def control_law(xc: Sequence[float], uc: Sequence[float], params: Any) -> ControlLawResult:
    """The controller as a static function of its state ``xc`` and inputs ``uc`` (module docstring)."""
    cp, adapt = _controller_params(params)
    cmd, outputs, xc_rate, (delta1, delta2, omega_d, omega_d_rate, Y, tau_d), phi_c, theta_c, tilt_limited = \
        _law([float(v) for v in xc], [float(v) for v in uc], cp, adapt)
    terms = BacksteppingTerms(np.array(delta1), np.array(delta2), np.array(omega_d), np.array(omega_d_rate),
                              np.array(Y), np.array(tau_d))
    return ControlLawResult(cmd, np.array(outputs), np.array(xc_rate), terms, phi_c, theta_c, tilt_limited)


class _LawConstants:
    """The derived arrays of a ControllerParams as tuples of floats (the law runs on floats)."""

    def __init__(self, cp: ControllerParams):
        self.params = cp
        self.K1, self.Ki, self.K2 = (tuple(float(v) for v in a) for a in (cp.K1, cp.Ki, cp.K2))
        self.Theta = tuple(tuple(float(v) for v in row) for row in cp.Theta)
        self.lo, self.hi = tuple(float(v) for v in cp.lambda_min), tuple(float(v) for v in cp.lambda_max)
        self.flap_inv = tuple(tuple(float(v) for v in row) for row in cp.flap_matrix_inv)
        self.spray_mass_rate = cp.spray_mass_rate


_CONSTANTS: dict[int, _LawConstants] = {}


def _law_constants(cp: ControllerParams) -> _LawConstants:
    """Cached per parameter object (its identity; the entry keeps the object alive)."""
    found = _CONSTANTS.get(id(cp))
    if found is not None and found.params is cp:
        return found
    if len(_CONSTANTS) > 16:
        _CONSTANTS.clear()
    found = _CONSTANTS[id(cp)] = _LawConstants(cp)
    return found


def _law(xc: list[float], uc: list[float], cp: ControllerParams, adapt: bool):
    """:func:`control_law` on lists of floats; returns ``(commands, outputs, xc_rate, terms,
    phi_c, theta_c, tilt_limited)`` with plain lists and tuples (no arrays: at these sizes
    numpy costs more than the arithmetic). The sampled block calls this directly."""
    c = _law_constants(cp)
    g, n = cp.gains, cp.nominal
    (phi_d, phi_d_rate, theta_d, theta_d_rate, psi_d, psi_d_rate, z_d, vh_d,
     xi_phi, xi_theta, xi_psi, xi_z, eta_x, eta_y) = xc[:14]
    lam_hat = xc[14:19]
    m_hat = lam_hat[4]
    psi_cmd, vh_cmd, speed_cmd, spray_on, _x, _y, h, vx, vy, vh, phi, theta, psi, p, q, r, side_speed_cmd = uc

    # Outer loop: tilt demands and reference-filter accelerations (eppo_blocks.controller.outer_loop).
    e_f, e_r = heading_frame_velocity_error(psi_d, speed_cmd, vx, vy, psi, side_speed_cmd)
    eta_f, eta_r = earth_to_heading(eta_x, eta_y, psi)          # earth-frame integral, resolved at the yaw
    phi_c, theta_c, eta_f_rate, eta_r_rate, tilt_limited = tilt_demands(e_f, e_r, eta_f, eta_r, m_hat, g, n)
    eta_x_rate, eta_y_rate = heading_to_earth(eta_f_rate, eta_r_rate, psi)
    phi_d_acc = second_order_filter_acceleration(phi_c - phi_d, phi_d_rate, g.omega_att, g.zeta_att)
    theta_d_acc = second_order_filter_acceleration(theta_c - theta_d, theta_d_rate, g.omega_att, g.zeta_att)
    psi_d_acc = heading_filter_acceleration(psi_cmd, psi_d, psi_d_rate, g)
    vh_d_rate = vertical_filter_acceleration(vh_cmd, vh_d, g)

    # Steps 1 and 2 (eppo_blocks.controller.backstepping).
    delta1 = (phi - phi_d, theta - theta_d, wrap_angle(psi - psi_d), h - z_d)
    delta2, omega_d, omega_d_rate, Y, tau_d = backstepping_values(
        phi, theta, (p, q, r, vh), delta1, (phi_d_rate, theta_d_rate, psi_d_rate, vh_d),
        (phi_d_acc, theta_d_acc, psi_d_acc, vh_d_rate), (xi_phi, xi_theta, xi_psi, xi_z), lam_hat,
        c.K1, c.Ki, c.K2, n.gravity)
    lam_rate = adaptation_rate_values(Y, delta2, lam_hat, c.lo, c.hi, c.Theta) if adapt else [0.0] * 5
    if g.spray_feedforward > 0.5 and spray_on > 0.0 and m_hat > c.lo[4]:
        lam_rate[4] -= c.spray_mass_rate * min(spray_on, 1.0)     # spray_on: the flow fraction (design.md 9)

    # Step 3 (eppo_blocks.controller.rotor_inversion).
    p_inv, q_inv = inversion_rates(p, q, omega_d[0], omega_d[1], g.rate_cancellation)
    # The torque model sees the measured velocity as airspeed (no wind input; rotor_inversion).
    air = body_velocity(vx, vy, vh, phi, theta, psi)
    # The hubs sit above the loaded CG (design.md sections 2.4, 4.4): their heights at m_hat.
    cmd = rotor_commands(tau_d, phi, theta, p_inv, q_inv, n, c.flap_inv, int(g.inversion_iterations), air,
                         loaded_hub_heights(m_hat, n))

    xc_rate = [phi_d_rate, phi_d_acc, theta_d_rate, theta_d_acc, psi_d_rate, psi_d_acc, vh_d, vh_d_rate,
               *delta1, eta_x_rate, eta_y_rate, *lam_rate]
    outputs = [cmd.Tm, cmd.Tt, cmd.delta_lon, cmd.delta_lat, *lam_hat, *delta1,
               vh - vh_cmd, math.hypot(vx, vy) - speed_cmd, wrap_angle(psi - psi_cmd),
               1.0 if cmd.saturated else 0.0]
    return cmd, outputs, xc_rate, (delta1, delta2, omega_d, omega_d_rate, Y, tau_d), phi_c, theta_c, tilt_limited


def controller_update(t: float, xc: Sequence[float], uc: Sequence[float], params: Any) -> np.ndarray:
    """dxc/dt in python-control's convention (module docstring)."""
    return control_law(xc, uc, params).xc_rate


def controller_output(t: float, xc: Sequence[float], uc: Sequence[float], params: Any) -> np.ndarray:
    """Outputs YC_NAMES in python-control's convention (``saturated`` as 0.0/1.0)."""
    return control_law(xc, uc, params).outputs


def initial_controller_state(uc: Sequence[float], params: Any) -> np.ndarray:
    """Bumpless start from a measurement: references at the measured attitude, heading, height
    and vertical speed, their rates and all integrals zero, estimates at their initial values."""
    cp, _ = _controller_params(params)
    u = [float(v) for v in uc]
    xc = np.zeros(len(XC_NAMES))
    xc[IXC["phi_d"]] = u[IUC["phi"]]
    xc[IXC["theta_d"]] = u[IUC["theta"]]
    xc[IXC["psi_d"]] = u[IUC["psi"]]
    xc[IXC["z_d"]] = u[IUC["h"]]
    xc[IXC["vh_d"]] = u[IUC["vh"]]
    xc[LAMBDA_SLICE] = cp.lambda0
    return xc


def discrete_step(xc: np.ndarray, xc_rate: np.ndarray, h: float, params: ControllerParams) -> np.ndarray:
    """Forward-Euler step of the controller state; the estimates are clipped into their box."""
    nxt = xc + h * xc_rate
    nxt[LAMBDA_SLICE] = np.minimum(np.maximum(nxt[LAMBDA_SLICE], params.lambda_min), params.lambda_max)
    return nxt


def input_vector(uc: Mapping[str, float] | Sequence[float]) -> list[float]:
    """Inputs in UC_NAMES order from a mapping or a sequence; a missing or non-finite one is named.
    A mapping may leave out the :data:`OPTIONAL_INPUTS` (their defaults are taken)."""
    if type(uc) in (list, tuple):                       # the block's usual call: skip the ABC checks
        values = [float(v) for v in uc]
        if len(values) == len(UC_NAMES):
            total = sum(values)
            if total - total == 0.0:                    # all finite (inf - inf and nan - nan are nan)
                return values
    elif isinstance(uc, Mapping) and any(name not in uc for name in OPTIONAL_INPUTS):
        uc = {**OPTIONAL_INPUTS, **uc}
    return checked_inputs(uc, UC_NAMES, "controller", ControllerInputError)


def inputs_from(commands: Mapping[str, float], measured: Mapping[str, float]) -> list[float]:
    """Inputs in UC_NAMES order: each from ``commands`` if given there, else from ``measured``,
    else the default of an optional input (:data:`OPTIONAL_INPUTS`); any other missing one raises
    KeyError naming it."""
    out = []
    for name in UC_NAMES:
        if name in commands:
            out.append(float(commands[name]))
        elif name in measured:
            out.append(float(measured[name]))
        elif name in OPTIONAL_INPUTS:
            out.append(OPTIONAL_INPUTS[name])
        else:
            raise KeyError(f"controller input {name!r} is neither a command nor a measurement given")
    return out


class ControllerBlock:
    """The sampled controller of the co-simulation; the BacksteppingController FMU wraps it.

    The state starts bumpless from the first inputs it sees (:func:`initial_controller_state`),
    unless given. ``outputs(uc)`` evaluates the law without changing anything; ``step(uc, h)``
    returns the same outputs and advances the state by ``h`` (:func:`discrete_step`).
    ``state`` is the controller state as an array (None before the first step); the block
    keeps it as a list of floats and runs the law on floats (:func:`_law`)."""

    def __init__(self, params: ControllerParams, xc0: Sequence[float] | None = None):
        self.params = params
        self._adapt = params.gains.adapt > 0.5
        consts = _law_constants(params)
        self._lo, self._hi = consts.lo, consts.hi
        self._xc: list[float] | None = None
        self.state = xc0

    @property
    def state(self) -> np.ndarray | None:
        return None if self._xc is None else np.array(self._xc)

    @state.setter
    def state(self, value: Sequence[float] | None) -> None:
        self._xc = None if value is None else [float(v) for v in value]

    def _state_for(self, u: list[float]) -> list[float]:
        return self._xc if self._xc is not None else initial_controller_state(u, self.params).tolist()

    def outputs(self, uc: Mapping[str, float] | Sequence[float]) -> dict[str, float]:
        u = input_vector(uc)
        return dict(zip(YC_NAMES, self._output_values(_law(self._state_for(u), u, self.params, self._adapt)[1])))

    def step(self, uc: Mapping[str, float] | Sequence[float], h: float) -> dict[str, float]:
        return dict(zip(YC_NAMES, self.step_values(uc, h)))

    def step_values(self, uc: Mapping[str, float] | Sequence[float], h: float) -> list[float]:
        """:meth:`step` returning the outputs as a list in YC_NAMES order (``saturated`` an int)."""
        if not h > 0.0:
            raise ValueError(f"controller step must be positive, got {h!r}")
        u = input_vector(uc)
        xc = self._state_for(u)
        _, outputs, xc_rate, *_ = _law(xc, u, self.params, self._adapt)
        nxt = [x + h * rate for x, rate in zip(xc, xc_rate)]          # forward Euler (discrete_step)
        for i, low, high in zip(range(LAMBDA_SLICE.start, LAMBDA_SLICE.stop), self._lo, self._hi):
            nxt[i] = min(max(nxt[i], low), high)
        self._xc = nxt
        return self._output_values(outputs)

    @staticmethod
    def _output_values(values: list[float]) -> list[float]:
        values[-1] = int(values[-1])                                   # saturated: 0 or 1
        return values

    def internal_state(self) -> dict[str, Any]:
        """JSON-serialisable state (floats round-trip exactly through JSON)."""
        return {"xc": None if self._xc is None else list(self._xc)}

    def restore_internal_state(self, saved: Mapping[str, Any]) -> None:
        self.state = saved.get("xc")

"""Linearised inner loop of plant and controller with python-control (design.md sections 2, 4).

Pipeline, per operating point (:class:`OperatingPoint`: trim speed, payload, estimate error):

1. **Systems.** The plant block (:func:`eppo_blocks.plant.dynamics.plant_update` / ``plant_output``, 15
   states including the flapping a, b) and the controller's law with the estimates frozen
   (``params["adapt"] = 0``: :func:`eppo_blocks.controller.law.controller_update` /
   ``controller_output``, 19 states) are ``control.nlsys`` systems; :func:`closed_loop_system`
   interconnects them (``control.interconnect``) with the commands as inputs.
2. **Equilibrium.** :func:`closed_loop_equilibrium` solves the closed loop's rates for zero
   (Levenberg-Marquardt from the plant's trim and the controller's bumpless start), with the
   estimates set to the point's (frozen) values, so that a mismatched estimate gives the
   equilibrium it really has (a height offset m_tilde g / (K1_z K2_vh) with Ki_z = 0, say).
3. **Linearisation.** ``control.linearize`` of the interconnection (the full closed loop, for
   the poles) and of each component (for the loops). :func:`structure` sorts the closed
   loop's states by the sparsity of its Jacobian A (exact zeros):

   * *constants*: zero rows (payload with the nozzle shut, frozen estimates);
   * *references*: not reached from any plant state (the heading and vertical-speed
     reference filters psi_d, psi_d', z_d, vh_d: driven by the commands only);
   * *loop*: reached from the plant and reaching it (the feedback loop proper);
   * *downstream*: reached from the plant but reaching nothing of it (x, y; integrals whose
     gain Ki is 0).

   Ordered [constants, references, loop, downstream], A is block lower triangular, so the
   closed-loop poles are those of the loop block plus the reference filters' plus zeros; the
   reduced plant and controller (:class:`LinearLoop`) keep the loop states and the
   measurements the controller uses, exactly.
4. **Sampling and delay.** The controller runs at the co-simulation step T with its commands
   held (Gauss-Seidel master: the commands of t_n come from the outputs of t_n). The
   *sampled* model (:func:`sampled_components`) is exact for the linearised co-simulation:
   plant discretised with a zero-order hold (``control.sample_system``), controller stepped
   by forward Euler (``xc+ = xc + T (A_k xc + B_k y)``, as ``ControllerBlock.step``). An extra
   transport delay tau = k T + r at the actuator inputs is z^-k (exact) times a Pade
   approximation of exp(-s r) ahead of the hold. The *continuous* model
   (:func:`continuous_components`) approximates hold and delay together by a Pade
   approximation of exp(-s (T/2 + tau)) at each actuator input (the hold's average delay T/2).
5. **Loops.** ``M = K P`` maps the actuator inputs u to the controller's commands v; the loop
   at the plant input is ``L_i = -K P``, at the plant output ``L_o = -P K``; breaking actuator
   j with the three others closed gives ``L_j = -(v_j/r_j)``
   (:func:`eppo_blocks.analysis.loop_margins.close_loops`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import control
import numpy as np
from scipy.optimize import least_squares

from eppo_blocks.controller.law import LAMBDA_SLICE, UC_NAMES, XC_NAMES, YC_NAMES, controller_output, inputs_from, \
    controller_update, initial_controller_state
from eppo_blocks.controller.params import ControllerParams
from eppo_blocks.analysis.loop_margins import close_loops, closed_loop_matrix
from eppo_blocks.plant.dynamics import INPUT_NAMES, OUTPUT_NAMES, STATE_NAMES, plant_output, plant_update
from eppo_blocks.plant.params import PlantParams, load_plant_params, mass_properties
from eppo_blocks.plant.trim import trim

ACTUATORS = ("Tm", "Tt", "delta_lon", "delta_lat")
COMMANDS = ("psi_cmd", "vh_cmd", "speed_cmd", "spray_on")
MEASURED = tuple(n for n in UC_NAMES if n in OUTPUT_NAMES)       # plant outputs the controller reads
EXOGENOUS = ("spray_on", "wind_x", "wind_y", "wind_h")            # plant inputs not from the controller
CL_INPUTS = ("psi_cmd", "vh_cmd", "speed_cmd", "spray_on", "wind_x", "wind_y", "wind_h")
CL_STATES = tuple(f"plant.{n}" for n in STATE_NAMES) + tuple(f"ctrl.{n}" for n in XC_NAMES)
N_PLANT = len(STATE_NAMES)


class EquilibriumError(RuntimeError):
    """The closed loop has no equilibrium near the trim point (names the operating point)."""


# --- operating points -------------------------------------------------------------------------

@dataclass(frozen=True)
class OperatingPoint:
    """Trim speed (m/s, along ``heading``), payload (kg) and the frozen estimates' relative errors."""
    payload_kg: float
    speed_mps: float
    mass_error: float = 0.0         # m_hat = (1 + mass_error) m
    inertia_error: float = 0.0      # I_hat = (1 + inertia_error) I for Ixx, Iyy, Izz, Ixz
    heading: float = 0.0
    altitude: float = 3.0
    fixed_estimates: tuple[float, ...] | None = None    # explicit Lambda_hat (then the errors are ignored)
    fixed_label: str = "fixed"                          # how such estimates are named
    airframe: str | None = None                         # a set of models/airframes.toml; None: the default

    @property
    def estimates_label(self) -> str:
        if self.fixed_estimates is not None:
            return self.fixed_label
        if self.mass_error == 0.0 and self.inertia_error == 0.0:
            return "exact"
        return f"m{100 * self.mass_error:+.0f}% I{100 * self.inertia_error:+.0f}%"

    @property
    def name(self) -> str:
        flight = "hover" if self.speed_mps == 0.0 else f"{self.speed_mps:g}mps"
        return f"{flight}-{self.payload_kg:g}kg-{self.estimates_label.replace(' ', '-')}"

    def true_lambda(self, plant: PlantParams) -> np.ndarray:
        """The plant's [Ixx, Iyy, Izz, Ixz, m] at this payload."""
        m, Ixx, Iyy, Izz, _, _ = mass_properties(plant.airframe, self.payload_kg)
        return np.array([Ixx, Iyy, Izz, plant.airframe.Ixz_empty, m])

    def estimates(self, plant: PlantParams) -> np.ndarray:
        """The controller's frozen Lambda_hat at this point."""
        if self.fixed_estimates is not None:
            return np.array(self.fixed_estimates, dtype=float)
        scale = np.array([1.0 + self.inertia_error] * 4 + [1.0 + self.mass_error])
        return self.true_lambda(plant) * scale


def mismatch_cases(mass: float, inertia: float) -> list[tuple[float, float]]:
    """(mass_error, inertia_error): exact, then the four corners +-mass x +-inertia."""
    return [(0.0, 0.0)] + [(sm * mass, si * inertia) for sm in (1.0, -1.0) for si in (1.0, -1.0)]


def operating_points(payloads, speeds, mass_mismatch: float, inertia_mismatch: float,
                     altitude: float = 3.0, heading: float = 0.0) -> list[OperatingPoint]:
    """Every speed x payload x estimate case (exact first within each speed and payload)."""
    return [OperatingPoint(float(m), float(v), dm, di, heading, altitude)
            for v in speeds for m in payloads for dm, di in mismatch_cases(mass_mismatch, inertia_mismatch)]


def plant_for(point: OperatingPoint, plant: PlantParams | None = None) -> PlantParams:
    """The plant's parameters with the point's payload (the point's airframe set of models/, or ``plant``)."""
    if plant is None:
        if point.airframe is not None:
            from eppo_blocks.airframes import airframe_set
            return airframe_set(point.airframe).plant_params(point.payload_kg)
        return load_plant_params(point.payload_kg)
    return replace(plant, payload=replace(plant.payload, payload_mass=point.payload_kg))


# --- python-control systems ---------------------------------------------------------------------

def _measured_name(name: str) -> str:
    return f"m_{name}" if name in MEASURED else name


def plant_system(plant: PlantParams) -> control.NonlinearIOSystem:
    """The plant block as ``control.nlsys`` (measured outputs renamed ``m_*`` for the interconnection)."""
    return control.nlsys(plant_update, plant_output, states=list(STATE_NAMES), inputs=list(INPUT_NAMES),
                         outputs=[_measured_name(n) for n in OUTPUT_NAMES], params={"plant": plant},
                         name="plant")


def controller_system(cp: ControllerParams) -> control.NonlinearIOSystem:
    """The controller's law with the estimates frozen (adapt = 0) as ``control.nlsys``."""
    return control.nlsys(controller_update, controller_output, states=list(XC_NAMES),
                         inputs=[_measured_name(n) for n in UC_NAMES], outputs=list(YC_NAMES),
                         params={"controller": cp, "adapt": 0}, name="ctrl")


def closed_loop_system(plant: PlantParams, cp: ControllerParams) -> control.InterconnectedSystem:
    """Plant and frozen controller interconnected; inputs CL_INPUTS, outputs the measured signals
    and the actuator commands; states CL_STATES (plant first)."""
    connections = [[f"plant.{n}", f"ctrl.{n}"] for n in ACTUATORS]
    connections += [[f"ctrl.m_{n}", f"plant.m_{n}"] for n in MEASURED]
    return control.interconnect([plant_system(plant), controller_system(cp)], connections=connections,
                                inplist=list(CL_INPUTS), inputs=list(CL_INPUTS),
                                outlist=[f"plant.m_{n}" for n in MEASURED] + [f"ctrl.{n}" for n in ACTUATORS],
                                outputs=list(MEASURED) + list(ACTUATORS), check_unused=False,
                                name="closed_loop")


# --- equilibrium --------------------------------------------------------------------------------

@dataclass(frozen=True)
class Equilibrium:
    """Closed-loop equilibrium: plant state and inputs, controller state and inputs, the commands."""
    x_plant: np.ndarray
    u_plant: np.ndarray
    xc: np.ndarray
    uc: np.ndarray
    commands: np.ndarray          # CL_INPUTS values
    residual: float               # largest |rate| of the solved states (1/s units of each state)
    y_plant: np.ndarray           # the plant's outputs OUTPUT_NAMES

    @property
    def x(self) -> np.ndarray:
        return np.concatenate((self.x_plant, self.xc))


def commands_at(point: OperatingPoint) -> np.ndarray:
    """CL_INPUTS at the operating point: heading, no climb, the trim speed, nozzle shut, no wind."""
    return np.array([point.heading, 0.0, point.speed_mps, 0.0, 0.0, 0.0, 0.0])


def bumpless_start(plant: PlantParams, cp: ControllerParams, point: OperatingPoint):
    """Plant trim state and the controller's bumpless start at it (estimates set to the point's):
    what a co-simulation that starts from trim has at t = 0. Returns (x_plant, u_plant, xc)."""
    tp = trim(plant, speed=point.speed_mps, heading=point.heading, h=point.altitude, payload=point.payload_kg)
    y = dict(zip(OUTPUT_NAMES, plant_output(0.0, tp.x, None, plant)))
    cmd = dict(zip(CL_INPUTS, commands_at(point)))
    uc = inputs_from(cmd, y)
    xc = initial_controller_state(uc, cp)
    xc[LAMBDA_SLICE] = point.estimates(plant)
    return tp.x.copy(), tp.u.copy(), xc


def closed_loop_equilibrium(plant: PlantParams, cp: ControllerParams, point: OperatingPoint,
                            system: control.InterconnectedSystem | None = None,
                            tolerance: float = 1e-9) -> Equilibrium:
    """Solve the closed loop's rates for zero near the trim (module docstring, step 2).

    Held fixed: the estimates (frozen), the payload (nozzle shut), the altitude (with z_d it
    forms a neutral direction: the plant does not depend on h) and the states nothing depends
    on (x, y; integrals with zero gain), whose rates are left free (x, y move in level flight).
    Every other state is solved so that every other rate is zero, to ``tolerance``."""
    sys = closed_loop_system(plant, cp) if system is None else system
    x_p, _, xc = bumpless_start(plant, cp, point)
    u = commands_at(point)
    x0 = np.concatenate((x_p, xc))
    rates = lambda x: sys.dynamics(0.0, x, u)
    A = _jacobian(rates, x0)
    constants = set(np.flatnonzero(~A.any(axis=1)))
    unused = set(np.flatnonzero(~A.any(axis=0)))
    fixed = constants | unused | {STATE_NAMES.index("d")}
    free = [i for i in range(len(x0)) if i not in fixed]
    equations = [i for i in range(len(x0)) if i not in constants | unused]

    def residual(z):
        x = x0.copy()
        x[free] = z
        return rates(x)[equations]

    sol = least_squares(residual, x0[free], method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    x = x0.copy()
    x[free] = sol.x
    worst = float(np.max(np.abs(residual(sol.x))))
    if not worst <= tolerance:
        raise EquilibriumError(f"operating point {point.name}: no closed-loop equilibrium found near the trim "
                               f"(largest rate {worst:.3g} > {tolerance:g})")
    x_plant, xc = x[:N_PLANT], x[N_PLANT:]
    y = dict(zip(OUTPUT_NAMES, plant_output(0.0, x_plant, None, plant)))
    cmd = dict(zip(CL_INPUTS, u))
    uc = np.array(inputs_from(cmd, y))
    act = controller_output(0.0, xc, uc, {"controller": cp, "adapt": 0})[:4]
    u_plant = np.concatenate((act, u[3:]))
    return Equilibrium(x_plant, u_plant, xc, uc, u, worst, plant_output(0.0, x_plant, None, plant))


def _jacobian(f, x0: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Forward-difference Jacobian (as control.linearize), used for its sparsity pattern."""
    f0 = f(x0)
    J = np.zeros((len(f0), len(x0)))
    for i in range(len(x0)):
        dx = np.zeros(len(x0))
        dx[i] = eps
        J[:, i] = (f(x0 + dx) - f0) / eps
    return J


# --- structure of the closed loop ----------------------------------------------------------------

@dataclass(frozen=True)
class Structure:
    """Indices (into CL_STATES) of the four state groups of the module docstring."""
    constants: tuple[int, ...]
    references: tuple[int, ...]
    loop: tuple[int, ...]
    downstream: tuple[int, ...]

    def names(self, group: str) -> list[str]:
        return [CL_STATES[i] for i in getattr(self, group)]


def structure(A: np.ndarray, n_plant: int = N_PLANT) -> Structure:
    """Sort the closed loop's states by the sparsity of A (``A[i, j] != 0``: j acts on i)."""
    n = A.shape[0]
    acts = A != 0.0
    constants = {i for i in range(n) if not acts[i].any()}

    def closure(start, forward):
        # states at the end (forward) or start (backward) of a path of length >= 1 from ``start``
        seen, todo = set(), list(start)
        while todo:
            j = todo.pop()
            nxt = np.flatnonzero(acts[:, j]) if forward else np.flatnonzero(acts[j, :])
            for i in nxt:
                if i not in seen:
                    seen.add(int(i))
                    todo.append(int(i))
        return seen

    plant_states = [i for i in range(n_plant) if i not in constants]
    reached = closure(plant_states, forward=True)        # states the plant acts on (paths >= 1 long)
    reaching = closure(plant_states, forward=False)      # states that act on the plant (paths >= 1 long)
    others = [i for i in range(n) if i not in constants]
    loop = [i for i in others if i in reached and i in reaching]
    downstream = [i for i in others if i in reached and i not in reaching]
    references = [i for i in others if i not in reached]
    return Structure(tuple(sorted(constants)), tuple(references), tuple(loop), tuple(downstream))


# --- the linearised loop ------------------------------------------------------------------------

@dataclass
class LinearLoop:
    """Linearisation at one operating point.

    ``plant``: reduced continuous plant, inputs ACTUATORS, outputs ``measured`` (the controller's);
    ``controller``: reduced continuous controller, inputs ``measured``, outputs ACTUATORS;
    ``full``: linearisation of the whole interconnection (CL_STATES, CL_INPUTS -> outputs);
    ``plant_full`` / ``controller_full``: the components' own linearisations (all states, inputs
    and outputs, for the time-domain cross-check)."""
    point: OperatingPoint
    equilibrium: Equilibrium
    full: control.StateSpace
    plant_full: control.StateSpace
    controller_full: control.StateSpace
    structure: Structure
    plant: control.StateSpace
    controller: control.StateSpace
    measured: tuple[str, ...]
    plant_states: tuple[str, ...]
    controller_states: tuple[str, ...]
    estimates_in_box: bool = True
    notes: list[str] = field(default_factory=list)

    def loop_poles(self) -> np.ndarray:
        """Poles of the continuous feedback loop (no sampling, no delay): eig of A's loop block."""
        idx = np.array(self.structure.loop)
        return np.linalg.eigvals(self.full.A[np.ix_(idx, idx)])

    def reference_poles(self) -> np.ndarray:
        idx = np.array(self.structure.references)
        return np.linalg.eigvals(self.full.A[np.ix_(idx, idx)]) if idx.size else np.zeros(0)


def linearize_loop(plant: PlantParams, cp: ControllerParams, point: OperatingPoint) -> LinearLoop:
    """Equilibrium, linearisations and the reduced loop at ``point`` (module docstring)."""
    plant = plant_for(point, plant)
    sys = closed_loop_system(plant, cp)
    eq = closed_loop_equilibrium(plant, cp, point, sys)
    full = control.linearize(sys, eq.x, eq.commands)
    P = control.linearize(plant_system(plant), eq.x_plant, eq.u_plant, inputs=list(INPUT_NAMES),
                          outputs=list(OUTPUT_NAMES), states=list(STATE_NAMES), name="plant")
    K = control.linearize(controller_system(cp), eq.xc, eq.uc, inputs=list(UC_NAMES), outputs=list(YC_NAMES),
                          states=list(XC_NAMES), name="ctrl")
    st = structure(np.asarray(full.A))
    loop_p = [i for i in st.loop if i < N_PLANT]
    loop_c = [i - N_PLANT for i in st.loop if i >= N_PLANT]
    iu = [INPUT_NAMES.index(n) for n in ACTUATORS]
    meas_cols = [UC_NAMES.index(n) for n in MEASURED]
    Bk, Dk = np.asarray(K.B), np.asarray(K.D)
    used = [n for n, c in zip(MEASURED, meas_cols) if Bk[loop_c, c].any() or Dk[:4, c].any()]
    iy = [OUTPUT_NAMES.index(n) for n in used]
    ic = [UC_NAMES.index(n) for n in used]
    Ap, Bp, Cp = np.asarray(P.A), np.asarray(P.B), np.asarray(P.C)
    Ak, Ck = np.asarray(K.A), np.asarray(K.C)
    plant_red = control.ss(Ap[np.ix_(loop_p, loop_p)], Bp[np.ix_(loop_p, iu)], Cp[np.ix_(iy, loop_p)],
                           np.zeros((len(iy), len(iu))), inputs=list(ACTUATORS), outputs=used,
                           states=[STATE_NAMES[i] for i in loop_p], name="plant")
    ctrl_red = control.ss(Ak[np.ix_(loop_c, loop_c)], Bk[np.ix_(loop_c, ic)], Ck[np.ix_(range(4), loop_c)],
                          Dk[np.ix_(range(4), ic)], inputs=used, outputs=list(ACTUATORS),
                          states=[XC_NAMES[i] for i in loop_c], name="ctrl")
    lam = point.estimates(plant)
    in_box = bool(np.all(lam >= cp.lambda_min) and np.all(lam <= cp.lambda_max))
    notes = [] if in_box else [f"estimates {np.round(lam, 3).tolist()} lie outside the controller's box "
                               f"[{cp.lambda_min.tolist()}, {cp.lambda_max.tolist()}]: the projection would "
                               f"never let them get there; analysed as a robustness case"]
    return LinearLoop(point, eq, full, P, K, st, plant_red, ctrl_red, tuple(used),
                      tuple(STATE_NAMES[i] for i in loop_p), tuple(XC_NAMES[i] for i in loop_c), in_box, notes)


# --- sampling and delay ---------------------------------------------------------------------------

def pade_delay(delay: float, order: int, channels: int) -> control.StateSpace:
    """``channels`` independent (order, order) Pade approximations of exp(-s delay) (identity if 0)."""
    if delay <= 0.0:
        return control.ss([], [], [], np.eye(channels))
    num, den = control.pade(delay, int(order))
    one = control.ss(control.tf(num, den))
    return control.append(*([one] * channels))


def sample_delay(k: int, channels: int, dt: float) -> control.StateSpace:
    """``channels`` independent shift registers z^-k (identity if k = 0)."""
    if k == 0:
        return control.ss([], [], [], np.eye(channels), dt)
    A = np.zeros((k, k))
    A[1:, :-1] = np.eye(k - 1)
    B = np.zeros((k, 1))
    B[0, 0] = 1.0
    C = np.zeros((1, k))
    C[0, -1] = 1.0
    one = control.ss(A, B, C, np.zeros((1, 1)), dt)
    return control.append(*([one] * channels))


def split_delay(delay: float, dt: float) -> tuple[int, float]:
    """delay = k dt + r with 0 <= r < dt (r = 0 within 1e-9 dt of a whole number of samples)."""
    k = math.floor(delay / dt + 1e-9)
    r = delay - k * dt
    return k, (0.0 if r < 1e-9 * dt else r)


def discrete_controller(K: control.StateSpace, dt: float) -> control.StateSpace:
    """Forward Euler of the controller, as ``ControllerBlock.step``: xc+ = xc + dt (A xc + B y)."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (K.A, K.B, K.C, K.D))
    return control.ss(np.eye(A.shape[0]) + dt * A, dt * B, C, D, dt)


def sampled_components(plant: control.StateSpace, controller: control.StateSpace, dt: float, delay: float,
                       pade_order: int) -> tuple[control.StateSpace, control.StateSpace]:
    """(plant with delay and zero-order hold, Euler controller), discrete with period ``dt``."""
    n_in = plant.ninputs
    k, r = split_delay(delay, dt)
    P = control.sample_system(plant * pade_delay(r, pade_order, n_in), dt, method="zoh")
    P = P * sample_delay(k, n_in, dt)
    return P, discrete_controller(controller, dt)


def continuous_components(plant: control.StateSpace, controller: control.StateSpace, dt: float, delay: float,
                          pade_order: int) -> tuple[control.StateSpace, control.StateSpace]:
    """(plant behind a Pade approximation of exp(-s (dt/2 + delay)), controller), continuous."""
    return plant * pade_delay(0.5 * dt + delay, pade_order, plant.ninputs), controller


def loop_at_input(P: control.StateSpace, K: control.StateSpace) -> control.StateSpace:
    """L_i = -K P (negative-feedback convention), square over the actuators."""
    return -(K * P)


def loop_at_output(P: control.StateSpace, K: control.StateSpace) -> control.StateSpace:
    """L_o = -P K, square over the measurements."""
    return -(P * K)


def broken_loop(P: control.StateSpace, K: control.StateSpace, channel: int) -> control.StateSpace:
    """L_j: the loop broken at actuator ``channel``, the others closed (SISO, negative feedback)."""
    return -close_loops(K * P, channel)


def closed_loop_poles(P: control.StateSpace, K: control.StateSpace) -> np.ndarray:
    """Poles of the loop with every channel closed (z for a discrete loop, s otherwise)."""
    return np.linalg.eigvals(closed_loop_matrix(K * P))


def equivalent_s(poles: np.ndarray, dt: float | None) -> np.ndarray:
    """Continuous-time equivalents s = ln(z)/dt of discrete poles (unchanged if continuous)."""
    if not dt:
        return np.asarray(poles)
    with np.errstate(divide="ignore"):
        return np.log(np.asarray(poles, dtype=complex)) / dt


def modes(poles: np.ndarray) -> list[dict]:
    """Each mode once (conjugate pairs merged): real, imaginary part, natural frequency, damping."""
    out = []
    for p in sorted(poles, key=lambda z: (abs(z), z.imag)):
        if p.imag < -1e-12 * max(1.0, abs(p)):
            continue
        wn = abs(p)
        out.append({"real": float(p.real), "imag": float(abs(p.imag)), "omega_n_rad_s": float(wn),
                    "damping": float(-p.real / wn) if wn > 0 else float("nan")})
    return out


# --- time responses of the linear model (the cross-check) ------------------------------------------

RESPONSE_SIGNALS = ("h", "vh", "vx", "vy", "phi", "theta", "psi", "p", "q", "r")


@dataclass
class LinearResponse:
    """Response of a linear closed loop at t_n = n dt: plant outputs and actuator commands (absolute)."""
    t: np.ndarray
    plant: dict[str, np.ndarray]
    actuators: dict[str, np.ndarray]      # the commands applied over [t_n, t_n+1]


def closed_loop_with_commands(loop: LinearLoop, model: str, dt: float, delay: float,
                              pade_order: int) -> control.StateSpace:
    """Whole linear closed loop (all plant and controller states) from the commands CL_INPUTS[:3]
    to the plant's outputs and the actuators; ``model`` is "sampled" or "continuous" (module
    docstring, step 4). States: the plant's, its delay states, then the controller's."""
    P = loop.plant_full[:, [INPUT_NAMES.index(n) for n in ACTUATORS]]
    K = loop.controller_full
    if model == "sampled":
        P, K = sampled_components(P, K, dt, delay, pade_order)
    elif model == "continuous":
        P, K = continuous_components(P, K, dt, delay, pade_order)
    else:
        raise ValueError(f"model must be 'sampled' or 'continuous', got {model!r}")
    P = control.ss(P, inputs=list(ACTUATORS), outputs=[f"p_{n}" for n in OUTPUT_NAMES], name="plant")
    K = control.ss(K, inputs=[f"c_{n}" for n in UC_NAMES], outputs=[f"k_{n}" for n in YC_NAMES], name="ctrl")
    connections = [[f"plant.{n}", f"ctrl.k_{n}"] for n in ACTUATORS]
    connections += [[f"ctrl.c_{n}", f"plant.p_{n}"] for n in MEASURED]
    return control.interconnect([P, K], connections=connections,
                                inplist=[f"ctrl.c_{n}" for n in COMMANDS[:3]], inputs=list(COMMANDS[:3]),
                                outlist=[f"plant.p_{n}" for n in OUTPUT_NAMES] + [f"ctrl.k_{n}" for n in ACTUATORS],
                                outputs=list(OUTPUT_NAMES) + list(ACTUATORS), check_unused=False)


def linear_response(loop: LinearLoop, commands, x_plant0, xc0, duration: float, dt: float, *,
                    model: str = "sampled", delay: float = 0.0, pade_order: int = 2) -> LinearResponse:
    """Response of the linearised loop to constant ``commands`` (psi_cmd, vh_cmd, speed_cmd) from
    the plant state ``x_plant0`` and controller state ``xc0`` (absolute values; the model works on
    the deviations from the equilibrium, delay states start at rest).

    The equilibrium's constant rates (x, y in level flight; xi_z with a mass error) act on
    downstream states only (:func:`structure`), which no compared signal depends on."""
    eq = loop.equilibrium
    sys = closed_loop_with_commands(loop, model, dt, delay, pade_order)
    n_steps = int(round(duration / dt))
    t = np.arange(n_steps + 1) * dt
    n_p, n_c = len(STATE_NAMES), len(XC_NAMES)
    x0 = np.zeros(sys.nstates)
    x0[:n_p] = np.asarray(x_plant0, dtype=float) - eq.x_plant
    x0[sys.nstates - n_c:] = np.asarray(xc0, dtype=float) - eq.xc
    du = np.asarray(commands, dtype=float)[:3] - eq.commands[:3]
    U = np.repeat(du[:, None], len(t), axis=1)
    resp = control.forced_response(sys, T=t, U=U, X0=x0)
    y = np.asarray(resp.outputs)
    plant = {n: eq.y_plant[i] + y[i] for i, n in enumerate(OUTPUT_NAMES)}
    act = {n: eq.u_plant[i] + y[len(OUTPUT_NAMES) + i] for i, n in enumerate(ACTUATORS)}
    return LinearResponse(t, plant, act)


# Signals compared by the cross-check, in groups of like signals: each signal's error is
# measured against the largest excursion within its group (a weakly excited component, such
# as vx in a hover heading step, is judged on the scale of its group, not on its own).
COMPARISON_GROUPS = {
    "h": ("h",), "vh": ("vh",), "horizontal velocity": ("vx", "vy"), "tilt": ("phi", "theta"),
    "heading": ("psi",), "roll and pitch rate": ("p", "q"), "yaw rate": ("r",),
    "main-rotor thrust": ("Tm",), "tail-rotor thrust": ("Tt",), "cyclic": ("delta_lon", "delta_lat"),
}


def response_errors(reference: dict[str, np.ndarray], model: dict[str, np.ndarray]) -> dict[str, dict]:
    """Per signal: ``max |model - reference|`` (absolute), the group's excursion
    ``max over the group of max |reference - reference[0]|`` and their ratio (the relative
    error the tolerance applies to). Signals absent from either side are skipped."""
    out = {}
    for group, names in COMPARISON_GROUPS.items():
        names = [n for n in names if n in reference and n in model]
        if not names:
            continue
        excursion = max(float(np.max(np.abs(reference[n] - reference[n][0]))) for n in names)
        for n in names:
            err = float(np.max(np.abs(np.asarray(model[n]) - np.asarray(reference[n]))))
            out[n] = {"group": group, "max_abs_error": err, "excursion": excursion,
                      "relative_error": err / excursion if excursion > 0 else float("inf")}
    return out

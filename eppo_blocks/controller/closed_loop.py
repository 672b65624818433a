"""Closed loop of the plant block and the controller block, without FMUs.

At each communication step t_n = n h (h = 0.02 s by default) the plant's outputs at t_n go
to :meth:`ControllerBlock.step`, whose commands are held by :func:`eppo_blocks.plant.dynamics.advance`
over [t_n, t_n + h] (the Gauss-Seidel order of a co-simulation master: controller, then plant).
:func:`step_metrics` computes rise time, overshoot and settling time of a step response.
:func:`simulate_design_model` runs the continuous controller on the design model of the
Lyapunov argument (eppo_blocks.controller.backstepping), with V2 along the trajectory.

``python -m eppo_blocks.controller.closed_loop`` prints the figures of the closed-loop checks.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from eppo_blocks.controller.law import UC_NAMES, YC_NAMES, ControllerBlock, initial_controller_state, inputs_from
from eppo_blocks.controller.params import ControllerParams, load_controller_params
from eppo_blocks.plant.dynamics import OUTPUT_NAMES, advance, plant_output
from eppo_blocks.plant.params import PlantParams, load_plant_params, mass_properties
from eppo_blocks.plant.trim import trim
from eppo_blocks import defaults

Commands = Callable[[float], Mapping[str, float]]


@dataclass
class ClosedLoopRun:
    """Sampled signals of a closed-loop run: ``t`` and one array per plant/controller output name."""
    t: np.ndarray
    plant: dict[str, np.ndarray]
    controller: dict[str, np.ndarray]
    xc: np.ndarray              # controller state used at t (before its step)
    uc: np.ndarray              # controller inputs at t (UC_NAMES)
    true_lambda: np.ndarray     # rows [Ixx, Iyy, Izz, Ixz, m] of the plant at t


def simulate(plant: PlantParams, controller: ControllerParams, commands: Commands, duration: float, *,
             step: float = defaults.STEP, speed: float = 0.0, h0: float = 3.0, heading: float = 0.0,
             xc0=None) -> ClosedLoopRun:
    """Start at the plant's trim (``speed`` m/s along ``heading``, altitude ``h0``) and fly.

    ``commands(t)`` returns psi_cmd, vh_cmd, speed_cmd, spray_on at t. Time is t_n = n step."""
    point = trim(plant, speed=speed, heading=heading, h=h0)
    x = point.x.copy()
    block = ControllerBlock(controller, xc0)
    n_steps = int(round(duration / step))
    t = np.arange(n_steps + 1) * step
    ys, us, xcs, ucs, lams = [], [], [], [], []
    for n in range(n_steps + 1):
        y = plant_output(0.0, x, None, plant)
        meas = dict(zip(OUTPUT_NAMES, y))
        cmd = commands(float(t[n]))
        uc = inputs_from(cmd, meas)
        ucs.append(uc)
        xcs.append(block.state.copy() if block.state is not None else initial_controller_state(uc, controller))
        out = block.step(uc, step) if n < n_steps else block.outputs(uc)
        ys.append(y)
        us.append([out[name] for name in YC_NAMES])
        m, Ixx, Iyy, Izz, _, _ = mass_properties(plant.airframe, x[14])
        lams.append([Ixx, Iyy, Izz, plant.airframe.Ixz_empty, m])   # the plant's Lambda at t
        if n < n_steps:
            u = [out["Tm"], out["Tt"], out["delta_lon"], out["delta_lat"], float(cmd.get("spray_on", 0.0)),
                 0.0, 0.0, 0.0]
            x = advance(x, u, step, plant)
    ys, us = np.array(ys), np.array(us)
    return ClosedLoopRun(t, {name: ys[:, i] for i, name in enumerate(OUTPUT_NAMES)},
                         {name: us[:, i] for i, name in enumerate(YC_NAMES)}, np.array(xcs), np.array(ucs),
                         np.array(lams))


@dataclass
class DesignModelRun:
    """Continuous closed loop of the design model: V2 and its dissipation -V2' bound along it."""
    t: np.ndarray
    V2: np.ndarray
    dissipation: np.ndarray     # delta1^T K1 delta1 + delta2^T K2 delta2 (V2' = -this without projection)
    states: np.ndarray          # [phi, theta, psi, h, p, q, r, vh, vx, vy]
    xc: np.ndarray


DESIGN_STATE_NAMES = ("phi", "theta", "psi", "h", "p", "q", "r", "vh", "vx", "vy")


def design_model_rates(s: np.ndarray, tau: np.ndarray, lam: np.ndarray, gravity: float) -> np.ndarray:
    """The model of the Lyapunov argument (eppo_blocks.controller.backstepping), driven by tau = [L, M, N, Fz].

    J w' = tau_LMN - w x J w; m vh' = Fz - m g; ZYX Euler kinematics; the rotor force is
    T = Fz / (cos phi cos theta) along the body's -z axis, which moves vx, vy. Written from the
    rigid-body equations with numpy's cross product, not from the regressor."""
    phi, theta, psi, _h, p, q, r, vh, _vx, _vy = s
    Ixx, Iyy, Izz, Ixz, m = lam
    J = np.array([[Ixx, 0.0, -Ixz], [0.0, Iyy, 0.0], [-Ixz, 0.0, Izz]])
    w = np.array([p, q, r])
    dw = np.linalg.solve(J, tau[:3] - np.cross(w, J @ w))
    sf, cf, tt, ct = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
    T = tau[3] / (cf * ct)
    sp, cp, st = math.sin(psi), math.cos(psi), math.sin(theta)
    ax = -(cf * st * cp + sf * sp) * T / m          # -(R e3)_north T / m
    ay = -(cf * st * sp - sf * cp) * T / m
    return np.array([p + (q * sf + r * cf) * tt, q * cf - r * sf, (q * sf + r * cf) / ct, vh,
                     dw[0], dw[1], dw[2], tau[3] / m - gravity, ax, ay])


def simulate_design_model(controller: ControllerParams, lam_true, commands: Mapping[str, float], s0,
                          duration: float, dt: float = 0.002) -> DesignModelRun:
    """RK4 (step ``dt``) of the design model and the continuous controller (controller_update),
    constant true parameters ``lam_true`` and constant ``commands``; V2 sampled at every step."""
    from eppo_blocks.controller.backstepping import lyapunov_V2
    from eppo_blocks.controller.law import IXC, XC_NAMES, control_law
    lam_true = np.asarray(lam_true, dtype=float)
    g = controller.nominal.gravity
    ns = len(DESIGN_STATE_NAMES)

    def uc_of(s):
        meas = dict(zip(DESIGN_STATE_NAMES, s), x=0.0, y=0.0)
        return inputs_from(commands, meas)

    def rates(z):
        s, xc = z[:ns], z[ns:]
        law = control_law(xc, uc_of(s), controller)
        return np.concatenate((design_model_rates(s, law.terms.tau_d, lam_true, g), law.xc_rate)), law

    z = np.concatenate((np.asarray(s0, dtype=float), initial_controller_state(uc_of(s0), controller)))
    n_steps = int(round(duration / dt))
    xi = slice(IXC["xi_phi"], IXC["xi_z"] + 1)
    out_t, out_V, out_D, out_s, out_xc = [], [], [], [], []
    for n in range(n_steps + 1):
        k1, law = rates(z)
        d1, d2 = law.terms.delta1, law.terms.delta2
        xc = z[ns:]
        out_t.append(n * dt)
        out_V.append(lyapunov_V2(d1, d2, xc[xi], xc[len(XC_NAMES) - 5:], lam_true, controller.Ki,
                                 controller.Theta_inv))
        out_D.append(float(d1 @ (controller.K1 * d1) + d2 @ (controller.K2 * d2)))
        out_s.append(z[:ns].copy())
        out_xc.append(xc.copy())
        if n == n_steps:
            break
        k2, _ = rates(z + 0.5 * dt * k1)
        k3, _ = rates(z + 0.5 * dt * k2)
        k4, _ = rates(z + dt * k3)
        z = z + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return DesignModelRun(np.array(out_t), np.array(out_V), np.array(out_D), np.array(out_s), np.array(out_xc))


@dataclass(frozen=True)
class StepMetrics:
    """Step-response figures: 10-90 % rise time (s), overshoot (% of the step), 2 % settling time (s)."""
    rise_time: float
    overshoot: float
    settling_time: float
    final_value: float


def step_metrics(t: np.ndarray, y: np.ndarray, t_step: float, initial: float, target: float,
                 band: float = 0.02) -> StepMetrics:
    """Figures of the response ``y`` to a step from ``initial`` to ``target`` applied at ``t_step``.

    Rise time: from the first crossing of 10 % to the first of 90 % of the step. Overshoot:
    largest excursion beyond the target, in % of the step. Settling: time after ``t_step`` from
    which |y - target| stays within ``band`` x |step| (nan if it never settles in the record)."""
    size = target - initial
    after = t >= t_step
    tt, frac = t[after], (y[after] - initial) / size
    def first(level):
        idx = np.nonzero(frac >= level)[0]
        return tt[idx[0]] if idx.size else math.nan
    rise = first(0.9) - first(0.1)
    overshoot = max(0.0, float(np.max(frac)) - 1.0) * 100.0
    outside = np.nonzero(np.abs(frac - 1.0) > band)[0]
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == len(frac) - 1:
        settling = math.nan
    else:
        settling = float(tt[outside[-1] + 1] - t_step)
    return StepMetrics(float(rise), overshoot, settling, float(y[-1]))


def constant_commands(**values) -> Commands:
    """Commands that do not change: psi_cmd, vh_cmd, speed_cmd, spray_on (0 unless given)."""
    base = dict(psi_cmd=0.0, vh_cmd=0.0, speed_cmd=0.0, spray_on=0.0)
    base.update(values)
    return lambda t: base


def step_commands(name: str, value: float, at: float, **others) -> Commands:
    """One command stepping from 0 to ``value`` at ``at``; the others constant."""
    base = dict(psi_cmd=0.0, vh_cmd=0.0, speed_cmd=0.0, spray_on=0.0)
    base.update(others)
    stepped = dict(base, **{name: value})
    return lambda t: stepped if t >= at else base


# --- the closed-loop check scenarios (from hover or level-flight trim at 3 m altitude) ---------------
STEP_AT = 5.0      # s: the steps come after the estimates have settled from their initial values


def yaw_step_run(plant: PlantParams, controller: ControllerParams, angle: float = math.radians(30.0),
                 duration: float = 15.0) -> ClosedLoopRun:
    """Hover, psi_cmd steps from 0 to ``angle`` at STEP_AT."""
    return simulate(plant, controller, step_commands("psi_cmd", angle, STEP_AT), duration)


def vh_step_run(plant: PlantParams, controller: ControllerParams, vh: float = 1.0,
                duration: float = 12.0) -> ClosedLoopRun:
    """Hover, vh_cmd steps from 0 to ``vh`` at STEP_AT."""
    return simulate(plant, controller, step_commands("vh_cmd", vh, STEP_AT), duration)


def level_spraying_run(plant: PlantParams, controller: ControllerParams, duration: float = 60.0,
                       speed: float = 3.0) -> ClosedLoopRun:
    """Level flight at ``speed`` north at 3 m from its trim, nozzle open from t = 0."""
    return simulate(plant, controller, constant_commands(speed_cmd=speed, spray_on=1.0), duration, speed=speed)


def climb_while_spraying_run(plant: PlantParams, controller: ControllerParams,
                             duration: float = 20.0) -> ClosedLoopRun:
    """Level flight at 3 m/s while spraying, a 1 m/s climb from 5 s to 10 s: the mass-error test."""
    base = dict(psi_cmd=0.0, vh_cmd=0.0, speed_cmd=3.0, spray_on=1.0)
    climb = dict(base, vh_cmd=1.0)
    return simulate(plant, controller, lambda t: climb if 5.0 <= t < 10.0 else base, duration, speed=3.0)


def true_lambda(plant: PlantParams) -> np.ndarray:
    """The plant's Lambda = [Ixx, Iyy, Izz, Ixz, m] with its configured payload."""
    m, Ixx, Iyy, Izz, _, _ = mass_properties(plant.airframe, plant.payload.payload_mass)
    return np.array([Ixx, Iyy, Izz, plant.airframe.Ixz_empty, m])


def rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def main() -> None:  # pragma: no cover - the report's figures, see the module docstring
    cp = load_controller_params()
    for payload in defaults.PAPER_PAYLOADS:
        plant = load_plant_params(payload)
        m_true = mass_properties(plant.airframe, plant.payload.payload_mass)[0]
        print(f"--- {payload} (true mass {m_true:g} kg, m_hat0 {cp.gains.m_hat0:g} kg)")
        run = yaw_step_run(plant, cp)
        m = step_metrics(run.t, run.plant["psi"], STEP_AT, 0.0, math.radians(30.0))
        after = run.t >= STEP_AT
        drift = np.hypot(run.plant["x"][after] - run.plant["x"][after][0], run.plant["y"][after] - run.plant["y"][after][0])
        print(f"yaw step 30 deg at {STEP_AT:g} s: rise {m.rise_time:.2f} s, overshoot {m.overshoot:.1f} %, "
              f"settling (2 %) {m.settling_time:.2f} s; during it |h - 3| <= "
              f"{np.max(np.abs(run.plant['h'][after] - 3.0)):.3f} m, horizontal drift <= {np.max(drift):.2f} m, "
              f"saturated steps {int(run.controller['saturated'].sum())}")
        run = vh_step_run(plant, cp)
        m = step_metrics(run.t, run.plant["vh"], STEP_AT, 0.0, 1.0)
        print(f"vh step +1 m/s at {STEP_AT:g} s: rise {m.rise_time:.2f} s, overshoot {m.overshoot:.1f} %, "
              f"settling (2 %) {m.settling_time:.2f} s; |psi| <= {np.max(np.abs(run.plant['psi'])):.2e} rad")
        run = level_spraying_run(plant, cp)
        lam = run.true_lambda[:, 4]
        print(f"level 3 m/s spraying 60 s: max |h - 3| {np.max(np.abs(run.plant['h'] - 3.0)):.3f} m "
              f"(after 10 s: {np.max(np.abs(run.plant['h'][run.t >= 10] - 3.0)):.4f} m); mass {lam[0]:.2f} -> "
              f"{lam[-1]:.2f} kg, m_hat {run.controller['m_hat'][0]:.2f} -> {run.controller['m_hat'][-1]:.3f} kg "
              f"(|m_hat - m| at 10 s {abs(run.controller['m_hat'][500] - lam[500]):.3f} kg, end "
              f"{abs(run.controller['m_hat'][-1] - lam[-1]):.4f} kg), m_hat in "
              f"[{run.controller['m_hat'].min():.2f}, {run.controller['m_hat'].max():.2f}] within "
              f"[{cp.gains.m_min:g}, {cp.gains.m_max:g}]")
    plant = load_plant_params(defaults.PAYLOAD)
    m_true = mass_properties(plant.airframe, plant.payload.payload_mass)[0]
    for adapt in (1.0, 0.0):
        run = climb_while_spraying_run(plant, cp.replace_gains(adapt=adapt, m_hat0=1.3 * m_true))
        print(f"30 % mass error (m_hat0 {1.3 * m_true:.1f} kg, true {m_true:g} kg), adaptation "
              f"{'on ' if adapt else 'off'}: e_z rms {rms(run.controller['e_z']):.3f} m, max "
              f"{np.max(np.abs(run.controller['e_z'])):.3f} m, final {run.controller['e_z'][-1]:.3f} m; "
              f"e_vh rms {rms(run.controller['e_vh']):.3f} m/s; m_hat end {run.controller['m_hat'][-1]:.2f} kg "
              f"(true {run.true_lambda[-1, 4]:.2f})")
    design = simulate_design_model(cp, true_lambda(plant), DESIGN_COMMANDS, DESIGN_S0, 8.0)
    dV = np.diff(design.V2)
    print(f"design model, constant Lambda: V2 {design.V2[0]:.4f} -> {design.V2[-1]:.4f}, largest step change "
          f"{dV.max():.3e} (non-increasing: {bool(np.all(dV <= 1e-12 * design.V2[0]))})")


# Initial state and commands of the V2 check on the design model (tests and report share them).
DESIGN_S0 = (0.05, -0.03, 0.2, 3.0, 0.1, -0.1, 0.05, 0.2, 0.5, -0.3)
DESIGN_COMMANDS = dict(psi_cmd=0.6, vh_cmd=0.5, speed_cmd=2.0, spray_on=0.0)


if __name__ == "__main__":  # pragma: no cover
    main()

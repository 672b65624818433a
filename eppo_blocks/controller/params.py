"""Parameter schemas of the adaptive backstepping flight controller (design.md section 4).

Two sets, both data in ``models/``:

* :class:`NominalModel` -- what the controller knows about the airframe: the rotor geometry,
  hub stiffness, flapping gains and time constant, torque model, actuator and flapping limits
  and the nozzle's mass flow. Its keys are the plant's own keys (same names, units and
  ranges, copied from :mod:`eppo_blocks.plant.params`) and it is read from the same files
  (``airframe.toml``, ``limits.toml``, ``spray.toml``), so that a master can set the plant
  and the controller from one parameter set. Mass and inertias are *not* in it: the
  controller estimates them.
* :class:`ControllerGains` -- gains, reference filters, the adaptation gain Theta (a full
  5 x 5 matrix over Lambda = [Ixx, Iyy, Izz, Ixz, m], checked symmetric positive definite),
  the initial estimates and their box bounds (``models/controller_gains.toml``).

Index convention of Theta: ``Theta_ij`` is row i, column j, 1-based over Lambda. Units follow
from ``Lambda_hat' = -Theta Y^T delta2``: inertia-inertia kg.m2.s2, inertia-mass kg.s2,
mass-mass kg.s2/m2 (angles in rad are dimensionless).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from models import model_path

from eppo_blocks import paramfile
from eppo_blocks.paramfile import ParameterError, param
from eppo_blocks.plant.params import Aero, Airframe, Limits, Spray

LAMBDA_NAMES = ("Ixx", "Iyy", "Izz", "Ixz", "m")

# --- nominal model: a copy of the plant's declarations for the keys the controller uses -----
NOMINAL_AIRFRAME_KEYS = ("hm", "xm", "ym", "lt", "ht", "Cma", "Cmb", "A_lon", "A_lat", "B_lon", "B_lat",
                         "tau_flap", "CQ", "DQ", "rotor_direction", "gravity", "rho_air",
                         # the loaded CG of the hover-trim feed-forward (design.md sections 2.4 and 4.1)
                         "mass_empty", "tank_offset")
# The torque at airspeed (design.md section 8.2, eppo_blocks.controller.rotor_inversion.nominal_torque).
NOMINAL_AERO_KEYS = ("airspeed_terms", "rotor_radius", "rotor_speed", "profile_torque_mu2", "inflow_iterations")
NOMINAL_LIMIT_KEYS = ("Tm_min", "Tm_max", "Tt_max", "cyclic_max", "flap_max")
NOMINAL_SPRAY_KEYS = ("spray_flow", "liquid_density")


def _copied_fields(schema: type, keys: tuple[str, ...]) -> list[tuple[str, type, dataclasses.Field]]:
    fields = {f.name: f for f in paramfile.fields_of(schema)}
    out = []
    for key in keys:
        meta = dict(fields[key].metadata)
        meta["description"] = "controller's nominal model: " + meta["description"]
        out.append((key, float, dataclasses.field(metadata=meta)))
    return out


NominalModel = dataclasses.make_dataclass(
    "NominalModel",
    _copied_fields(Airframe, NOMINAL_AIRFRAME_KEYS) + _copied_fields(Limits, NOMINAL_LIMIT_KEYS)
    + _copied_fields(Spray, NOMINAL_SPRAY_KEYS) + _copied_fields(Aero, NOMINAL_AERO_KEYS),
    frozen=True, namespace={"__module__": __name__})
NominalModel.__doc__ = ("The controller's nominal airframe model: the plant's keys of airframe.toml, "
                        "limits.toml, spray.toml and aero.toml that the control law uses (no mass, no inertias).")


def _theta_unit(i: int, j: int) -> str:
    inertia_i, inertia_j = i < 4, j < 4
    if inertia_i and inertia_j:
        return "kg.m2.s2"
    if inertia_i or inertia_j:
        return "kg.s2"
    return "kg.s2/m2"


def theta_key(i: int, j: int) -> str:
    """Parameter name of Theta's entry at 0-based (i, j): ``Theta_<i+1><j+1>``."""
    return f"Theta_{i + 1}{j + 1}"


_THETA_FIELDS = [(theta_key(i, j), float, param(
    _theta_unit(i, j), f"adaptation gain Theta, row {LAMBDA_NAMES[i]}, column {LAMBDA_NAMES[j]} "
                       "(symmetric positive definite as a whole)", min=-1e6, max=1e6))
    for i in range(5) for j in range(5)]


# Upper bounds: far beyond any sane tuning of a helicopter up to a few hundred kg; they exist so
# that every parameter has a finite admissible range (an FMU refuses 1e300 by name).
def _positive(unit: str, what: str, max: float):
    return param(unit, what, min=0.0, min_open=True, max=max)


@dataclass(frozen=True)
class _GainsBase:
    # Outer loop (design.md section 4: heading, cruise speed, vertical speed -> Pi_d).
    k_v: float = _positive("1/s", "horizontal velocity error to acceleration demand", max=50.0)
    k_vi: float = param("1/s2", "integral of the horizontal velocity error (heading frame)", min=0.0, max=100.0)
    e_int_max: float = _positive("m/s", "largest velocity error the velocity integral integrates (anti-windup)", max=20.0)
    tilt_max: float = _positive("rad", "saturation of the roll and pitch demands phi_c, theta_c", max=0.8)
    vh_max: float = _positive("m/s", "saturation of the vertical-speed command", max=20.0)
    omega_att: float = _positive("rad/s", "natural frequency of the roll/pitch reference filters", max=100.0)
    zeta_att: float = _positive("1", "damping ratio of the roll/pitch reference filters", max=10.0)
    omega_psi: float = _positive("rad/s", "natural frequency of the heading reference filter", max=100.0)
    zeta_psi: float = _positive("1", "damping ratio of the heading reference filter", max=10.0)
    tau_vh: float = _positive("s", "time constant of the vertical-speed reference filter", max=100.0)
    # Step 1: delta1 = Pi - Pi_d, Omega_d = Gamma^-1 (Pi_d' - K1 delta1 - Ki xi).
    K1_phi: float = _positive("1/s", "step-1 gain K1 on the roll error", max=100.0)
    K1_theta: float = _positive("1/s", "step-1 gain K1 on the pitch error", max=100.0)
    K1_psi: float = _positive("1/s", "step-1 gain K1 on the heading error", max=100.0)
    K1_z: float = _positive("1/s", "step-1 gain K1 on the height error", max=100.0)
    Ki_phi: float = param("1/s2", "step-1 integral gain Ki on the roll error", min=0.0, max=1000.0)
    Ki_theta: float = param("1/s2", "step-1 integral gain Ki on the pitch error", min=0.0, max=1000.0)
    Ki_psi: float = param("1/s2", "step-1 integral gain Ki on the heading error", min=0.0, max=1000.0)
    Ki_z: float = param("1/s2", "step-1 integral gain Ki on the height error", min=0.0, max=1000.0)
    # Step 2: tau_d = Y Lambda_hat - Gamma^T delta1 - K2 delta2.
    K2_p: float = _positive("N.m.s/rad", "step-2 gain K2 on the roll-rate error", max=10000.0)
    K2_q: float = _positive("N.m.s/rad", "step-2 gain K2 on the pitch-rate error", max=10000.0)
    K2_r: float = _positive("N.m.s/rad", "step-2 gain K2 on the yaw-rate error", max=10000.0)
    K2_vh: float = _positive("N.s/m", "step-2 gain K2 on the vertical-speed error", max=100000.0)
    # Adaptation switches.
    adapt: float = param("1", "1: update Lambda_hat by the adaptive law; 0: estimates frozen (except spray feed-forward)",
                         min=0.0, max=1.0, integer=True)
    spray_feedforward: float = param("1", "1: the known spray mass flow feeds m_hat forward while spray_on; 0: off",
                                     min=0.0, max=1.0, integer=True)
    # Initial estimates and box bounds of Lambda_hat.
    Ixx_hat0: float = _positive("kg.m2", "initial estimate of Ixx", max=1000.0)
    Iyy_hat0: float = _positive("kg.m2", "initial estimate of Iyy", max=1000.0)
    Izz_hat0: float = _positive("kg.m2", "initial estimate of Izz", max=1000.0)
    Ixz_hat0: float = param("kg.m2", "initial estimate of Ixz", min=-100.0, max=100.0)
    m_hat0: float = _positive("kg", "initial estimate of the mass m", max=1000.0)
    Ixx_min: float = _positive("kg.m2", "lower bound of the Ixx estimate", max=1000.0)
    Ixx_max: float = _positive("kg.m2", "upper bound of the Ixx estimate", max=1000.0)
    Iyy_min: float = _positive("kg.m2", "lower bound of the Iyy estimate", max=1000.0)
    Iyy_max: float = _positive("kg.m2", "upper bound of the Iyy estimate", max=1000.0)
    Izz_min: float = _positive("kg.m2", "lower bound of the Izz estimate", max=1000.0)
    Izz_max: float = _positive("kg.m2", "upper bound of the Izz estimate", max=1000.0)
    Ixz_min: float = param("kg.m2", "lower bound of the Ixz estimate", min=-100.0, max=100.0)
    Ixz_max: float = param("kg.m2", "upper bound of the Ixz estimate", min=-100.0, max=100.0)
    m_min: float = _positive("kg", "lower bound of the mass estimate", max=1000.0)
    m_max: float = _positive("kg", "upper bound of the mass estimate", max=1000.0)
    # Step 3: inversion of the force/moment model.
    inversion_iterations: float = param("1", "fixed-point iterations of the rotor force/moment inversion",
                                        min=1.0, max=50.0, integer=True)
    rate_cancellation: float = param("1", "fraction c of the rotor's rate damping the cyclic cancels: the steady "
                                     "flapping model is inverted at the rate c Omega + (1 - c) Omega_d",
                                     min=0.0, max=1.0)
    # The communication step the law was checked at: doStep refuses a longer one, and a master
    # reads it before the run (orchestrator/cosim/checks.py, "step_max").
    step_max: float = param("s", "largest communication step the controller accepts (a longer doStep is refused)",
                            min=0.0, min_open=True, max=1.0)


ControllerGains = dataclasses.make_dataclass("ControllerGains", _THETA_FIELDS, bases=(_GainsBase,),
                                             frozen=True, namespace={"__module__": __name__})
ControllerGains.__doc__ = "Gains, reference filters, adaptation gain Theta, initial estimates and bounds."


@dataclass(frozen=True)
class ControllerParams:
    """Everything the controller needs, checked together (see :func:`check_consistency`).

    Derived, read-only arrays (``K1``, ``Ki``, ``K2``, ``Theta``, ``Theta_inv``, ``lambda0``,
    ``lambda_min``, ``lambda_max``, ``flap_matrix_inv``) are computed once here."""
    nominal: NominalModel
    gains: ControllerGains

    def __post_init__(self):
        check_consistency(self.nominal, self.gains, origin="controller parameters")
        g = self.gains
        put = lambda name, value: object.__setattr__(self, name, value)
        put("K1", np.array([g.K1_phi, g.K1_theta, g.K1_psi, g.K1_z]))
        put("Ki", np.array([g.Ki_phi, g.Ki_theta, g.Ki_psi, g.Ki_z]))
        put("K2", np.array([g.K2_p, g.K2_q, g.K2_r, g.K2_vh]))
        put("Theta", theta_matrix(g))
        put("Theta_inv", np.linalg.inv(self.Theta))
        put("lambda0", np.array([g.Ixx_hat0, g.Iyy_hat0, g.Izz_hat0, g.Ixz_hat0, g.m_hat0]))
        put("lambda_min", np.array([g.Ixx_min, g.Iyy_min, g.Izz_min, g.Ixz_min, g.m_min]))
        put("lambda_max", np.array([g.Ixx_max, g.Iyy_max, g.Izz_max, g.Ixz_max, g.m_max]))
        n = self.nominal
        put("flap_matrix_inv", np.linalg.inv(np.array([[n.A_lon, n.A_lat], [n.B_lon, n.B_lat]])))

    @property
    def spray_mass_rate(self) -> float:
        """Known mass flow of the nozzle while spraying, kg/s (design.md section 2: rho_p Q)."""
        return self.nominal.spray_flow * self.nominal.liquid_density

    def flat(self) -> dict[str, float]:
        """All values as ``{name: value}`` (names unique across both sets): the FMU's parameters."""
        return paramfile.flatten((self.nominal, self.gains))

    @classmethod
    def from_flat(cls, values: dict[str, float], origin: str) -> "ControllerParams":
        """Inverse of :meth:`flat`; an unknown, missing or invalid value names ``origin`` and the key."""
        parts = paramfile.parts_from_flat(SCHEMAS, values, origin, "controller")
        check_consistency(*parts, origin=origin)
        return cls(*parts)

    def replace_gains(self, **changes) -> "ControllerParams":
        """A copy with some gains changed (checked again), e.g. ``adapt=0.0``."""
        return ControllerParams(self.nominal, dataclasses.replace(self.gains, **changes))


SCHEMAS = (NominalModel, ControllerGains)


def _names(schema: type) -> list[str]:
    return [name for name, _, _ in paramfile.describe(schema)]


ALL_NAMES = frozenset(name for schema in SCHEMAS for name in _names(schema))


def theta_matrix(gains) -> np.ndarray:
    """Theta as a 5 x 5 array from its 25 entries ``Theta_ij``."""
    return np.array([[getattr(gains, theta_key(i, j)) for j in range(5)] for i in range(5)])


def check_consistency(nominal, gains, origin: str) -> None:
    """Checks that involve more than one value; each error names the offending key."""
    if nominal.rotor_direction not in (-1.0, 1.0):
        raise ParameterError(origin, "rotor_direction", f"must be +1 or -1, got {nominal.rotor_direction!r}")
    if nominal.Tm_min >= nominal.Tm_max:
        raise ParameterError(origin, "Tm_min", f"must be below Tm_max ({nominal.Tm_min} >= {nominal.Tm_max})")
    det = nominal.A_lon * nominal.B_lat - nominal.A_lat * nominal.B_lon
    if abs(det) < 1e-9:
        raise ParameterError(origin, "A_lon", "flapping gain matrix [[A_lon, A_lat], [B_lon, B_lat]] is singular: "
                                              "the cyclic cannot be solved for (paper's eqs. 33-34)")
    if nominal.hm * nominal.Tm_min + nominal.Cma <= 0.0 or nominal.hm * nominal.Tm_min + nominal.Cmb <= 0.0:
        raise ParameterError(origin, "Cma", "hm*Tm + Cma and hm*Tm + Cmb must be positive: the flapping "
                                            "moment could not be inverted")
    theta = theta_matrix(gains)
    for i in range(5):
        for j in range(i + 1, 5):
            a, b = theta[i, j], theta[j, i]
            if abs(a - b) > 1e-12 * max(abs(a), abs(b), 1e-300):
                raise ParameterError(origin, theta_key(i, j), f"Theta must be symmetric: {theta_key(i, j)} = {a!r} "
                                                              f"but {theta_key(j, i)} = {b!r}")
    try:
        np.linalg.cholesky(theta)
    except np.linalg.LinAlgError:
        smallest = float(np.min(np.linalg.eigvalsh(theta)))
        raise ParameterError(origin, "Theta", f"Theta (Theta_11..Theta_55) must be positive definite; its "
                                              f"smallest eigenvalue is {smallest:.6g}") from None
    lam0 = (gains.Ixx_hat0, gains.Iyy_hat0, gains.Izz_hat0, gains.Ixz_hat0, gains.m_hat0)
    for name, value in zip(LAMBDA_NAMES, lam0):
        lo, hi = getattr(gains, f"{name}_min"), getattr(gains, f"{name}_max")
        if not lo < hi:
            raise ParameterError(origin, f"{name}_min", f"must be below {name}_max ({lo} >= {hi})")
        if not lo <= value <= hi:
            raise ParameterError(origin, f"{name}_hat0", f"initial estimate {value} lies outside its bounds "
                                                          f"[{lo}, {hi}]")
    if max(gains.Ixz_min ** 2, gains.Ixz_max ** 2) >= gains.Ixx_min * gains.Izz_min:
        raise ParameterError(origin, "Ixz_max", "the box must keep the estimated inertia matrix positive "
                                                "definite: need max(Ixz_min^2, Ixz_max^2) < Ixx_min * Izz_min")


def nominal_from_plant_sets(airframe: Airframe, limits: Limits, spray: Spray, aero: Aero | None = None):
    """The controller's nominal model from the plant's own parameter sets (same keys);
    ``aero`` None reads ``models/aero.toml``."""
    aero = paramfile.load(Aero, model_path("aero")) if aero is None else aero
    values = {key: getattr(airframe, key) for key in NOMINAL_AIRFRAME_KEYS}
    values.update({key: getattr(limits, key) for key in NOMINAL_LIMIT_KEYS})
    values.update({key: getattr(spray, key) for key in NOMINAL_SPRAY_KEYS})
    values.update({key: getattr(aero, key) for key in NOMINAL_AERO_KEYS})
    return NominalModel(**values)


def load_controller_params(gains: str | Path = "controller_gains", *, airframe: str | Path = "airframe",
                           limits: str | Path = "limits", spray: str | Path = "spray",
                           aero: str | Path = "aero") -> ControllerParams:
    """Load the controller's parameters from models/ (names) or explicit paths."""
    def path(ref):
        return Path(ref) if isinstance(ref, Path) or "/" in str(ref) else model_path(str(ref))
    nominal = nominal_from_plant_sets(paramfile.load(Airframe, path(airframe)), paramfile.load(Limits, path(limits)),
                                      paramfile.load(Spray, path(spray)), paramfile.load(Aero, path(aero)))
    gain_set = paramfile.load(ControllerGains, path(gains))
    check_consistency(nominal, gain_set, origin=f"controller parameters ({path(gains).name}, ...)")
    return ControllerParams(nominal, gain_set)


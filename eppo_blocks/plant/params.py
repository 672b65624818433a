"""Parameter schemas of the helicopter plant (design.md section 2) and their loading from models/.

The numbers live in ``models/*.toml`` with units and sources; this module only declares
what each one is, its unit and its admissible range, and derives the payload-dependent
mass properties (tank as a lumped cube below the empty airframe's centre of gravity).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from models import model_path

from eppo_blocks import paramfile
from eppo_blocks.paramfile import ParameterError, param
from eppo_blocks.defaults import PAYLOAD
from eppo_blocks.plant.mass import mass_properties  # noqa: F401 - its home is mass.py (a compiled kernel)


@dataclass(frozen=True)
class Airframe:
    """Empty airframe: rigid body, main rotor, tail rotor, fuselage drag, tank geometry."""
    mass_empty: float = param("kg", "mass of the empty airframe (tank empty)", min=0.0, min_open=True, max=500.0)
    Ixx_empty: float = param("kg.m2", "roll inertia of the empty airframe about its CG", min=0.0, min_open=True, max=1e3)
    Iyy_empty: float = param("kg.m2", "pitch inertia of the empty airframe about its CG", min=0.0, min_open=True, max=1e3)
    Izz_empty: float = param("kg.m2", "yaw inertia of the empty airframe about its CG", min=0.0, min_open=True, max=1e3)
    Ixz_empty: float = param("kg.m2", "roll-yaw product of inertia of the empty airframe", min=-100.0, max=100.0)
    hm: float = param("m", "main-rotor hub height above the empty airframe's CG", min=0.0, max=5.0)
    xm: float = param("m", "main-rotor hub offset forward of the CG", min=-1.0, max=1.0)
    ym: float = param("m", "main-rotor hub offset right of the CG", min=-1.0, max=1.0)
    lt: float = param("m", "tail-rotor hub distance behind the CG", min=0.0, min_open=True, max=10.0)
    ht: float = param("m", "tail-rotor hub height above the empty airframe's CG", min=-2.0, max=2.0)
    Cma: float = param("N.m/rad", "hub torsional stiffness, longitudinal flapping", min=0.0, max=1e5)
    Cmb: float = param("N.m/rad", "hub torsional stiffness, lateral flapping", min=0.0, max=1e5)
    A_lon: float = param("rad/rad", "longitudinal flapping per longitudinal cyclic", min=-20.0, max=20.0)
    A_lat: float = param("rad/rad", "longitudinal flapping per lateral cyclic (cross term)", min=-20.0, max=20.0)
    B_lon: float = param("rad/rad", "lateral flapping per longitudinal cyclic (cross term)", min=-20.0, max=20.0)
    B_lat: float = param("rad/rad", "lateral flapping per lateral cyclic", min=-20.0, max=20.0)
    tau_flap: float = param("s", "effective rotor-flybar flapping time constant te", min=0.0, min_open=True, max=2.0)
    CQ: float = param("m/N^0.5", "main-rotor torque coefficient of Qm = CQ*Tm^1.5 + DQ", min=0.0, max=1.0)
    DQ: float = param("N.m", "main-rotor profile torque of Qm = CQ*Tm^1.5 + DQ", min=0.0, max=1e4)
    rotor_direction: float = param("1", "sigma: +1 main rotor counter-clockwise seen from above, -1 clockwise",
                                   min=-1.0, max=1.0, integer=True)
    S_fus_x: float = param("m2", "fuselage drag area, body x (frontal)", min=0.0, max=50.0)
    S_fus_y: float = param("m2", "fuselage drag area, body y (side)", min=0.0, max=50.0)
    S_fus_z: float = param("m2", "fuselage drag area, body z (vertical)", min=0.0, max=50.0)
    rho_air: float = param("kg/m3", "air density", min=0.0, min_open=True, max=2.0)
    gravity: float = param("m/s2", "gravitational acceleration", min=0.0, min_open=True, max=20.0)
    tank_volume: float = param("m3", "pesticide tank capacity", min=0.0, max=1.0)
    tank_side: float = param("m", "side of the (cubic, lumped) tank", min=0.0, max=2.0)
    tank_offset: float = param("m", "tank centre below the empty airframe's CG", min=-2.0, max=2.0)


@dataclass(frozen=True)
class Payload:
    """A payload configuration: the liquid in the tank at take-off."""
    payload_mass: float = param("kg", "pesticide mass in the tank at the start", min=0.0, max=200.0)


@dataclass(frozen=True)
class Spray:
    """The nozzle: volumetric flow while spraying, and the liquid's density."""
    spray_flow: float = param("m3/s", "nozzle volumetric flow while spraying", min=0.0, max=1e-3)
    liquid_density: float = param("kg/m3", "density of the sprayed liquid", min=0.0, min_open=True, max=3000.0)


@dataclass(frozen=True)
class Limits:
    """Actuator and flapping saturations."""
    Tm_min: float = param("N", "lowest main-rotor thrust", min=0.0, max=1e4)
    Tm_max: float = param("N", "highest main-rotor thrust", min=0.0, min_open=True, max=1e4)
    Tt_max: float = param("N", "largest tail-rotor thrust magnitude", min=0.0, min_open=True, max=2e3)
    cyclic_max: float = param("rad", "largest cyclic input magnitude (delta_lon, delta_lat)",
                              min=0.0, min_open=True, max=0.6)
    flap_max: float = param("rad", "largest flapping angle magnitude (a, b)", min=0.0, min_open=True, max=0.6)


@dataclass(frozen=True)
class PlantNumerics:
    """Fixed-step integration of the plant."""
    substep: float = param("s", "internal fixed integration substep (RK4)", min=0.0, min_open=True, max=0.1)


@dataclass(frozen=True)
class Aero:
    """Aerodynamics at airspeed (design.md section 8): rotor inflow and flapping, empennage, tail rotor."""
    airspeed_terms: float = param("1", "1: aerodynamics at airspeed (design.md section 8); 0: the hover model of section 2",
                                  min=0.0, max=1.0, integer=True)
    rotor_radius: float = param("m", "main-rotor radius R", min=0.0, min_open=True, max=10.0)
    rotor_speed: float = param("rad/s", "main-rotor speed Omega", min=0.0, min_open=True, max=1000.0)
    blade_lift_slope: float = param("1/rad", "main-rotor blade lift-curve slope a", min=0.0, min_open=True, max=10.0)
    rotor_solidity: float = param("1", "main-rotor solidity sigma_s", min=0.0, min_open=True, max=0.5)
    flap_speed_scaling: float = param("1", "K_mu: scaling of the flap-back with speed (flybar)", min=0.0, max=2.0)
    profile_torque_mu2: float = param("1", "k of the profile torque DQ (1 + k mu^2)", min=0.0, max=10.0)
    S_ht: float = param("m2", "horizontal-stabiliser area", min=0.0, max=10.0)
    CLa_ht: float = param("1/rad", "horizontal-stabiliser lift-curve slope", min=0.0, max=10.0)
    l_ht: float = param("m", "horizontal stabiliser behind the CG", min=0.0, max=10.0)
    S_vf: float = param("m2", "vertical-fin area (at the tail-rotor hub)", min=0.0, max=10.0)
    CLa_vf: float = param("1/rad", "vertical-fin lift-curve slope", min=0.0, max=10.0)
    tail_rotor_radius: float = param("m", "tail-rotor radius", min=0.0, min_open=True, max=5.0)
    tail_rotor_speed: float = param("rad/s", "tail-rotor speed", min=0.0, min_open=True, max=5000.0)
    tail_rotor_solidity: float = param("1", "tail-rotor solidity", min=0.0, max=1.0)
    tail_rotor_CD0: float = param("1", "tail-rotor blade profile drag coefficient", min=0.0, max=1.0)
    induced_power_factor: float = param("1", "kappa of the tail rotor's induced power (power report only)", min=1.0, max=2.0)
    inflow_iterations: float = param("1", "largest number of Newton steps on the inflow at the first evaluation "
                                          "of a step (later evaluations take two, warm-started)",
                                     min=2.0, max=50.0, integer=True)
    inflow_tolerance: float = param("1", "Newton stops at a correction below this fraction of v_h",
                                    min=0.0, min_open=True, max=1e-3)


SCHEMAS = (Airframe, Payload, Spray, Limits, PlantNumerics, Aero)


@dataclass(frozen=True)
class PlantParams:
    """Everything the plant needs: the parameter sets of design.md section 2, checked together."""
    airframe: Airframe
    payload: Payload
    spray: Spray
    limits: Limits
    numerics: PlantNumerics
    aero: Aero

    def __post_init__(self):
        check_consistency(self, origin="plant parameters")

    @property
    def sigma(self) -> float:
        """Main-rotor direction, +1 counter-clockwise seen from above (design.md section 2)."""
        return self.airframe.rotor_direction

    @property
    def spray_mass_rate(self) -> float:
        """Mass leaving the tank while spraying, kg/s: flow x density (design.md section 2)."""
        return self.spray.spray_flow * self.spray.liquid_density

    def flat(self) -> dict[str, float]:
        """All values as ``{name: value}``; names are unique across the schemas."""
        return paramfile.flatten((self.airframe, self.payload, self.spray, self.limits, self.numerics, self.aero))

    @classmethod
    def from_flat(cls, values: dict[str, float], origin: str) -> "PlantParams":
        """Inverse of :meth:`flat`; an unknown, missing or invalid value names ``origin`` and the key."""
        parts = paramfile.parts_from_flat(SCHEMAS, values, origin, "plant")
        check_consistency_parts(*parts, origin=origin)
        return cls(*parts)


def check_consistency(p: PlantParams, origin: str) -> None:
    check_consistency_parts(p.airframe, p.payload, p.spray, p.limits, p.numerics, p.aero, origin=origin)


def check_consistency_parts(airframe: Airframe, payload: Payload, spray: Spray, limits: Limits,
                            numerics: PlantNumerics, aero: Aero, origin: str) -> None:
    """Checks that involve more than one value."""
    if airframe.rotor_direction not in (-1.0, 1.0):
        raise ParameterError(origin, "rotor_direction", f"must be +1 or -1, got {airframe.rotor_direction!r}")
    if airframe.Ixx_empty * airframe.Izz_empty - airframe.Ixz_empty ** 2 <= 0.0:
        raise ParameterError(origin, "Ixz_empty", "inertia matrix is not positive definite "
                                                  "(Ixx*Izz - Ixz^2 <= 0)")
    capacity = airframe.tank_volume * spray.liquid_density
    if payload.payload_mass > capacity * (1 + 1e-12):
        raise ParameterError(origin, "payload_mass", f"{payload.payload_mass} kg does not fit in the tank "
                                                     f"({airframe.tank_volume} m3 x {spray.liquid_density} kg/m3 "
                                                     f"= {capacity:g} kg)")
    if limits.Tm_min >= limits.Tm_max:
        raise ParameterError(origin, "Tm_min", f"must be below Tm_max ({limits.Tm_min} >= {limits.Tm_max})")


def load_plant_params(payload: str | float = PAYLOAD, *, airframe: str | Path = "airframe",
                      spray: str | Path = "spray", limits: str | Path = "limits",
                      numerics: str | Path = "plant_numerics", aero: str | Path = "aero") -> PlantParams:
    """Load the plant's parameter sets from models/ (names) or explicit paths.

    ``payload`` is a payload file (``"payload_10kg"``, ``"payload_16kg"``, a path) or a
    mass in kg."""
    def path(ref):
        return Path(ref) if isinstance(ref, Path) or "/" in str(ref) else model_path(str(ref))
    if isinstance(payload, (int, float)) and not isinstance(payload, bool):
        payload_set = paramfile.from_mapping(Payload, {"payload_mass": payload}, "payload argument")
    else:
        payload_set = paramfile.load(Payload, path(payload))
    parts = (paramfile.load(Airframe, path(airframe)), payload_set, paramfile.load(Spray, path(spray)),
             paramfile.load(Limits, path(limits)), paramfile.load(PlantNumerics, path(numerics)),
             paramfile.load(Aero, path(aero)))
    check_consistency_parts(*parts, origin=f"plant parameters ({path(airframe).name}, ...)")
    return PlantParams(*parts)

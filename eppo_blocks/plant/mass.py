"""The loaded airframe's mass properties (design.md section 2.4 and Appendix A).

Its own module so that it is compiled with the plant's kernels (design.md section 11): the
plant's rate function calls it at every RK4 stage whose payload differs from the previous
one's (three times per substep while spraying). :mod:`eppo_blocks.plant.params` re-exports it.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:                                    # annotation only (params imports this module)
    from eppo_blocks.plant.params import Airframe


def mass_properties(airframe: Airframe, payload_mass: float) -> tuple[float, float, float, float, float, float]:
    """Mass, inertias about the loaded CG and hub heights for a given payload.

    The tank is a lumped cube of side s whose centre lies d = ``tank_offset`` below the
    empty CG (design.md Appendix A). With m = m_e + m_p the loaded CG sits z_c = m_p d / m
    below the empty CG, and the parallel-axis theorem gives
    Ixx = Ixx_e + m_p s^2/6 + (m_e m_p / m) d^2 (same for Iyy), Izz = Izz_e + m_p s^2/6,
    Ixz unchanged; hub heights above the loaded CG grow by z_c.

    Returns (m, Ixx, Iyy, Izz, hm, ht).
    """
    return loaded_mass_properties(airframe_mass_constants(airframe), payload_mass)


def airframe_mass_constants(airframe: Airframe) -> tuple:
    """The airframe values :func:`loaded_mass_properties` reads, as one tuple: (m_e, d, s, Ixx_e,
    Iyy_e, Izz_e, hm, ht) (the plant's integrator reads them once, not at every RK4 stage)."""
    return (airframe.mass_empty, airframe.tank_offset, airframe.tank_side, airframe.Ixx_empty, airframe.Iyy_empty,
            airframe.Izz_empty, airframe.hm, airframe.ht)


def loaded_mass_properties(constants: tuple, payload_mass: float) -> tuple[float, float, float, float, float, float]:
    """:func:`mass_properties` on the values of :func:`airframe_mass_constants` (its formulas)."""
    # C doubles when compiled (design.md section 11); Python ignores these annotations.
    m_e: float; m_p: float; m: float; d: float; s: float; z_c: float; cube: float; reduced: float
    Ixx_e: float; Iyy_e: float; Izz_e: float; hm: float; ht: float
    m_e, d, s, Ixx_e, Iyy_e, Izz_e, hm, ht = constants
    m_p = max(payload_mass, 0.0)
    m = m_e + m_p
    z_c = m_p * d / m
    cube = m_p * s * s / 6.0
    reduced = m_e * m_p / m * d * d
    return (m, Ixx_e + cube + reduced, Iyy_e + cube + reduced, Izz_e + cube, hm + z_c, ht + z_c)

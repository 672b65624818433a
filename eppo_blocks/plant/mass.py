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
    # C doubles when compiled (design.md section 11); Python ignores these annotations.
    m_e: float; m_p: float; m: float; d: float; s: float; z_c: float; cube: float; reduced: float
    m_e, m_p = airframe.mass_empty, max(payload_mass, 0.0)
    m = m_e + m_p
    d, s = airframe.tank_offset, airframe.tank_side
    z_c = m_p * d / m
    cube = m_p * s * s / 6.0
    reduced = m_e * m_p / m * d * d
    return (m, airframe.Ixx_empty + cube + reduced, airframe.Iyy_empty + cube + reduced,
            airframe.Izz_empty + cube, airframe.hm + z_c, airframe.ht + z_c)

"""The barrier half-planes at a point mass (tests of eppo_blocks.commander.safety_filter): one
constraint per obstacle, with the least barrier value and clearance among them."""
import math

from eppo_blocks.commander.safety_filter import barrier_constraint, clearance_curvature, clearance_gradient


def point_constraints(obstacles, p, v, curvature: bool, margin: float, tau: float, alpha: float, h: float = 3.0):
    """(constraints, least psi, least clearance) at position ``p`` and velocity ``v`` (level flight at
    ``h``), the curvature term counted when ``curvature``."""
    cons, least_psi, least_c = [], math.inf, math.inf
    for ob in obstacles:
        c, gx, gy, gz = clearance_gradient(ob, p[0], p[1], h)
        kappa = clearance_curvature(ob, p[0], p[1], h, v[0], v[1]) if curvature else 0.0
        psi, cst = barrier_constraint(c, gx, gy, gz, v[0], v[1], 0.0, margin, tau, alpha, kappa)
        least_psi, least_c = min(least_psi, psi), min(least_c, c)
        cons.append(cst)
    return cons, least_psi, least_c

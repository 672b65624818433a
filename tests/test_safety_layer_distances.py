"""The safety layer computes each obstacle's horizontal distance from H once per step and hands
it to the field's and the barriers' reach tests (eppo_blocks/commander/safety_layer.py): the
same forces and half-planes as each computing it, where they act and where they do not."""
from __future__ import annotations

import math

import numpy as np

from eppo_blocks.commander.avoidance import AvoidanceCommanderBlock
from eppo_blocks.scenario import load_scenario
from models import model_path


def test_distances_handed_on_give_the_same_forces_and_constraints():
    scenario = load_scenario(model_path("scenarios/dense_16_a"))
    block = AvoidanceCommanderBlock(scenario.commander_params())
    layer, obstacles = block.safety_layer, block.params.obstacles
    rng = np.random.default_rng(20161)
    acting = binding = 0
    for ob in obstacles:                               # points around every obstacle, near and far
        for _ in range(6):
            angle, r = rng.uniform(0.0, 2.0 * math.pi), rng.uniform(0.0, 40.0)
            x, y = ob.x + r * math.cos(angle), ob.y + r * math.sin(angle)
            h, vx, vy, vh = rng.uniform(1.0, 8.0), rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0), rng.uniform(-1.0, 1.0)
            dist = (rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3))
            centre = tuple(math.hypot(x - o.x, y - o.y) for o in obstacles)
            forces = layer._forces(x, y, h, vx, vy, (-1.0, 0.0), 30.0, centre)
            assert forces == layer._forces(x, y, h, vx, vy, (-1.0, 0.0), 30.0)
            constraints = layer.constraints(x, y, h, vx, vy, vh, dist, centre)
            assert constraints == layer.constraints(x, y, h, vx, vy, vh, dist)
            acting += sum(f.acting for f in forces)
            binding += len(constraints)
    assert acting > 10 and binding > 10                 # the comparison covered forces and barriers that act

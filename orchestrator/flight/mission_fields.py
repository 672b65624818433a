"""Random spraying fields with obstacles inside them (design.md section 9): the field generator of
the missions' Monte-Carlo study (orchestrator/studies/mission/montecarlo.py) and of mission-based
``eppo batch`` studies (:mod:`orchestrator.flight.mission_study`). Ranges:
``models/mission_field_ranges.toml``.

Field f is drawn from ``numpy.random.default_rng(SeedSequence(seed, spawn_key=(f,)))`` only, so a
field does not depend on the number of fields, the workers or the order of the runs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from models import model_path

from eppo_blocks import paramfile
from eppo_blocks.mission.field import Field, field_from_mapping, obstacle_footprints
from eppo_blocks.mission.planner import inner_area
from eppo_blocks.paramfile import param

SEED = 20160243
SPRAYING = {"swath_width": 8.0, "headland_width": 8.0, "height": 3.0, "speed": 5.0, "flow_mode": "speed"}


@dataclass(frozen=True)
class FieldRanges:
    area_min: float = param("m2", "smallest field", min=500.0, max=1e6)
    area_max: float = param("m2", "largest field", min=500.0, max=1e6)
    aspect_min: float = param("1", "least long/short side ratio", min=1.0, max=10.0)
    aspect_max: float = param("1", "largest long/short side ratio", min=1.0, max=10.0)
    corner_jitter: float = param("1", "corner displacement / short side", min=0.0, max=0.3)
    obstacles_min: float = param("1", "fewest obstacles", min=0.0, max=3.0, integer=True)
    obstacles_max: float = param("1", "most obstacles", min=0.0, max=3.0, integer=True)
    house_side_min: float = param("m", "smallest house side", min=2.0, max=100.0)
    house_side_max: float = param("m", "largest house side", min=2.0, max=100.0)
    house_height: float = param("m", "house height", min=1.0, max=50.0)
    tree_length_min: float = param("m", "shortest tree line", min=2.0, max=500.0)
    tree_length_max: float = param("m", "longest tree line", min=2.0, max=500.0)
    tree_width: float = param("m", "tree line width", min=0.5, max=50.0)
    tree_height: float = param("m", "tree line height", min=1.0, max=50.0)
    pole_radius: float = param("m", "pole safety radius", min=0.1, max=10.0)
    pole_height: float = param("m", "pole height", min=1.0, max=50.0)
    edge_clearance: float = param("m", "obstacles this far inside the inner area", min=0.0, max=100.0)
    obstacle_gap: float = param("m", "least gap between footprints", min=0.0, max=100.0)


def load_ranges(name: str | Path = "mission_field_ranges") -> FieldRanges:
    path = Path(name) if "/" in str(name) else model_path(str(name))
    ranges = paramfile.load(FieldRanges, path)
    paramfile.check_min_max(ranges, str(path), ("area", "aspect", "obstacles", "house_side", "tree_length"))
    return ranges


def random_field(f: int, seed: int = SEED, ranges: FieldRanges | None = None, attempts: int = 200) -> Field:
    """Field ``f`` of the study: a jittered, rotated rectangle with a house, a tree line and a pole
    (1 to 3 of them, in that order) inside its inner area."""
    r = ranges or load_ranges()
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(f,)))
    area = rng.uniform(r.area_min, r.area_max)
    aspect = rng.uniform(r.aspect_min, r.aspect_max)
    short = math.sqrt(area / aspect)
    long_ = short * aspect
    turn = rng.uniform(0.0, math.pi)
    c, s = math.cos(turn), math.sin(turn)
    corners = []
    for u, v in ((0.0, 0.0), (long_, 0.0), (long_, short), (0.0, short)):
        u += rng.uniform(-1, 1) * r.corner_jitter * short
        v += rng.uniform(-1, 1) * r.corner_jitter * short
        corners.append([round(u * c - v * s, 3), round(u * s + v * c, 3)])
    doc = {"name": f"mc_field_{f:03d}", "boundary": corners, "payload": 16.0, "spraying": dict(SPRAYING)}
    base = field_from_mapping(doc, f"random field {f}")
    count = int(rng.integers(int(r.obstacles_min), int(r.obstacles_max) + 1))
    return place_obstacles(base, rng, r, count, attempts)


KINDS = ("house", "tree line", "power pole")


def place_obstacles(base: Field, rng: np.random.Generator, r: FieldRanges, count: int, attempts: int = 200) -> Field:
    """``base`` with ``count`` (at most 3) new obstacles in place of its own: a house, a tree line and
    a pole, in that order, each placed at random in the inner area shrunk by ``edge_clearance``
    (headland, swath extensions and route waypoints stay clear) and ``obstacle_gap`` from the others;
    one that finds no place in ``attempts`` draws is left out."""
    if not 0 <= count <= len(KINDS):
        raise ValueError(f"{count} obstacles asked for; the field generator places 0 to {len(KINDS)} "
                         f"(a house, a tree line, a pole)")
    doc = _field_document(base)
    room = inner_area(base).buffer(-r.edge_clearance)
    obstacles = []
    for kind in KINDS[:count]:
        for _ in range(attempts):
            if room.is_empty:
                break
            x0, y0, x1, y1 = room.bounds
            x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
            if kind == "house":
                entry = {"shape": "cuboid", "width": rng.uniform(r.house_side_min, r.house_side_max),
                         "length": rng.uniform(r.house_side_min, r.house_side_max), "height": r.house_height,
                         "heading": rng.uniform(0.0, math.pi)}
            elif kind == "tree line":
                entry = {"shape": "cuboid", "width": rng.uniform(r.tree_length_min, r.tree_length_max),
                         "length": r.tree_width, "height": r.tree_height, "heading": rng.uniform(0.0, math.pi)}
            else:
                entry = {"shape": "cylinder", "radius": r.pole_radius, "height": r.pole_height}
            entry.update(name=kind, x=float(x), y=float(y))
            trial = field_from_mapping({**doc, "obstacles": obstacles + [entry]}, base.origin)
            prints = obstacle_footprints(trial)
            if not room.contains(prints[-1]):
                continue
            if any(prints[-1].distance(p) < r.obstacle_gap for p in prints[:-1]):
                continue
            obstacles.append(entry)
            break
    placed = field_from_mapping({**doc, "obstacles": obstacles}, base.origin)
    return base.with_changes(obstacles=placed.obstacles, obstacle_names=placed.obstacle_names)


def _field_document(field: Field) -> dict:
    """A field document with ``field``'s boundary and spraying settings, without obstacles (to
    validate the drawn obstacles the way a field file's are)."""
    return {"name": field.name, "boundary": [list(p) for p in field.boundary], "payload": field.payload,
            "spraying": {"swath_width": field.spraying.swath_width, "headland_width": field.spraying.headland_width,
                         "height": field.spraying.height, "speed": field.spraying.speed}}

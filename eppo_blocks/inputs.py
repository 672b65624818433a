"""Checking a block's inputs: by name or in order, every one present and finite."""
from __future__ import annotations

import math
from typing import Mapping, Sequence


def checked_inputs(values: Mapping[str, float] | Sequence[float], names: Sequence[str], what: str,
                   error: type[Exception]) -> list[float]:
    """``values`` as floats in ``names`` order, from a mapping by name or a sequence.

    Raises ``error`` naming the first missing or non-finite input (``what`` names the block)."""
    if type(values) is tuple or type(values) is list:     # the step's usual call: no ABC check
        out = [float(v) for v in values]
        if len(out) == len(names):
            total = sum(out)
            if total - total == 0.0:        # all finite (a nan or an inf makes it nan); else named below
                return out
    if isinstance(values, Mapping):
        missing = [name for name in names if name not in values]
        if missing:
            raise error(f"{what} input {missing[0]!r} is missing")
        out = [float(values[name]) for name in names]
    else:
        out = [float(v) for v in values]
        if len(out) != len(names):
            raise error(f"{what} needs {len(names)} inputs {tuple(names)}, got {len(out)}")
    for name, value in zip(names, out):
        if not math.isfinite(value):
            raise error(f"{what} input {name!r} is not finite ({value!r})")
    return out

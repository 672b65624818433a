"""The plant's integrator object (eppo_blocks/plant/dynamics.py ``PlantRates``, design.md 11):
the compiled kernel (C arrays, a C rate function) and the Python source give the same steps bit
for bit; the integrator kept per parameter object and thread leaves no trace from one step in
the next; its state may be any sequence of 15 floats."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from eppo_blocks.plant import dynamics as d
from eppo_blocks.plant.params import load_plant_params

REPO = Path(__file__).resolve().parent.parent
# a state off trim (non-zero rates, flapping, velocity, payload) and inputs with wind and spraying
X0 = [3.0, -2.0, -12.0, 2.5, -0.7, 0.3, 0.06, -0.04, 0.7, 0.12, -0.08, 0.05, 0.012, -0.009, 4.0]
U0 = [260.0, 9.0, 0.03, -0.02, 0.6, 1.5, -0.8, 0.3]

STEPS = r"""
import json, sys
from eppo_blocks import compiled
from eppo_blocks.plant import dynamics as d
from eppo_blocks.plant.params import load_plant_params
x, u = json.loads(sys.argv[1])
p = load_plant_params()
out = []
for k in range(200):                              # the payload runs out on the way (tank dry exactly)
    uk = list(u)
    uk[2] = u[2] * (1.0 if (k // 20) % 2 else -1.0)   # cyclic steps: the flapping and rates move
    x = d.advance_floats(x, uk, 0.02, p)
    out.append([v.hex() for v in x])
f = d.rate_function(p, u)
rates = [v.hex() for v in f(*x)]
print(json.dumps({"status": compiled.LOADED.get("eppo_blocks.plant.dynamics"), "steps": out, "rates": rates,
                  "memo": [float(v) for v in f.memo[:3]]}))
"""


def _steps(mode: str) -> dict:
    pytest.importorskip("Cython", reason="the compiled kernels need Cython (pip install -e '.[kernels]')")
    from fmus.kernels import build_kernels
    build_kernels(log=lambda *_: None)
    env = {k: v for k, v in os.environ.items() if k not in ("EPPO_KERNELS", "EPPO_KERNEL_DIR")}
    env["EPPO_KERNELS"] = mode
    x0 = list(X0)
    x0[14] = 0.02                                  # about 2.5 s of spraying left
    done = subprocess.run([sys.executable, "-c", STEPS, json.dumps([x0, U0])], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout)


def test_compiled_and_interpreted_plant_steps_are_bit_for_bit_the_same():
    compiled, interpreted = _steps("compiled"), _steps("interpreted")
    assert compiled["status"] == "compiled" and interpreted["status"] == "interpreted"
    assert compiled["steps"] == interpreted["steps"]
    assert compiled["rates"] == interpreted["rates"] and compiled["memo"] == interpreted["memo"]
    last = [float.fromhex(v) for v in compiled["steps"][-1]]
    first = [float.fromhex(v) for v in compiled["steps"][0]]
    assert last[14] == 0.0 and first[14] > 0.0     # the tank ran dry in the window
    assert max(abs(a - b) for a, b in zip(first[9:14], last[9:14])) > 1e-3    # rates and flapping moved


def _reference_step(x, u, step, p):
    """One step with a fresh rate function per step (what the cached integrator must equal)."""
    u_sat, _ = d.saturate_inputs(u, p)
    n = d.substeps_for(step, p.numerics.substep)
    return d.PlantRates(p, u_sat).integrate(list(x), n, step / n, p.limits.flap_max)


def test_cached_integrator_keeps_nothing_between_steps():
    p = load_plant_params()
    other = load_plant_params(payload=2.0)
    x, y = list(X0), list(X0)
    for k in range(30):
        u = list(U0)
        u[0] += 5.0 * k
        x = d.advance_floats(x, u, 0.02, p)
        d.advance_floats(list(X0), U0, 0.04, other)    # another parameter set in between
        y = _reference_step(y, u, 0.02, p)
        assert x == y


def test_the_integrator_takes_any_sequence_of_15_floats():
    p = load_plant_params()
    as_list = d.advance_floats(list(X0), U0, 0.02, p)
    rates = d.PlantRates(p, d.saturate_inputs(U0, p)[0])
    assert rates.integrate(tuple(X0), 2, 0.01, p.limits.flap_max) == as_list
    assert d.advance(np.array(X0), U0, 0.02, p).tolist() == as_list
    with pytest.raises(ValueError, match="15 values"):
        d.advance_floats(X0[:14], U0, 0.02, p)
    with pytest.raises(TypeError, match="15 states"):
        d.rate_function(p, U0)(*X0[:14])


def test_threads_each_get_their_own_integrator():
    p = load_plant_params()
    expected = list(X0)
    for _ in range(50):
        expected = d.advance_floats(expected, U0, 0.02, p)
    results, errors = [None] * 4, []

    def fly(i):
        try:
            s = list(X0)
            for _ in range(50):
                s = d.advance_floats(s, U0, 0.02, p)
            results[i] = s
        except Exception as exc:                   # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=fly, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and all(r == expected for r in results)

"""Independent engines run the SSP that we write and agree with our master (Jacobi, same step).

Engines: Vico/ecos in process (ecospy), the Open Simulation Platform's libcosim (libcosimpy),
fmpy's SSP runner, and the ``ecos`` command-line tool (a non-Python host, out of process).
A missing engine skips its tests, except with ``EPPO_REQUIRE_ENGINES=1`` (set by .ci/run),
where it fails them.

Tolerances (absolute), and why:

- ecospy, libcosim, fmpy: 1e-12. The engines load the same FMU files, apply the same SSV
  values (written with ``repr``, read back exactly) and exchange the same doubles, so any
  difference comes from the time arguments of doStep: ecos and fmpy accumulate ``t += h``
  (a few ulps after these runs), libcosim counts integer nanoseconds and passes
  ``h = t_{n+1}*1e-9 - t_n*1e-9``, which differs from ``h`` by ~1e-17 s. Those move the
  results here by < 1e-14 (seen: at most 4e-15); a semantic difference (one step of delay,
  a parameter not applied) moves them by 0.1 or more.
- ecos CLI: 5e-7 + 1e-12. The tool writes its CSV with ``std::to_string`` (6 decimals).
"""
from __future__ import annotations

import os
import zipfile

import numpy as np
import pytest

from eppo_blocks.plant.dynamics import OUTPUT_NAMES
from eppo_blocks.plant.params import load_plant_params
from eppo_blocks.plant.trim import trim
from fmus.build import build_fmu
from orchestrator import interop
from orchestrator.cosim.fmu_engine import simulate_fmus
from orchestrator.cosim.interface import interface_from_fmu
from orchestrator.cosim.ssp import write_ssp
from orchestrator.cosim.system import Component, Connection, Probe, System

from test_master import test_fmus  # noqa: F401  (the session fixture of small FMUs)

REQUIRE = os.environ.get("EPPO_REQUIRE_ENGINES") == "1"
TOLERANCE = {"ecospy": 1e-12, "libcosim": 1e-12, "fmpy_ssp": 1e-12, "ecos_cli": 5e-7 + 1e-12}
# The communication points each engine samples (n of t_n = t0 + n*h): libcosim initialises at
# its first step and fmpy records after each step, so neither has t0.
FIRST_SAMPLE = {"ecospy": 0, "libcosim": 1, "fmpy_ssp": 1, "ecos_cli": 0}


def engine(name: str):
    """The runner of engine ``name``; skip (or, with EPPO_REQUIRE_ENGINES=1, fail) if unavailable."""
    try:
        interop.check_engine(name)
    except interop.EngineUnavailable as exc:
        if REQUIRE:
            pytest.fail(f"engine {name} is required (EPPO_REQUIRE_ENGINES=1) but unavailable: {exc}")
        pytest.skip(f"engine {name} unavailable: {exc} (EPPO_REQUIRE_ENGINES=1 makes this a failure)")
    return interop.RUNNERS[name]


def write(system: System, path) -> str:
    interfaces = {c.name: interface_from_fmu(c.source) for c in system.components}
    return str(write_ssp(system, interfaces, path))


# -- the small test FMUs: a chain, a linear system with a start value, an echo of it --------------

H, N = 0.1, 20
GAIN, A, B, U = 2.5, 0.5, 3.0, 2.0
CHAIN_OUTPUTS = ["Source.y", "Follower.y", "Decay.x", "Echo.y"]


def chain_system(fmus, rate: int = 1, start: float = 0.0) -> System:
    """Source -> Follower (gain 2.5); Decay (x' = -a x + b u, u only a start value) -> Echo (gain 1)."""
    return System(
        name="chain", method="jacobi", step=H, start_time=start, stop_time=start + N * H,
        components=(Component("Source", str(fmus["source"])),
                    Component("Follower", str(fmus["follower"]), {"gain": GAIN}, rate=rate),
                    Component("Decay", str(fmus["decay"]), {"a": A, "b": B, "u": U}),
                    Component("Echo", str(fmus["follower"]), {"gain": 1.0})),
        connections=(Connection("Source", "y", "Follower", "u"), Connection("Decay", "x", "Echo", "u")),
        probes=tuple(Probe(*name.split(".")) for name in CHAIN_OUTPUTS))


def chain_closed_form(n: np.ndarray) -> dict[str, np.ndarray]:
    """By hand, for Jacobi (every connection delayed one step), t_n = n h, t0 = 0:
    Source.y = t_n; Follower.y = gain t_{n-1} (0 at n = 0); Decay.x = x_ss + (1 - x_ss) e^{-a t_n}
    with x_ss = b u / a = 12; Echo.y = Decay.x(t_{n-1}) (0 at n = 0)."""
    t = n * H
    x_ss = B * U / A
    decay = lambda tt: x_ss + (1.0 - x_ss) * np.exp(-A * tt)  # noqa: E731
    return {"Source.y": t, "Follower.y": np.where(n > 0, GAIN * (t - H), 0.0), "Decay.x": decay(t),
            "Echo.y": np.where(n > 0, decay(t - H), 0.0)}


@pytest.fixture(scope="module")
def chain(test_fmus, tmp_path_factory):
    system = chain_system(test_fmus)
    ssp = write(system, tmp_path_factory.mktemp("chain") / "chain.ssp")
    return ssp, interop.signals_of(simulate_fmus(system))


def test_our_chain_run_is_the_closed_form(chain):
    _, ours = chain
    expected = chain_closed_form(np.arange(N + 1))
    for col in CHAIN_OUTPUTS:
        np.testing.assert_allclose(ours[col], expected[col], rtol=0, atol=1e-12, err_msg=col)


@pytest.mark.parametrize("name", interop.ENGINES)
def test_engine_runs_our_ssp_like_our_jacobi_master(name, chain):
    run = engine(name)
    ssp, ours = chain
    theirs = run(ssp, H, N * H, CHAIN_OUTPUTS)
    tol = TOLERANCE[name]
    n = np.array(sorted(interop.on_grid(theirs, 0.0, H)))
    assert n.tolist() == list(range(FIRST_SAMPLE[name], N + 1))
    expected = chain_closed_form(n)
    # fmpy's first step feeds 0.0 to every input connector (no initial exchange): Echo.y(t1) is
    # gain * 0 instead of Decay.x(t0) = 1. Everything else agrees.
    skip_first = {"Echo.y"} if name == "fmpy_ssp" else set()
    for col in CHAIN_OUTPUTS:
        values = theirs[col][1:] if col in skip_first else theirs[col]
        np.testing.assert_allclose(values, expected[col][len(theirs[col]) - len(values):], rtol=0, atol=tol,
                                   err_msg=f"{name}: {col} against the closed form")
    diffs, _ = interop.max_differences(ours, theirs, 0.0, H, sorted(set(CHAIN_OUTPUTS) - skip_first))
    assert max(diffs.values()) <= tol, diffs
    if skip_first:
        diffs, common = interop.max_differences(ours, theirs, 0.0, H, ["Echo.y"], from_step=2)
        assert diffs["Echo.y"] <= tol and common[0] == 2
        assert theirs["Echo.y"][0] == 0.0 and ours["Echo.y"][1] == pytest.approx(1.0, abs=1e-15)


# -- the HelicopterPlant alone, from hover trim with a small rate disturbance ---------------------

PLANT_H, PLANT_N = 0.02, 100
PLANT_OUTPUTS = [f"Plant.{name}" for name in OUTPUT_NAMES]


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    out = tmp_path_factory.mktemp("plant")
    fmu = build_fmu("HelicopterPlant", out)          # only the plant: other FMUs may be in progress
    point = trim(load_plant_params("payload_10kg"), h=3.0)
    start = point.start_values()
    start.update(p0=0.05, q0=-0.03)                   # off trim, so that the state moves
    system = System(name="plant", method="jacobi", step=PLANT_H, stop_time=PLANT_N * PLANT_H,
                    components=(Component("Plant", str(fmu), start),), connections=(),
                    probes=tuple(Probe("Plant", name) for name in OUTPUT_NAMES))
    ssp = write(system, out / "plant.ssp")
    return ssp, interop.signals_of(simulate_fmus(system))


def test_plant_run_moves_and_holds_altitude_so_the_comparison_means_something(plant):
    _, ours = plant
    assert ours["Plant.h"][0] == 3.0 and ours["Plant.p"][0] == 0.05
    assert np.max(np.abs(ours["Plant.p"] - 0.05)) > 0.01       # the disturbance decays
    assert np.max(np.abs(ours["Plant.h"] - 3.0)) < 0.01          # the trim thrust was applied
    with zipfile.ZipFile(plant[0]) as archive:                  # thrust is a start value, not a connector
        assert b'name="Tm"' not in archive.read("SystemStructure.ssd")


@pytest.mark.parametrize("name", interop.ENGINES)
def test_engine_runs_the_plant_like_our_master(name, plant):
    run = engine(name)
    ssp, ours = plant
    theirs = run(ssp, PLANT_H, PLANT_N * PLANT_H, PLANT_OUTPUTS)
    diffs, common = interop.max_differences(ours, theirs, 0.0, PLANT_H, PLANT_OUTPUTS)
    assert common == list(range(FIRST_SAMPLE[name], PLANT_N + 1))
    assert max(diffs.values()) <= TOLERANCE[name], {k: v for k, v in diffs.items() if v > TOLERANCE[name]}


# -- what differs between engines: start time, rates, the step from the SSD ----------------------

@pytest.fixture(scope="module")
def late_start(test_fmus, tmp_path_factory):
    system = System(name="late", method="jacobi", step=H, start_time=0.5, stop_time=0.5 + N * H,
                    components=(Component("Source", str(test_fmus["source"])),), connections=(),
                    probes=(Probe("Source", "y"), Probe("Source", "last_t")))
    return write(system, tmp_path_factory.mktemp("late") / "late.ssp"), interop.signals_of(simulate_fmus(system))


@pytest.mark.parametrize("name", ["libcosim", "fmpy_ssp"])
def test_start_time_is_honoured(name, late_start):
    run = engine(name)
    ssp, ours = late_start
    theirs = run(ssp, H, 0.5 + N * H, ["Source.y", "Source.last_t"])
    np.testing.assert_allclose(theirs["Source.y"], 0.5 + np.arange(1, N + 1) * H, rtol=0, atol=1e-12)
    diffs, _ = interop.max_differences(ours, theirs, 0.5, H)
    assert max(diffs.values()) <= 1e-12, diffs


@pytest.mark.parametrize("name", ["ecospy", "ecos_cli"])
def test_ecos_refuses_a_start_time_it_would_ignore(name, late_start):
    run = engine(name)
    with pytest.raises(ValueError, match=r"starts at t=0\.5 s; ecos 0\.7\.2"):
        run(late_start[0], H, 0.5 + N * H, ["Source.y"])


@pytest.fixture(scope="module")
def multi_rate(test_fmus, tmp_path_factory):
    system = chain_system(test_fmus, rate=2)
    return write(system, tmp_path_factory.mktemp("rate") / "rate.ssp"), interop.signals_of(simulate_fmus(system))


def test_libcosim_honours_component_rates_like_our_master(multi_rate):
    run = engine("libcosim")
    ssp, ours = multi_rate
    theirs = run(ssp, H, N * H, CHAIN_OUTPUTS)
    diffs, _ = interop.max_differences(ours, theirs, 0.0, H)
    assert max(diffs.values()) <= 1e-12, diffs
    # by hand: the follower steps at n = 0, 2, 4, ... with the source's t_n and shows gain*t_n at t_{n+2}
    held = theirs["Follower.y"][2:6]                  # t3, t4, t5, t6
    np.testing.assert_allclose(held, [GAIN * 0.0, GAIN * 0.2, GAIN * 0.2, GAIN * 0.4], rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["ecospy", "fmpy_ssp", "ecos_cli"])
def test_engines_without_rates_refuse_a_multi_rate_system(name, multi_rate):
    run = engine(name)
    with pytest.raises(ValueError, match="'Follower' has rate 2"):
        run(multi_rate[0], H, N * H, ["Follower.y"])


def test_libcosim_takes_the_step_from_the_ssd(chain):
    run = engine("libcosim")
    ssp, ours = chain
    theirs = run(ssp, None, N * H, ["Follower.y"])      # the osp:FixedStepAlgorithm annotation
    assert len(theirs["time"]) == N
    diffs, _ = interop.max_differences(ours, theirs, 0.0, H)
    assert diffs["Follower.y"] <= 1e-12


def test_bad_requests_name_the_output_and_the_grid(chain):
    ssp, _ = chain
    with pytest.raises(ValueError, match="component 'Source' has no output 'nope'"):
        interop.run_fmpy_ssp(ssp, H, N * H, ["Source.nope"])
    with pytest.raises(ValueError, match="has no component 'Ghost'"):
        interop.run_fmpy_ssp(ssp, H, N * H, ["Ghost.y"])
    with pytest.raises(ValueError, match="not start 0.0 \\+ a positive whole number of steps"):
        interop.run_fmpy_ssp(ssp, H, 0.25, ["Source.y"])


# -- a non-Python host: what it needs --------------------------------------------------------------

def test_host_environment_names_libpython_and_the_site_packages_with_numpy():
    env = interop.host_environment()
    lib = env["LD_PRELOAD"]
    assert os.path.isfile(lib) and os.path.basename(lib).startswith("libpython3.")
    assert any(os.path.isdir(os.path.join(p, "numpy")) for p in env["PYTHONPATH"].split(os.pathsep))
    lines = interop.environment_lines({"LD_PRELOAD": "/a b/libpython3.11.so.1.0", "PYTHONPATH": "/x"})
    assert lines == ["export LD_PRELOAD='/a b/libpython3.11.so.1.0'", "export PYTHONPATH=/x"]


def test_ecos_cli_without_libpython_fails_with_a_clear_message(chain):
    run = engine("ecos_cli")
    with pytest.raises(interop.EngineError, match="needs LD_PRELOAD=<libpython> and PYTHONPATH"):
        run(chain[0], H, N * H, ["Source.y"], environment={"LD_PRELOAD": "", "PYTHONPATH": ""})


def test_ecos_cli_needs_ten_steps(chain):
    engine("ecos_cli")
    with pytest.raises(ValueError, match="needs at least 10"):
        interop.run_ecos_cli(chain[0], H, 5 * H, ["Source.y"])


@pytest.mark.parametrize("loaded, expected", [
    ({"a": "interpreted", "b": "interpreted", "c": "not imported"}, {"EPPO_KERNELS": "interpreted"}),
    ({"a": "compiled", "b": "compiled"}, {"EPPO_KERNELS": "compiled"}),
    ({"a": "compiled", "b": "interpreted"}, {}),
    ({"a": "not imported"}, {}),
])
def test_a_child_engine_flies_the_kernels_this_process_flies(monkeypatch, loaded, expected):
    """A session that imported the kernels before they were compiled runs the Python source; the
    child engine (ecospy) must then run it too, or the comparison shows kernel bits, not engines."""
    from eppo_blocks import compiled
    monkeypatch.setattr(compiled, "status", lambda: dict(loaded))
    assert interop._kernels_of_this_process() == expected

"""A smoke test of ``eppo bench`` (not timed), and the fast formulations checked against their
array forms (the plant's kernel is checked in tests/test_plant.py).

The fast paths (the controller's written-out products, the master's
and the runtimes' exchange, the tables' value transport) must give the numbers of the array
forms they replaced: to the bit where the operations are the same, to rounding otherwise.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from fmus.build import slave_classes
from eppo_blocks.controller.backstepping import (adaptation_rate_values, backstepping_values, gamma_inverse,
                                      gamma_inverse_rate, gamma_matrix, project_to_tangent_cone, regressor)
from eppo_blocks.controller.law import UC_NAMES, YC_NAMES, ControllerBlock
from eppo_blocks.controller.params import load_controller_params
from orchestrator import bench
from orchestrator.cosim import master
from orchestrator.cosim.blocks_engine import block_runtimes, simulate_blocks
from orchestrator.flight.system import scenario_system


# -- the controller: written-out products against the matrices -------------------------------------

def test_backstepping_values_are_the_matrix_products():
    rng = np.random.default_rng(11)
    for _ in range(100):
        phi, theta = rng.uniform(-0.5, 0.5, 2)
        omega, delta1, rate, acc, xi = (rng.normal(size=4) for _ in range(5))
        lam = np.array([2.0, 3.0, 2.5, 0.1, 50.0]) * rng.uniform(0.5, 1.5, 5)
        K1, Ki, K2 = rng.uniform(0.5, 5, 4), rng.uniform(0, 1, 4), rng.uniform(1, 20, 4)
        G, Gi = gamma_matrix(phi, theta), gamma_inverse(phi, theta)
        rho = rate - K1 * delta1 - Ki * xi
        pi_rate = G @ omega
        rho_rate = acc - K1 * (pi_rate - rate) - Ki * delta1
        omega_d = Gi @ rho
        omega_d_rate = Gi @ rho_rate + gamma_inverse_rate(phi, theta, pi_rate[0], pi_rate[1]) @ rho
        Y = regressor(omega, omega_d_rate, 9.80665)
        tau_d = Y @ lam - G.T @ delta1 - K2 * (omega - omega_d)
        got = backstepping_values(phi, theta, *(list(v) for v in (omega, delta1, rate, acc, xi, lam, K1, Ki, K2)),
                                  9.80665)
        for value, expected in zip(got, (omega - omega_d, omega_d, omega_d_rate, Y, tau_d)):
            np.testing.assert_allclose(np.array(value), expected, rtol=1e-12, atol=1e-12)


def test_adaptation_values_are_the_projected_gradient():
    cp = load_controller_params()
    rng = np.random.default_rng(12)
    for i in range(100):
        Y, d2 = rng.normal(size=(4, 5)), rng.normal(size=4)
        lam = cp.lambda0 * rng.uniform(0.9, 1.1, 5)
        if i % 3 == 0:
            lam[4] = cp.lambda_min[4]                                 # at a bound: the projection acts
        expected = project_to_tangent_cone(-cp.Theta @ (Y.T @ d2), lam, cp.lambda_min, cp.lambda_max, cp.Theta)
        got = adaptation_rate_values(Y.tolist(), d2.tolist(), lam.tolist(), cp.lambda_min.tolist(),
                                     cp.lambda_max.tolist(), cp.Theta.tolist())
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-15)


def test_block_step_values_are_its_step_in_order():
    cp = load_controller_params()
    uc = [0.3, 0.5, 3.0, 1.0, 0.0, 0.0, 3.0, 0.1, 0.2, 0.0, 0.01, -0.02, 0.2, 0.0, 0.0, 0.0, 0.0]
    a, b = ControllerBlock(cp), ControllerBlock(cp)
    for _ in range(5):
        named, values = a.step(uc, 0.02), b.step_values(uc, 0.02)
        assert list(named) == list(YC_NAMES) and list(named.values()) == values
        assert isinstance(values[-1], int)
    np.testing.assert_array_equal(a.state, b.state)
    assert len(UC_NAMES) == len(uc)


# -- the FMU wrappers' value transport and the master's recorder -------------------------------------

def test_table_slave_real_transport_is_the_values_dict():
    from pythonfmu import Integer
    from fmus.eppo_controller_fmu import BacksteppingController
    slave = BacksteppingController(instance_name="c", resources=None)
    by_name = {v.name: vr for vr, v in slave.vars.items()}
    vrs = [by_name["h"], by_name["K1_phi"], by_name["Tm"]]
    slave.set_real(vrs[:2], [12.5, -3.0])
    assert slave.values["h"] == 12.5 and slave.values["K1_phi"] == -3.0
    assert slave.get_real(vrs) == [12.5, -3.0, 0.0]
    assert isinstance(slave.vars[by_name["saturated"]], Integer)
    # a value reference of another type: logged as an fmi2Error naming it, never raised (no
    # Python exception may leave a pythonfmu callback: fmus/support.py)
    values = slave.get_real([vrs[0], by_name["saturated"]])
    assert values[0] == 12.5 and math.isnan(values[1])
    slave.set_real([by_name["saturated"]], [1.0])
    assert slave.values["saturated"] == 0
    errors = [m.msg for m in slave.log_queue if int(m.status) == 3]
    assert len(errors) == 2 and all("'saturated'" in m and "as Real" in m for m in errors)


class _WithoutWatch:
    """A runtime that offers only ``get`` for recorded extras (like interop's wrapper)."""

    def __init__(self, runtime):
        self.runtime = runtime

    def __getattr__(self, name):
        if name in ("watch", "read_watched"):
            raise AttributeError(name)
        return getattr(self.runtime, name)


def test_recorder_reads_probes_of_runtimes_without_watch(built_fmus):
    from eppo_blocks.scenario import load_scenario
    from models import model_path
    scenario = load_scenario(model_path("scenario_paper")).with_changes(stop_time=2.0)
    system = scenario_system(scenario, built_fmus["HelicopterPlant"].parent)
    reference = simulate_blocks(system, slave_classes())
    runtimes, interfaces = block_runtimes(system, slave_classes())
    wrapped = {name: _WithoutWatch(rt) for name, rt in runtimes.items()}
    results = master.run(system, wrapped, interfaces)
    assert results.columns == reference.columns
    np.testing.assert_array_equal(results.data, reference.data)


# -- the benchmark itself -------------------------------------------------------------------------

def test_linear_fit_of_points_on_a_line_and_off_it():
    fit = bench.linear_fit([0.0, 1.0, 2.0], [1.0, 3.0, 5.0])
    assert fit["slope"] == pytest.approx(2.0, abs=1e-12) and fit["intercept"] == pytest.approx(1.0, abs=1e-12)
    assert fit["max_relative_deviation"] == pytest.approx(0.0, abs=1e-12)
    # Least squares through (0, 1), (1, 4), (2, 5): slope 2, intercept 10/3 - 2 = 4/3; the point
    # farthest from the line relative to it is x = 0: |1 - 4/3| / (4/3) = 1/4.
    bent = bench.linear_fit([0.0, 1.0, 2.0], [1.0, 4.0, 5.0])
    assert bent["slope"] == pytest.approx(2.0, abs=1e-12) and bent["intercept"] == pytest.approx(4 / 3, abs=1e-12)
    assert bent["max_relative_deviation"] == pytest.approx(0.25, rel=1e-9)


def test_obstacles_beside_the_route_stay_out_of_reach_and_alternate():
    from eppo_blocks.commander.obstacles import signed_clearance
    from eppo_blocks.scenario import load_scenario
    from models import model_path
    base = load_scenario(model_path("scenario_paper"))
    obstacles, names = bench.obstacles_beside_route(base, 8)
    scenario = base.with_changes(obstacles=obstacles, obstacle_names=names)      # validated again
    assert len(scenario.obstacles) == 8
    (x0, y0), (x1, y1) = base.route[0], base.route[1]
    length = math.hypot(x1 - x0, y1 - y0)
    sides = []
    for ob in obstacles:
        cross = ((x1 - x0) * (ob.y - y0) - (y1 - y0) * (ob.x - x0)) / length    # signed distance to the route
        sides.append(cross > 0)
        # Every point of the route at spraying height is beyond the field's reach of this obstacle.
        for s in np.linspace(0.0, 1.0, 201):
            px, py = x0 + s * (x1 - x0), y0 + s * (y1 - y0)
            assert signed_clearance(ob, px, py, base.spray_height) > base.field.rho0
    assert sides == [True, False] * 4


def test_bench_quick_writes_its_figures(built_fmus, tmp_path):
    report = bench.run_bench(tmp_path, repeat=1, quick=True, fmu_dir=built_fmus["HelicopterPlant"].parent,
                             skip=["memory", "batch", "dask", "fmi3"], engines=["a", "b"], log=lambda *_: None)
    saved = json.loads((tmp_path / "bench.json").read_text())
    n_steps = round(bench.QUICK_STOP / 0.02)
    assert saved["run"]["simulated_s"] == bench.QUICK_STOP and saved["run"]["n_steps"] == n_steps
    for key in ("a", "b"):
        entry = saved["engines"][key]
        w = entry["wall_s"]
        assert entry["status"] == "ok" and w["min"] <= w["median"] <= w["max"] and w["min"] > 0
        assert entry["real_time_factor"] == pytest.approx(bench.QUICK_STOP / w["median"], rel=1e-12)
        assert entry["us_per_step"] == pytest.approx(w["median"] / n_steps * 1e6, rel=1e-12)
    assert saved["engines"]["a"]["ratio_to_a"] == 1.0 and saved["engines"]["a"]["ratio_to_a_cpu"] == 1.0
    assert saved["engines"]["b"]["ratio_to_a_of_min"] == pytest.approx(
        saved["engines"]["b"]["wall_s"]["min"] / saved["engines"]["a"]["wall_s"]["min"], rel=1e-12)
    assert 0 < saved["engines"]["b"]["cpu_s"]["min"] <= saved["engines"]["b"]["cpu_s"]["max"]
    # Both engines flew the same run: the final positions agree (engines agree to 1e-6).
    np.testing.assert_allclose(saved["engines"]["a"]["final_position_m"], saved["engines"]["b"]["final_position_m"],
                               atol=1e-6)
    points = saved["scaling"]["duration"]["points"]
    assert [p["simulated_s"] for p in points] == pytest.approx([f * bench.QUICK_STOP for f in bench.DURATION_FRACTIONS])
    assert [p["obstacles"] for p in saved["scaling"]["obstacles"]["points"]] == list(bench.OBSTACLE_COUNTS)
    targets = {t["target"]: t for t in saved["targets"]}
    assert targets["(b) / (a) at most 1.3"]["measured"] == pytest.approx(saved["engines"]["b"]["ratio_to_a"])
    assert targets["(b) / (a) at most 1.3"]["met"] == (saved["engines"]["b"]["ratio_to_a"] <= 1.3)
    assert targets["(b) / (c) fmpy_ssp below 1"]["met"] is None                   # (c) was not run
    assert (tmp_path / "bench.md").read_text().count("| (a) blocks engine") == 1
    table = bench.format_report(report)
    assert "(a)  blocks" in table and "(b)  fmu" in table


def test_targets_compare_the_figures_with_the_issue_limits():
    engines = {"a": {"wall_s": {"median": 2.0}},
               "b": {"wall_s": {"median": 3.0}, "real_time_factor": 126.7, "ratio_to_a": 1.5},
               "c": {"wall_s": {"median": 6.0}}, "d": {"wall_s": {"median": 2.5}}}
    batch = {"process_pool": {"speedup_2_over_1": 1.85}, "dask": {"status": "skipped"}}
    got = {t["target"]: (t["measured"], t["met"]) for t in bench.targets(engines, batch)}
    assert got["(b) x real time at least 100"] == (126.7, True)
    assert got["(b) / (a) at most 1.3"] == (1.5, False)
    assert got["(b) / (c) fmpy_ssp below 1"] == (0.5, True)
    assert got["(b) / (d) ecospy below 1"] == (1.2, False)
    assert got["(b) / (e) libcosim below 1"] == (None, None)
    assert got["2 workers / 1 worker throughput at least 1.8 (process pool)"] == (1.85, True)
    assert got["2 workers / 1 worker throughput at least 1.8 (dask)"] == (None, None)

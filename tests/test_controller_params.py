"""Controller parameter sets: the shipped gains, the nominal model, and bad values named."""
import dataclasses
import re

import numpy as np
import pytest

from eppo_blocks.controller.params import (ALL_NAMES, LAMBDA_NAMES, ControllerParams, NominalModel,
                                           load_controller_params, theta_key)
from eppo_blocks.paramfile import ParameterError
from models import model_path


@pytest.fixture(scope="module")
def params():
    return load_controller_params()


def test_shipped_gains_are_positive_and_theta_symmetric_positive_definite(params):
    assert np.all(params.K1 > 0) and np.all(params.K2 > 0) and np.all(params.Ki >= 0)
    theta = params.Theta
    assert theta.shape == (5, 5)
    np.testing.assert_array_equal(theta, theta.T)
    assert np.min(np.linalg.eigvalsh(theta)) > 0
    assert np.all(params.lambda_min < params.lambda0) and np.all(params.lambda0 < params.lambda_max)


def test_nominal_model_is_the_plants_airframe_file(params):
    # Values read from models/airframe.toml and limits.toml (the plant's own keys).
    n = params.nominal
    assert n.hm == 0.4377457 and n.lt == 1.6951003 and n.Cma == 650.14434 and n.tau_flap == 0.2062336
    assert n.Tm_max == 1040.0 and n.cyclic_max == 0.13962634
    assert params.spray_mass_rate == pytest.approx(0.8 / 60.0, rel=1e-12)   # 800 mL/min at 1 kg/L
    # The mass and inertias are estimated, not known; the empty airframe's mass and the tank's offset
    # are airframe data that place the loaded CG for the hover-trim feed-forward (design.md section 4.1).
    assert not {"payload_mass", "Ixx_empty", "Iyy_empty", "Izz_empty"} & set(params.flat())
    assert n.mass_empty == 37.0 and n.tank_offset == 0.2


def test_mid_payload_initial_estimates_lie_between_the_two_payloads(params):
    assert 37.0 + 10.0 < params.gains.m_hat0 < 37.0 + 16.0
    assert params.gains.m_min == 37.0          # never below the empty airframe


def test_flat_round_trip(params):
    flat = params.flat()
    assert set(flat) == ALL_NAMES
    again = ControllerParams.from_flat(flat, "test")
    assert again.flat() == flat


def _with(params, **changes):
    flat = params.flat()
    flat.update(changes)
    return ControllerParams.from_flat(flat, "origin-x")


@pytest.mark.parametrize("key", ["K1_phi", "K1_z", "K2_q", "K2_vh", "k_v", "omega_psi", "tau_vh"])
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_non_positive_gain_is_rejected_by_name(params, key, value):
    with pytest.raises(ParameterError) as info:
        _with(params, **{key: value})
    assert info.value.key == key and "origin-x" in str(info.value) and "below" in info.value.problem


def test_negative_integral_gain_is_rejected_by_name(params):
    with pytest.raises(ParameterError) as info:
        _with(params, Ki_phi=-0.1)
    assert info.value.key == "Ki_phi"


def test_non_symmetric_theta_names_the_entry(params):
    with pytest.raises(ParameterError) as info:
        _with(params, Theta_12=0.1)                  # Theta_21 stays 0
    assert info.value.key == "Theta_12" and "symmetric" in info.value.problem and "Theta_21" in info.value.problem


def test_symmetric_indefinite_theta_is_rejected(params):
    # [[0.5, 1], [1, 0.5]] block: eigenvalues 1.5 and -0.5 (hand computed).
    with pytest.raises(ParameterError) as info:
        _with(params, Theta_12=1.0, Theta_21=1.0)
    assert info.value.key == "Theta" and "positive definite" in info.value.problem
    assert re.search(r"-0\.5\b", info.value.problem)


def test_negative_diagonal_theta_is_rejected(params):
    with pytest.raises(ParameterError) as info:
        _with(params, Theta_55=-2.0)
    assert info.value.key == "Theta"


def test_symmetric_positive_definite_theta_with_cross_terms_is_accepted(params):
    p = _with(params, Theta_15=0.1, Theta_51=0.1, Theta_12=0.2, Theta_21=0.2)
    assert p.Theta[0, 4] == 0.1 and p.Theta[4, 0] == 0.1


def test_estimate_outside_its_bounds_is_rejected(params):
    with pytest.raises(ParameterError) as info:
        _with(params, m_hat0=80.0)
    assert info.value.key == "m_hat0" and "outside" in info.value.problem


def test_inverted_bounds_are_rejected(params):
    with pytest.raises(ParameterError) as info:
        _with(params, Ixx_min=6.0)
    assert info.value.key in ("Ixx_min", "Ixx_hat0")


def test_box_that_allows_an_indefinite_inertia_is_rejected(params):
    # Ixx_min Izz_min = 1.3 x 1.8 = 2.34 < 1.6^2 = 2.56.
    with pytest.raises(ParameterError) as info:
        _with(params, Ixz_max=1.6)
    assert info.value.key == "Ixz_max"


def test_singular_flapping_matrix_is_rejected(params):
    with pytest.raises(ParameterError) as info:
        _with(params, A_lat=4.2, B_lon=4.2)          # det = 4.2^2 - 4.2^2 = 0
    assert info.value.key == "A_lon" and "singular" in info.value.problem


def test_unknown_and_missing_keys_are_named(params):
    flat = params.flat()
    with pytest.raises(ParameterError) as info:
        ControllerParams.from_flat(dict(flat, K3_phi=1.0), "o")
    assert info.value.key == "K3_phi"
    del flat["K2_r"]
    with pytest.raises(ParameterError) as info:
        ControllerParams.from_flat(flat, "o")
    assert info.value.key == "K2_r"


def test_wrong_unit_in_the_gain_file_names_file_and_key(tmp_path):
    text = model_path("controller_gains").read_text()
    bad = tmp_path / "gains.toml"
    bad.write_text(text.replace('K2_vh      = { value = 250.0, unit = "N.s/m"',
                                'K2_vh      = { value = 250.0, unit = "N/m"'))
    assert bad.read_text() != text
    with pytest.raises(ParameterError) as info:
        load_controller_params(bad)
    assert info.value.key == "K2_vh" and str(bad) in str(info.value)


def test_theta_units_follow_the_adaptive_law():
    units = {f.name: f.metadata["unit"] for f in dataclasses.fields(type(load_controller_params().gains))}
    assert units[theta_key(0, 0)] == "kg.m2.s2"
    assert units[theta_key(0, 4)] == units[theta_key(4, 0)] == "kg.s2"
    assert units[theta_key(4, 4)] == "kg.s2/m2"
    assert LAMBDA_NAMES == ("Ixx", "Iyy", "Izz", "Ixz", "m")


def test_nominal_model_keys_have_the_plants_units():
    from eppo_blocks.plant.params import Airframe
    plant_units = {f.name: f.metadata["unit"] for f in dataclasses.fields(Airframe)}
    for f in dataclasses.fields(NominalModel):
        if f.name in plant_units:
            assert f.metadata["unit"] == plant_units[f.name], f.name

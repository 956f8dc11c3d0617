import numpy as np
import pytest

from nmpc.parameters import ParameterLayout
from nmpc.problem import Problem

from .conftest import small_config


def test_the_blocks_are_enumerated_in_order_and_tile_the_parameter_vector():
    lay = ParameterLayout.of(n_free=2, n_fixed=1, horizon=6, n_target=4)
    blocks = [(b.name, b.offset, b.size, b.shape) for b in lay.blocks]
    assert blocks == [
        ("x_init", 0, 10, (5, 2)),
        ("fixed_xy", 10, 12, (6, 2)),
        ("target_mean", 22, 4, (4,)),
        ("target_cov", 26, 16, (4, 4)),
        ("meas_cov", 42, 0, (2, 2, 0)),
        ("cov_scale", 42, 0, (0,)),
        ("cost_scale", 42, 1, ()),
        ("cost_offset", 43, 1, ()),
    ]
    assert lay.size == 44 and lay.fixed_xy.slice == slice(10, 22)
    with_noise = ParameterLayout.of(n_free=2, n_fixed=1, horizon=6, n_target=4, n_meas=3)
    assert with_noise.meas_cov.slice == slice(42, 54) and with_noise.cost_offset.offset == 55
    lifted = ParameterLayout.of(n_free=2, n_fixed=1, horizon=6, n_target=4, n_lifted=4)
    assert lifted.cov_scale.slice == slice(42, 46) and lifted.size == 48


def test_unpack_inverts_pack_column_major():
    lay = ParameterLayout.of(n_free=1, n_fixed=2, horizon=3, n_target=6, n_meas=3)
    rng = np.random.default_rng(0)
    values = {b.name: rng.normal(size=b.shape) for b in lay.blocks}
    p = lay.pack(**values)
    np.testing.assert_array_equal(p[lay.fixed_xy.slice], values["fixed_xy"].ravel(order="F"))
    out = lay.unpack(p)
    assert list(out) == [b.name for b in lay.blocks]
    for name, v in values.items():
        np.testing.assert_array_equal(out[name], v)


def test_the_problem_packs_a_snapshot_into_its_layout(snapshot2):
    pb = Problem(small_config(planning_model="cv4"))
    blocks = pb.layout.unpack(pb.pack(snapshot2))
    checked = pb.check_snapshot(snapshot2)
    np.testing.assert_array_equal(blocks["x_init"].T, checked.uav_states)
    np.testing.assert_array_equal(blocks["target_cov"], checked.target_cov)
    assert blocks["fixed_xy"].shape == (6, 0) and blocks["cost_scale"] == 1.0 and blocks["cost_offset"] == 0.0
    assert blocks["cov_scale"].shape == (0,)
    lifted = Problem(small_config(planning_model="cv4", transcription="lifted"))
    scale = lifted.layout.unpack(lifted.pack(snapshot2))["cov_scale"]
    np.testing.assert_allclose(scale, np.sqrt(np.diag(checked.target_cov)), rtol=1e-15)


def test_pack_names_a_missing_block_and_a_wrong_shape():
    lay = ParameterLayout.of(n_free=1, n_fixed=0, horizon=2, n_target=4)
    values = {b.name: np.zeros(b.shape) for b in lay.blocks}
    with pytest.raises(ValueError, match="pack needs exactly the blocks"):
        lay.pack(**{k: v for k, v in values.items() if k != "cost_offset"})
    with pytest.raises(ValueError, match=r"target_cov must have shape \(4, 4\), got \(6, 6\)"):
        lay.pack(**dict(values, target_cov=np.eye(6)))
    with pytest.raises(ValueError, match=r"p must have shape \(27,\)"):
        lay.unpack(np.zeros(26))

"""The numba kernels against their slow twins (tests/grid-compact/naive.py)."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, strategies as st

from porosim_grid_compact import _filter
from porosim_grid_compact import _kernels
from porosim_grid_compact._driver import MARGIN, compact_bed, grid_shape

_spec = importlib.util.spec_from_file_location("gc_naive", Path(__file__).with_name("naive.py"))
naive = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(naive)


def _run_kernel(radii, init, shape, lo, hi, rho, n_nb, margin, r_split=None):
    ni, nj, nk = shape
    cell, ncell, rb = _kernels.cell_grid(lo, hi, radii, margin, r_split=r_split)
    pos = np.empty_like(init)
    status = np.zeros(len(radii), np.int8)
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    box = _kernels.Cuboid(lo, hi, hi - lo, np.zeros(3, np.bool_))
    opts = _kernels.Compaction(float(rho), int(n_nb), float(margin), 1000)
    code = _kernels._compact_bed(radii, init, (ni, nj, nk), box, opts, (cell, ncell, rb), pos,
                                 status, _kernels.new_counters())
    assert code == _kernels.OK
    return pos, status


@given(seed=st.integers(0, 2**32 - 1), ni=st.integers(1, 4), nj=st.integers(1, 4),
       nk=st.integers(1, 4), ratio=st.sampled_from([1.0, 1.5, 3.0, 10.0]),
       noise=st.sampled_from([0.0, 0.1, 0.5]), n_nb=st.integers(0, 2),
       rho=st.sampled_from([0.01, 0.05, 0.3]), box=st.floats(2.0, 8.0),
       bimodal=st.booleans())
def test_kernels_match_twins(seed, ni, nj, nk, ratio, noise, n_nb, rho, box, bimodal):
    rng = np.random.default_rng(seed)
    n = ni * nj * nk
    radii = rng.uniform(1.0, ratio, n) if ratio > 1 else np.ones(n)
    r_split = None
    if bimodal:  # a few large spheres: the two-level cell list
        radii = np.where(rng.random(n) < 0.15, 5.0, 1.0) * rng.uniform(1, 1.2, n)
        r_split = 1.2
    noise_arr = rng.random((n, 3)) * noise
    lo = np.zeros(3)
    hi = np.full(3, box * radii.mean())
    margin = MARGIN * radii.mean()
    init = np.empty((n, 3))
    _kernels._initial_positions(radii, noise_arr, ni, nj, nk, lo, margin, init)
    np.testing.assert_allclose(init, naive.initial_positions(radii, noise_arr, ni, nj, nk, lo, margin),
                               rtol=0, atol=1e-12)
    pos, status = _run_kernel(radii, init, (ni, nj, nk), lo, hi, rho * radii.mean(), n_nb, margin,
                              r_split)
    pos2, status2 = naive.compact_bed(radii, init, ni, nj, nk, lo, hi, rho * radii.mean(), n_nb, margin)
    np.testing.assert_array_equal(status, status2)
    # the kernel solves the back-off exactly, the twin bisects: equal to 1e-9 of a radius
    np.testing.assert_allclose(pos, pos2, rtol=0, atol=1e-8 * radii.mean())
    kept = status == 0
    p, r = pos[kept], radii[kept]
    d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(len(r)) * 1e9
    assert np.all(d >= r[:, None] + r[None, :])
    assert np.all(p - r[:, None] >= lo) and np.all(p + r[:, None] <= hi)


def test_grid_shape_follows_the_paper():
    # N_w = L_w / (2 r_avg + rho), scaled by f_ov and rounded up
    assert grid_shape([1.0, 2.0, 0.5], 0.1, 0.05, 1.0) == (4, 8, 2)
    assert grid_shape([1.0, 1.0, 1.0], 0.1, 0.05, 1.3) == (6, 6, 6)


def test_compact_bed_has_no_overlap_and_fills_the_box():
    rng = np.random.default_rng(3)
    bed = compact_bed([0, 0, 0], [1, 1, 1], (False,) * 3, lambda n, g: g.uniform(0.02, 0.06, n),
                      0.04, rho_abs=0.002, noise_abs=0.004, overfill=1.3, n_neighbor=0,
                      max_iterations=1000, rng=rng)
    assert all(bed.filled)
    from scipy.spatial import cKDTree
    i, j = cKDTree(bed.positions).query_pairs(0.12, output_type="ndarray").T
    gap = np.linalg.norm(bed.positions[i] - bed.positions[j], axis=1) - bed.radii[i] - bed.radii[j]
    assert gap.min() > 0
    assert 0.25 < (4 / 3 * np.pi * bed.radii**3).sum() < 0.5


def test_two_level_cell_list_for_a_wide_law():
    from scipy.spatial import cKDTree
    rng = np.random.default_rng(8)
    draw = lambda n, g: np.exp(g.normal(np.log(0.01), 0.8, n))  # noqa: E731  lognormal
    bed = compact_bed([0, 0, 0], [0.6, 0.6, 0.6], (False, True, False), draw, 0.0138,
                      rho_abs=0.0007, noise_abs=0.0014, overfill=1.3, n_neighbor=0,
                      max_iterations=1000, rng=rng)
    cell, ncell, rb = _kernels.cell_grid([0] * 3, [0.6] * 3, bed.radii, 1e-11)
    assert len(rb) >= 3 and rb[0] < rb[-1] and ncell[0, 0] > ncell[-1, 0]
    p, r = bed.positions, bed.radii
    i, j = cKDTree(p, boxsize=[1e9, 0.6, 1e9]).query_pairs(2 * r.max(), output_type="ndarray").T
    d = p[i] - p[j]
    d[:, 1] -= 0.6 * np.round(d[:, 1] / 0.6)
    assert np.all(np.linalg.norm(d, axis=1) >= r[i] + r[j])


def test_periodic_seam_has_no_overlap():
    from scipy.spatial import cKDTree
    rng = np.random.default_rng(5)
    L = 0.5
    bed = compact_bed([0, 0, 0], [L] * 3, (True, True, True), lambda n, g: g.uniform(0.02, 0.05, n),
                      0.035, rho_abs=0.002, noise_abs=0.004, overfill=1.3, n_neighbor=0,
                      max_iterations=1000, rng=rng)
    p = bed.positions
    assert np.all((p >= 0) & (p < L))
    i, j = cKDTree(p, boxsize=L).query_pairs(0.1, output_type="ndarray").T
    d = p[i] - p[j]
    d -= L * np.round(d / L)
    gap = np.linalg.norm(d, axis=1) - bed.radii[i] - bed.radii[j]
    assert gap.min() > 0


def test_radius_weights_recover_a_tilt_of_the_quantiles():
    rng = np.random.default_rng(0)
    u = rng.random(200_000)
    w, b = _filter.radius_weights(u)
    assert np.abs(b).max() < 0.05 and w.mean() == pytest.approx(1, abs=0.01)
    # thin with probability exp(-0.5 u): the fit finds b close to (-0.5, 0) and the
    # weighted histogram of the thinned sample is flat again
    keep = rng.random(len(u)) < np.exp(-0.5 * u)
    w, b = _filter.radius_weights(u[keep])
    assert b[0] == pytest.approx(-0.5, abs=0.06) and abs(b[1]) < 0.06
    h, _ = np.histogram(u[keep], bins=10, range=(0, 1), weights=w)
    assert np.allclose(h / h.mean(), 1, atol=0.03)
    assert w.mean() == pytest.approx(1, abs=0.01)
    assert np.all(_filter.radius_weights(np.ones(5))[0] == 1)


def test_select_hits_the_target_volume_and_is_a_threshold_rule():
    rng = np.random.default_rng(1)
    vol = rng.uniform(1, 2, 5000)
    prob = rng.uniform(0, 0.5, 5000)
    mask, c = _filter.select(prob, vol, 1000.0, np.random.default_rng(2))
    assert abs(vol[mask].sum() - 1000.0) <= vol.max()
    u = np.random.default_rng(2).random(5000)
    np.testing.assert_array_equal(mask, u <= c * prob + 1e-15)
    mask, c = _filter.select(prob, vol, 1e9, rng)
    assert not mask.any() and np.isinf(c)

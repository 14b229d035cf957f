"""Kernel-level tests of the lbm plugin on plain numpy masks (no porosim objects).

Grids are tiny and few distinct shapes are used: each shape compiles its generated
kernel once (then numba's cache serves it).
"""

import numpy as np
import pytest

from porosim_lbm import voxel
from porosim_lbm._driver import Diverged, FlowProblem, fluid_runs, solve
from porosim_lbm._pores import PoreProblem
from porosim_lbm.lattice import C, OPPOSITE, W

from . import naive


def interior(p, q):
    return p.populations()[q]


def slit_nodal_k(h):
    """Darcy permeability (cells^2) of the nodal parabola: mean of x (h - x) / 2 at the
    cell centres x = i + 1/2 (the continuum mean is h^2 / 12: the nodal one is larger by
    the factor 1 + 1 / (2 h^2))."""
    x = np.arange(h) + 0.5
    return np.mean(x * (h - x)) / 2


def test_lattice_tables():
    assert np.isclose(W.sum(), 1)
    assert np.allclose(W @ C, 0)
    assert np.allclose((W[:, None, None] * C[:, :, None] * C[:, None, :]).sum(0), np.eye(3) / 3)
    assert (C[OPPOSITE] == -C).all()


@pytest.mark.parametrize("tau", [0.6, 1.0, 1.5])
def test_slit_trt_exact_at_any_tau(tau):
    # Walls at the x faces, periodic y and z: TRT with Lambda = 3/16 reproduces the nodal
    # parabola exactly, so the error is round-off plus the convergence tolerance.
    h = 8
    p = FlowProblem(np.zeros((2, 2, h), bool), (False, True, True), collision="trt", tau=tau)
    r = solve(p, force=1e-5, tolerance=1e-12, max_steps=40000)
    assert r["converged"]
    assert abs(r["permeability"] / slit_nodal_k(h) - 1) < 1e-9


@pytest.mark.parametrize("tau", [0.8, 1.0, 1.3])
def test_slit_bgk_error_matches_closed_form(tau):
    # BGK with half-way bounce-back puts the wall at a tau-dependent place: the nodal
    # velocity gains the constant (16 Lambda - 3) / 12 F / (2 nu), Lambda = (tau - 1/2)^2,
    # i.e. k = k_nodal + (16 Lambda - 3) / 24, relative error (16 Lambda - 3) / (2 h^2 + 1).
    h = 8
    p = FlowProblem(np.zeros((2, 2, h), bool), (False, True, True), collision="bgk", tau=tau)
    r = solve(p, force=1e-5, tolerance=1e-12, max_steps=40000)
    lam = (tau - 0.5) ** 2
    expected = slit_nodal_k(h) + (16 * lam - 3) / 24
    assert abs(r["permeability"] / expected - 1) < 1e-9
    assert abs(r["permeability"] / slit_nodal_k(h) - 1 - (16 * lam - 3) / (2 * h * h + 1)) < 1e-9


def test_slit_float32_stores_deviation():
    h = 8
    p = FlowProblem(np.zeros((2, 2, h), bool), (False, True, True), precision="float32")
    r = solve(p, force=1e-5, tolerance=1e-7, max_steps=20000)
    assert abs(r["permeability"] / slit_nodal_k(h) - 1) < 1e-5


def test_square_duct_against_series():
    # Square duct a x a (walls at the x and y faces), periodic z, against the double sine
    # series at the nodes.  The solution is not polynomial, so TRT is second order here:
    # measured -0.43 % at a = 8, -0.17 % at a = 12 (error * a^2 = const), the same at every
    # tau.  Tolerances: 20 % on the second-order constant, 1e-7 on tau independence.
    errs = {}
    for a, tau in ((8, 1.0), (12, 1.0), (12, 1.5)):
        p = FlowProblem(np.zeros((2, a, a), bool), (False, False, True), tau=tau)
        r = solve(p, force=1e-5, tolerance=1e-11, max_steps=40000)
        errs[a, tau] = r["permeability"] / naive.duct_nodal_mean(a) - 1  # k = <u> for F/nu = 1
    assert abs(errs[12, 1.0]) < 2e-3
    assert errs[8, 1.0] * 64 == pytest.approx(errs[12, 1.0] * 144, rel=0.2)
    assert abs(errs[12, 1.5] - errs[12, 1.0]) < 1e-7


@pytest.mark.parametrize("cls", [FlowProblem, PoreProblem])
def test_engine_matches_numpy_twin_step_by_step(cls):
    rng = np.random.default_rng(3)
    solid = rng.random((6, 5, 4)) < 0.25
    force, tau = 1e-3, 0.9
    p = cls(solid, (True, True, True), tau=tau)
    p.initialise(force)
    p.steps(8, force)
    g = naive.periodic_run(solid, 8, force, tau)
    fluid = ~solid
    for q in range(19):
        assert np.allclose(interior(p, q)[fluid], g[q][fluid], rtol=1e-12, atol=1e-15)


def test_mass_conserved_and_linear_in_force():
    rng = np.random.default_rng(5)
    solid = rng.random((6, 5, 4)) < 0.2
    ks = []
    for force in (1e-6, 1e-3):
        p = FlowProblem(solid, (True, True, True))
        r = solve(p, force=force, tolerance=1e-8, max_steps=20000)
        assert abs(r["mass_change"]) < 1e-12
        ks.append(r["permeability"])
    assert abs(ks[0] / ks[1] - 1) < 1e-6


def test_divergence_raises_not_nan():
    solid = np.zeros((6, 5, 4), bool)
    solid[0] = True
    p = FlowProblem(solid, (True, True, True), collision="bgk", tau=0.5001,
                    equilibrium="navier-stokes")
    with pytest.raises(Diverged):
        solve(p, force=1e6, tolerance=1e-8, max_steps=5000)


def test_voxeliser_matches_brute_force():
    rng = np.random.default_rng(6)
    shape = (9, 8, 7)
    centres = rng.random((6, 3)) * np.array([7, 8, 9])
    radii = rng.uniform(0.5, 3.0, 6)
    for periodic in ((True, True, True), (False, True, False)):
        got = voxel.voxelise(centres, radii, shape, periodic)
        assert np.array_equal(got, naive.voxelise(centres, radii, shape, periodic))


def test_link_fractions_match_ray_intersection():
    centre = np.array([5.3, 4.9, 5.1])
    r = 2.7
    shape = (10, 10, 10)
    solid = naive.voxelise([centre], [r], shape, (True,) * 3)
    p = FlowProblem(solid, (True, True, True), boundary="bouzidi", spheres=([centre], [r]))
    keys = p.link_keys
    assert p.n_links > 0
    NP, sy, sz = p.np_, p.sy, p.sz
    for k, qw in zip(keys[::7], p.link_q[::7]):
        q, s = divmod(int(k), NP)
        shift = C[q, 0] + C[q, 1] * sy + C[q, 2] * sz
        n = s + shift
        z, rem = divmod(n, sz)
        y, x = divmod(rem, sy)
        pos = np.array([x - 0.5, y - 0.5, z - 0.5])  # padded index -> cell centre
        expected = naive.link_fraction(pos, -C[q], centre, r)
        assert abs(qw - expected) < 1e-12
        assert 0 < qw <= 1


def test_fluid_runs():
    fluid = np.array([[[1, 1, 0, 1], [0, 0, 0, 0], [0, 1, 1, 1]]], bool)
    row_ptr, x0, x1 = fluid_runs(fluid)
    assert row_ptr.tolist() == [0, 2, 2, 3]
    assert x0.tolist() == [1, 4, 2] and x1.tolist() == [3, 5, 5]


@pytest.mark.parametrize("periodic", [(True, True, True), (False, True, True)])
def test_aa_in_place_equals_two_lattices(periodic):
    # The AA layout (one lattice, in place, ghost fill and fold, links in two phases)
    # must give the two-lattice numbers: interpolated links on a sphere, walls on x.
    centre, r = np.array([2.7, 2.4, 3.2]), 1.9
    solid = naive.voxelise([centre], [r], (6, 5, 4), periodic)
    out = []
    for streaming in ("two", "aa"):
        p = FlowProblem(solid, periodic, boundary="cli", spheres=([centre], [r]),
                        streaming=streaming, tau=0.8)
        p.initialise(1e-4)
        p.steps(12, 1e-4)
        out.append(p.populations()[:, ~solid])
    assert np.allclose(out[0], out[1], rtol=1e-13, atol=1e-18)


def test_percolation_check():
    from porosim_lbm.connectivity import percolates
    fluid = np.zeros((6, 5, 5), bool)
    fluid[:, 2, 2] = True  # a straight channel along z
    assert percolates(fluid) and percolates(fluid, (True, True, True))
    fluid[3] = False  # cut it
    assert not percolates(fluid) and not percolates(fluid, (True, True, True))
    # a channel that reaches the far end only through the periodic x face
    fluid = np.zeros((4, 3, 6), bool)
    fluid[:2, 1, 4:] = True
    fluid[1:, 1, :2] = True
    fluid[1, 1, 1:5] = False
    fluid[1, 1, 5] = fluid[1, 1, 0] = True
    assert not percolates(fluid, (False, False, False))
    assert percolates(fluid, (True, False, False))
    # a closed loop that winds along z only through the periodic z face percolates
    loop = np.zeros((4, 3, 3), bool)
    loop[:, 1, 1] = True
    assert percolates(loop, (False, False, True))
    loop[2, 1, 1] = False
    assert not percolates(loop, (False, False, True))


@pytest.mark.parametrize("off_lattice", [0, 1])
def test_links_kernel_matches_numpy_twin(off_lattice):
    # One parallel loop over chunks of links of all directions: chunks straddle direction
    # groups (more links here than one chunk), and every link must be written as the
    # per-direction formula says, interpolation weights included.
    import numba
    from porosim_lbm import _kernels
    rng = np.random.default_rng(7)
    shape = (24, 22, 20)
    centres = rng.random((120, 3)) * np.array(shape[::-1])
    radii = rng.uniform(1.2, 2.6, 120)
    solid = voxel.voxelise(centres, radii, shape, (True, True, True))
    p = FlowProblem(solid, (True, True, True), boundary="cli", spheres=(centres, radii))
    q_ptr, cell, b, c = p.links
    assert q_ptr[19] - q_ptr[1] > 2 * _kernels.LINK_CHUNK
    assert np.count_nonzero(b) > 0
    f = rng.standard_normal(39 * p.np_ + p.np_)
    off = off_lattice * 19 * p.np_
    want = f.copy()
    for q in range(1, 19):
        s = cell[q_ptr[q]:q_ptr[q + 1]].astype(np.int64)
        n = s + p.shifts[q]
        bo, bq = off + OPPOSITE[q] * p.np_, off + q * p.np_
        v1 = f[bo + n]
        kb, kc = b[q_ptr[q]:q_ptr[q + 1]], c[q_ptr[q]:q_ptr[q + 1]]
        v = v1 + kb * (f[bo + n + p.shifts[q]] - v1)
        want[bq + s] = v + kc * (f[bq + n] - v1)
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    _kernels._apply_links(f, off, p.np_, p.shifts, q_ptr, cell, b, c)
    assert np.array_equal(f, want)

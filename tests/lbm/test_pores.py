"""The pore-only kernels (fluid-cell list, :mod:`porosim_lbm._pores`) against the dense AA
kernel: the same populations (bitwise with half-way bounce-back, to round-off with the
interpolated links), the same k, memory per fluid cell, and clear refusals.

Tiny grids, few shapes (each shape compiles the dense kernel once; the pore kernels are
one module for every grid).
"""

import numpy as np
import pytest

import porosim
from porosim.errors import ParameterError
from porosim_lbm import _pore_codegen
from porosim_lbm._driver import FlowProblem, solve
from porosim_lbm._pores import PoreProblem, neighbour_table, slot
from porosim_lbm.lattice import C, OPPOSITE

from . import naive

SHAPE = (6, 5, 4)
CENTRE, RADIUS = np.array([2.7, 2.4, 3.2]), 1.9


def _pair(solid, periodic, steps=12, **kw):
    out = []
    for cls in (FlowProblem, PoreProblem):
        p = cls(solid, periodic, streaming="aa", tau=0.8, **kw)
        p.initialise(1e-4)
        p.steps(steps, 1e-4)
        out.append(p)
    return out


@pytest.mark.parametrize("periodic", [(True, True, True), (False, True, True), (False, False, True)])
@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_halfway_equals_dense_bitwise(periodic, precision):
    # half-way bounce-back sits in the neighbour table: no link pass, the same arithmetic
    rng = np.random.default_rng(4)
    solid = rng.random(SHAPE) < 0.3
    d, p = _pair(solid, periodic, precision=precision)
    assert np.array_equal(d.populations()[:, ~solid], p.populations()[:, ~solid])
    assert np.all(p.populations()[:, solid] == 0)


@pytest.mark.parametrize("periodic", [(True, True, True), (False, True, True)])
@pytest.mark.parametrize("boundary", ["cli", "bouzidi"])
def test_interpolated_links_equal_dense(periodic, boundary):
    # the link formula split between two steps: the same numbers to round-off
    solid = naive.voxelise([CENTRE], [RADIUS], SHAPE, periodic)
    d, p = _pair(solid, periodic, boundary=boundary, spheres=([CENTRE], [RADIUS]))
    a, b = d.populations()[:, ~solid], p.populations()[:, ~solid]
    assert p.list_links[1].size > 0
    assert np.allclose(a, b, rtol=0, atol=1e-15 * np.abs(a).max())
    assert not np.array_equal(a, np.zeros_like(a))


def test_bouzidi_one_cell_gap():
    # two spheres one cell apart: a cell with links on both sides (kind-3 pairs, which
    # read each other's slot) must still give the dense numbers
    centres = np.array([[1.0, 2.5, 2.5], [6.0, 2.5, 2.5]])  # surfaces at x = 2.8 and 4.2
    radii = np.array([1.8, 1.8])
    shape = (5, 5, 7)
    solid = naive.voxelise(centres, radii, shape, (True,) * 3)
    d, p = _pair(solid, (True,) * 3, boundary="bouzidi", spheres=(centres, radii))
    ptr = p.list_links[0]
    pairs = ptr[:, 4] - ptr[:, 3]
    assert pairs.sum() > 0 and np.all(pairs % 2 == 0)
    a, b = d.populations()[:, ~solid], p.populations()[:, ~solid]
    assert np.allclose(a, b, rtol=0, atol=1e-15 * np.abs(a).max())


def test_permeability_equals_dense():
    solid = naive.voxelise([CENTRE], [RADIUS], SHAPE, (True,) * 3)
    ks = []
    for cls in (FlowProblem, PoreProblem):
        p = cls(solid, (True,) * 3, streaming="aa", boundary="cli", spheres=([CENTRE], [RADIUS]))
        r = solve(p, force=1e-5, tolerance=1e-9, max_steps=4000)
        assert r["converged"]
        ks.append(r["permeability"])
        rho, u = p.fields(1e-5)
        assert np.all(np.isfinite(u)) and np.all(u[:, solid] == 0)
    assert ks[1] == pytest.approx(ks[0], rel=1e-12)


def test_neighbour_table_against_loops():
    rng = np.random.default_rng(7)
    fluid = rng.random((4, 3, 5)) < 0.6
    periodic = (True, False, True)
    L, S, NS = 8, 8 + 8, 8 + 16
    cells, nbr = neighbour_table(fluid, periodic, L, S, NS)
    nz, ny, nx = fluid.shape
    index = {int(c): k for k, c in enumerate(cells)}
    for k, c in enumerate(cells):
        z, y, x = np.unravel_index(c, fluid.shape)
        for q in range(1, 19):
            xyz = np.array([x, y, z]) - C[q]
            inside = True
            for a, size in enumerate((nx, ny, nz)):
                if periodic[a]:
                    xyz[a] %= size
                elif not 0 <= xyz[a] < size:
                    inside = False
            j = index.get(int(np.ravel_multi_index(xyz[::-1], fluid.shape))) if inside else None
            want = slot(int(OPPOSITE[q]), j, L, S) if j is not None else slot(q, k, L, S)
            assert nbr[(k // L) * 18 * NS + (q - 1) * NS + k % L] == want


def test_memory_per_fluid_cell():
    # 19 populations + 18 four-byte neighbour entries per fluid cell, plus the block
    # padding; nothing per solid cell
    rng = np.random.default_rng(4)
    solid = rng.random(SHAPE) < 0.3
    p = PoreProblem(solid, (True,) * 3)
    p.initialise(0.0)
    assert p.f.size == p.n_slots
    L = p.lanes
    blocks = -(-p.n_cells // L)
    assert p.f.nbytes == blocks * 19 * p.stride * 8
    assert p.nbr.nbytes == blocks * 18 * _pore_codegen.nbr_stride("float64") * 4
    assert p.n_cells == int((~solid).sum())


def test_refusals():
    solid = np.zeros(SHAPE, bool)
    with pytest.raises(ValueError, match="drive='force' only"):
        PoreProblem(solid, drive="pressure")
    with pytest.raises(ValueError, match="streaming='two'"):
        PoreProblem(solid, streaming="two")
    p = PoreProblem(solid)
    p.initialise(0.0)
    with pytest.raises(ValueError, match="pairs of steps"):
        p.steps(3)
    with pytest.raises(ValueError, match="kernel='dense' only"):
        FlowProblem(solid, kernel="pores")
    with pytest.raises(ParameterError, match="streaming='two'"):
        porosim.solver("lbm", kernel="pores", streaming="two")
    walled = porosim.domain("box", lengths=(1e-3,) * 3, periodic=False)
    with pytest.raises(ParameterError, match="kernel='pores' is invalid with the pressure drive"):
        porosim.solver("lbm", kernel="pores").check(["flow"], walled)
    with pytest.raises(ParameterError, match="kernel='pores' is invalid with the pressure drive"):
        porosim.solver("lbm", kernel="pores", drive="pressure").check(["flow"])


def test_parallel_kernels_equal_serial():
    # the chunks of a step touch disjoint slots: threads change nothing, bitwise
    solid = naive.voxelise([CENTRE], [RADIUS], SHAPE, (True,) * 3)
    out = []
    for threads in (1, 2):
        p = PoreProblem(solid, (True,) * 3, boundary="cli", spheres=([CENTRE], [RADIUS]),
                        threads=threads)
        p.initialise(1e-4)
        p.steps(6, 1e-4)
        out.append(p.populations())
    assert np.array_equal(out[0], out[1])


def test_solver_runs_pores_where_auto_says_and_gets_the_dense_k():
    # a simple cubic array at solid fraction 0.5 (porosity 0.5 <= PORES_UP_TO): auto takes
    # the pore list; k and the fields equal the dense kernel's
    from .test_solver import sc_array
    packing, _ = sc_array(0.5)
    runs = {kernel: porosim.solver("lbm", resolution=12, tau=1.5, tolerance=1e-8,
                                   kernel=kernel).run(packing)
            for kernel in ("auto", "dense")}
    assert runs["auto"].attrs["method"].endswith("pores kernel")
    assert runs["dense"].attrs["method"].endswith("dense kernel")
    assert float(runs["auto"]["permeability"]) == pytest.approx(
        float(runs["dense"]["permeability"]), rel=1e-12)
    u = runs["dense"]["velocity"].values
    assert np.allclose(runs["auto"]["velocity"].values, u, rtol=0, atol=1e-12 * np.abs(u).max())
    # and above it the dense kernel
    dilute, _ = sc_array(0.1)
    ds = porosim.solver("lbm", resolution=8, tau=1.5, max_steps=200).run(dilute)
    assert ds.attrs["method"].endswith("dense kernel")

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


# --- hard cases: both kernels through the solver ------------------------------------------
L_HARD = 1e-3


def _ball(radius, lengths=(L_HARD,) * 3):
    """One sphere at the centre of a periodic box (it overlaps its own images when
    radius > L/2)."""
    cell = porosim.domain("box", lengths=lengths, periodic=(True, True, True))
    return porosim.Packing(positions=[[x / 2 for x in lengths]], radii=[radius], domain=cell)


def _both(packing, **kw):
    """The solver's Dataset and warning texts for kernel='pores' and 'dense'."""
    import warnings
    out = {}
    for kernel in ("pores", "dense"):
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            ds = porosim.solver("lbm", kernel=kernel, **kw).run(packing)
        out[kernel] = (ds, [str(x.message) for x in w])
    return out


@pytest.mark.parametrize("radius", [0.73, 0.9])
def test_no_fluid_or_a_closed_pocket_gives_exact_zero_on_both_kernels(radius):
    # 0.9 L: every cell centre is inside the sphere or an image of it (no fluid cell);
    # 0.73 L: only the eight corner cells are fluid, a closed pocket across the period
    runs = _both(_ball(radius * L_HARD), resolution=8)
    for ds, warned in runs.values():
        assert float(ds["permeability"]) == 0.0
        assert any("no connected path" in m for m in warned)
        assert np.all(ds["velocity"].values == 0.0)


@pytest.mark.parametrize("mask", ["solid", "one", "pocket"])
def test_pore_problem_on_degenerate_masks_equals_dense(mask):
    # the kernels themselves on no fluid cell, one and a closed slab: finite, equal
    solid = np.ones(SHAPE, bool)
    if mask == "one":
        solid[2, 2, 2] = False
    elif mask == "pocket":
        solid[:] = False
        solid[3] = True
    d, p = _pair(solid, (True,) * 3)
    assert p.n_cells == int((~solid).sum())
    a, b = d.populations()[:, ~solid], p.populations()[:, ~solid]
    assert np.all(np.isfinite(b))
    assert np.array_equal(a, b)


def test_sphere_larger_than_the_box_overlapping_its_images():
    # r = 0.6 L: the sphere meets its own images across every face; the pores (the
    # corners) still connect along the flow; both kernels give one finite k > 0
    runs = _both(_ball(0.6 * L_HARD), resolution=8, tolerance=1e-7)
    k = {name: float(ds["permeability"]) for name, (ds, _) in runs.items()}
    assert runs["pores"][0].attrs["method"].endswith("pores kernel")
    assert np.isfinite(k["pores"]) and k["pores"] > 0
    assert k["pores"] == pytest.approx(k["dense"], rel=1e-12)


def test_sphere_one_or_two_cells_across():
    packing = _ball(0.1 * L_HARD)
    # resolution 8: 1.6 cells across and centred on a cell corner, no cell centre inside
    for kernel in ("pores", "dense"):
        with pytest.raises(ParameterError, match="no cell centre .* inside a sphere"):
            porosim.solver("lbm", kernel=kernel, resolution=8).run(packing)
    # resolution 10: 2 cells across, one solid cell; both kernels give the same k
    runs = _both(packing, resolution=10, max_steps=2000)
    k = [float(ds["permeability"]) for ds, _ in runs.values()]
    assert np.isfinite(k[0]) and k[0] > 0 and k[0] == pytest.approx(k[1], rel=1e-12)
    assert all(any("cells across" in m for m in warned) for _, warned in runs.values())


@pytest.mark.parametrize("collision", ["trt", "bgk"])
@pytest.mark.parametrize("tau", [0.5001, 0.51])
def test_tau_near_one_half_same_as_dense(tau, collision):
    # the same warnings (near 1/2, then not converged within max_steps) and the same k
    runs = _both(_ball(0.4 * L_HARD), resolution=8, tau=tau, collision=collision,
                 max_steps=200)
    texts = {}
    for name, (ds, warned) in runs.items():
        k = float(ds["permeability"])
        assert np.isfinite(k) and k > 0
        assert any("near 1/2" in m for m in warned)
        assert any("not converged" in m for m in warned)
        texts[name] = sorted(m for m in warned)
    assert texts["pores"] == texts["dense"]
    assert float(runs["pores"][0]["permeability"]) == pytest.approx(
        float(runs["dense"][0]["permeability"]), rel=1e-10)


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_one_cell_wide_channel(precision):
    # a straight duct one cell wide along z: every fluid cell has four wall links; the
    # two kernels converge to the same k, finite and > 0
    solid = np.ones(SHAPE, bool)
    solid[:, 2, 2] = False
    ks = []
    for cls in (FlowProblem, PoreProblem):
        p = cls(solid, (True,) * 3, streaming="aa", tau=0.8, precision=precision)
        r = solve(p, force=1e-5, drho=0.0, sample=(0, SHAPE[0]), tolerance=1e-8,
                  criterion="permeability", max_steps=2000, check_every=20, progress=False,
                  k_scale=1.0, k_unit="lu")
        assert r["converged"]
        ks.append(r["permeability"])
    assert np.isfinite(ks[0]) and ks[0] > 0
    assert ks[0] == pytest.approx(ks[1], rel=1e-12 if precision == "float64" else 1e-6)


def test_auto_kernel_switches_at_the_porosity_threshold():
    # radii whose 8^3 images sit just below and just above PORES_UP_TO (0.6)
    from porosim_lbm.solver import PORES_UP_TO
    solver = porosim.solver("lbm", resolution=8, max_steps=50)
    by_porosity = {}
    for r in np.linspace(0.4, 0.7, 61) * L_HARD:
        solid = solver.grid(_ball(r))[2]
        by_porosity.setdefault(1.0 - float(solid.mean()), r)
    below = max(e for e in by_porosity if e <= PORES_UP_TO)
    above = min(e for e in by_porosity if e > PORES_UP_TO)
    assert above - below < 0.1
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for eps, want in ((below, "pores"), (above, "dense")):
            ds = solver.run(_ball(by_porosity[eps]))
            assert ds.attrs["method"].endswith(f"{want} kernel")
            assert float(ds["porosity"]) == pytest.approx(eps)


def test_bgk_at_tau_near_one_half_diverges_the_same_on_both_kernels():
    # 10^3, r = 0.45 L: BGK at tau = 0.5001 turns k negative after 950 steps on both
    # kernels, a ConvergenceError naming tau; TRT on the same bed converges to one k
    from porosim.errors import ConvergenceError
    import warnings
    packing = _ball(0.45 * L_HARD)
    messages = []
    for kernel in ("pores", "dense"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with pytest.raises(ConvergenceError, match=r"diverged.*tau=0\.5001") as exc:
                porosim.solver("lbm", kernel=kernel, resolution=10, tau=0.5001,
                               collision="bgk", max_steps=3000).run(packing)
        messages.append(str(exc.value))
    assert messages[0] == messages[1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        k = [float(porosim.solver("lbm", kernel=kernel, resolution=10, tau=0.5001,
                                  max_steps=3000).run(packing)["permeability"])
             for kernel in ("pores", "dense")]
    assert np.isfinite(k[0]) and k[0] > 0 and k[0] == pytest.approx(k[1], rel=1e-12)

"""The edge kernel (``_edges._edges``, one numba call for all edges, resumed when it needs
Python) against the per-radius Python loop it replaced (``twin_fill_edge``): the same
spheres bit for bit, on walls, on periodic centre planes and with an exact inside test,
whatever the sizes of the arrays it must regrow; and whole packs unchanged."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

import porosim
from porosim_3drsp import _stages
from porosim_3drsp._driver import Engine
from porosim_3drsp._stages import EDGE, Draw

WEIBULL = porosim.distribution(scipy.stats.weibull_min(3.55, scale=15.7e-6))
GAMMA = porosim.distribution(scipy.stats.gamma(2.0, scale=7e-6))


def twin_fill_edge(eng, stage, start, axis, req, draw, max_failures, forward):
    """The edge loop in Python, one ``attempt`` per radius (the loop before the kernel)."""
    prev = start
    failures = 0
    placed = 0
    while failures < max_failures:
        r = draw()
        cands = eng.attempt(prev, r, req=req, maxout=2)
        if eng.inside is not None and len(cands):
            cands = cands[eng.inside(cands, np.full(len(cands), r))]
        d = cands[:, axis] - eng.pos[prev, axis] if len(cands) else np.empty(0)
        if eng.per[axis] and len(d):
            d = d - eng.L[axis] * np.round(d / eng.L[axis])
        ok = np.flatnonzero(d * forward > 0)
        if len(ok) == 0:
            failures += 1
            continue
        prev = eng.add(cands[ok[0]], r)
        stage.append(EDGE)
        placed += 1
        failures = 0
    return placed


def twin_fill_edges(eng, stage, edges, draw, max_failures, forward=1.0):
    """``_stages._fill_edges`` with the per-radius loop, edge after edge."""
    return [twin_fill_edge(eng, stage, start, axis, req, draw, max_failures, forward)
            for start, axis, req in edges]


def engine(kind, law, capacity, lbuf):
    """An engine with one corner sphere and the edges leaving it: (engine, edges), each
    edge (axis, required rows)."""
    rbar = law.mean
    L = np.array([13.0, 11.0, 9.0]) * rbar
    if kind == "periodic":
        cplanes = [[1, 0, 0, 0.0], [0, 1, 0, 0.0], [0, 0, 1, 0.0]]
        eng = Engine(np.zeros(3), L, (True,) * 3, [], [], cplanes, rbar, 0.5 * rbar,
                     capacity=capacity)
        corner = np.zeros(3)
        edges = [(a, [(3, b) for b in range(3) if b != a]) for a in range(3)]
    else:
        walls = [[1, 0, 0, 0], [-1, 0, 0, -L[0]], [0, 1, 0, 0], [0, -1, 0, -L[1]],
                 [0, 0, 1, 0], [0, 0, -1, -L[2]]]
        inside = None
        if kind == "inside":
            # a ball cut out of the far half of the x edge: some candidates fail the test
            c, R = np.array([0.6 * L[0], 0.0, 0.0]), 2.5 * rbar

            def inside(x, r):
                ok = np.linalg.norm(x - c, axis=1) >= R + r
                eng.rejected += int((~ok).sum())
                return ok
        eng = Engine(np.zeros(3), L, (False,) * 3, walls, [], [], rbar, 0.5 * rbar, inside=inside,
                     capacity=capacity)
        corner = np.full(3, rbar + eng.margin)
        edges = [(a, [(1, 2 * b) for b in range(3) if b != a]) for a in range(3)]
    eng.rejected = 0
    eng._lbuf = lbuf
    eng._alloc_local()
    eng.add(corner, rbar)
    return eng, edges


@pytest.mark.parametrize("kind", ["walls", "periodic", "inside"])
@pytest.mark.parametrize("law", [WEIBULL, GAMMA], ids=["weibull", "gamma"])
def test_edge_kernel_equals_the_per_radius_loop(kind, law):
    runs = []
    # tiny sphere arrays and neighbour buffers: room is made mid-edge; small blocks of
    # radii: many NEED_RADII resumes
    for fill, capacity, lbuf in (("kernel", 1, 4), ("kernel", 4096, 512), ("twin", 1, 4)):
        eng, edges = engine(kind, law, capacity, lbuf)
        draw = Draw(law, np.random.default_rng(5), block=37)
        stage = []
        fill_edges = _stages._fill_edges if fill == "kernel" else twin_fill_edges
        placed = fill_edges(eng, stage, [(0, a, req) for a, req in edges], draw, 10, +1.0)
        runs.append((eng.positions, eng.radii, placed, stage, eng.attempts, draw.drawn, eng.solid,
                     eng.rmax, eng.rejected > 0))
    ref = runs[-1]
    assert sum(ref[2]) >= 8
    assert ref[-1] == (kind == "inside")      # the inside test rejected candidates there
    for run in runs[:-1]:
        assert np.array_equal(run[0], ref[0]) and np.array_equal(run[1], ref[1])
        assert run[2:] == ref[2:]


@pytest.mark.parametrize("method, bricks", [(1, (2, 1, 1)), (2, (1, 1, 2))])
def test_whole_packs_unchanged(monkeypatch, method, bricks):
    box = porosim.domain("box", lengths=(24 * WEIBULL.mean, 12 * WEIBULL.mean, 12 * WEIBULL.mean))
    packer = porosim.packer(f"3drsp-method{method}", body_goal=0.4, contact=0.1, bricks=bricks,
                            allow_partial=True)
    new = packer.pack(box, WEIBULL, seed=3)
    monkeypatch.setattr(_stages, "_fill_edges", twin_fill_edges)
    old = packer.pack(box, WEIBULL, seed=3)
    assert new.info["stages"]["edges"] > 10
    assert np.array_equal(new.positions, old.positions) and np.array_equal(new.radii, old.radii)
    assert new.info["attempts"] == old.info["attempts"]
    assert math.isclose(new.volume_fraction, old.volume_fraction, rel_tol=0, abs_tol=0)


# --- hard cases: whole packs on tight boxes and degenerate or wide laws -------------------
def _valid(p):
    """Inside the returned domain, no pair overlap beyond 1e-6 of its radii sum (minimum
    image on periodic axes), and no sphere wider than a periodic side (its own image)."""
    from scipy.spatial import cKDTree
    assert np.all(p.domain.contains(p.positions, p.radii))
    lo, hi = (np.asarray(b, float) for b in p.domain.bounds)
    L, per = hi - lo, np.array(p.domain.periodic)
    assert not np.any(per & (2 * p.radii.max() >= L))
    far = 10 * (L + 4 * p.radii.max())
    box = np.where(per, L, far)
    x = np.minimum(np.where(per, np.mod(p.positions - lo, L), p.positions - lo + far / 3),
                   np.nextafter(box, 0))
    i, j = cKDTree(x, boxsize=box).query_pairs(2 * p.radii.max(), output_type="ndarray").T
    d = x[i] - x[j]
    d = np.where(per, d - L * np.round(d / L), d)
    gap = np.linalg.norm(d, axis=1) - p.radii[i] - p.radii[j]
    assert gap.size == 0 or gap.min() >= -1e-6 * (p.radii[i] + p.radii[j]).max()


UM = 1e-6
CONSTANT = porosim.distribution("constant", radius=20 * UM)
WIDE = porosim.distribution(scipy.stats.lognorm(1.0, scale=10 * UM), low=1 * UM, high=100 * UM)
UNIFORM = porosim.distribution("uniform", low=10 * UM, high=40 * UM)


@pytest.mark.parametrize("packer", ["3drsp-method1", "3drsp-method2"])
@pytest.mark.parametrize("law, lengths_um", [
    (UNIFORM, (70, 400, 400)),      # one edge shorter than the largest diameter (80)
    (UNIFORM, (52, 52, 400)),       # two edges
    (UNIFORM, (55, 55, 55)),        # a cube that holds a few spheres
    (WIDE, (150, 400, 400)),        # 100:1 truncated law, edge < largest diameter (200)
    (CONSTANT, (200, 200, 200)),    # degenerate law: one radius
    (CONSTANT, (50, 50, 300)),      # one radius, edges 1.25 diameters
])
def test_tight_boxes_and_extreme_laws(packer, law, lengths_um):
    import warnings
    dom = porosim.domain("box", lengths=np.array(lengths_um) * UM, periodic=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # body_goal not reached: said, and allowed
        p = porosim.packer(packer).pack(dom, law, seed=1)
    assert len(p) >= 1
    _valid(p)
    assert 0 < p.volume_fraction < 0.75
    assert p.radii.min() >= law.support[0] and p.radii.max() <= law.support[1]


@pytest.mark.parametrize("packer", ["3drsp-method1", "3drsp-method2"])
def test_box_narrower_than_a_mean_diameter_is_refused(packer):
    dom = porosim.domain("box", lengths=(30 * UM, 300 * UM, 300 * UM), periodic=False)
    with pytest.raises(porosim.errors.ParameterError, match="at least one mean diameter"):
        porosim.packer(packer).pack(dom, CONSTANT, seed=1)


from hypothesis import given, settings, strategies as st  # noqa: E402


@settings(max_examples=30, deadline=None, derandomize=True)
@given(low=st.floats(0.5, 30), ratio=st.floats(1.01, 100.0), kind=st.sampled_from(["c", "u", "ln"]),
       sides=st.tuples(*[st.floats(1.0, 6.0)] * 3), method=st.sampled_from([1, 2]),
       seed=st.integers(0, 2 ** 16))
def test_any_box_and_law_is_valid_or_refused(low, ratio, kind, sides, method, seed):
    import warnings
    high = low * ratio
    law = {"c": lambda: porosim.distribution("constant", radius=low * UM),
           "u": lambda: porosim.distribution("uniform", low=low * UM, high=high * UM),
           "ln": lambda: porosim.distribution(scipy.stats.lognorm(0.8, scale=low * UM * ratio ** 0.5),
                                              low=low * UM, high=high * UM)}[kind]()
    if kind == "c":
        high = low
    # sides from 1 to 6 mean diameters (often below the largest diameter), shrunk (not
    # below one mean diameter) until the box holds at most ~10^4 of the smallest spheres
    dbar = 2 * float(law.mean)
    lengths = np.array(sides) * dbar
    lengths = lengths * min(1.0, (3e4 * (low * UM) ** 3 / np.prod(lengths)) ** (1 / 3))
    lengths = np.maximum(lengths, 1.001 * dbar)
    dom = porosim.domain("box", lengths=lengths, periodic=False)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            p = porosim.packer(f"3drsp-method{method}").pack(dom, law, seed=seed)
    except porosim.errors.ParameterError as exc:
        assert "mean diameter" in str(exc)
        return
    _valid(p)
    assert np.isfinite(p.volume_fraction) and p.volume_fraction > 0

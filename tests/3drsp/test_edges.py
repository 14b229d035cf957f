"""The edge kernel (``_edges._edge``, one numba call per edge, resumed when it needs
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
        placed = [(_stages._fill_edge if fill == "kernel" else twin_fill_edge)(
            eng, stage, 0, a, req, draw, 10, +1.0) for a, req in edges]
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
    monkeypatch.setattr(_stages, "_fill_edge", twin_fill_edge)
    old = packer.pack(box, WEIBULL, seed=3)
    assert new.info["stages"]["edges"] > 10
    assert np.array_equal(new.positions, old.positions) and np.array_equal(new.radii, old.radii)
    assert new.info["attempts"] == old.info["attempts"]
    assert math.isclose(new.volume_fraction, old.volume_fraction, rel_tol=0, abs_tol=0)

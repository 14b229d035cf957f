"""The engine's numba kernels against brute-force NumPy twins: the cell-list gather (all
periodic images, thin periodic slabs included) and the placement attempt (every free
tangent centre, found by trying all triples of parents)."""

from __future__ import annotations

import itertools

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from porosim_3drsp import _kernels as K
from porosim_3drsp._driver import Engine
from porosim_3drsp.tangency import solve


def gather_twin(x, reach, skip, pos, rad, L, per):
    """(index, image position) of every sphere image within reach of x."""
    shifts = [range(-3, 4) if p else (0,) for p in per]
    out = []
    for s in itertools.product(*shifts):
        img = pos + np.asarray(s) * L
        d = np.linalg.norm(img - x, axis=1)
        for j in np.flatnonzero(d <= reach):
            if j == skip and not any(s):
                continue
            out.append((int(j), tuple(np.round(img[j], 12))))
    return sorted(out)


def random_engine(seed, n, L, per, rbar=1.0):
    rng = np.random.default_rng(seed)
    eng = Engine(np.zeros(3), L, per, [], [], [], rbar, 0.5 * rbar)
    for _ in range(n):
        eng.add(rng.random(3) * L, rbar * (0.3 + rng.random()))
    return eng, rng


@settings(max_examples=25)
@given(st.integers(0, 10_000), st.integers(1, 60),
       st.tuples(st.booleans(), st.booleans(), st.booleans()),
       st.floats(0.5, 6.0))
def test_gather_equals_all_images(seed, n, per, reach):
    L = np.array([8.0, 5.0, 2.5])  # z thinner than the reach: several images
    eng, rng = random_engine(seed, n, L, per)
    x = eng.pos[0] if n else rng.random(3) * L
    loc = K.make_local(4096)
    lpos, lidx = loc.lpos, loc.lidx
    m = K._gather(x, reach, 0, eng.spheres(), loc)
    got = sorted((int(lidx[k]), tuple(np.round(lpos[k], 12))) for k in range(m))
    assert got == gather_twin(x, reach, 0, eng.pos[:eng.n], eng.rad[:eng.n], L, per)


def attempt_twin(eng, i, r, delta, req=None):
    """All free centres for sphere r touching sphere i: brute-force parents and triples."""
    xi, ri = eng.pos[i], eng.rad[i]
    pos, rad = eng.pos[:eng.n], eng.rad[:eng.n]
    shifts = [range(-2, 3) if p else (0,) for p in eng.per]
    imgs = []
    for s in itertools.product(*shifts):
        for j in range(eng.n):
            if j == i and not any(s):
                continue
            imgs.append((pos[j] + np.asarray(s) * eng.L, rad[j]))
    rows = []
    for p, R in imgs:
        gap = np.linalg.norm(p - xi) - ri - R
        if gap <= delta and gap <= 2 * r:
            rows.append([0, *p, R + r])
    for w in eng.walls:
        gap = w[:3] @ xi - w[3] - ri
        if gap <= delta and gap <= 2 * r:
            rows.append([1, *w[:3], w[3] + r + eng.margin])
    first = [0, *xi, ri + r]
    probs = [[first, a, b] for a, b in itertools.combinations(rows, 2)]
    if not probs:
        return np.zeros((0, 3))
    c, k = solve(np.array(probs), eng.atol)
    out = []
    for m in range(len(probs)):
        for s in range(k[m]):
            x = c[m, s]
            ok = all(w[:3] @ x - w[3] - r >= 0 for w in eng.walls)
            ok &= all(np.linalg.norm(x - p) - r - R >= -eng.ovl for p, R in imgs + [(xi, ri)])
            if ok:
                out.append(eng.lo + np.where(eng.per, np.mod(x - eng.lo, eng.L), x - eng.lo))
    return np.array(out).reshape(-1, 3)


@settings(max_examples=25)
@given(st.integers(0, 10_000), st.integers(3, 40), st.booleans(), st.floats(0.3, 1.5))
def test_attempt_finds_exactly_the_free_centres(seed, n, periodic, r):
    L = np.array([6.0, 6.0, 6.0])
    rng = np.random.default_rng(seed)
    walls = [] if periodic else [[1, 0, 0, 0], [-1, 0, 0, -6], [0, 1, 0, 0], [0, -1, 0, -6],
                                 [0, 0, 1, 0], [0, 0, -1, -6]]
    eng = Engine(np.zeros(3), L, (periodic,) * 3, walls, [], [], 1.0, 0.5)
    # a loose cluster of touching spheres grown with the engine itself
    eng.add(L / 2, 1.0)
    eng.add(L / 2 + [2.0, 0, 0], 1.0)
    eng.add(L / 2 + [1.0, np.sqrt(3), 0], 1.0)
    for _ in range(n):
        i = int(rng.integers(eng.n))
        rr = 0.4 + 0.8 * rng.random()
        got = eng.attempt(i, rr, start=rng.random())
        if len(got):
            eng.add(got[0], rr)
    i = int(rng.integers(eng.n))
    out = np.empty((512, 3))
    k = K._attempt(i, r, 0.0, eng.spheres(), eng.region(), eng.tol, K.make_local(4096), out)
    got = out[:k]
    want = attempt_twin(eng, i, r, eng.delta)
    key = lambda a: sorted(map(tuple, np.round(a, 7)))  # noqa: E731
    assert key(got) == key(want)


@numba.njit
def _numba_argsort(key):
    return np.argsort(key)


@pytest.mark.parametrize("n", [0, 1, 2, 7, 15, 16, 17, 40, 300])
def test_argsort_is_numbas(n):
    """The allocation-free sort of the attempt gives numba's np.argsort order, ties
    included (the order of the neighbours sets the order of the parents, so the packing)."""
    rng = np.random.default_rng(n)
    for key in (rng.random(n), np.round(rng.random(n) * 4) / 4, np.zeros(n), np.arange(n)[::-1] * 1.0):
        loc = K.make_local(max(n, 1))
        K._argsort(key, n, loc.work.order, loc.work.stack)
        assert np.array_equal(loc.work.order[:n], _numba_argsort(key))

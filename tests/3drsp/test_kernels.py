"""The engine's numba kernels against brute-force NumPy twins: the cell-list gather (all
periodic images, thin periodic slabs included) and the placement attempt (every free
tangent centre, found by trying all triples of parents)."""

from __future__ import annotations

import itertools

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


def _parents_twin(key, gap, lidx, lpos, delta, lim):
    """The parents (gap <= delta and <= lim) sorted by (key, index, x, y, z)."""
    par = [m for m in range(len(key)) if gap[m] <= delta and gap[m] <= lim]
    return sorted(par, key=lambda m: (key[m], lidx[m], *lpos[m]))


@pytest.mark.parametrize("seed", range(6))
def test_parents_order_is_a_total_order_whatever_the_gather_order(seed):
    """``_parents`` orders the parents by key, then sphere index, then centre (periodic
    images of one sphere), so shuffling the local list (another cell layout) gives the
    same parents in the same order."""
    rng = np.random.default_rng(seed)
    for n in (0, 1, 5, 17, 40):
        key = rng.random(n)
        if seed % 2:
            key = np.round(key * 5) / 5            # many ties
        gap = key - 0.3 + 0.2 * rng.random(n) * (seed > 3)
        lidx = rng.integers(0, max(n // 2, 1), n)  # repeated indices: periodic images
        lpos = rng.random((n, 3))
        orders = []
        for perm in (np.arange(n), rng.permutation(n)):
            loc = K.make_local(max(n, 1))
            loc.work.key[:n] = key[perm]
            loc.work.gap[:n] = gap[perm]
            loc.lidx[:n] = lidx[perm]
            loc.lpos[:n] = lpos[perm]
            cnt = K._parents(n, 0.5, loc, loc.work, 0.4, 1e-11)
            got = [int(perm[m]) for m in loc.work.order[:cnt]]
            assert got == _parents_twin(key, gap, lidx, lpos, 0.4, 1.0 + 1e-11)
            orders.append(got)
        assert orders[0] == orders[1]


def test_cut_is_solve3_bit_for_bit():
    """A triplet solved from the parents' planes (``_triplets``) gives ``_solve3``'s
    centres exactly, and ``_too_far`` rejects only pairs ``_solve3`` finds no centre for."""
    from porosim_3drsp import _triplets as T
    from porosim_3drsp.tangency import _solve3
    rng = np.random.default_rng(7)
    atol = 1e-11
    sol, ref = np.empty((2, 3)), np.empty((2, 3))
    solved = 0
    for _ in range(3000):
        r = 0.3 + rng.random()
        rows = np.empty((3, 5))
        rows[0] = [0, *(rng.random(3) * 0.1), 1.0 + r]
        for k in (1, 2):
            if rng.random() < 0.25:
                n = rng.normal(size=3)
                n /= np.linalg.norm(n)
                rows[k] = [1, *n, n @ rows[0, 1:4] + (rng.random() * 2 - 1) * (1 + r)]
            else:
                R = 0.3 + rng.random()
                d = rng.normal(size=3)
                d *= (1.0 + R + rng.random() * 2 * r) / np.linalg.norm(d)
                rows[k] = [0, *(rows[0, 1:4] + d), R + r]
        want = _solve3(rows, atol, ref)
        planes = np.empty((3, 4))
        ok = all(T._reduce(rows, k, *rows[0, 1:4], rows[0, 4], atol, planes) for k in (1, 2))
        got = T._cut(rows, planes, 0, 1, 2, atol, sol) if ok else 0
        assert got == want
        assert np.array_equal(sol[:got], ref[:want])
        if T._too_far(rows, 1, 2, atol):
            assert want == 0
        solved += want > 0
    assert solved > 300       # the random triplets are not all hopeless


def test_borrowed_arrays_are_views_of_the_same_data():
    """``_borrow.borrow`` (arrays without reference counting, anywhere in nested tuples)
    reads and writes the caller's arrays."""
    import numba

    from porosim_3drsp._borrow import borrow

    @numba.njit
    def touch(t):
        a, (b, c), k = borrow(t)
        a[0] += 1.0
        b[1, 2] = 7
        return a.sum() + c.sum() + k

    a, b, c = np.zeros(3), np.zeros((2, 3), np.int64), np.arange(4.0)
    assert touch((a, (b, c), 5)) == 1.0 + 6.0 + 5
    assert a[0] == 1.0 and b[1, 2] == 7


def test_an_attempt_with_more_rows_than_its_tables_asks_for_larger_buffers():
    """``_attempt`` allocates nothing (compiled without numba's runtime): with more
    constraint rows than its tables hold (here 100 far-away obstacles) it returns -1, and
    the engine grows the buffers and finds the centres it finds without the obstacles."""
    L = np.array([6.0, 6.0, 6.0])
    walls = [[1, 0, 0, 0], [-1, 0, 0, -6], [0, 1, 0, 0], [0, -1, 0, -6], [0, 0, 1, 0], [0, 0, -1, -6]]
    far = [[100.0 + 3 * k, 100.0, 100.0, 0.5] for k in range(100)]
    engines = [Engine(np.zeros(3), L, (False,) * 3, walls, obst, [], 1.0, 0.5) for obst in ([], far)]
    for eng in engines:
        for x in (L / 2, L / 2 + [2.0, 0, 0], L / 2 + [1.0, np.sqrt(3), 0]):
            eng.add(x, 1.0)
    plain, crowded = engines
    out = np.empty((512, 3))
    small = K.make_local(8)                       # tables of 8 + PARENT_EXTRA rows < 112
    assert K._attempt(0, 0.8, 0.0, crowded.spheres(), crowded.region(), crowded.tol, small, out) == -1
    crowded._lbuf = 8
    crowded._alloc_local()
    want = plain.attempt(0, 0.8, start=0.0)
    got = crowded.attempt(0, 0.8, start=0.0)
    assert len(want) > 0 and crowded._lbuf > 8
    np.testing.assert_array_equal(got, want)

"""The tangency solver against a slow NumPy twin, and on the cases that break solvers:
nearly collinear parents, parents that barely reach, round-off radicands, size ratios
up to 10. A solve gives a correct centre or a clean rejection: never NaN, never a centre
that misses a row by more than atol."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given
from hypothesis import strategies as st

from porosim_3drsp import plane_row, solve, sphere_row
from porosim_3drsp.tangency import SPHERE

ATOL = 1e-11


# --- twin ------------------------------------------------------------------------------
def twin(rows):
    """Trilateration by SVD: each sphere row minus the first is linear; the linear rows
    (with plane rows) fix a line p + t u (null space); t from the first sphere row."""
    rows = np.asarray(rows, float)
    sph = [k for k in range(3) if rows[k, 0] == SPHERE]
    if not sph:
        A = rows[:, 1:4]
        if abs(np.linalg.det(A)) < 1e-7:
            return []
        return [np.linalg.solve(A, rows[:, 4])]
    c1, rho1 = rows[sph[0], 1:4], rows[sph[0], 4]
    A, b = [], []
    for k in range(3):
        if k == sph[0]:
            continue
        if rows[k, 0] == SPHERE:
            ck, rk = rows[k, 1:4], rows[k, 4]
            A.append(2 * (ck - c1))
            b.append(rho1 ** 2 - rk ** 2 + ck @ ck - c1 @ c1)
        else:
            A.append(rows[k, 1:4])
            b.append(rows[k, 4])
    A, b = np.array(A), np.array(b)
    _, s, vt = np.linalg.svd(A)
    if s[-1] < 1e-9 * s[0]:
        return []
    u = vt[-1]
    p = np.linalg.lstsq(A, b, rcond=None)[0]
    # |p + t u - c1|^2 = rho1^2
    w = p - c1
    bq = 2 * u @ w
    cq = w @ w - rho1 ** 2
    disc = bq * bq - 4 * cq
    if disc < 0:
        return []
    return [p + t * u for t in ((-bq + np.sqrt(disc)) / 2, (-bq - np.sqrt(disc)) / 2)]


def residual(rows, x):
    out = []
    for row in rows:
        if row[0] == SPHERE:
            out.append(abs(np.linalg.norm(x - row[1:4]) - row[4]))
        else:
            out.append(abs(row[1:4] @ x - row[4]))
    return max(out)


def check_clean(rows, atol=ATOL):
    c, k = solve(np.asarray(rows)[None], atol)
    k = int(k[0])
    assert 0 <= k <= 2
    assert np.all(np.isfinite(c[0, :k]))
    assert np.all(np.isnan(c[0, k:]))
    for s in range(k):
        assert residual(rows, c[0, s]) <= atol * 1.0000001
    return c[0, :k]


coord = st.floats(-3.0, 3.0, allow_nan=False)
radius = st.floats(0.1, 1.0, allow_nan=False)
unit = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).filter(
    lambda v: 0.1 < np.linalg.norm(v))


# --- agreement with the twin on well-posed problems --------------------------------------
@given(st.lists(st.tuples(coord, coord, coord, radius), min_size=3, max_size=3), radius)
def test_three_spheres_agree_with_twin(parents, r):
    rows = np.array([sphere_row(p[:3], p[3], r) for p in parents])
    got = check_clean(rows)
    want = [x for x in twin(rows) if residual(rows, x) <= 1e-9]
    # the twin is less careful; compare only where it is well conditioned
    ex = np.array([p[:3] for p in parents])
    spread = np.linalg.norm(np.cross(ex[1] - ex[0], ex[2] - ex[0]))
    if spread > 0.05:
        for x in want:
            if all(residual(rows, x) <= 1e-12 for _ in [0]):
                assert any(np.allclose(x, g, atol=1e-8) for g in got) or len(got) == 0
        for g in got:
            assert any(np.allclose(g, x, atol=1e-8) for x in twin(rows))


@given(st.integers(0, 3), st.lists(unit, min_size=3, max_size=3),
       st.lists(st.floats(0.1, 10.0), min_size=3, max_size=3),
       st.floats(0.2, 2.0), st.tuples(coord, coord, coord))
def test_constructed_centre_is_found(nplanes, dirs, sizes, r, centre):
    """Build parents that all touch a known sphere (x*, r), sizes 0.1..10 r; solve finds x*
    whenever the directions are well spread (|det| > 0.05); otherwise a clean answer."""
    xs = np.asarray(centre, float)
    dirs = np.array([np.asarray(d) / np.linalg.norm(d) for d in dirs])
    rows = []
    for k in range(3):
        if k < nplanes:
            # wall with inward normal -d touching the sphere: n.x = d0 + r
            n = -dirs[k]
            rows.append(plane_row(n, n @ xs - r, r))
        else:
            R = sizes[k] * r
            rows.append(sphere_row(xs + dirs[k] * (r + R), R, r))
    rows = np.array(rows)
    # the solver wants at least one sphere row, or three planes
    got = check_clean(rows, atol=1e-9)
    if abs(np.linalg.det(dirs)) > 0.05:
        assert any(np.allclose(g, xs, atol=1e-7) for g in got), (got, xs)


# --- degenerate cases ---------------------------------------------------------------------
@given(st.floats(0.0, 1e-6), st.floats(0.2, 1.0), st.lists(radius, min_size=3, max_size=3))
def test_nearly_collinear_parents_are_clean(offset, r, radii):
    centres = np.array([[0.0, 0, 0], [1.0, offset, 0], [2.0, -offset, offset]])
    rows = np.array([sphere_row(c, R, r) for c, R in zip(centres, radii)])
    check_clean(rows)


@given(st.lists(unit, min_size=3, max_size=3), st.lists(st.floats(0.1, 10.0), min_size=3,
       max_size=3), st.floats(0.2, 2.0), st.floats(-1e-13, 1e-13))
def test_barely_reaching_parents(dirs, sizes, r, jitter):
    """Three parents whose centres lie in one plane through x*: the two solutions merge
    (radicand 0, rounding to either sign). The solver must still find x* (one centre)."""
    xs = np.zeros(3)
    e = np.array([0.0, 0.0, 1.0])
    dirs = [np.asarray(d, float) for d in dirs]
    dirs = [d - (d @ e) * e for d in dirs]
    assume(all(np.linalg.norm(d) > 0.1 for d in dirs))
    dirs = [d / np.linalg.norm(d) for d in dirs]
    assume(abs(np.cross(dirs[1] - dirs[0], dirs[2] - dirs[0])[2]) > 0.05)
    rows = np.array([sphere_row(xs + d * (r + s * r), s * r, r + jitter * r)
                     for d, s in zip(dirs, sizes)])
    got = check_clean(rows, atol=1e-9 * r)
    assert len(got) >= 1
    assert all(np.allclose(g, xs, atol=1e-4 * r) for g in got)


@given(st.floats(0.01, 1.0), st.floats(0.2, 1.0))
def test_unreachable_parents_are_rejected(extra, r):
    """Parents farther apart than 2r + their radii: no sphere of radius r touches both."""
    rows = np.array([sphere_row([0, 0, 0], 1.0, r), sphere_row([2 + 2 * r + extra, 0, 0], 1.0, r),
                     sphere_row([1, 3, 0], 1.0, r)])
    assert len(check_clean(rows)) == 0


def test_coincident_and_parallel_are_rejected():
    r = 0.5
    same = np.array([sphere_row([0, 0, 0], 1, r), sphere_row([0, 0, 0], 1, r), sphere_row([1, 1, 0], 1, r)])
    assert len(check_clean(same)) == 0
    parallel = np.array([sphere_row([0, 0, 0], 1, r), plane_row([0, 0, 1], -5, r),
                         plane_row([0, 0, -1], -5, r)])
    assert len(check_clean(parallel)) == 0


def test_corner_three_planes_and_edge():
    r = 0.25
    corner = np.array([plane_row([1, 0, 0], 0, r), plane_row([0, 1, 0], 0, r), plane_row([0, 0, 1], 0, r)])
    got = check_clean(corner)
    assert np.allclose(got, [[r, r, r]])
    edge = np.array([sphere_row([1, 1, 1], 1, r), plane_row([0, 1, 0], 0, r), plane_row([0, 0, 1], 0, r)])
    got = check_clean(edge)
    assert len(got) == 2
    d = np.sqrt((1 + r) ** 2 - 2 * (1 - r) ** 2)
    assert np.allclose(sorted(got[:, 0]), [1 - d, 1 + d])


def test_nan_input_is_rejected_not_propagated():
    rows = np.array([sphere_row([0, 0, 0], 1, 0.5), sphere_row([np.nan, 0, 0], 1, 0.5),
                     sphere_row([0, 1, 0], 1, 0.5)])
    assert len(check_clean(rows)) == 0


def test_solve_validates_input():
    import pytest
    with pytest.raises(ValueError):
        solve(np.zeros((2, 3, 4)), 1e-9)
    with pytest.raises(ValueError):
        solve(np.zeros((1, 3, 5)), 0.0)

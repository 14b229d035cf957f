"""The stage kernel (``_kernels._grow``, one numba call per stage, resumed when it needs
Python) against the per-radius Python loop it replaced (``twin_grow``: one ``_place``
call per radius): the same spheres bit for bit, with and without ``correct_bias``, with
an exact inside test, and whatever the sizes of the arrays it must regrow."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

import porosim
from porosim_3drsp import _kernels as K
from porosim_3drsp._driver import Engine
from porosim_3drsp._stages import Draw

WEIBULL = porosim.distribution(scipy.stats.weibull_min(3.55, scale=15.7e-6))
GAMMA = porosim.distribution(scipy.stats.gamma(2.0, scale=7e-6))


def twin_grow(eng, front, draw, rng, *, req=None, goal=None, covered=0.0, r_low=0.0,
              max_failures=1000, correct_bias=False, max_deferred=20):
    """The fill loop in Python, one ``_place`` per radius (the loop before the kernel)."""
    nb = 121
    lo_r = max(r_low, 1e-6 * eng.rbar)
    edges = lo_r * np.geomspace(1.0, max(20.0 * eng.rbar / lo_r, 2.0), nb - 1)
    m = 4096
    fr = K.Front(edges, np.full(m, np.inf), np.zeros((nb, m), np.int32), np.zeros(nb, np.int64),
                 np.full(m, -1, np.int64), np.full(m, -1, np.int64), float(r_low))
    out = np.empty((8 if eng.inside is not None else 1, 3))
    ui = np.zeros(1, np.int64)
    draws = K.Draws(rng.random(8192), ui, eng.nat)
    reg = eng.region(req)
    for i in front:
        K._put(int(i), nb - 1, fr)
    cov = [covered]

    def reached():
        if goal is None:
            return False
        return (cov[0] if goal[0] == "area" else eng.solid) >= goal[1]

    def place(r):
        nonlocal draws
        while True:
            status, i, k = K._place(float(r), fr, draws, eng.spheres(), reg, eng.tol, eng.local, out)
            if status == -2:
                ui[0] = 0
                draws = K.Draws(rng.random(8192), ui, eng.nat)
                continue
            if status == -1:
                eng._lbuf *= 2
                eng._alloc_local()
                continue
            if status == 0:
                return False
            cands = out[:k]
            if eng.inside is not None:
                cands = cands[eng.inside(cands, np.full(len(cands), r))]
                if len(cands) == 0:
                    K._fail(i, float(r), fr)
                    continue
            j = eng.add(cands[0], r)
            fr.cap[j] = np.inf
            K._put(j, nb - 1, fr)
            if goal is not None and goal[0] == "area":
                cov[0] += math.pi * eng.rad[j] ** 2
            return True

    placed = discarded = failures = 0
    deferred = []
    reason = "goal"
    while True:
        if reached():
            break
        if int(fr.counts.sum()) == 0:
            reason = "front exhausted"
            break
        if correct_bias and deferred:
            done = False
            for q, rr in enumerate(deferred):
                if place(rr):
                    deferred.pop(q)
                    placed += 1
                    failures = 0
                    done = True
                    break
            if done:
                continue
            if len(deferred) >= max_deferred:
                reason = "deferred radii do not fit"
                break
        r = draw()
        if place(r):
            placed += 1
            failures = 0
        else:
            failures += 1
            if correct_bias:
                deferred.append(r)
            else:
                discarded += 1
            if failures >= max_failures:
                reason = "no further sphere fits"
                break
    return {"placed": placed, "discarded": discarded, "deferred": len(deferred), "stop": reason,
            "covered": cov[0]}


def engine(kind, law, capacity=1024, lbuf=512):
    rbar = law.mean
    L = np.array([9.0, 8.0, 7.0]) * rbar
    if kind == "periodic":
        cplanes = [[1, 0, 0, 0.0], [0, 1, 0, 0.0], [0, 0, 1, 0.0]]
        eng = Engine(np.zeros(3), L, (True,) * 3, [], [], cplanes, rbar, 0.5 * rbar, capacity=capacity)
        seeds = [np.zeros(3), [2 * rbar, 0, 0], [rbar, math.sqrt(3) * rbar, 0]]
    else:
        walls = [[1, 0, 0, 0], [-1, 0, 0, -L[0]], [0, 1, 0, 0], [0, -1, 0, -L[1]],
                 [0, 0, 1, 0], [0, 0, -1, -L[2]]]
        inside = None
        if kind == "ball":
            c, R = L / 2, 3.4 * rbar

            def inside(x, r):
                return np.linalg.norm(x - c, axis=1) + r <= R
        eng = Engine(np.zeros(3), L, (False,) * 3, walls, [], [], rbar, 0.5 * rbar, inside=inside,
                     capacity=capacity)
        seeds = [L / 2, L / 2 + [2 * rbar, 0, 0], L / 2 + [rbar, math.sqrt(3) * rbar, 0]]
    eng._lbuf = lbuf
    eng._alloc_local()
    for x in seeds:
        eng.add(x, rbar)
    return eng, L


# (domain, law, correct_bias, goal, max_failures, max_deferred): the stops seen are the
# goal, "no further sphere fits" (also after deferred radii fitted) and "deferred radii
# do not fit"
CASES = [("periodic", WEIBULL, False, ("volume", 0.45), 30, 10),
         ("periodic", WEIBULL, True, ("volume", 0.9), 3, 30),
         ("periodic", GAMMA, True, ("volume", 0.9), 6, 40),
         ("walls", GAMMA, True, ("volume", 0.9), 6, 40),     # a deferred radius fits
         ("walls", GAMMA, False, None, 30, 10),
         ("ball", WEIBULL, False, ("volume", 0.45), 30, 10),
         ("periodic", WEIBULL, False, ("area", 0.8), 30, 10)]


@pytest.mark.parametrize("kind, law, correct_bias, goal, max_failures, max_deferred", CASES)
def test_stage_kernel_equals_the_per_radius_loop(kind, law, correct_bias, goal, max_failures,
                                                 max_deferred):
    runs = []
    # tiny neighbour buffers: both loops regrow them mid-search (which changes the search,
    # so the same size in all three runs); tiny sphere arrays: room is made mid-stage
    for grow, capacity, lbuf in (("kernel", 1, 4), ("kernel", 4096, 4), ("twin", 4096, 4)):
        eng, L = engine(kind, law, capacity, lbuf)
        rng = np.random.default_rng(11)
        draw = Draw(law, rng, block=37)        # small blocks: many NEED_RADII resumes
        target = None
        if goal is not None:
            target = (goal[0], goal[1] * (np.prod(L) if goal[0] == "volume" else L[0] * L[1]))
        kw = dict(goal=target, r_low=float(law.ppf(1e-3)), max_failures=max_failures,
                  correct_bias=correct_bias, max_deferred=max_deferred,
                  req=[(3, 2)] if goal is not None and goal[0] == "area" else None)
        front = np.arange(eng.n)
        res = (eng.grow if grow == "kernel" else lambda *a, **k: twin_grow(eng, *a, **k))(
            front, draw, rng, **kw)
        runs.append((eng.positions, eng.radii, res, eng.attempts, draw.drawn, eng.solid))
    (p0, r0, s0, a0, d0, v0), rest = runs[0], runs[1:]
    assert len(r0) > 20
    for p, r, s, a, d, v in rest:
        assert np.array_equal(p, p0) and np.array_equal(r, r0)
        assert s == s0 and a == a0 and d == d0 and v == v0

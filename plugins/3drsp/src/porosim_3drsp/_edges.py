"""The edge stage in one numba call: spheres along one edge of the region, each tangent to
the previous one and to the edge's two required rows (walls or centre planes), placed
forward along the edge (Black & Cheviakov 2022, Section 2.1, edges).

:func:`_edge` is the loop of the former Python ``_fill_edge`` (one kernel call per radius)
as one call per edge, resumed when it needs Python, like the stage kernel
``_kernels._grow``: ``NEED_RADII`` (the block of drawn radii is used up), ``NEED_LOCAL``
(neighbour buffers too small), ``NEED_ROOM`` (the sphere arrays or a cell are full) and
``CHECK`` (``out[:nout]`` holds the forward candidates for the domain's exact ``inside``
test; Python answers by setting the phase). The radii, the attempts and the arithmetic are
those of the loop it replaced, so the spheres are the same bit for bit (tested in
``tests/3drsp/test_edges.py``). On a small brick the per-radius Python calls were about a
quarter of the pack's CPU time. :func:`_edges` fills a list of edges in one call (a brick's
twelve: one call each cost about 15 us of Python and dispatch).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from ._borrow import borrow
from ._kernels import (CHECK, DONE, NEED_LOCAL, NEED_RADII, NEED_ROOM, Radii, Region, Spheres,
                       Tolerances, _attempt, _cell_of, _local)

# phases (EdgeState.ist[PHASE]): draw a radius, try it at the previous sphere, store the
# candidate in out[0], wait for Python's inside test
DRAW, TRY, COMMIT, CHECKING = 0, 1, 2, 3
# EdgeState.ist fields: previous sphere, radii in a row that did not fit, spheres placed,
# phase, candidates handed to the inside test, spheres stored
PREV, FAILURES, PLACED, PHASE, NOUT, N = range(6)
# EdgeState.fst fields: radius being placed (m), solid volume (m3), largest radius (m)
R, SOLID, RMAX = range(3)


class EdgeState(NamedTuple):
    """The resumable state of one edge: ints ``ist`` (6,) and floats ``fst`` (3,), fields
    named above."""

    ist: np.ndarray
    fst: np.ndarray


class EdgeRules(NamedTuple):
    """The edge's ``axis`` (0, 1, 2) and direction ``forward`` (+1 or -1); it ends after
    ``max_failures`` radii in a row fit nowhere; ``check`` whether candidates go to Python's
    inside test; ``three`` the exponent 3.0 (read at run time, so ``r ** three`` is the C
    library's ``pow``, as in Python)."""

    axis: int
    forward: float
    max_failures: int
    check: bool
    three: float


@numba.njit(cache=True)
def _store_sphere(x, r, st, rules, sph):
    """Store sphere (x, r) as ``Engine.add`` does (periodic axes wrapped with fmod); False
    (nothing stored) when the sphere arrays or the cell are full."""
    ist, fst = st.ist, st.fst
    lo, L, per = sph.lo, sph.L, sph.per
    n = ist[N]
    if n >= sph.rad.shape[0]:
        return False
    y = np.empty(3)
    for a in range(3):
        v = x[a]
        if per[a]:
            v = lo[a] + np.fmod(x[a] - lo[a], L[a])   # exact, as math.fmod
            if v < lo[a]:
                v += L[a]
            if v >= lo[a] + L[a]:
                v = lo[a]
        y[a] = v
    c = _cell_of(y, lo, sph.csize, sph.gdim, per)
    k = sph.ccount[c]
    if k >= sph.cells.shape[1]:
        return False
    sph.pos[n, 0] = y[0]
    sph.pos[n, 1] = y[1]
    sph.pos[n, 2] = y[2]
    sph.rad[n] = r
    sph.cells[c, k] = n
    sph.ccount[c] = k + 1
    ist[N] = n + 1
    ist[PREV] = n
    fst[RMAX] = max(fst[RMAX], r)
    fst[SOLID] += 4.0 / 3.0 * math.pi * r ** rules.three
    return True


@numba.njit(cache=True)
def _edge(st, rules, radii, nat, sph, reg, tol, loc, out):
    """Run (or resume) one edge until ``max_failures`` radii in a row fit nowhere or it
    needs Python; returns the status (``_kernels.DONE`` etc.).

    Each radius is tried once, tangent to the previous sphere and the required rows of
    ``reg`` (``_kernels._attempt`` from start 0, up to ``out.shape[0]`` centres); the first
    centre ahead of the previous sphere along ``axis`` (minimum image on a periodic axis)
    is taken.
    """
    ist, fst = st.ist, st.fst
    axis, forward = rules.axis, rules.forward
    La = sph.L[axis]
    while True:
        ph = ist[PHASE]
        if ph == DRAW:
            if ist[FAILURES] >= rules.max_failures:
                return DONE
            k = radii.kd[0]
            if k >= radii.buf.shape[0]:
                return NEED_RADII
            fst[R] = radii.buf[k]
            radii.kd[0] = k + 1
            radii.kd[1] += 1
            ist[PHASE] = TRY
            continue
        if ph == TRY:
            r = fst[R]
            cur = Spheres(sph.pos, sph.rad, sph.cells, sph.ccount, sph.lo, sph.L, sph.csize,
                          sph.gdim, sph.per, fst[RMAX])
            prev = ist[PREV]
            k = _attempt(prev, r, 0.0, cur, reg, tol, loc, out)
            if k < 0:
                return NEED_LOCAL
            nat[0] += 1
            # the candidates ahead of the previous sphere, in order, to the front of out
            m = 0
            for c in range(k):
                d = out[c, axis] - sph.pos[prev, axis]
                if sph.per[axis]:
                    d = d - La * np.rint(d / La)
                if d * forward > 0:
                    for a in range(3):
                        out[m, a] = out[c, a]
                    m += 1
            if m == 0:
                ist[FAILURES] += 1
                ist[PHASE] = DRAW
                continue
            if rules.check:
                ist[NOUT] = m
                ist[PHASE] = CHECKING
                return CHECK
            ist[PHASE] = COMMIT
            continue
        if ph == COMMIT:
            cur = Spheres(sph.pos, sph.rad, sph.cells, sph.ccount, sph.lo, sph.L, sph.csize,
                          sph.gdim, sph.per, fst[RMAX])
            if not _store_sphere(out[0], fst[R], st, rules, cur):
                return NEED_ROOM
            ist[PLACED] += 1
            ist[FAILURES] = 0
            ist[PHASE] = DRAW
            continue
        # CHECKING: Python answers by setting the phase (COMMIT, or DRAW after a failure)
        return CHECK


# --- several edges in one call ---------------------------------------------------------------
# EdgeList.ist fields: the edge being filled, whether it has started
EDGE_AT, STARTED = range(2)


class EdgeList(NamedTuple):
    """Edges filled one after the other in one call (:func:`_edges`): edge k starts from
    sphere ``starts[k]`` along axis ``axes[k]`` with the required rows ``reqs[k]`` (2, 2)
    (kind, index); ``placed[k]`` gets the spheres it placed. ``ist`` (2,) is the resumable
    position, fields named above."""

    starts: np.ndarray
    axes: np.ndarray
    reqs: np.ndarray
    placed: np.ndarray
    ist: np.ndarray


@numba.njit(cache=True)
def _edges(lst, st, rules, radii, nat, sph, reg, tol, loc, out):
    """Run (or resume) the edges of ``lst`` in order, each as :func:`_edge` with ``rules``
    but for the axis (the state ``st`` reset at each edge's start, its sphere count and
    volume carried on), until all are done or one needs Python; returns the status. The
    same spheres as one :func:`_edge` call per edge."""
    ist, li = st.ist, lst.ist
    while li[EDGE_AT] < lst.starts.shape[0]:
        k = li[EDGE_AT]
        if li[STARTED] == 0:
            ist[PREV] = lst.starts[k]
            ist[FAILURES] = 0
            ist[PLACED] = 0
            ist[PHASE] = DRAW
            ist[NOUT] = 0
            li[STARTED] = 1
        edge_rules = EdgeRules(lst.axes[k], rules.forward, rules.max_failures, rules.check,
                               rules.three)
        edge_reg = Region(reg.walls, reg.obst, reg.cplanes, lst.reqs[k], 2)
        status = _edge(st, edge_rules, radii, nat, sph, edge_reg, tol, loc, out)
        if status != DONE:
            return status
        lst.placed[k] = ist[PLACED]
        li[EDGE_AT] = k + 1
        li[STARTED] = 0
    return DONE


@numba.njit(cache=True)
def _edges_call(lst, st, rules, radii, nat, sph, reg, tol, loc, out):
    """:func:`_edges` called from Python, records passed as plain tuples (see
    ``_kernels._attempt_call``: numba types a plain tuple in C, a namedtuple in Python);
    their arrays are borrowed (:mod:`._borrow`)."""
    return _edges(EdgeList(*borrow(lst)), EdgeState(*borrow(st)), EdgeRules(*rules),
                  Radii(*borrow(radii)), borrow(nat), Spheres(*borrow(sph)), Region(*borrow(reg)),
                  Tolerances(*tol), _local(borrow(loc)), borrow(out))

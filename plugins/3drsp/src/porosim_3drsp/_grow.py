"""Numba kernel of one fill stage: the loop of :meth:`Engine.grow <._driver.Engine.grow>`.

The whole stage -- goal test, radius draw, placement search, storing the sphere and
putting it on the front -- runs in one call of :func:`_grow`, so a radius costs no Python
call (the fixed cost that dominated small beds). The kernel returns to Python only for
what it cannot do itself, and is called again to resume where it stopped (the state
lives in :class:`Stage`):

* ``NEED_RADII``: the block of drawn radii is used up (Python draws the next block from
  the law with the Generator);
* ``NEED_UNIFORMS``: the block of uniforms of :class:`~._kernels.Draws` is used up;
* ``NEED_LOCAL``: the neighbour buffers are too small;
* ``NEED_ROOM``: the sphere arrays, the front arrays or a cell of the cell list are full;
* ``CHECK``: ``out[:k]`` holds candidate centres for the domain's exact ``inside`` test
  (a domain known only by its signed distance);
* ``DONE``: the stage ended (``Stage.ist[REASON]`` says why).

Python draws radii and uniforms from the Generator in exactly the order of the former
per-radius loop, so positions are bit for bit those of that loop.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from ._kernels import Spheres, _cell_of, _fail, _place, _put

# returned statuses
DONE, NEED_RADII, NEED_UNIFORMS, NEED_LOCAL, NEED_ROOM, CHECK = 0, 1, 2, 3, 4, 5
# phases (Stage.ist[PHASE]): at the loop's top, retrying deferred radius q, placing a
# new radius, waiting for the inside test, storing the candidate in out[0], drawing a radius
TOP, DEFER, NEW, CHECKING, COMMIT, DRAW = 0, 1, 2, 3, 4, 5
# Stage.ist fields
PHASE, FROM, Q, NDEF, PLACED, DISCARDED, FAILURES, REASON, N, FRONT_I, NOUT = range(11)
# Stage.fst fields: radius being placed, solid volume (m3), covered face area (m2), rmax (m)
R, SOLID, COVERED, RMAX = range(4)
# stop reasons
GOAL, EXHAUSTED, DEFERRED_STUCK, NO_FIT = 0, 1, 2, 3
REASONS = ("goal", "front exhausted", "deferred radii do not fit", "no further sphere fits")
# goal kinds
NO_GOAL, AREA_GOAL, VOLUME_GOAL = 0, 2, 3


class Stage(NamedTuple):
    """The resumable state of one stage: ints ``ist`` (11,) and floats ``fst`` (4,) (fields
    named above), and the deferred radii ``deferred`` (max_deferred + 1,) m."""

    ist: np.ndarray
    fst: np.ndarray
    deferred: np.ndarray


class Rules(NamedTuple):
    """What ends the stage: goal kind (0 none, 2 covered area, 3 solid volume) and
    ``target`` (m2 or m3); ``max_failures`` radii in a row that fit nowhere;
    ``correct_bias``/``max_deferred`` (see the packers); ``check`` whether candidates go
    to Python's inside test; ``two``, ``three`` the exponents 2.0, 3.0 (read at run time,
    so ``r ** two`` is the C library's ``pow``, as in Python)."""

    goal: int
    target: float
    max_failures: int
    correct_bias: bool
    max_deferred: int
    check: bool
    two: float
    three: float


class Radii(NamedTuple):
    """A block of drawn radii ``buf`` (m) and ``kd`` (2,): the next one to use, the number
    drawn so far."""

    buf: np.ndarray
    kd: np.ndarray


@numba.njit(cache=True)
def _reached(stage, rules):
    if rules.goal == AREA_GOAL:
        return stage.fst[COVERED] >= rules.target
    if rules.goal == VOLUME_GOAL:
        return stage.fst[SOLID] >= rules.target
    return False


@numba.njit(cache=True)
def _store(x, r, stage, rules, front, sph):
    """Store sphere (x, r) as the engine's ``add`` does (periodic axes wrapped with fmod) and
    put it on the front; False (nothing stored) when an array or its cell is full."""
    ist, fst = stage.ist, stage.fst
    lo, L, per = sph.lo, sph.L, sph.per
    n = ist[N]
    if n >= sph.rad.shape[0] or n >= front.cap.shape[0]:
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
    fst[RMAX] = max(fst[RMAX], r)
    fst[SOLID] += 4.0 / 3.0 * math.pi * r ** rules.three
    front.cap[n] = np.inf
    _put(n, front.counts.shape[0] - 1, front)
    if rules.goal == AREA_GOAL:
        fst[COVERED] += math.pi * r ** rules.two
    ist[PLACED] += 1
    return True


@numba.njit(cache=True)
def _settle(placed, stage, rules):
    """Book the outcome of placing the radius of phase ``ist[FROM]``; returns True when the
    stage ends (reason set)."""
    ist, fst, deferred = stage.ist, stage.fst, stage.deferred
    came = ist[FROM]
    if came == DEFER:
        if placed:
            q = ist[Q]
            for t in range(q, ist[NDEF] - 1):
                deferred[t] = deferred[t + 1]
            ist[NDEF] -= 1
            ist[FAILURES] = 0
            ist[PHASE] = TOP
        else:
            ist[Q] += 1
            ist[PHASE] = DEFER
        return False
    if placed:
        ist[FAILURES] = 0
        ist[PHASE] = TOP
        return False
    ist[FAILURES] += 1
    if rules.correct_bias:
        deferred[ist[NDEF]] = fst[R]
        ist[NDEF] += 1
    else:
        ist[DISCARDED] += 1
    ist[PHASE] = TOP
    if ist[FAILURES] >= rules.max_failures:
        ist[REASON] = NO_FIT
        return True
    return False


@numba.njit(cache=True)
def _grow(stage, rules, front, draws, radii, sph, reg, tol, loc, out):
    """Run (or resume) one stage until it ends or needs Python; returns the status.

    The loop is the paper's fill loop (Sections 2.1, 3): while the goal is not reached
    and the front is not empty, retry deferred radii (``correct_bias``), else draw a radius
    and search the front for a place (:func:`~._kernels._place`).
    """
    ist, fst, deferred = stage.ist, stage.fst, stage.deferred
    while True:
        sph = Spheres(sph.pos, sph.rad, sph.cells, sph.ccount, sph.lo, sph.L, sph.csize,
                      sph.gdim, sph.per, fst[RMAX])
        ph = ist[PHASE]
        if ph == TOP:
            if _reached(stage, rules):
                ist[REASON] = GOAL
                return DONE
            total = 0
            for b in range(front.counts.shape[0]):
                total += front.counts[b]
            if total == 0:
                ist[REASON] = EXHAUSTED
                return DONE
            if rules.correct_bias and ist[NDEF] > 0:
                ist[Q] = 0
                ist[PHASE] = DEFER
                continue
            ph = DRAW
        elif ph == DEFER and ist[Q] >= ist[NDEF]:
            # no deferred radius fits
            if ist[NDEF] >= rules.max_deferred:
                ist[REASON] = DEFERRED_STUCK
                return DONE
            ph = DRAW
        if ph == DRAW:
            k = radii.kd[0]
            if k >= radii.buf.shape[0]:
                ist[PHASE] = DRAW
                return NEED_RADII
            fst[R] = radii.buf[k]
            radii.kd[0] = k + 1
            radii.kd[1] += 1
            ist[PHASE] = NEW
            continue
        if ph == DEFER or ph == NEW:
            r = deferred[ist[Q]] if ph == DEFER else fst[R]
            status, i, k = _place(r, front, draws, sph, reg, tol, loc, out)
            if status == -2:
                return NEED_UNIFORMS
            if status == -1:
                return NEED_LOCAL
            ist[FROM] = ph
            if status == 0:
                if _settle(False, stage, rules):
                    return DONE
                continue
            if rules.check:
                ist[FRONT_I] = i
                ist[NOUT] = k
                ist[PHASE] = CHECKING
                return CHECK
            ist[PHASE] = COMMIT
            continue
        if ph == COMMIT:
            came = ist[FROM]
            r = deferred[ist[Q]] if came == DEFER else fst[R]
            if not _store(out[0], r, stage, rules, front, sph):
                return NEED_ROOM
            if _settle(True, stage, rules):
                return DONE
            continue
        # CHECKING: Python answers by setting the phase (COMMIT, or FROM after _fail)
        return CHECK

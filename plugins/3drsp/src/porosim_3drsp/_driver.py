"""The placement engine: spheres, cell list, advancing front and the fill loop.

One :class:`Engine` holds the spheres placed so far in a region (a unit brick, or a
whole curved domain). :meth:`Engine.grow` runs one stage of 3DRSP -- a face or the
volume: draw a radius, find a front sphere where it fits tangent to parents, place it,
until a goal is reached or no further sphere fits.

Which front sphere? Every sphere of the stage's front carries a *cap*, the smallest
radius that has failed at it (inf at first). The front is kept in buckets of cap (a log
scale of radius), so a radius r is tried at random front spheres whose cap surely
exceeds r (O(1) to pick), then at up to 64 random ones of r's own bucket whose cap
exceeds r. A failure lowers the cap to r; a sphere leaves the front once its cap is below
``r_low`` (the 0.1 % quantile of the law); radii below ``r_low`` are tried at 64 random
front spheres and lower no cap. A radius that finds no place "fits nowhere" and is
discarded (the paper's rule) or, with ``correct_bias``, deferred and retried first. The
search for one radius is ``_kernels._place``, and a whole stage one numba call
(``_kernels._grow``, resumed when it needs Python), so a radius costs no Python. Caps are a
heuristic bound (spheres are only added, so pockets only shrink, but a smaller radius
can fail where a larger one would fit, at another tangency).
"""

from __future__ import annotations

import math

import numpy as np

from . import _edges as E
from . import _kernels as K

TINY = 1e-10      # wall margin and allowed overlap, in units of the mean radius
ATOL = 1e-11      # tangency residual tolerance, in units of the mean radius
#: cell side of the cell list, at least this many mean radii (two mean diameters: an
#: attempt's reach, r_i + 2 r + r_max, is about 4.6 r̄, so it visits 3-5 cells per axis;
#: measured on the peer cubes against 2 r̄: 0.91x CPU at 15 r̄, 0.86x at 30, 0.84x at 45)
CELL = 4.0


#: uniforms a fill stage takes from the Generator at its start, and again whenever they run
#: out (the Generator's stream is consumed in these blocks, so a seed gives one packing)
STAGE_BLOCK = 8192
#: ... of which this many are drawn first, then twice as many as drawn, or as many as the
#: next search may use (a small brick's stage uses a few hundred; drawing a whole block
#: cost about 20 us a stage)
UNIFORM_CHUNK = 2048
#: bit generators whose ``advance(n)`` skips exactly what ``Generator.random(n)`` draws
_ADVANCES_BY_DOUBLES = (np.random.PCG64, np.random.PCG64DXSM)


def skip_doubles(rng, n):
    """Move ``rng`` on as if ``rng.random(n)`` had been drawn and thrown away; the
    buffered half of a 32-bit draw, which ``advance`` clears, is kept, so later
    ``integers`` and ``permutation`` draws are those after a real ``random(n)``. Only for
    the bit generators of ``_ADVANCES_BY_DOUBLES``."""
    if n <= 0:
        return
    bg = rng.bit_generator
    before = bg.state
    bg.advance(int(n))
    if before["has_uint32"]:
        after = bg.state
        after["has_uint32"], after["uinteger"] = before["has_uint32"], before["uinteger"]
        bg.state = after


class Uniforms:
    """The uniforms of one fill stage as the stage kernel reads them (``Draws``): blocks of
    ``STAGE_BLOCK`` from ``rng.random``, the first at the stage's start, each block drawn
    in parts as the kernel asks (``MORE_UNIFORMS``).

    The Generator's stream is consumed exactly as by drawing each block whole: the rest of
    the block is drawn before anything else draws from the Generator (:meth:`draw_rest`,
    e.g. before a new block of radii) and skipped at the stage's end (:meth:`close`) with
    the bit generator's ``advance``. A bit generator without an exact ``advance`` gets
    whole blocks."""

    def __init__(self, rng, nat):
        self.rng = rng
        self.chunk = (UNIFORM_CHUNK if type(rng.bit_generator) in _ADVANCES_BY_DOUBLES
                      else STAGE_BLOCK)
        self.ui = np.zeros(3, np.int64)       # next to use, drawn so far, needed next
        self.draws = K.Draws(np.empty(STAGE_BLOCK), self.ui, nat)
        self._draw_to(self.chunk)

    def _draw_to(self, end):
        start = int(self.ui[1])
        end = min(max(int(end), start), STAGE_BLOCK)
        if end > start:
            self.rng.random(out=self.draws.us[start:end])
            self.ui[1] = end

    def more(self):
        """Draw what the kernel's next search needs (``MORE_UNIFORMS``), and at least as
        many again as are drawn (so a block takes a few calls)."""
        self._draw_to(max(self.ui[2], 2 * self.ui[1]))

    def next_block(self):
        """A new block, the kernel having used up this one (``NEED_UNIFORMS``)."""
        self.ui[:] = 0
        self._draw_to(self.chunk)

    def draw_rest(self):
        """Draw the rest of the block now: called before anything else draws from the
        Generator."""
        self._draw_to(STAGE_BLOCK)

    def close(self):
        """The stage is over: skip what is left of the block."""
        skip_doubles(self.rng, STAGE_BLOCK - int(self.ui[1]))
        self.ui[1] = STAGE_BLOCK


class Engine:
    """Spheres in a region bounded by walls (planes), excluded balls and periodic axes.

    Parameters
    ----------
    lo, hi : (3,) region bounding box (m); periodic axes wrap with period hi - lo.
    periodic : three bools.
    walls : (nw, 4) inward unit normal and offset: inside means n.x - d >= r.
    obstacles : (no, 4) excluded balls (centre, radius).
    cplanes : (nc, 4) planes on which centres may be required to lie.
    rbar : mean radius (m): sets the cell size and the tolerances.
    delta : parent distance (m): surface gaps up to delta make parents.
    inside : optional callable (centres (M,3), radii (M,)) -> bool (M,), an extra exact
        domain test (for domains known only by their signed distance).
    """

    def __init__(self, lo, hi, periodic, walls, obstacles, cplanes, rbar, delta,
                 inside=None, capacity=1024):
        self.lo = np.asarray(lo, float).copy()
        self.L = np.asarray(hi, float) - self.lo
        self.per = np.array(periodic, dtype=np.bool_)
        self.walls = np.ascontiguousarray(np.asarray(walls, float).reshape(-1, 4))
        self.obst = np.ascontiguousarray(np.asarray(obstacles, float).reshape(-1, 4))
        self.cplanes = np.ascontiguousarray(np.asarray(cplanes, float).reshape(-1, 4))
        self.rbar = float(rbar)
        self.delta = float(delta)
        self.margin = TINY * self.rbar
        self.ovl = TINY * self.rbar
        self.atol = ATOL * self.rbar
        self.tol = K.Tolerances(self.delta, self.margin, self.ovl, self.atol)
        self.tol_tuple = tuple(self.tol)
        self.inside = inside
        self.gdim = np.maximum(1, np.floor(self.L / (CELL * self.rbar))).astype(np.int64)
        self.csize = self.L / self.gdim
        self.cells = np.full((int(np.prod(self.gdim)), 8), -1, np.int64)
        self.ccount = np.zeros(len(self.cells), np.int64)
        self.pos = np.empty((capacity, 3))
        self.rad = np.empty(capacity)
        self.n = 0
        self.rmax = 0.0
        self.solid = 0.0
        self._lbuf = 512
        self._alloc_local()
        self.out = np.empty((1, 3))
        self.nat = np.zeros(1, np.int64)
        self._edges = {}          # cap bucket edges by r_low (the same in every stage)

    # --- storage --------------------------------------------------------------------
    def _alloc_local(self):
        self.local = K.make_local(self._lbuf)
        self.lpos, self.lrad, self.lidx = self.local.lpos, self.local.lrad, self.local.lidx
        # the plain-tuple form the per-call kernels take (see _kernels._attempt_call)
        self.local_tuple = (*self.local[:3], tuple(self.local.work))

    def spheres(self) -> K.Spheres:
        """The spheres and their cell list as the kernels take them (arrays shared)."""
        return K.Spheres(self.pos, self.rad, self.cells, self.ccount, self.lo, self.L,
                         self.csize, self.gdim, self.per, self.rmax)

    def region(self, req=None) -> K.Region:
        """Walls, obstacles and centre planes, with the required rows ``req`` ((kind, index)
        pairs, at most two)."""
        reqa = np.zeros((2, 2), np.int64)
        for q, (kind, idx) in enumerate(req or ()):
            reqa[q] = (kind, idx)
        return K.Region(self.walls, self.obst, self.cplanes, reqa, len(req) if req else 0)

    def add(self, x, r) -> int:
        """Store a sphere (no checks); returns its index."""
        if self.n == len(self.rad):
            cap = 2 * len(self.rad)
            self.pos = np.concatenate([self.pos, np.empty((cap - self.n, 3))])
            self.rad = np.concatenate([self.rad, np.empty(cap - self.n)])
        x = np.array(x, float)
        for a in range(3):
            if self.per[a]:
                v = self.lo[a] + math.fmod(x[a] - self.lo[a], self.L[a])
                if v < self.lo[a]:
                    v += self.L[a]
                if v >= self.lo[a] + self.L[a]:
                    v = self.lo[a]
                x[a] = v
        j = self.n
        self.pos[j] = x
        self.rad[j] = r
        self.n += 1
        while not K._insert(self.cells, self.ccount, j, x, self.lo, self.csize, self.gdim, self.per):
            grown = np.full((len(self.cells), 2 * self.cells.shape[1]), -1, np.int64)
            grown[:, :self.cells.shape[1]] = self.cells
            self.cells = grown
        self.rmax = max(self.rmax, float(r))
        self.solid += 4.0 / 3.0 * math.pi * r ** 3
        return j

    @property
    def attempts(self) -> int:
        """Placement attempts made so far (tangency solves around one front sphere)."""
        return int(self.nat[0])

    @property
    def positions(self):
        return self.pos[:self.n].copy()

    @property
    def radii(self):
        return self.rad[:self.n].copy()

    # --- geometry queries -----------------------------------------------------------
    def attempt(self, i, r, req=None, start=0.0, maxout=1):
        """Free centres (k, 3) for a sphere of radius r tangent to sphere i (and parents)."""
        reg = self.region(req)
        if self.out.shape[0] != maxout:
            self.out = np.empty((maxout, 3))
        while True:
            k = K._attempt_call(int(i), float(r), float(start), tuple(self.spheres()),
                                tuple(reg), self.tol_tuple, self.local_tuple, self.out)
            if k >= 0:
                break
            self._lbuf *= 2
            self._alloc_local()
        self.nat[0] += 1
        return self.out[:k]

    def is_free(self, x, r) -> bool:
        """Whether a sphere (x, r) fits where it is (no overlap, inside the region)."""
        x = np.asarray(x, float)
        while True:
            k = K._is_free_call(x, float(r), tuple(self.spheres()), tuple(self.region()),
                                self.tol_tuple, self.local_tuple)
            if k >= 0:
                break
            self._lbuf *= 2
            self._alloc_local()
        if k == 0:
            return False
        if self.inside is not None:
            return bool(self.inside(x[None, :], np.array([r]))[0])
        return True

    # --- the edges ------------------------------------------------------------------
    def edges(self, edges, draw, max_failures, forward=1.0):
        """Fill edges one after the other: edge (start, axis, req) from sphere ``start``
        along ``axis`` (direction ``forward``), each sphere tangent to the previous one and
        the two required rows ``req``, until ``max_failures`` radii in a row fit nowhere.
        One call of ``_edges._edges`` for all of them, resumed whenever it needs Python.
        Returns the number of spheres placed on each edge."""
        k = len(edges)
        reqs = np.zeros((k, 2, 2), np.int64)
        for e, (_, _, req) in enumerate(edges):
            reqs[e] = req
        lst = E.EdgeList(np.array([e[0] for e in edges], np.int64),
                         np.array([e[1] for e in edges], np.int64), reqs,
                         np.zeros(k, np.int64), np.zeros(2, np.int64))
        st = E.EdgeState(np.array([0, 0, 0, E.DRAW, 0, self.n], np.int64),
                         np.array([0.0, self.solid, self.rmax]))
        rules = E.EdgeRules(0, float(forward), int(max_failures), self.inside is not None, 3.0)
        reg = self.region()
        if self.out.shape[0] != 2:
            self.out = np.empty((2, 3))
        ist, fst = st.ist, st.fst
        lst_t, st_t, rules_t, reg_t = tuple(lst), tuple(st), tuple(rules), tuple(reg)
        while True:
            status = E._edges_call(lst_t, st_t, rules_t, (draw.buf, draw.kd), self.nat,
                                   tuple(self.spheres()), reg_t, self.tol_tuple,
                                   self.local_tuple, self.out)
            self.n = int(ist[E.N])
            self.solid = float(fst[E.SOLID])
            self.rmax = float(fst[E.RMAX])
            if status == K.DONE:
                return [int(v) for v in lst.placed]
            if status == K.NEED_RADII:
                draw.refill()
            elif status == K.NEED_LOCAL:
                self._lbuf *= 2
                self._alloc_local()
            elif status == K.NEED_ROOM:
                self._room_spheres()
            elif status == K.CHECK:
                cands = self.out[:ist[E.NOUT]]
                ok = np.flatnonzero(self.inside(cands, np.full(len(cands), fst[E.R])))
                if len(ok) == 0:
                    ist[E.FAILURES] += 1
                    ist[E.PHASE] = E.DRAW
                else:
                    self.out[0] = cands[ok[0]]
                    ist[E.PHASE] = E.COMMIT

    # --- one stage --------------------------------------------------------------------
    def grow(self, front, draw, rng, *, req=None, goal=None, covered=0.0, r_low=0.0,
             max_failures=1000, correct_bias=False, max_deferred=20):
        """Run one fill stage (one call of the kernel ``_kernels._grow``, resumed whenever it
        needs Python: radii, uniforms, room, the exact inside test).

        front : indices of the spheres new ones may be tangent to at first; every
            placed sphere joins it.
        draw : a :class:`~._stages.Draw` (the kernel reads its block of radii).
        goal : None, ("area", A) or ("volume", V): the stage ends once the area of the
            placed spheres' great circles plus ``covered`` reaches A (m2), or once the
            engine's solid volume reaches V (m3).

        Returns a dict: placed, discarded, deferred (left), stop reason, covered (m2).
        """
        nb = 121
        edges = self._edges.get(r_low)
        if edges is None:
            lo_r = max(r_low, 1e-6 * self.rbar)
            edges = self._edges[r_low] = lo_r * np.geomspace(1.0, max(20.0 * self.rbar / lo_r, 2.0), nb - 1)
        m = max(self.n + 64, 16)
        fr = K.Front(edges, np.full(m, np.inf), np.empty((nb, m), np.int32),
                     np.zeros(nb, np.int64), np.full(m, -1, np.int64), np.full(m, -1, np.int64),
                     float(r_low))
        maxout = 8 if self.inside is not None else 1
        uniforms = Uniforms(rng, self.nat)
        reg = self.region(req)
        K._put_all(np.asarray(front, np.int64), nb - 1, tuple(fr))
        if self.out.shape[0] != maxout:
            self.out = np.empty((maxout, 3))
        kind, target = (K.NO_GOAL, 0.0) if goal is None else \
            ({"area": K.AREA_GOAL, "volume": K.VOLUME_GOAL}[goal[0]], float(goal[1]))
        rules = K.Rules(kind, target, int(max_failures), bool(correct_bias), int(max_deferred),
                        self.inside is not None, 2.0, 3.0)
        stage = K.Stage(np.zeros(11, np.int64), np.array([0.0, self.solid, covered, self.rmax]),
                        np.empty(int(max_deferred) + 1))
        ist, fst = stage.ist, stage.fst
        rules_t, reg_t = tuple(rules), tuple(reg)
        while True:
            ist[K.N] = self.n
            status = K._grow_call(tuple(stage), rules_t, tuple(fr), tuple(uniforms.draws),
                                  (draw.buf, draw.kd), tuple(self.spheres()), reg_t,
                                  self.tol_tuple, self.local_tuple, self.out)
            self.n = int(ist[K.N])
            self.solid = float(fst[K.SOLID])
            self.rmax = float(fst[K.RMAX])
            if status == K.DONE:
                break
            if status == K.MORE_UNIFORMS:
                uniforms.more()
            elif status == K.NEED_RADII:
                if draw.draws_from_rng:
                    uniforms.draw_rest()
                draw.refill()
            elif status == K.NEED_UNIFORMS:
                uniforms.next_block()
            elif status == K.NEED_LOCAL:
                self._lbuf *= 2
                self._alloc_local()
            elif status == K.NEED_ROOM:
                fr = self._room(fr)
            elif status == K.CHECK:
                r = float(stage.deferred[ist[K.Q]] if ist[K.FROM] == K.DEFER else fst[K.R])
                cands = self.out[:ist[K.NOUT]]
                cands = cands[self.inside(cands, np.full(len(cands), r))]
                if len(cands) == 0:
                    K._fail(int(ist[K.FRONT_I]), r, fr)
                    ist[K.PHASE] = ist[K.FROM]
                else:
                    self.out[0] = cands[0]
                    ist[K.PHASE] = K.COMMIT
        uniforms.close()
        return {"placed": int(ist[K.PLACED]), "discarded": int(ist[K.DISCARDED]),
                "deferred": int(ist[K.NDEF]), "stop": K.REASONS[ist[K.REASON]],
                "covered": float(fst[K.COVERED])}

    def _room(self, fr):
        """Grow whatever is full for the next sphere: the sphere arrays (doubled), the
        front's per-sphere arrays, the cell list (twice the members per cell)."""
        self._room_spheres()
        m = len(fr.cap)
        if self.n >= m:
            grow = max(m, self.n + 1 - m)
            mem = np.empty((fr.members.shape[0], m + grow), np.int32)
            mem[:, :m] = fr.members
            fr = fr._replace(cap=np.concatenate([fr.cap, np.full(grow, np.inf)]),
                             where_b=np.concatenate([fr.where_b, np.full(grow, -1, np.int64)]),
                             where_k=np.concatenate([fr.where_k, np.full(grow, -1, np.int64)]),
                             members=mem)
        return fr

    def _room_spheres(self):
        """Room for the next sphere: the sphere arrays doubled when full, and the cell list
        given twice the members per cell when a cell is full."""
        if self.n == len(self.rad):
            cap = 2 * len(self.rad)
            self.pos = np.concatenate([self.pos, np.empty((cap - self.n, 3))])
            self.rad = np.concatenate([self.rad, np.empty(cap - self.n)])
        if self.ccount.max() >= self.cells.shape[1]:
            grown = np.full((len(self.cells), 2 * self.cells.shape[1]), -1, np.int64)
            grown[:, :self.cells.shape[1]] = self.cells
            self.cells = grown


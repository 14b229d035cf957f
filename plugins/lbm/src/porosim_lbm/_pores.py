"""Pore-only storage: the lattice Boltzmann run on a list of the fluid cells.

Only fluid cells are stored and updated (list-based LBM with indirect addressing;
Wittmann, Zeiser, Hager & Wellein 2013, Comput. Math. Appl. 65, 924, and waLBerla's
list-based kernels).  The cells are numbered in row order (x fastest, then y, then z), so
the neighbours along x are the next entries and those along y and z a few rows away.

State, per fluid cell (layout and kernels in :mod:`porosim_lbm._pore_codegen`):

* ``f``: the 19 populations, in place with the AA pattern (Bailey, Myre, Walsh, Lilja &
  Saar 2009, ICPP), in blocks of 4096 cells (8192 in float32), population q of a block in
  one run, runs padded by a cache line (:func:`slot`) - 152 B in float64, 76 B in float32;
* ``nbr``: per direction q = 1..18 where the odd step reads population q and writes
  population opp(q) - slot opp(q) of the neighbour c - c_q when that is fluid, else slot q
  of c itself, which *is* half-way bounce-back (a solid neighbour costs nothing) -
  18 x 4 B = 72 B (uint32; uint64 for more than about 2^32 / 19 slots);
* the interpolated links with a weight (CLI, Bouzidi): two 4-byte slot offsets and the
  weight each, done inside the kernels.

So 224 B per fluid cell in float64 (148 B in float32) plus 16 B per link (12 B), against
160 B per cell of the *box* for the dense AA layout.  Per time step a fluid cell moves
2 x 152 B of populations, plus the 72 B table every other step.  Same numbers as the dense
AA kernel: bitwise with half-way walls (the same generated cell code), to round-off with
the interpolated links (the link formula split over two steps).  Body-force drive only.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from numba import prange

from . import _pore_codegen
from ._driver import FlowProblem
from .lattice import C, OPPOSITE, W

_C = C.copy()
_OPP = OPPOSITE.astype(np.int64)


class Links(NamedTuple):
    """The interpolated links with a weight (:mod:`porosim_lbm._pore_codegen`): per chunk
    the segments ``ptr[ch, 0:5]`` of kinds 0, 1, 2 and of the one-cell-gap pairs; per link
    the chunk-relative slot offsets of population q (``here``) and opp(q) (``opposite``)
    of its cell, and its ``weight`` (1)."""

    ptr: np.ndarray
    here: np.ndarray
    opposite: np.ndarray
    weight: np.ndarray


class Rates(NamedTuple):
    """What the cell code needs besides the populations: the body force (lattice units,
    per cell), the relaxation rates and 1 for the quadratic equilibrium (0: Stokes)."""

    fx: float
    fy: float
    fz: float
    omega_plus: float
    omega_minus: float
    nonlinear: float


def slot(q, c, lanes, stride):
    """Flat index of population q of fluid cell c in blocks of ``lanes`` cells, populations
    ``stride`` apart."""
    return (c // lanes) * (19 * stride) + q * stride + c % lanes


@numba.njit(cache=True, parallel=True, error_model="numpy")
def _monitor(f, n, lanes, stride, fz):
    """Sums over the fluid cells of j_z, |u_z| and drho after an even step (population q
    in slot opp(q); j = sum c g - F/2), as :func:`_kernels._monitor`."""
    sj = 0.0
    su = 0.0
    sr = 0.0
    for i in prange(n):
        drho = 0.0
        jz = -0.5 * fz
        base = (i // lanes) * 19 * stride + i % lanes
        for q in range(19):
            g = f[base + q * stride]
            drho += g
            jz += -1.0 * _C[q, 2] * g
        sj += jz
        su += abs(jz / (1.0 + drho))
        sr += drho
    return sj, su, sr


@numba.njit(cache=True, parallel=True, error_model="numpy")
def _moments(f, n, lanes, stride, fx, fy, fz, rho, u):
    """Density (n,) and velocity (3, n) of every fluid cell after an even step."""
    for i in prange(n):
        drho = 0.0
        jx = -0.5 * fx
        jy = -0.5 * fy
        jz = -0.5 * fz
        base = (i // lanes) * 19 * stride + i % lanes
        for q in range(19):
            g = f[base + q * stride]
            drho += g
            jx += -1.0 * _C[q, 0] * g
            jy += -1.0 * _C[q, 1] * g
            jz += -1.0 * _C[q, 2] * g
        r = 1.0 + drho
        rho[i] = r
        u[0, i] = jx / r
        u[1, i] = jy / r
        u[2, i] = jz / r


@numba.njit(cache=True, inline="always")
def _wrap(a, size, periodic):
    """Coordinate ``a`` on an axis of ``size`` cells: wrapped when periodic, else -1 past
    a face (a wall)."""
    if periodic:
        return a % size
    return a if 0 <= a < size else -1


@numba.njit(cache=True, parallel=True)
def _fill_neighbours(cells, index, shape, periodic, lanes, stride, nstride, nbr):
    """The odd step's table of :func:`neighbour_table`, one fluid cell per iteration (no
    temporaries of the list's size: at 512^3 each would be 0.4 GiB)."""
    nz, ny, nx = shape[0], shape[1], shape[2]
    for c in prange(cells.size):
        flat = cells[c]
        z = flat // (ny * nx)
        rem = flat - z * (ny * nx)
        y = rem // nx
        x = rem - y * nx
        entry = (c // lanes) * (18 * nstride) + c % lanes
        own = (c // lanes) * (19 * stride) + c % lanes
        for q in range(1, 19):
            a = _wrap(x - _C[q, 0], nx, periodic[0])
            b = _wrap(y - _C[q, 1], ny, periodic[1])
            e = _wrap(z - _C[q, 2], nz, periodic[2])
            j = -1
            if a >= 0 and b >= 0 and e >= 0:
                j = index[(e * ny + b) * nx + a]
            if j >= 0:
                nbr[entry + (q - 1) * nstride] = ((j // lanes) * (19 * stride)
                                                  + _OPP[q] * stride + j % lanes)
            else:
                nbr[entry + (q - 1) * nstride] = own + q * stride


def neighbour_table(fluid: np.ndarray, periodic, lanes, stride, nstride):
    """(cells, nbr): flat indices of the fluid cells of ``fluid`` [z, y, x] in row order,
    and the odd step's table (module docstring), blocked like the populations: entry
    (q, c) at ``(c // L) 18 N + (q - 1) N + c % L`` (L = ``lanes``, N = ``nstride``) is
    slot(opp(q), j) for the fluid
    neighbour j at c - c_q, else slot(q, c) (half-way bounce-back; a non-periodic face is
    a wall)."""
    cells = np.flatnonzero(fluid)
    n = cells.size
    dtype = np.uint32 if 19 * stride * (n // lanes + 1) < 2 ** 32 else np.uint64
    index = np.full(fluid.size, -1, dtype=np.int32 if n < 2 ** 31 else np.int64)
    index[cells] = np.arange(n, dtype=index.dtype)
    nbr = np.zeros(18 * nstride * -(-n // lanes), dtype=dtype)
    _fill_neighbours(cells, index, np.array(fluid.shape, dtype=np.int64),
                     np.array(periodic, dtype=np.bool_), lanes, stride, nstride, nbr)
    return cells, nbr


class PoreProblem(FlowProblem):
    """:class:`~porosim_lbm._driver.FlowProblem` on the fluid-cell list (module docstring).

    Same parameters; ``drive`` must be ``"force"`` and ``streaming`` ``"aa"`` (the only
    layout of the list).  The dense set-up runs once to find the links and their wall
    fractions; afterwards only arrays proportional to the pore volume are kept.
    """

    def __init__(self, solid, periodic=(True, True, True), *, drive="force", streaming="aa",
                 kernel="pores", **kw):
        if drive != "force":
            raise ValueError(f"kernel='pores' supports drive='force' only, got drive={drive!r}: "
                             "use kernel='dense' for the pressure drive")
        if streaming != "aa":
            raise ValueError(f"kernel='pores' streams in place (AA pattern), got "
                             f"streaming={streaming!r}: use streaming='aa' or 'auto'")
        super().__init__(solid, periodic, drive=drive, streaming="aa", kernel="dense", **kw)
        self.kernel = "pores"
        self.lanes = _pore_codegen.LANES[self.dtype.name]
        self.stride = _pore_codegen.stride(self.dtype.name)
        self.cells, self.nbr = neighbour_table(self.fluid, self.periodic, self.lanes, self.stride,
                                               _pore_codegen.nbr_stride(self.dtype.name))
        self.n_cells = self.cells.size
        self.n_slots = 19 * self.stride * -(-self.n_cells // self.lanes)
        self._list_links()
        self.rows = self.fluid_rows = None  # the dense kernel's row tables: not used
        self.fluid_padded = None

    def _list_links(self):
        """The interpolated links of the dense set-up (those with a weight), per chunk of
        the list: ``(ptr, here, opposite, w)`` (:mod:`porosim_lbm._pore_codegen`)."""
        S = _pore_codegen.CHUNK
        q_ptr, cell, b, c = self.links
        q = np.repeat(np.arange(19), np.diff(q_ptr))
        x = np.searchsorted(self.fluid_padded, cell.astype(np.int64) + self.shifts[q])
        keep = np.flatnonzero((b != 0) | (c != 0))
        b, c, q, x = b[keep], c[keep], q[keep], x[keep]
        kind = np.where((b != 0) & (c != 0), 0, np.where(b != 0, 1, 2))
        if np.any((kind == 0) & (c != -b)):
            raise RuntimeError("a link with both weights must be CLI's (c = -b): the link "
                               "set-up and the pore kernels disagree")
        w = np.where(kind == 2, c, b)
        # a cell's two opposite links (x, q), (x, opp q), both kind 2 (Bouzidi in a
        # one-cell gap), read each other's slot: adjacent records, the first (kind 3)
        # does both, the second (kind 4) is skipped
        qo = OPPOSITE[q]
        order = np.lexsort((q, np.minimum(q, qo), x))
        b, c, q, x, kind, w, qo = (a[order] for a in (b, c, q, x, kind, w, qo))
        pair = np.zeros(q.size, dtype=bool)
        if q.size > 1:
            pair[:-1] = (x[1:] == x[:-1]) & (q[1:] == qo[:-1]) & (kind[1:] == 2) & (kind[:-1] == 2)
        kind[pair] = 3
        kind[np.flatnonzero(pair) + 1] = 4
        # per chunk: kinds 0, 1, 2, then the pairs, as segments ptr[ch, 0:5]
        group = np.minimum(kind, 3)
        order = np.lexsort((np.arange(q.size), group, x // S))
        q, x, kind, w, qo, group = (a[order] for a in (q, x, kind, w, qo, group))
        nch = -(-self.n_cells // S)
        starts = np.searchsorted((x // S) * 4 + group, np.arange(4 * nch + 1))
        ptr = starts[np.arange(nch)[:, None] * 4 + np.arange(5)].astype(np.int64)
        lane = x % S
        self.list_links = Links(ptr, (q * self.stride + lane).astype(np.uint32),
                                (qo * self.stride + lane).astype(np.uint32), w.astype(self.dtype))
        self.links = self.link_keys = self.link_q = None  # the dense set-up's: not kept

    @property
    def bytes_per_cell(self) -> float:
        """Bytes of state per fluid cell: populations, neighbour table and links."""
        total = self.n_slots * self.dtype.itemsize
        total += self.nbr.nbytes + sum(a.nbytes for a in self.list_links)
        return total / max(self.n_cells, 1)

    def initialise(self, force=0.0, start=None):
        """The forced rest state (or ``start`` = (drho, j)) as after an even step: population q
        in slot opp(q) (:meth:`FlowProblem.initialise`)."""
        f = np.zeros(self.n_slots, dtype=self.dtype)
        at = slot(0, np.arange(self.n_cells), self.lanes, self.stride)
        for q in range(19):
            g = 1.5 * W[q] * C[q, 2] * force
            if start is not None:
                drho, j = start
                fl = self.fluid
                g = g + W[q] * (drho[fl] + 3.0 * (C[q, 0] * j[0][fl] + C[q, 1] * j[1][fl]
                                                  + C[q, 2] * j[2][fl]))
            f[at + int(OPPOSITE[q]) * self.stride] = g
        self.f = f
        self.step_count = 0

    def _step_functions(self):
        mod = _pore_codegen.module()
        suffix = ("_f32" if self.dtype == np.float32 else "") + ("" if self.threads > 1 else "_serial")
        return tuple(getattr(mod, name + suffix) for name in ("pore_odd", "pore_even", "pore_fix"))

    def steps(self, n, force=0.0, rho_in=1.0, rho_out=1.0):
        """Advance ``n`` time steps (``n`` even: the AA pattern advances in pairs).  The
        state in between is as after an even step, without the link fix."""
        if n % 2:
            raise ValueError(f"the AA layout advances in pairs of steps, got n={n}")
        if n == 0:
            return
        f, nbr, N, links = self.f, self.nbr, self.n_cells, self.list_links
        t = self.dtype.type
        rates = Rates(t(0.0), t(0.0), t(force), t(self.wp), t(self.wm), t(self.nl))
        odd, even, fix = self._step_functions()
        fix(f, N, links)
        for k in range(n // 2):
            odd(f, nbr, N, links, rates)
            even(f, N, links, rates, k < n // 2 - 1)
            self.step_count += 2

    @property
    def offset(self):
        return 0

    def monitor(self, force=0.0):
        """(sum j_z, sum |u_z|, sum drho) over fluid cells."""
        return _monitor(self.f, self.n_cells, self.lanes, self.stride, force)

    def fields(self, force=0.0):
        """(rho [z, y, x], u [3, z, y, x]) in lattice units; 1 and 0 in solids."""
        n = self.n_cells
        r, v = np.empty(n), np.empty((3, n))
        _moments(self.f, n, self.lanes, self.stride, 0.0, 0.0, force, r, v)
        rho = np.ones(self.fluid.size)
        u = np.zeros((3, self.fluid.size))
        rho[self.cells] = r
        u[:, self.cells] = v
        return rho.reshape(self.shape), u.reshape((3,) + self.shape)

    def monitor_ahead(self, force=0.0, fields=False):
        """:meth:`monitor` one step later, without the step (:meth:`FlowProblem.monitor_ahead`):
        the moments of what the next odd step gathers, the even step's link fix included."""
        n = self.n_cells
        t = self.dtype.type
        rates = Rates(t(0.0), t(0.0), t(force), t(self.wp), t(self.wm), t(self.nl))
        sums = np.zeros(((n + _pore_codegen.CHUNK - 1) // _pore_codegen.CHUNK, 3))
        out = np.zeros((4, n) if fields else (4, 0))
        suffix = "_f32" if self.dtype == np.float32 else ""
        getattr(_pore_codegen.module(), "pore_ahead" + suffix)(self.f, self.nbr, n,
                                                               self.list_links, rates, sums, out)
        totals = tuple(float(v) for v in sums.sum(axis=0))
        if not fields:
            return totals
        rho = np.ones(self.fluid.size)
        u = np.zeros((3, self.fluid.size))
        rho[self.cells] = 1.0 + out[0]
        u[:, self.cells] = out[1:] / rho[self.cells]
        return totals, (rho.reshape(self.shape), u.reshape((3,) + self.shape))

    def mean_fields(self, force=0.0, rho_in=1.0, rho_out=1.0):
        """:meth:`FlowProblem.mean_fields` on the list, at the memory of :meth:`fields`: the
        grid fields of now, then the step ahead per fluid cell added into them."""
        rho, u = self.fields(force)
        n = self.n_cells
        t = self.dtype.type
        rates = Rates(t(0.0), t(0.0), t(force), t(self.wp), t(self.wm), t(self.nl))
        sums = np.zeros(((n + _pore_codegen.CHUNK - 1) // _pore_codegen.CHUNK, 3))
        ahead = np.zeros((4, n))
        suffix = "_f32" if self.dtype == np.float32 else ""
        getattr(_pore_codegen.module(), "pore_ahead" + suffix)(self.f, self.nbr, n,
                                                               self.list_links, rates, sums, ahead)
        ahead[0] += 1.0
        ahead[1:] /= ahead[0]
        rho_flat, u_flat = rho.reshape(-1), u.reshape(3, -1)
        rho_flat[self.cells] = 0.5 * (rho_flat[self.cells] + ahead[0])
        for a in range(3):
            u_flat[a, self.cells] = 0.5 * (u_flat[a, self.cells] + ahead[1 + a])
        return rho, u

    def populations(self):
        """Post-collision deviations g[q, z, y, x] (zero in solids)."""
        g = np.zeros((19, self.fluid.size), dtype=self.dtype)
        at = slot(0, np.arange(self.n_cells), self.lanes, self.stride)
        for q in range(19):
            g[q, self.cells] = self.f[at + int(OPPOSITE[q]) * self.stride]
        return g.reshape((19,) + self.shape)

    def plane_drho(self, z: int) -> float:
        raise NotImplementedError("kernel='pores' has no pressure drive")

"""One rank's slab of the lattice: its voxels, its wall fractions, its halo exchange.

:class:`SlabProblem` is a :class:`~porosim_lbm._driver.FlowProblem` on the planes
``z0:z1`` of a lattice of ``nz`` planes (flow along z), with one ghost plane below and one
above filled from the neighbouring ranks.  A step (two lattices, pull) is:

1. periodic x/y ghosts of the own planes; pressure inlet/outlet planes at the lattice ends;
2. non-blocking ``Isend``/``Irecv`` of the crossing populations - the five with c_z = -1 of
   the first plane to the rank below, the five with c_z = +1 of the last plane to the rank
   above (whole padded planes, x/y ghosts included);
3. boundary links and stream-collide of the inner planes (they read no ghost), overlapped
   with the messages;
4. wait (with the ``mpi_timeout`` deadline), unpack into the ghost planes, then the links
   and the update of the first and last plane.

Every cell and every link computes exactly what it computes in one process, from the same
inputs, so the populations are bitwise those of one process; only the sums over cells of
the convergence monitor are added in another order (per rank, then over ranks).
"""

from __future__ import annotations

import numba
import numpy as np

from . import _comm, _kernels
from ._driver import FlowProblem, _plane_drho
from .lattice import C
from .voxel import link_fractions

UP, DOWN = 11, 12  # message tags: populations going to the rank above / below


@numba.njit(cache=True, error_model="numpy")
def _neem_side(f, off, nx, ny, nz, side, rho_b, nl):
    """One side of :func:`porosim_lbm._kernels._neem_planes` (0: inlet ghost plane z = 0
    from plane 1; 1: outlet ghost plane z = nz + 1 from plane nz), the same arithmetic."""
    sy = nx + 2
    sz = (ny + 2) * sy
    npad = (nz + 2) * sz
    zg = 0 if side == 0 else nz + 1
    zn = 1 if side == 0 else nz
    drb = rho_b - 1.0
    for y in range(1, ny + 1):
        for x in range(1, nx + 1):
            i = zn * sz + y * sy + x
            ig = zg * sz + y * sy + x
            drho = 0.0
            jx = 0.0
            jy = 0.0
            jz = 0.0
            for q in range(19):
                g = f[off + q * npad + i]
                drho += g
                jx += _kernels._C[q, 0] * g
                jy += _kernels._C[q, 1] * g
                jz += _kernels._C[q, 2] * g
            rho = 1.0 + drho
            ux = jx / rho
            uy = jy / rho
            uz = jz / rho
            uu = 1.5 * (ux * ux + uy * uy + uz * uz)
            rb = 1.0 + drb
            for q in range(19):
                cu = _kernels._C[q, 0] * ux + _kernels._C[q, 1] * uy + _kernels._C[q, 2] * uz
                quad = nl * (4.5 * cu * cu - uu)
                eq_n = _kernels._W[q] * (drho + rho * (3.0 * cu + quad))
                eq_b = _kernels._W[q] * (drb + rb * (3.0 * cu + quad))
                f[off + q * npad + ig] = eq_b + f[off + q * npad + i] - eq_n


def near_slab(centres_axis, radii, lo, hi, n, periodic, margin=1):
    """Spheres (mask) whose cells may reach planes ``lo - margin : hi + margin`` along an
    axis of ``n`` cells (all periodic images considered)."""
    a = np.floor(centres_axis - radii - 0.5) - margin
    b = np.ceil(centres_axis + radii - 0.5) + margin
    keep = (b >= lo) & (a < hi)
    if periodic:
        keep |= (b - a + 1 >= n)
        for t in (-n, n):
            keep |= (b + t >= lo) & (a + t < hi)
    return keep


class SlabProblem(FlowProblem):
    """Planes ``z0:z0 + nzl`` of a lattice of ``nz`` planes on one rank.

    ``halo`` is (solid plane below, solid plane above) from the neighbours, None at a
    lattice end; ``neighbours`` (rank below, rank above), None at an end.  Other
    parameters as :class:`FlowProblem`; ``periodic`` is the whole lattice's.
    """

    def __init__(self, solid, halo, z0, nz, comm, neighbours, periodic=(True, True, True), *,
                 timeout=300.0, spheres=None, **kw):
        self.z0, self.nz_global = int(z0), int(nz)
        self._halo = halo
        self.comm = comm
        self.lower, self.upper = neighbours
        self.timeout = float(timeout)
        self._watch = ()
        self._planes = {}
        self.comm_time = 0.0
        if spheres is not None:  # only the spheres that reach the slab
            keep = near_slab(spheres[0][:, 2], spheres[1], self.z0, self.z0 + solid.shape[0],
                             self.nz_global, bool(periodic[2]))
            spheres = (spheres[0][keep], spheres[1][keep])
        super().__init__(solid, periodic, spheres=spheres, **kw)
        if self.streaming != "two":
            raise ValueError("a slab runs streaming='two' only")
        self.global_periodic_z = bool(periodic[2]) and self.drive == "force"
        self._split()
        nz_, ny, nx = self.shape
        sz = (ny + 2) * (nx + 2)
        self._up = np.flatnonzero(C[:, 2] == 1)
        self._down = np.flatnonzero(C[:, 2] == -1)
        dt = self.dtype
        self._bufs = {name: np.empty((5, sz), dtype=dt) for name in
                      ("send_up", "send_down", "recv_bottom", "recv_top")}

    @property
    def global_shape(self):
        return (self.nz_global,) + self.shape[1:]

    # -- geometry -----------------------------------------------------------------------
    def _padded_solid(self):
        s = self.solid
        open_end = self.drive == "pressure"  # reservoir planes at the lattice ends
        below, above = (np.full(s.shape[1:], not open_end) if p is None else np.asarray(p, bool)
                        for p in self._halo)
        s = np.concatenate([below[None], s, above[None]], axis=0)
        for ax, p in ((1, self.periodic[1]), (2, self.periodic[0])):
            width = [(0, 0)] * 3
            width[ax] = (1, 1)
            s = np.pad(s, width, mode="wrap") if p else np.pad(s, width, constant_values=True)
        return s

    def _wall_fractions(self, spheres, keys):
        nzl, ny, nx = self.shape
        sy = nx + 2
        sz = (ny + 2) * sy
        per = np.array([self.periodic[0], self.periodic[1],
                        self.drive == "force" and self.periodic[2]], dtype=np.bool_)
        return link_fractions(spheres[0], spheres[1], self.fluid, per, keys, self.np_,
                              z0=self.z0, nz=self.nz_global)

    def _split(self):
        """Links and row runs of the inner planes (no ghost read) and of the edge planes."""
        nzl, ny, _ = self.shape
        sz = self.sz
        q_ptr, cell, b, c = self.links
        reader = cell.astype(np.int64) + np.repeat(self.shifts, np.diff(q_ptr))
        zr = reader // sz  # padded plane of the fluid cell that reads the link
        edge = (zr == 1) | (zr == nzl)

        def subset(mask):
            counts = np.array([int(mask[q_ptr[q]:q_ptr[q + 1]].sum()) for q in range(19)])
            ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
            return (ptr, cell[mask], b[mask], c[mask])

        self.links_inner, self.links_edge = subset(~edge), subset(edge)
        row_ptr, x0, x1 = self.rows
        zrow = np.repeat(np.arange(nzl * ny) // ny, np.diff(row_ptr))
        on_edge = (zrow == 0) | (zrow == nzl - 1)
        self.rows_inner = (row_ptr, x0, np.where(on_edge, x0, x1))
        self.rows_edge = (row_ptr, x0, np.where(on_edge, x1, x0))

    # -- run ----------------------------------------------------------------------------
    def _exchange(self, off):
        from mpi4py import MPI  # noqa: F401  (requests)
        nzl = self.shape[0]
        lat = self.f[off: off + 19 * self.np_].reshape(19, nzl + 2, self.sz)
        bufs, reqs = self._bufs, []
        comm = self.comm
        if self.lower is not None:
            reqs.append(comm.Irecv(bufs["recv_bottom"], source=self.lower, tag=UP))
        if self.upper is not None:
            reqs.append(comm.Irecv(bufs["recv_top"], source=self.upper, tag=DOWN))
        if self.lower is not None:
            bufs["send_down"][...] = lat[self._down, 1]
            reqs.append(comm.Isend(bufs["send_down"], dest=self.lower, tag=DOWN))
        if self.upper is not None:
            bufs["send_up"][...] = lat[self._up, nzl]
            reqs.append(comm.Isend(bufs["send_up"], dest=self.upper, tag=UP))
        return lat, reqs

    def _unpack(self, lat):
        nzl = self.shape[0]
        if self.lower is not None:
            lat[self._up, 0] = self._bufs["recv_bottom"]
        if self.upper is not None:
            lat[self._down, nzl + 1] = self._bufs["recv_top"]

    def steps(self, n, force=0.0, rho_in=1.0, rho_out=1.0):
        """Advance ``n`` steps, exchanging the halo each step."""
        import time
        f, NP = self.f, self.np_
        nzl, ny, nx = self.shape
        t = self.dtype.type
        tail = (t(0.0), t(0.0), t(force), t(self.wp), t(self.wm), t(self.nl))
        first, second = self._step_functions()
        px, py = self.periodic[0], self.periodic[1]
        for _ in range(n):
            off = 0 if self.step_count % 2 == 0 else 19 * NP
            kernel = first if off == 0 else second
            if px or py:
                _kernels._fill_periodic(f, off, nx, ny, nzl, px, py, False)
            if self.drive == "pressure":
                if self.lower is None:
                    _neem_side(f, off, nx, ny, nzl, 0, rho_in, self.nl)
                if self.upper is None:
                    _neem_side(f, off, nx, ny, nzl, 1, rho_out, self.nl)
            lat, reqs = self._exchange(off)
            _kernels._apply_links(f, off, NP, self.shifts, *self.links_inner)
            kernel(f, *self.rows_inner, *tail)
            t0 = time.perf_counter()
            _comm.wait(reqs, self.timeout, f"the halo of step {self.step_count + 1}", self.comm)
            self.comm_time += time.perf_counter() - t0
            self._unpack(lat)
            _kernels._apply_links(f, off, NP, self.shifts, *self.links_edge)
            kernel(f, *self.rows_edge, *tail)
            self.step_count += 1

    # -- reductions over ranks ------------------------------------------------------------
    def watch_planes(self, planes):
        """Global planes whose mean density deviation the convergence check reads."""
        self._watch = tuple(int(z) for z in planes)

    def monitor(self, force=0.0):
        """Sums over all ranks' fluid cells (added per rank, then in rank order); also
        gathers the watched planes' density deviations (each from its owner)."""
        local = super().monitor(force)
        nzl = self.shape[0]
        vals = [float(v) for v in local]
        for z in self._watch:
            zl = z - self.z0
            vals.append(_plane_drho(self, zl) if 0 <= zl < nzl else 0.0)
        send = np.array(vals, dtype=np.float64)
        recv = np.empty((self.comm.Get_size(), send.size), dtype=np.float64)
        req = self.comm.Iallgather(send, recv)
        _comm.wait([req], self.timeout, f"the convergence sums after step {self.step_count}",
                   self.comm)
        total = [0.0] * send.size
        for r in range(recv.shape[0]):
            for i in range(send.size):
                total[i] += float(recv[r, i])
        self._planes = dict(zip(self._watch, total[3:]))
        return tuple(total[:3])

    def plane_drho(self, z):
        return self._planes[int(z)]


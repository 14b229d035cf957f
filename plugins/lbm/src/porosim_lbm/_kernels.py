"""Small numba kernels around the generated stream-collide step.

All work on the flat population array ``f`` (layout in :mod:`porosim_lbm._codegen`):
``off`` is the start of the lattice being read (0 or 19 * NP), ``(nx, ny, nz)`` the interior
size, padded strides ``sy = nx + 2`` and ``sz = (ny + 2) * sy``.  Populations are deviations
``g = f - w``.
"""

from __future__ import annotations

import numba
from numba import prange

from .lattice import C, OPPOSITE, W

_C = C.copy()
_W = W.copy()
_OPP = OPPOSITE.copy()


@numba.njit(cache=True, parallel=True, error_model="numpy", boundscheck=False)
def _fill_periodic(f, off, nx, ny, nz, px, py, pz):
    """Copy periodic images into the ghost layers of one lattice (x, then y, then z,
    each including the ghost extent of the previous axes, so edges and corners fill)."""
    sy = nx + 2
    sz = (ny + 2) * sy
    npad = (nz + 2) * sz
    for q in prange(19):
        b = off + q * npad
        if px:
            for z in range(1, nz + 1):
                for y in range(1, ny + 1):
                    r = b + z * sz + y * sy
                    f[r] = f[r + nx]
                    f[r + nx + 1] = f[r + 1]
        if py:
            for z in range(1, nz + 1):
                r = b + z * sz
                for x in range(nx + 2):
                    f[r + x] = f[r + ny * sy + x]
                    f[r + (ny + 1) * sy + x] = f[r + sy + x]
        if pz:
            for j in range(sz):
                f[b + j] = f[b + nz * sz + j]
                f[b + (nz + 1) * sz + j] = f[b + sz + j]


#: Links per work item of the link kernels: one parallel region over all directions (a
#: region per direction cost 18 thread barriers per step, measured 5x slower on 2 loaded cores)
LINK_CHUNK = 4096


@numba.njit(cache=True, inline="always")
def _link_direction(q_ptr, k):
    """The direction q of link k (links are grouped by q: q_ptr[q] <= k < q_ptr[q + 1])."""
    q = 1
    while k >= q_ptr[q + 1]:
        q += 1
    return q


@numba.njit(cache=True, parallel=True, error_model="numpy", boundscheck=False)
def _apply_links(f, off, npad, shift, q_ptr, cell, b, c):
    """Write each boundary link's incoming population into the solid slot it is pulled from.

    Links are grouped by direction: ``cell[q_ptr[q]:q_ptr[q + 1]]`` are the solid cells s
    that fluid cells n = s + c_q pull direction q from.  With i = opp(q) (pointing from n
    to the wall) the incoming population is
        f~_i(n) + b (f~_i(n + c_q) - f~_i(n)) + c (f~_q(n) - f~_i(n))
    - half-way bounce-back b = c = 0, Bouzidi and CLI their interpolation weights.  All
    slots share one lattice weight, so the deviation form g = f - w is preserved.  Links
    only read fluid slots and only write solid ones, so they run in any order: one
    parallel loop over chunks of ``LINK_CHUNK`` links of all directions.
    """
    k_lo = q_ptr[1]
    n_chunks = (q_ptr[19] - k_lo + LINK_CHUNK - 1) // LINK_CHUNK
    for ch in prange(n_chunks):
        k0 = k_lo + ch * LINK_CHUNK
        k1 = min(k0 + LINK_CHUNK, q_ptr[19])
        q = _link_direction(q_ptr, k0)
        while k0 < k1:
            ke = min(k1, q_ptr[q + 1])
            sh = shift[q]
            bq = off + q * npad
            bo = off + _OPP[q] * npad
            for k in range(k0, ke):
                s = cell[k]
                n = s + sh
                v1 = f[bo + n]
                v = v1
                if b[k] != 0.0:
                    v += b[k] * (f[bo + n + sh] - v1)
                if c[k] != 0.0:
                    v += c[k] * (f[bq + n] - v1)
                f[bq + s] = v
            k0 = ke
            q += 1


@numba.njit(cache=True, parallel=True, error_model="numpy", boundscheck=False)
def _apply_links_aa(f, npad, shift, q_ptr, cell, b, c, phase):
    """The links of :func:`_apply_links` for the in-place AA layout.

    ``phase`` 0 runs after an even step (post-collision f*_p(y) sits in slot opp(p) of y):
    the incoming population is written to slot i of the solid cell s, where the odd step
    will read it.  ``phase`` 1 runs after an odd step (f*_p(y) sits in slot p of y + c_p):
    it is written to slot q of the fluid cell n itself, read by the next even step.
    Same weights and formula as the two-lattice links; one parallel loop over chunks of
    links of all directions (each link writes a slot no link reads).
    """
    k_lo = q_ptr[1]
    n_chunks = (q_ptr[19] - k_lo + LINK_CHUNK - 1) // LINK_CHUNK
    for ch in prange(n_chunks):
        k0 = k_lo + ch * LINK_CHUNK
        k1 = min(k0 + LINK_CHUNK, q_ptr[19])
        q = _link_direction(q_ptr, k0)
        while k0 < k1:
            ke = min(k1, q_ptr[q + 1])
            sh = shift[q]
            bq = q * npad
            bo = _OPP[q] * npad
            for k in range(k0, ke):
                s = cell[k]
                n = s + sh
                if phase == 0:
                    i1 = bq + n
                    i2 = bq + n + sh
                    i3 = bo + n
                    dst = bo + s
                else:
                    i1 = bo + s
                    i2 = bo + n
                    i3 = bq + n + sh
                    dst = bq + n
                v1 = f[i1]
                v = v1
                if b[k] != 0.0:
                    v += b[k] * (f[i2] - v1)
                if c[k] != 0.0:
                    v += c[k] * (f[i3] - v1)
                f[dst] = v
            k0 = ke
            q += 1


@numba.njit(cache=True, error_model="numpy", boundscheck=False)
def _copy_slots(f, dst, src):
    """f[dst[k]] = f[src[k]] (ghost-layer fill and fold of the AA layout)."""
    for k in range(dst.size):
        f[dst[k]] = f[src[k]]


@numba.njit(cache=True, error_model="numpy")
def _neem_planes(f, off, nx, ny, nz, rho_in, rho_out, nl):
    """Pressure inlet (ghost plane z = 0) and outlet (z = nz + 1) by non-equilibrium
    extrapolation (Guo, Zheng & Shi 2002): ghost = f_eq(rho_b, u_nb) + (f_nb - f_eq(nb))
    with nb the first (last) interior plane; only columns 1..nx, 1..ny (the rest are walls)."""
    sy = nx + 2
    sz = (ny + 2) * sy
    npad = (nz + 2) * sz
    for side in range(2):
        zg = 0 if side == 0 else nz + 1
        zn = 1 if side == 0 else nz
        drb = (rho_in if side == 0 else rho_out) - 1.0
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
                    jx += _C[q, 0] * g
                    jy += _C[q, 1] * g
                    jz += _C[q, 2] * g
                rho = 1.0 + drho
                ux = jx / rho
                uy = jy / rho
                uz = jz / rho
                uu = 1.5 * (ux * ux + uy * uy + uz * uz)
                rb = 1.0 + drb
                for q in range(19):
                    cu = _C[q, 0] * ux + _C[q, 1] * uy + _C[q, 2] * uz
                    quad = nl * (4.5 * cu * cu - uu)
                    eq_n = _W[q] * (drho + rho * (3.0 * cu + quad))
                    eq_b = _W[q] * (drb + rb * (3.0 * cu + quad))
                    f[off + q * npad + ig] = eq_b + f[off + q * npad + i] - eq_n


@numba.njit(cache=True, parallel=True, error_model="numpy")
def _monitor(f, off, nx, ny, nz, row_ptr, x0, x1, fz, rev):
    """Sums over fluid cells of j_z, |u_z| and drho, for convergence.

    The stored populations are post-collision: their momentum is j + F/2, so
    j = sum c g - F/2.  ``rev = -1`` reads the AA layout after an even step, where
    population q sits in slot opp(q)."""
    sy = nx + 2
    sz = (ny + 2) * sy
    npad = (nz + 2) * sz
    sj = 0.0
    su = 0.0
    sr = 0.0
    for z in prange(nz):
        for y in range(ny):
            r = z * ny + y
            base = (z + 1) * sz + (y + 1) * sy
            for k in range(row_ptr[r], row_ptr[r + 1]):
                for x in range(x0[k], x1[k]):
                    i = off + base + x
                    drho = 0.0
                    jz = -0.5 * fz
                    for q in range(19):
                        g = f[i + q * npad]
                        drho += g
                        jz += rev * _C[q, 2] * g
                    sj += jz
                    su += abs(jz / (1.0 + drho))
                    sr += drho
    return sj, su, sr


@numba.njit(cache=True, parallel=True, error_model="numpy", boundscheck=False)
def _pulled_moments(f, nx, ny, nz, row_ptr, x0, x1, fz, sums, out):
    """Moments one step ahead of the AA layout's state, without taking the step: population q
    of fluid cell x as the next (odd) step pulls it, from slot opp(q) of x - c_q (run after
    the ghost fill and the phase-0 links).  These are the pre-collision populations of the
    next time, so j = sum c g + F/2 (Guo).  Per plane z: ``sums[z]`` = (sum j_z, sum |u_z|,
    sum drho) over its fluid cells; ``out`` [4, nz, ny, nx] (drho, jx, jy, jz; zero in
    solids) is filled when it has that shape (give a size-0 array to skip it)."""
    sy = nx + 2
    sz = (ny + 2) * sy
    npad = (nz + 2) * sz
    want = out.shape[1] == nz
    for z in prange(nz):
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for y in range(ny):
            r = z * ny + y
            base = (z + 1) * sz + (y + 1) * sy
            for k in range(row_ptr[r], row_ptr[r + 1]):
                for x in range(x0[k], x1[k]):
                    i = base + x
                    drho = 0.0
                    jx = 0.0
                    jy = 0.0
                    jz = 0.5 * fz
                    for q in range(19):
                        g = f[_OPP[q] * npad + i - (_C[q, 0] + _C[q, 1] * sy + _C[q, 2] * sz)]
                        drho += g
                        jx += _C[q, 0] * g
                        jy += _C[q, 1] * g
                        jz += _C[q, 2] * g
                    s0 += jz
                    s1 += abs(jz / (1.0 + drho))
                    s2 += drho
                    if want:
                        out[0, z, y, x - 1] = drho
                        out[1, z, y, x - 1] = jx
                        out[2, z, y, x - 1] = jy
                        out[3, z, y, x - 1] = jz
        sums[z, 0] = s0
        sums[z, 1] = s1
        sums[z, 2] = s2


@numba.njit(cache=True, parallel=True, error_model="numpy")
def _fields(f, off, nx, ny, nz, fluid, fx, fy, fz, rev, rho, u):
    """Density (nz, ny, nx) and velocity (3, nz, ny, nx) on the interior; zero in solids
    (j = sum c g - F/2 from post-collision populations)."""
    sy = nx + 2
    sz = (ny + 2) * sy
    npad = (nz + 2) * sz
    for z in prange(nz):
        for y in range(ny):
            for x in range(nx):
                if not fluid[z, y, x]:
                    rho[z, y, x] = 1.0
                    u[0, z, y, x] = 0.0
                    u[1, z, y, x] = 0.0
                    u[2, z, y, x] = 0.0
                    continue
                i = off + (z + 1) * sz + (y + 1) * sy + x + 1
                drho = 0.0
                jx = -0.5 * fx
                jy = -0.5 * fy
                jz = -0.5 * fz
                for q in range(19):
                    g = f[i + q * npad]
                    drho += g
                    jx += rev * _C[q, 0] * g
                    jy += rev * _C[q, 1] * g
                    jz += rev * _C[q, 2] * g
                r = 1.0 + drho
                rho[z, y, x] = r
                u[0, z, y, x] = jx / r
                u[1, z, y, x] = jy / r
                u[2, z, y, x] = jz / r

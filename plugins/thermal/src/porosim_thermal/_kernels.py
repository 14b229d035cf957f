"""Numba kernels of the thermal solver, on named records of plain arrays (SI units).

State travels in named records (namedtuples, which numba compiles into structs read by
field name at no cost):

* :class:`Links` -- the network: heat capacities ``C`` (N,) m c_p (J/K), convection
  conductances ``kb`` (N,) W/K, ambient ``T_R`` (K), contacts as a symmetric CSR
  ``indptr, indices, kdata`` (both directions stored; ``kdata`` the conductance in W/K of
  each entry, ``entry_pair`` the undirected contact pair an entry belongs to, for bonds),
  ``free`` (N,) bool (spheres whose temperature evolves; the others are held fixed), and
  the coupling to fixed spheres ``g_fix`` (N,) W/K, ``c_fix`` W (explicit steps only).
* :class:`Beam` -- laser exposure as intervals ``iv_part, iv_in, iv_out`` sorted by
  ``iv_in``; the energy a sphere receives over [a, b] is
  ``coef[p] * (G(min(b, out)) - G(max(a, in)))`` with G the identity (seed rule) or the
  piecewise-linear table ``Gt, Gv`` (power-conserving rule), so the source is integrated
  exactly over each step; and its scratch: ``cursor`` (2,) = [next interval to activate
  (:data:`NEXT`), number active (:data:`ACTIVE`)], ``active``, and the step's output
  ``idx, E`` (sphere, J).
* :class:`Nonlinear` -- radiation (``rad_on``, ``hr`` (N,) W/K^4), melting (``melt_on``,
  latent heats ``mL`` (N,) J, solidus ``Tsol`` and liquidus ``Tliq`` K) and bonding
  (``bond_on``, sintering temperature ``Ts`` K).
* :class:`State` -- temperatures ``T`` and ``Told`` (N,) K, ``peak`` (N,) K, bond times
  ``bond_time`` (pairs,) and ``sphere_bond_time`` (N,) s (NaN: none), and the energy
  budget ``acc`` / ``acc_old`` (5,) J indexed by :data:`ABSORBED`, :data:`CONVECTED`,
  :data:`RADIATED`, :data:`BOUNDARY` (to fixed spheres) and :data:`STORED` (a state, not
  a sum).
* :class:`Rows` -- the contacts again, in fixed-width rows for the fused explicit kernel
  :func:`_explicit_fused` (the one the driver runs; :func:`_explicit_steps` is its
  unfused twin), with its scratch.
* :class:`Output` -- the requested ``times`` (s), the next one to write ``ptr`` (1,),
  and the recorded ``T`` (n_out, N) K and ``acc`` (n_out, 5) J.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange

_OPTS = dict(cache=True, nogil=True, boundscheck=False, error_model="numpy")

#: Entries of the energy budget ``acc`` (J), and their names in that order.
ABSORBED, CONVECTED, RADIATED, BOUNDARY, STORED = range(5)
ACC_NAMES = ("absorbed", "convected", "radiated", "boundary", "stored")
#: Entries of the beam's ``cursor``.
NEXT, ACTIVE = range(2)


class Links(NamedTuple):
    """The lumped network (see the module docstring)."""

    C: np.ndarray
    kb: np.ndarray
    T_R: float
    indptr: np.ndarray
    indices: np.ndarray
    kdata: np.ndarray
    entry_pair: np.ndarray
    free: np.ndarray
    g_fix: np.ndarray
    c_fix: float


class Beam(NamedTuple):
    """Exposure intervals of the beam and the scratch of one step (see the module docstring)."""

    iv_part: np.ndarray
    iv_in: np.ndarray
    iv_out: np.ndarray
    coef: np.ndarray
    Gt: np.ndarray
    Gv: np.ndarray
    use_G: bool
    cursor: np.ndarray
    active: np.ndarray
    idx: np.ndarray
    E: np.ndarray


class Nonlinear(NamedTuple):
    """Radiation, melting and bonding switches and coefficients (see the module docstring)."""

    rad_on: bool
    hr: np.ndarray
    melt_on: bool
    mL: np.ndarray
    Tsol: float
    Tliq: float
    bond_on: bool
    Ts: float


class State(NamedTuple):
    """Temperatures, peaks, bond times and the energy budget (see the module docstring)."""

    T: np.ndarray
    Told: np.ndarray
    peak: np.ndarray
    bond_time: np.ndarray
    sphere_bond_time: np.ndarray
    acc: np.ndarray
    acc_old: np.ndarray


class Output(NamedTuple):
    """Output times and what is recorded there (see the module docstring)."""

    times: np.ndarray
    ptr: np.ndarray
    T: np.ndarray
    acc: np.ndarray


@njit(**_OPTS)
def _interp_sorted(x, xp, fp):
    """np.interp for sorted ``xp`` (clamped ends), a scalar."""
    n = xp.shape[0]
    if x <= xp[0]:
        return fp[0]
    if x >= xp[n - 1]:
        return fp[n - 1]
    lo = 0
    hi = n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    w = (x - xp[lo]) / (xp[hi] - xp[lo])
    return fp[lo] + w * (fp[hi] - fp[lo])


@njit(**_OPTS)
def _source_step(a, b, beam):
    """Energies (J) delivered by the beam during [a, b] into ``beam.idx, beam.E``; returns
    how many entries were written.

    ``beam.active`` holds the indices of intervals that have started. Intervals that end
    by ``b`` are retired.
    """
    iv_part, iv_in, iv_out, coef, Gt, Gv, use_G = beam[:7]
    active, out_idx, out_E = beam.active, beam.idx, beam.E
    K = iv_part.shape[0]
    ptr = beam.cursor[NEXT]
    na = beam.cursor[ACTIVE]
    while ptr < K and iv_in[ptr] < b:
        active[na] = ptr
        na += 1
        ptr += 1
    cnt = 0
    k = 0
    while k < na:
        iv = active[k]
        lo = max(a, iv_in[iv])
        hi = min(b, iv_out[iv])
        if hi > lo:
            if use_G:
                g = _interp_sorted(hi, Gt, Gv) - _interp_sorted(lo, Gt, Gv)
            else:
                g = hi - lo
            p = iv_part[iv]
            out_idx[cnt] = p
            out_E[cnt] = coef[p] * g
            cnt += 1
        if iv_out[iv] <= b:
            active[k] = active[na - 1]
            na -= 1
        else:
            k += 1
    beam.cursor[NEXT] = ptr
    beam.cursor[ACTIVE] = na
    return cnt


@njit(**_OPTS)
def _enthalpy(T, C, mL, T_R, Tsol, Tliq):
    """Sensible + latent energy (J) of one sphere relative to T_R (linear melting ramp)."""
    f = (T - Tsol) / (Tliq - Tsol)
    if f < 0.0:
        f = 0.0
    elif f > 1.0:
        f = 1.0
    return C * (T - T_R) + mL * f


@njit(**_OPTS)
def _temperature_of_enthalpy(H, C, mL, T_R, Tsol, Tliq):
    Hs = C * (Tsol - T_R)
    Hl = C * (Tliq - T_R) + mL
    if H <= Hs:
        return T_R + H / C
    if H >= Hl:
        return T_R + (H - mL) / C
    return Tsol + (H - Hs) / (Hl - Hs) * (Tliq - Tsol)


@njit(**_OPTS)
def _radiate(Ts, C, h, hr, T_R):
    """Backward-Euler radiation step of one sphere: C (x - Ts) = h hr (T_R^4 - x^4).

    Newton from the upper end of the bracket [min(Ts, T_R), max(Ts, T_R)] converges
    monotonically (the residual is convex and increasing), so x stays in the bracket.
    """
    x = Ts if Ts > T_R else T_R
    lo = Ts if Ts < T_R else T_R
    TR4 = T_R * T_R * T_R * T_R
    for _ in range(100):
        x2 = x * x
        f = C * (x - Ts) + h * hr * (x2 * x2 - TR4)
        df = C + 4.0 * h * hr * x2 * x
        dx = f / df
        xn = x - dx
        if xn < lo:
            xn = lo
        if abs(xn - x) <= 1e-14 * x:
            x = xn
            break
        x = xn
    return x


@njit(**_OPTS)
def _post_one(x, Told_i, C_i, h, hr_i, mL_i, T_R, rad_on, melt_on, Tsol, Tliq):
    """Radiation and melting of one free sphere after its linear step: returns the final
    temperature (K), its stored energy (J, relative to T_R) and the energy it radiated (J).
    Scalars only: a record of arrays passed per sphere would cost reference counting."""
    radiated = 0.0
    if rad_on and hr_i > 0.0:
        xr = _radiate(x, C_i, h, hr_i, T_R)
        radiated = C_i * (x - xr)
        x = xr
    if melt_on:
        H = _enthalpy(Told_i, C_i, mL_i, T_R, Tsol, Tliq) + C_i * (x - Told_i)
        x = _temperature_of_enthalpy(H, C_i, mL_i, T_R, Tsol, Tliq)
        return x, H, radiated
    return x, C_i * (x - T_R), radiated


@njit(**_OPTS)
def _bonds(t0, h, T, Told, net, Ts, bond_time, sphere_bond_time):
    """Bonds that form during [t0, t0 + h]: a contact whose two spheres are both above the
    sintering temperature ``Ts`` gets the later of their (linearly interpolated) crossing
    times, once."""
    indptr, indices, entry_pair = net.indptr, net.indices, net.entry_pair
    N = T.shape[0]
    t1 = t0 + h
    for i in range(N):
        if not (T[i] > Ts):
            continue
        for e in range(indptr[i], indptr[i + 1]):
            j = indices[e]
            if j == i or not (T[j] > Ts):
                continue
            p = entry_pair[e]
            if not np.isnan(bond_time[p]):
                continue
            ci = t0
            if Told[i] <= Ts and T[i] != Told[i]:
                ci = t0 + h * (Ts - Told[i]) / (T[i] - Told[i])
            cj = t0
            if Told[j] <= Ts and T[j] != Told[j]:
                cj = t0 + h * (Ts - Told[j]) / (T[j] - Told[j])
            tb = ci if ci > cj else cj
            if tb > t1:
                tb = t1
            bond_time[p] = tb
            if np.isnan(sphere_bond_time[i]) or tb < sphere_bond_time[i]:
                sphere_bond_time[i] = tb
            if np.isnan(sphere_bond_time[j]) or tb < sphere_bond_time[j]:
                sphere_bond_time[j] = tb


@njit(**_OPTS)
def _post_step(t0, h, net, nl, st):
    """Everything after the linear step on [t0, t0 + h]: radiation, melting, peaks, bonds.

    ``st.T`` holds the linear-step result on entry and the final temperatures on exit.
    Updates ``st.acc[RADIATED]`` and ``st.acc[STORED]``.
    """
    C, free, T_R = net.C, net.free, net.T_R
    T, Told, peak, bond_time, sphere_bond_time, acc = st[:6]
    rad_on, hr, melt_on, mL, Tsol, Tliq = nl[:6]
    N = T.shape[0]
    stored = 0.0
    radiated = 0.0
    for i in range(N):
        if not free[i]:
            continue
        x, s, r = _post_one(T[i], Told[i], C[i], h, hr[i], mL[i], T_R, rad_on, melt_on, Tsol, Tliq)
        stored += s
        radiated += r
        T[i] = x
        if x > peak[i]:
            peak[i] = x
    acc[RADIATED] += radiated
    acc[STORED] = stored
    if nl.bond_on:
        _bonds(t0, h, T, Told, net, nl.Ts, bond_time, sphere_bond_time)


@njit(**_OPTS)
def _record_arrays(t0, h, T, Told, acc, acc_old, out):
    """Linear interpolation of temperatures and budget at the output times inside (t0, t0 + h]."""
    out_times, out_ptr, out_T, out_acc = out
    t1 = t0 + h
    k = out_ptr[0]
    n_out = out_times.shape[0]
    N = T.shape[0]
    while k < n_out and out_times[k] <= t1 * (1.0 + 1e-13) + 1e-300:
        w = (out_times[k] - t0) / h
        if w < 0.0:
            w = 0.0
        elif w > 1.0:
            w = 1.0
        for i in range(N):
            out_T[k, i] = Told[i] + w * (T[i] - Told[i])
        for q in range(acc.shape[0]):
            out_acc[k, q] = acc_old[q] + w * (acc[q] - acc_old[q])
        k += 1
    out_ptr[0] = k


@njit(**_OPTS)
def _record(t0, h, st, out):
    """Linear interpolation of state and budget at the output times inside (t0, t0 + h]."""
    _record_arrays(t0, h, st.T, st.Told, st.acc, st.acc_old, out)


@njit(**_OPTS)
def _explicit_steps(n_steps, t_start, h, net, beam, nl, st, out):
    """``n_steps`` forward-Euler steps of size ``h`` from ``t_start`` (state in ``st.T``).

    T_i <- T_i + h / C_i [k_b,i (T_R - T_i) + sum_j k_ij (T_j - T_i)] + E_i / C_i,
    with E_i the exact beam energy of the step. Returns nothing; ``st.T`` and ``st.acc``
    advance.
    """
    C, kb, T_R, indptr, indices, kdata, entry_pair, free, g_fix, c_fix = net
    T, Told, acc, acc_old = st.T, st.Told, st.acc, st.acc_old
    src_idx, src_E = beam.idx, beam.E
    N = T.shape[0]
    for n in range(n_steps):
        t0 = t_start + n * h
        for i in range(N):
            Told[i] = T[i]
        for q in range(acc.shape[0]):
            acc_old[q] = acc[q]
        conv = 0.0
        for i in range(N):
            if not free[i]:
                continue
            Ti = Told[i]
            q = kb[i] * (T_R - Ti)
            conv -= q
            for e in range(indptr[i], indptr[i + 1]):
                q += kdata[e] * (Told[indices[e]] - Ti)
            T[i] = Ti + h * q / C[i]
        bnd = 0.0
        for i in range(N):
            if free[i] and g_fix[i] != 0.0:
                bnd += g_fix[i] * Told[i]
        acc[CONVECTED] += h * conv
        acc[BOUNDARY] += h * (bnd - c_fix)
        cnt = _source_step(t0, t0 + h, beam)
        absorbed = 0.0
        for k in range(cnt):
            p = src_idx[k]
            if free[p]:
                T[p] += src_E[k] / C[p]
                absorbed += src_E[k]
        acc[ABSORBED] += absorbed
        _post_step(t0, h, net, nl, st)
        _record(t0, h, st, out)


class Rows(NamedTuple):
    """The contacts of each sphere in the layout the fused explicit kernel reads: the first
    ``W`` entries of row i at ``idx[i*W:(i+1)*W]``, ``k[...]`` (W/K; padded with the row's
    own index and a zero conductance), any further ones in the overflow CSR ``xptr, xidx,
    xk``; the order of the entries is the CSR's, so each row's sum is the same. Scratch:
    ``mark`` (N,) bool (spheres the beam heats this step), ``unbonded`` (N,) contacts of
    each sphere not bonded yet."""

    W: int
    idx: np.ndarray
    k: np.ndarray
    xptr: np.ndarray
    xidx: np.ndarray
    xk: np.ndarray
    mark: np.ndarray
    unbonded: np.ndarray


@njit(**_OPTS)
def _bonds_unbonded(t0, h, T, Told, net, Ts, bond_time, sphere_bond_time, unbonded):
    """:func:`_bonds`, skipping spheres all of whose contacts are bonded already
    (``unbonded`` counts the others and is kept up to date): the same bonds, the same times."""
    indptr, indices, entry_pair = net.indptr, net.indices, net.entry_pair
    N = T.shape[0]
    t1 = t0 + h
    for i in range(N):
        if unbonded[i] == 0 or not (T[i] > Ts):
            continue
        for e in range(indptr[i], indptr[i + 1]):
            j = indices[e]
            if j == i or not (T[j] > Ts):
                continue
            p = entry_pair[e]
            if not np.isnan(bond_time[p]):
                continue
            ci = t0
            if Told[i] <= Ts and T[i] != Told[i]:
                ci = t0 + h * (Ts - Told[i]) / (T[i] - Told[i])
            cj = t0
            if Told[j] <= Ts and T[j] != Told[j]:
                cj = t0 + h * (Ts - Told[j]) / (T[j] - Told[j])
            tb = ci if ci > cj else cj
            if tb > t1:
                tb = t1
            bond_time[p] = tb
            unbonded[i] -= 1
            unbonded[j] -= 1
            if np.isnan(sphere_bond_time[i]) or tb < sphere_bond_time[i]:
                sphere_bond_time[i] = tb
            if np.isnan(sphere_bond_time[j]) or tb < sphere_bond_time[j]:
                sphere_bond_time[j] = tb


@njit(**_OPTS)
def _sphere_pass(lo, hi, h, a, b, net, rows, nl, peak):
    """One explicit step of spheres ``lo..hi-1`` (from ``a`` into ``b``, K) for
    :func:`_explicit_fused`: the linear update, and for the spheres the beam does not heat
    the radiation, melting and peak. Returns the step's (convected W, boundary W, stored J,
    radiated J) sums over these spheres, in sphere order."""
    C, kb, T_R, free, g_fix = net.C, net.kb, net.T_R, net.free, net.g_fix
    W, ridx, rk, xptr, xidx, xk, mark = rows.W, rows.idx, rows.k, rows.xptr, rows.xidx, rows.xk, rows.mark
    rad_on, hr, melt_on, mL, Tsol, Tliq = nl[:6]
    linear = not (rad_on or melt_on)
    overflow = xidx.shape[0] > 0
    conv = 0.0
    bnd = 0.0
    stored = 0.0
    radiated = 0.0
    for i in range(lo, hi):
        Ti = a[i]
        if not free[i]:
            b[i] = Ti
            continue
        q = kb[i] * (T_R - Ti)
        conv -= q
        base = i * W
        for w in range(W):
            q += rk[base + w] * (a[ridx[base + w]] - Ti)
        if overflow:
            for e in range(xptr[i], xptr[i + 1]):
                q += xk[e] * (a[xidx[e]] - Ti)
        x = Ti + h * q / C[i]
        if g_fix[i] != 0.0:
            bnd += g_fix[i] * Ti
        if not mark[i]:
            if linear:
                stored += C[i] * (x - T_R)
            else:
                x, s_i, r_i = _post_one(x, Ti, C[i], h, hr[i], mL[i], T_R, rad_on, melt_on, Tsol, Tliq)
                stored += s_i
                radiated += r_i
            if x > peak[i]:
                peak[i] = x
        b[i] = x
    return conv, bnd, stored, radiated


@njit(parallel=True, **_OPTS)
def _explicit_fused(n_steps, t_start, h, net, rows, beam, nl, st, out, cuts):
    """The steps of :func:`_explicit_steps` with every per-sphere pass fused into one.

    One pass over the spheres per step (:func:`_sphere_pass`) computes the
    linear update (fixed-width rows: the inner loop's trip count is constant, so it is
    predicted), the convection and boundary rates, and the radiation, melting, stored
    energy and peak of every sphere the beam does not heat this step; the few it heats get
    their energy and then the same post-step afterwards, in the same order of operations.
    ``cuts`` (chunks + 1,) splits the spheres into chunks stepped in parallel (numba
    threads; each chunk's sums are added in chunk order, so a run is reproducible for a
    given number of chunks); one chunk runs serially.
    ``st.T`` and ``st.Told`` swap roles each step instead of being copied; the bond search
    skips spheres with every contact bonded. Temperatures, peaks, bond times and the
    budget equal :func:`_explicit_steps`' bit for bit, except the stored and radiated
    energies of a step, summed in another order when the beam heats spheres or when there
    are several chunks (round-off, about N x 1e-16 relative).
    """
    C, free, c_fix = net.C, net.free, net.c_fix
    mark, unbonded = rows.mark, rows.unbonded
    peak, acc, acc_old = st.peak, st.acc, st.acc_old
    rad_on, hr, melt_on, mL, Tsol, Tliq = nl[:6]
    src_idx, src_E = beam.idx, beam.E
    N = C.shape[0]
    chunks = cuts.shape[0] - 1
    part = np.zeros((chunks, 4))
    a = st.T
    b = st.Told
    for n in range(n_steps):
        t0 = t_start + n * h
        for q in range(acc.shape[0]):
            acc_old[q] = acc[q]
        cnt = _source_step(t0, t0 + h, beam)
        for k in range(cnt):
            mark[src_idx[k]] = True
        if chunks == 1:
            conv, bnd, stored, radiated = _sphere_pass(0, N, h, a, b, net, rows, nl, peak)
        else:
            for c in prange(chunks):
                part[c, 0], part[c, 1], part[c, 2], part[c, 3] = _sphere_pass(
                    cuts[c], cuts[c + 1], h, a, b, net, rows, nl, peak)
            conv, bnd, stored, radiated = 0.0, 0.0, 0.0, 0.0
            for c in range(chunks):
                conv += part[c, 0]
                bnd += part[c, 1]
                stored += part[c, 2]
                radiated += part[c, 3]
        acc[CONVECTED] += h * conv
        acc[BOUNDARY] += h * (bnd - c_fix)
        absorbed = 0.0
        for k in range(cnt):
            p = src_idx[k]
            if free[p]:
                b[p] += src_E[k] / C[p]
                absorbed += src_E[k]
        acc[ABSORBED] += absorbed
        for k in range(cnt):
            p = src_idx[k]
            if mark[p]:
                mark[p] = False
                if free[p]:
                    x, s_i, r_i = _post_one(b[p], a[p], C[p], h, hr[p], mL[p], net.T_R, rad_on, melt_on, Tsol, Tliq)
                    stored += s_i
                    radiated += r_i
                    b[p] = x
                    if x > peak[p]:
                        peak[p] = x
        acc[RADIATED] += radiated
        acc[STORED] = stored
        if nl.bond_on:
            _bonds_unbonded(t0, h, b, a, net, nl.Ts, st.bond_time, st.sphere_bond_time, unbonded)
        _record_arrays(t0, h, b, a, acc, acc_old, out)
        a, b = b, a
    if n_steps % 2 == 1:  # the latest temperatures are in st.Told's array: swap back
        for i in range(N):
            x = st.T[i]
            st.T[i] = st.Told[i]
            st.Told[i] = x


@njit(**_OPTS)
def _csr_matvec(indptr, indices, data, x, out):
    n = indptr.shape[0] - 1
    for i in range(n):
        s = 0.0
        for e in range(indptr[i], indptr[i + 1]):
            s += data[e] * x[indices[e]]
        out[i] = s


@njit(**_OPTS)
def _pcg(indptr, indices, data, dinv, b, x, rtol, maxiter, work):
    """Jacobi-preconditioned conjugate gradients for SPD CSR ``data``; ``x`` is the warm start
    and the answer, ``work`` four scratch vectors. Stops when ||b - A x|| <= rtol ||b||;
    returns the iteration count (-1 if ``maxiter`` was reached)."""
    r, z, p, Ap = work
    n = b.shape[0]
    bb = 0.0
    for i in range(n):
        bb += b[i] * b[i]
    if bb == 0.0:
        for i in range(n):
            x[i] = 0.0
        return 0
    _csr_matvec(indptr, indices, data, x, Ap)
    rr = 0.0
    rz = 0.0
    for i in range(n):
        r[i] = b[i] - Ap[i]
        z[i] = dinv[i] * r[i]
        p[i] = z[i]
        rr += r[i] * r[i]
        rz += r[i] * z[i]
    lim = rtol * rtol * bb
    it = 0
    while rr > lim:
        if it >= maxiter:
            return -1
        _csr_matvec(indptr, indices, data, p, Ap)
        pAp = 0.0
        for i in range(n):
            pAp += p[i] * Ap[i]
        alpha = rz / pAp
        rr = 0.0
        rz_new = 0.0
        for i in range(n):
            x[i] += alpha * p[i]
            r[i] -= alpha * Ap[i]
            z[i] = dinv[i] * r[i]
            rr += r[i] * r[i]
            rz_new += r[i] * z[i]
        beta = rz_new / rz
        rz = rz_new
        for i in range(n):
            p[i] = z[i] + beta * p[i]
        it += 1
    return it

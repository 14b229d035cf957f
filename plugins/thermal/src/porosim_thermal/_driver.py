"""Time integration of the lumped network: explicit Euler, backward Euler, Crank–Nicolson.

The linear part C dT/dt = -A T + b + s(t) is advanced by the theta scheme
(theta = 0 explicit, 1 backward Euler, 1/2 Crank–Nicolson) with the beam energy of each
step integrated exactly; radiation (backward Euler per sphere) and melting (enthalpy
correction) follow as split steps that conserve energy exactly. The step grid restarts
at every beam on/off event, so no step straddles an event and no step size exceeds ``dt``;
implicit matrices are factorised once per distinct step size (a handful per run).
"""

from __future__ import annotations

import contextlib
import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from porosim.errors import ConvergenceError, ParameterError
from porosim.jit import KernelClock

from . import _kernels as K
from .assembly import Network
from .source import Source

__all__ = ["Physics", "Result", "integrate", "time_grid", "INTEGRATORS"]

INTEGRATORS = ("explicit", "backward-euler", "crank-nicolson", "bdf")
_THETA = {"explicit": 0.0, "backward-euler": 1.0, "crank-nicolson": 0.5}
AUTO_SPLU_MAX = 200_000  # "auto": sparse LU up to this many free spheres, CG above (LU 2.3x faster per solve at 100k, measured)
ACC_NAMES = K.ACC_NAMES   # columns of Result.budget


@dataclass
class Physics:
    """Non-linear and bookkeeping options of a run (plain arrays, SI)."""

    hr: np.ndarray | None = None          # radiation coefficient eps sigma A_i (W/K^4); None = off
    mL: np.ndarray | None = None          # latent heat per sphere (J); None = no melting
    solidus: float = 1658.0
    liquidus: float = 1723.0
    bond_temperature: float | None = None  # sintering temperature T_S; None = no bonding


@dataclass
class Result:
    times: np.ndarray
    temperature: np.ndarray            # (n_out, N)
    budget: np.ndarray                 # (n_out, 5) see ACC_NAMES
    peak: np.ndarray
    bond_time: np.ndarray              # (P,) NaN where no bond
    sphere_bond_time: np.ndarray       # (N,)
    final: np.ndarray
    info: dict = field(default_factory=dict)


def time_grid(duration: float, dt: float, events=()):
    """Blocks ``(t_start, n_steps, h)`` covering [0, duration], restarting at each event.

    Every step size satisfies h <= dt; steps in intervals of equal length share one h.
    """
    pts = [0.0, float(duration)]
    pts += [float(e) for e in np.asarray(events, float).ravel() if 0.0 < e < duration]
    pts = np.unique(pts)
    tol = 1e-12 * max(duration, 1e-300)
    keep = [pts[0]]
    for p in pts[1:]:
        if p - keep[-1] > tol:
            keep.append(p)
    keep[-1] = float(duration)
    blocks = []
    for a, b in zip(keep[:-1], keep[1:]):
        n = max(1, int(math.ceil((b - a) / dt - 1e-9)))
        h = (b - a) / n
        h = min(float(f"{h:.12e}"), dt)  # shared key for equal intervals; never above dt
        blocks.append((float(a), n, h))
    return blocks


def _alloc(net: Network, src: Source, ph: Physics, T0, out_times, n_pairs):
    """The kernels' records for one run: state, outputs, beam (with scratch), nonlinear terms."""
    N = net.n
    T = np.ascontiguousarray(T0, float).copy()
    st = K.State(T=T, Told=T.copy(), peak=T.copy(), bond_time=np.full(n_pairs, np.nan),
                 sphere_bond_time=np.full(N, np.nan), acc=np.zeros(5), acc_old=np.zeros(5))
    n_out = len(out_times)
    out = K.Output(times=np.ascontiguousarray(out_times, float), ptr=np.zeros(1, np.int64),
                   T=np.zeros((n_out, N)), acc=np.zeros((n_out, 5)))
    m = max(len(src.iv_part), 1)
    beam = K.Beam(src.iv_part, src.iv_in, src.iv_out, src.coef, src.Gt, src.Gv, src.use_G,
                  cursor=np.zeros(2, np.int64), active=np.zeros(m, np.int64),
                  idx=np.zeros(m, np.int64), E=np.zeros(m))
    nl = K.Nonlinear(
        rad_on=ph.hr is not None, hr=np.zeros(N) if ph.hr is None else np.ascontiguousarray(ph.hr, float),
        melt_on=ph.mL is not None, mL=np.zeros(N) if ph.mL is None else np.ascontiguousarray(ph.mL, float),
        Tsol=float(ph.solidus), Tliq=float(ph.liquidus), bond_on=ph.bond_temperature is not None,
        Ts=float(ph.bond_temperature if ph.bond_temperature is not None else np.inf))
    if nl.melt_on:
        H = [K._enthalpy(T[i], net.C[i], nl.mL[i], net.T_R, nl.Tsol, nl.Tliq)
             for i in range(N) if net.free[i]]
        st.acc[K.STORED] = float(np.sum(H))
    else:
        st.acc[K.STORED] = float(np.sum((net.C * (T - net.T_R))[net.free]))
    st.acc_old[:] = st.acc
    return st, out, beam, nl


def _links(net: Network, g_fix=None, c_fix: float = 0.0) -> K.Links:
    """The network as the kernels take it; ``g_fix, c_fix`` couple free spheres to fixed ones
    (explicit steps only)."""
    g = np.zeros(net.n) if g_fix is None else np.ascontiguousarray(g_fix, float)
    return K.Links(net.C, net.kb, float(net.T_R), net.indptr, net.indices, net.kdata,
                   net.entry_pair, net.free, g, float(c_fix))


def integrate(net: Network, src: Source, ph: Physics, T0, *, duration: float, dt: float,
              integrator: str = "backward-euler", output_times=None, linear_solver: str = "splu",
              max_steps: int = 10 ** 9, check_limit: bool = True, progress: bool = False,
              threads: int = 1, fused: bool = True) -> Result:
    """Advance the network from ``T0`` over [0, duration] with steps of at most ``dt``.

    ``threads``: numba threads of the explicit pass (1: serial; the result is the same,
    temperatures bit for bit); ``fused=False`` runs the unfused reference kernel
    :func:`~porosim_thermal._kernels._explicit_steps` (the twin the tests compare with).
    Raises :class:`ParameterError` for an explicit ``dt`` above the stability limit and
    :class:`ConvergenceError` if a temperature ever becomes non-finite.
    """
    if integrator not in INTEGRATORS:
        raise ParameterError(f"integrator={integrator!r} is invalid: must be one of {INTEGRATORS}")
    if linear_solver not in ("splu", "cg", "auto"):
        raise ParameterError(f"linear_solver={linear_solver!r} is invalid: must be 'auto', 'splu' or 'cg'")
    if linear_solver == "auto":
        linear_solver = "splu" if int(np.sum(net.free)) <= AUTO_SPLU_MAX else "cg"
    duration = float(duration)
    dt = float(dt)
    if not (duration > 0 and math.isfinite(duration)):
        raise ParameterError(f"duration={duration!r} is invalid: must be > 0")
    if not (dt > 0 and math.isfinite(dt)):
        raise ParameterError(f"dt={dt!r} is invalid: must be > 0")
    out_times = np.linspace(0.0, duration, 51) if output_times is None else np.sort(np.asarray(output_times, float))
    if len(out_times) and (out_times[0] < 0 or out_times[-1] > duration * (1 + 1e-12)):
        raise ParameterError(f"output_times are invalid: must lie in [0, duration={duration}]")
    info: dict = {"integrator": integrator}
    t_start = time.perf_counter()
    stab, mono, arg = net.explicit_limits()
    info["assembly_wall_time"] = time.perf_counter() - t_start
    info["stability_limit"] = float(stab)
    info["monotone_limit"] = float(mono)
    info["stiffest_sphere"] = int(np.flatnonzero(net.free)[arg]) if arg >= 0 else -1
    if integrator == "explicit" and check_limit:
        if dt > stab * (1 + 1e-9):
            raise ParameterError(
                f"dt={dt!r} is invalid: explicit Euler is unstable above the limit "
                f"2/lambda_max = {stab:.4g} s of this bed (set by its stiffest spheres, e.g. sphere "
                f"{info['stiffest_sphere']}); use dt <= {stab:.4g} s (<= {mono:.4g} s keeps the maximum "
                "principle), or integrator='backward-euler' / 'crank-nicolson', stable at any step")
        if dt > mono * (1 + 1e-9):
            warnings.warn(f"dt={dt:.4g} s is above the explicit monotone limit {mono:.4g} s: stable, "
                          "but temperatures may overshoot (maximum principle not guaranteed)",
                          RuntimeWarning, stacklevel=3)
    if integrator == "crank-nicolson" and dt > 2 * mono * (1 + 1e-9):
        info["cn_monotone"] = False
    blocks = time_grid(duration, dt, src.events)
    n_steps = sum(b[1] for b in blocks)
    if n_steps > max_steps:
        raise ParameterError(f"dt={dt!r} is invalid: {n_steps} steps exceed max_steps={max_steps}; "
                             "use a larger dt with an implicit integrator")
    info["steps"] = int(n_steps)
    info["dt"] = dt
    info["step_sizes"] = sorted({b[2] for b in blocks})
    rec = _alloc(net, src, ph, T0, out_times, len(net.i))
    st, out = rec[0], rec[1]
    clock = KernelClock().start()   # numba's compile time stays out of the timings
    c_run = time.process_time()
    bar = _progress_bar(progress, n_steps, integrator)
    try:
        with _single_threaded_blas():
            if integrator == "explicit":
                _run_explicit(net, rec, blocks, bar, threads=threads, fused=fused)
            elif integrator == "bdf":
                _run_bdf(net, src, rec, blocks, info)
            else:
                _run_theta(net, rec, blocks, _THETA[integrator], linear_solver, info, bar)
    finally:
        if bar is not None:
            bar.close()
    info["integrator_wall_time"] = clock.stop()
    info["integrator_cpu_time"] = max(time.process_time() - c_run - clock.compile_time, 0.0)
    info["compile_time"] = clock.compile_time
    info["particle_steps_per_second"] = net.n * n_steps / max(info["integrator_wall_time"], 1e-12)
    T = st.T
    if not np.all(np.isfinite(T)):
        raise ConvergenceError("thermal run produced non-finite temperatures")
    k = int(out.ptr[0])
    if k < len(out_times):  # outputs at the very end (round-off on the last step)
        out.T[k:] = T
        out.acc[k:] = st.acc
    return Result(out_times, out.T, out.acc, st.peak, st.bond_time, st.sphere_bond_time,
                  T.copy(), info)


def _single_threaded_blas():
    """One BLAS thread while stepping: the per-step vectors are small, and OpenBLAS's
    worker threads spin on a loaded machine (measured here: 7x slower per step)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - optional
        import contextlib
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def _progress_bar(progress, total, label):
    if not progress:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover
        return None
    return tqdm(total=total, desc=f"thermal ({label})", unit="step")


def _chunks(a, n, h, bar):
    """Split a block into pieces so a progress bar can advance (one piece without a bar)."""
    if bar is None:
        yield a, n
        return
    size = max(1, n // 50)
    for s0 in range(0, n, size):
        yield a + s0 * h, min(size, n - s0)


def rows_layout(net: Network, bond_time=None, width: int | None = None) -> K.Rows:
    """The contacts of each sphere for :func:`~porosim_thermal._kernels._explicit_fused`:
    ``width`` entries per row (default: the degree that covers 95 % of the spheres, so the
    padding stays small), the rest in an overflow CSR; the CSR's entry order is kept.
    ``bond_time`` (pairs,) NaN where not bonded: sets the count of unbonded contacts."""
    n = net.n
    deg = np.diff(net.indptr)
    if width is None:
        width = int(np.percentile(deg, 95)) if n else 0
    W = max(int(width), 0)
    index_type = np.int32 if max(n, len(net.indices)) < 2 ** 31 - 1 else np.int64
    pos = np.arange(len(net.indices)) - np.repeat(net.indptr[:-1], deg)   # place in its row
    row = np.repeat(np.arange(n), deg)
    head = pos < W
    idx = np.repeat(np.arange(n, dtype=index_type), W)          # padding: the row itself, k = 0
    k = np.zeros(n * W)
    at = row[head] * W + pos[head]
    idx[at] = net.indices[head]
    k[at] = net.kdata[head]
    extra = np.maximum(deg - W, 0)
    xptr = np.concatenate([[0], np.cumsum(extra)]).astype(np.int64)
    open_ = np.ones(len(net.indices), bool) if bond_time is None else np.isnan(bond_time[net.entry_pair])
    unbonded = np.bincount(row[open_ & (net.indices != row)], minlength=n).astype(np.int64)
    return K.Rows(W, idx, k, xptr, net.indices[~head].astype(index_type), net.kdata[~head].copy(),
                  np.zeros(n, np.bool_), unbonded)


def _run_explicit(net, rec, blocks, bar=None, threads=1, fused=True):
    st, out, beam, nl = rec
    A_FF, b, g, c0, F = net.reduced(st.T)
    gfull = np.zeros(net.n)
    gfull[:] = g
    links = _links(net, gfull, c0)
    rows = rows_layout(net, st.bond_time) if fused else None
    chunks = [(a, n, h) for (a0, n0, h) in blocks for (a, n) in _chunks(a0, n0, h, bar)]
    # one chunk per requested thread, whatever the threads available: the sums (and so
    # the energy budget's round-off) depend on the chunks only
    cuts = np.linspace(0, net.n, max(1, int(threads)) + 1).round().astype(np.int64)
    with _numba_threads(threads):
        for (a, n, h) in chunks:
            if bar is not None:
                bar.update(n)
            if fused:
                K._explicit_fused(n, a, h, links, rows, beam, nl, st, out, cuts)
            else:
                K._explicit_steps(n, a, h, links, beam, nl, st, out)
            if not np.all(np.isfinite(st.T)):
                raise ConvergenceError(f"explicit thermal step produced non-finite temperatures by t={a + n * h:.4g} s")


@contextlib.contextmanager
def _numba_threads(threads):
    """Run numba's parallel loops on ``threads`` threads (at most ``NUMBA_NUM_THREADS``;
    restored after)."""
    import numba
    before = numba.get_num_threads()
    numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    try:
        yield
    finally:
        numba.set_num_threads(before)


class _CG:
    """Jacobi-preconditioned conjugate gradients (numba) on an SPD matrix, warm-started."""

    def __init__(self, A, rtol=1e-12, maxiter=10000):
        A = A.tocsr()
        A.sort_indices()
        self.indptr = A.indptr.astype(np.int64)
        self.indices = A.indices.astype(np.int64)
        self.data = A.data.astype(float)
        self.dinv = 1.0 / A.diagonal()
        n = A.shape[0]
        self.work = tuple(np.zeros(n) for _ in range(4))
        self.rtol = rtol
        self.maxiter = maxiter
        self.iterations = 0
        self.solves = 0

    def solve(self, rhs, x0):
        x = np.array(x0, dtype=float, copy=True)
        it = K._pcg(self.indptr, self.indices, self.data, self.dinv, np.ascontiguousarray(rhs), x,
                    self.rtol, self.maxiter, self.work)
        if it < 0:
            raise ConvergenceError(f"conjugate gradients did not reach rtol={self.rtol} in {self.maxiter} iterations")
        self.iterations += it
        self.solves += 1
        return x


def _run_theta(net, rec, blocks, theta, linear_solver, info, bar=None):
    st, out, beam, nl = rec
    T = st.T
    links = _links(net)
    A_FF, b, g, c0, F = net.reduced(T)
    CF = net.C[F]
    kbF = net.kb[F]
    gF = g[F]
    loc = np.full(net.n, -1, np.int64)
    loc[F] = np.arange(len(F))
    cache = {}
    t_fac = 0.0
    solvers = []
    for (a, n, h) in blocks:
        if h not in cache:
            t0 = time.perf_counter()
            M = (sp.diags(CF / h) + theta * A_FF).tocsc()
            if linear_solver == "splu":
                lu = splu(M, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                          options={"SymmetricMode": True})
                cache[h] = lu
            else:
                cache[h] = _CG(M)
                solvers.append(cache[h])
            t_fac += time.perf_counter() - t0
        lin = cache[h]
        TF_prev = None
        if bar is not None:
            bar.update(n)
        for s in range(n):
            t0 = a + s * h
            st.Told[:] = T
            st.acc_old[:] = st.acc
            TF = T[F]
            rhs = (CF / h) * TF + b
            if theta < 1.0:
                rhs -= (1.0 - theta) * (A_FF @ TF)
            cnt = K._source_step(t0, t0 + h, beam)
            if cnt:
                l = loc[beam.idx[:cnt]]
                E = beam.E[:cnt]
                m = l >= 0
                np.add.at(rhs, l[m], E[m] / h)
                st.acc[K.ABSORBED] += float(E[m].sum())
            if linear_solver == "splu":
                TFn = lin.solve(rhs)
            else:
                TFn = lin.solve(rhs, TF if TF_prev is None else 2.0 * TF - TF_prev)
                TF_prev = TF
            if not np.all(np.isfinite(TFn)):
                raise ConvergenceError(f"implicit thermal step produced non-finite temperatures at t={t0:.4g} s")
            Tth = theta * TFn + (1.0 - theta) * TF
            st.acc[K.CONVECTED] += h * float(kbF @ (Tth - net.T_R))
            st.acc[K.BOUNDARY] += h * (float(gF @ Tth) - c0)
            T[F] = TFn
            K._post_step(t0, h, links, nl, st)
            K._record(t0, h, st, out)
    info["factorizations"] = len(cache)
    info["factorization_wall_time"] = t_fac
    info["linear_solver"] = linear_solver
    if solvers:
        info["cg_iterations"] = int(sum(s.iterations for s in solvers))
        info["cg_solves"] = int(sum(s.solves for s in solvers))


def _run_bdf(net, src, rec, blocks, info):
    """Adaptive BDF (scipy) on each event-free interval, with max_step = the block's h.

    A library BDF without ``max_step`` sees a zero source at its first trial points and can
    step over the whole scan; restarting at every beam event and capping the step at ``dt``
    makes it see the beam. Nonlinear terms are handled as split steps on the sampling grid.
    """
    from scipy.integrate import solve_ivp
    st, out, _, nl = rec
    T = st.T
    links = _links(net)
    A_FF, b, g, c0, F = net.reduced(T)
    CF = net.C[F]
    kbF = net.kb[F]
    gF = g[F]
    nfev = 0

    def rhs(t, y):
        s = src.rate(t)[F] if len(src.iv_part) else 0.0
        return (-(A_FF @ y) + b + s) / CF

    jac = (-sp.diags(1.0 / CF) @ A_FF).tocsc()
    for (a, n, h) in blocks:
        t_eval = a + h * np.arange(n + 1)
        sol = solve_ivp(rhs, (a, a + n * h), T[F].copy(), method="BDF", t_eval=t_eval, jac=jac,
                        max_step=h, rtol=1e-8, atol=1e-6)
        if not sol.success:
            raise ConvergenceError(f"BDF failed on [{a:.4g}, {a + n * h:.4g}] s: {sol.message}")
        nfev += sol.nfev
        for s in range(n):
            t0 = a + s * h
            st.Told[:] = T
            st.acc_old[:] = st.acc
            TF, TFn = sol.y[:, s], sol.y[:, s + 1]
            E = src.energy(t0, t0 + h)[F]
            st.acc[K.ABSORBED] += float(E.sum())
            Tth = 0.5 * (TF + TFn)
            st.acc[K.CONVECTED] += h * float(kbF @ (Tth - net.T_R))
            st.acc[K.BOUNDARY] += h * (float(gF @ Tth) - c0)
            T[F] = TFn
            K._post_step(t0, h, links, nl, st)
            K._record(t0, h, st, out)
    info["function_evaluations"] = int(nfev)

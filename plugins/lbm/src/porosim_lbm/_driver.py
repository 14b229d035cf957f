"""The lattice Boltzmann run on a plain voxel mask (no porosim objects needed).

:class:`FlowProblem` takes a solid mask ``[z, y, x]`` with the flow along z and runs the
D3Q19 TRT/BGK scheme to steady state.  Two drives:

* ``"force"`` - a body force along z; z must be periodic (x, y periodic or walls);
* ``"pressure"`` - density (pressure) inlet at z = 0 and outlet at z = nz by
  non-equilibrium extrapolation; x and y faces are walls.  Put fluid buffer layers in the
  mask at both ends (the solver does) so the first and last planes are open.

Walls at the domain faces sit exactly on the face (half-way bounce-back, the ghost layer
is solid).  Sphere surfaces use half-way bounce-back or, given the spheres, Bouzidi et al.
(2001) linear interpolated bounce-back with analytic wall fractions.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from porosim.jit import KernelClock

from . import _codegen, _kernels
from .lattice import C, CS2, OPPOSITE, W, omegas, viscosity
from .voxel import link_fractions


class Diverged(RuntimeError):
    """The populations became non-finite (raised as porosim's ConvergenceError upstream)."""


def fluid_runs(fluid: np.ndarray):
    """Runs of fluid cells per row: ``row_ptr`` (nz*ny + 1,), ``x0``, ``x1`` in padded x."""
    nz, ny, nx = fluid.shape
    rows = fluid.reshape(nz * ny, nx)
    pad = np.zeros((nz * ny, nx + 2), dtype=np.int8)
    pad[:, 1:-1] = rows
    d = np.diff(pad, axis=1)  # +1 at run start (index = interior x), -1 at run end
    r0, s = np.nonzero(d == 1)
    _, e = np.nonzero(d == -1)
    counts = np.bincount(r0, minlength=nz * ny)
    row_ptr = np.zeros(nz * ny + 1, dtype=np.int64)
    np.cumsum(counts, out=row_ptr[1:])
    return row_ptr, (s + 1).astype(np.int64), (e + 1).astype(np.int64)


def dense_runs(nx: int, ny: int, nz: int):
    """One run per row covering all of it (the dense kernel)."""
    return (np.arange(nz * ny + 1, dtype=np.int64), np.ones(nz * ny, dtype=np.int64),
            np.full(nz * ny, nx + 1, dtype=np.int64))


class FlowProblem:
    """Set up one steady Stokes/Navier-Stokes flow problem on a voxel mask.

    Parameters
    ----------
    solid : bool array [z, y, x]
    periodic : (px, py, pz)
    drive : "force" | "pressure"
    collision, tau, magic : the relaxation (see :func:`porosim_lbm.lattice.omegas`)
    precision : "float64" | "float32"
    equilibrium : "stokes" (linear, exactly linear in the drive) | "navier-stokes"
    kernel : "dense" (every cell of the box; the pore-only list is
        :class:`porosim_lbm._pores.PoreProblem`)
    streaming : "two" (two lattices, pull) | "aa" (one lattice in place, AA pattern: half
        the memory, two thirds of the traffic; body-force drive only; same numbers)
    spheres : None or (centres (N, 3), radii (N,)) in cells (internal axes), for the
        interpolated boundaries
    boundary : "halfway" | "bouzidi" (Bouzidi et al. 2001) | "cli" (Ginzburg et al. 2008)
    """

    def __init__(self, solid, periodic=(True, True, True), *, drive="force", collision="trt",
                 tau=1.0, magic=3.0 / 16.0, precision="float64", equilibrium="stokes",
                 kernel="dense", spheres=None, boundary="halfway", threads=1,
                 streaming="two"):
        solid = np.ascontiguousarray(solid, dtype=np.bool_)
        if solid.ndim != 3:
            raise ValueError(f"solid must be 3-d [z, y, x], got shape {solid.shape}")
        self.solid = solid
        self.fluid = ~solid
        nz, ny, nx = solid.shape
        self.shape = solid.shape
        self.periodic = tuple(bool(p) for p in periodic)
        if drive == "force" and not self.periodic[2]:
            raise ValueError("drive='force' needs a periodic flow axis (z)")
        if drive == "pressure":
            self.periodic = (False, False, False)
        self.drive = drive
        if streaming == "aa" and drive != "force":
            raise ValueError("streaming='aa' supports drive='force' only")
        self.streaming = streaming
        self.collision = collision
        self.tau = float(tau)
        self.nu = viscosity(self.tau)
        self.wp, self.wm = omegas(collision, self.tau, magic)
        self.dtype = np.dtype(precision)
        self.nl = 0.0 if equilibrium == "stokes" else 1.0
        self.threads = int(threads)
        self._mod = None
        self.sy = nx + 2
        self.sz = (ny + 2) * self.sy
        self.np_ = (nz + 2) * self.sz
        if kernel != "dense":
            raise ValueError(f"FlowProblem runs kernel='dense' only, got kernel={kernel!r} "
                             "(kernel='pores' is porosim_lbm._pores.PoreProblem)")
        self.fluid_rows = fluid_runs(self.fluid)
        self.rows = dense_runs(nx, ny, nz)
        self.kernel = kernel
        self.boundary = boundary
        self._build_links(spheres if boundary != "halfway" else None)
        self.f = None

    @property
    def mod(self):
        """The generated dense kernel module of this grid size (imported on first use)."""
        if self._mod is None:
            self._mod = _codegen.kernel_module(*self.shape[::-1])
        return self._mod

    # -- geometry -----------------------------------------------------------------------
    def _padded_solid(self):
        s = self.solid
        for ax, name in ((0, "z"), (1, "y"), (2, "x")):
            width = [(0, 0)] * 3
            width[ax] = (1, 1)
            p = self.periodic[2 - ax]
            if p:
                s = np.pad(s, width, mode="wrap")
            else:
                reservoir = self.drive == "pressure" and name == "z"
                s = np.pad(s, width, mode="constant", constant_values=not reservoir)
        return s

    def _build_links(self, spheres):
        NP, sy, sz = self.np_, self.sy, self.sz
        sp = self._padded_solid().ravel()
        fp = np.zeros_like(sp).reshape(self.shape[0] + 2, self.shape[1] + 2, self.shape[2] + 2)
        fp[1:-1, 1:-1, 1:-1] = self.fluid
        idx = np.flatnonzero(fp.ravel())
        self.fluid_padded = idx
        tgt, n_of, q_of = [], [], []
        for q in range(1, 19):
            shift = C[q, 0] + C[q, 1] * sy + C[q, 2] * sz
            s = idx - shift
            hit = sp[s]
            tgt.append(q * NP + s[hit])
            n_of.append(idx[hit])
            q_of.append(np.full(int(hit.sum()), q))
        keys = np.concatenate(tgt).astype(np.int64)
        n = np.concatenate(n_of).astype(np.int64)
        q = np.concatenate(q_of).astype(np.int64)
        shift = C[q, 0] + C[q, 1] * sy + C[q, 2] * sz
        if spheres is not None:
            qw = self._wall_fractions(spheres, keys)
        else:
            qw = np.full(keys.size, 0.5)
        behind_open = ~sp[n + shift]
        b = np.zeros(keys.size)  # weight of f~_i(x_f - c_i) - f~_i(x_f)
        c = np.zeros(keys.size)  # weight of f~_ibar(x_f) - f~_i(x_f)
        if self.boundary == "cli":
            # central linear interpolation (Ginzburg, Verhaeghe & d'Humieres 2008):
            # f~_i + alpha (f~_i(x_f - c_i) - f~_ibar), alpha = (1 - 2 q) / (1 + 2 q)
            alpha = (1 - 2 * qw) / (1 + 2 * qw)
            b[behind_open] = alpha[behind_open]
            c[behind_open] = -alpha[behind_open]
        elif self.boundary == "bouzidi":
            # Bouzidi, Firdaouss & Lallemand (2001), linear: q < 1/2 from x_f and x_f - c_i,
            # q >= 1/2 from f~_i and f~_ibar at x_f
            small = (qw < 0.5) & behind_open
            large = qw >= 0.5
            b[small] = 1 - 2 * qw[small]
            c[large] = 1 - 1 / (2 * qw[large])
        self.link_q = qw
        self.shifts = (C[:, 0] + C[:, 1] * sy + C[:, 2] * sz).astype(np.int64)
        q_ptr = np.searchsorted(keys, np.arange(20) * NP).astype(np.int64)
        cell = (keys - q * NP).astype(np.int32 if NP < 2 ** 31 else np.int64)
        self.links = (q_ptr, cell, b.astype(self.dtype), c.astype(self.dtype))
        self.link_keys = keys
        self.n_links = keys.size

    def _wall_fractions(self, spheres, keys):
        """Wall fractions of the sorted link ``keys`` (a subdomain overrides this)."""
        return link_fractions(spheres[0], spheres[1], self.fluid, self.periodic, keys, self.np_)

    @property
    def global_shape(self):
        """Shape of the whole lattice (a subdomain of a parallel run holds part of it)."""
        return self.shape

    def plane_drho(self, z: int) -> float:
        """Mean density deviation over the fluid cells of interior plane z (may be -1 or nz:
        the reservoir ghost planes)."""
        return _plane_drho(self, z)

    # -- run ------------------------------------------------------------------------------
    def initialise(self, force=0.0, start=None):
        """Populations of the forced rest state: the post-collision state of fluid at rest,
        g* = 3/2 w (c.F), so the first macroscopic velocity is exactly zero.  (AA layout:
        stored as after an even step, population q in slot opp(q).)

        ``start`` = (drho [z, y, x], j [3, z, y, x]) in lattice units (a warm start): the
        post-collision state g* = w (drho + 3 c.j) + 3/2 w (c.F), whose moments are that
        density deviation and momentum."""
        NP = self.np_
        aa = self.streaming == "aa"
        f = np.zeros((20 if aa else 39) * NP, dtype=self.dtype)
        for q in range(19):
            slot = OPPOSITE[q] if aa else q
            g = 1.5 * W[q] * C[q, 2] * force
            if start is not None:
                drho, j = start
                fl = self.fluid
                g = g + W[q] * (drho[fl] + 3.0 * (C[q, 0] * j[0][fl] + C[q, 1] * j[1][fl]
                                                  + C[q, 2] * j[2][fl]))
            f[slot * NP + self.fluid_padded] = g
        f[(19 if aa else 38) * NP + self.fluid_padded] = 1.0
        self.f = f
        self.step_count = 0

    def _ghost_pairs(self):
        """(ghost slot, interior slot) flat indices of the AA layout: slot p of periodic
        ghost g is read (odd step) and written (odd step) by the interior cell g - c_p; its
        periodic image is the interior cell wrap(g)."""
        nz, ny, nx = self.shape
        n = np.array([nx, ny, nz])
        zz, yy, xx = np.meshgrid(np.arange(nz + 2), np.arange(ny + 2), np.arange(nx + 2),
                                 indexing="ij")
        pos = np.stack([xx.ravel(), yy.ravel(), zz.ravel()], axis=1)
        ghost = ((pos < 1) | (pos > n)).any(axis=1)
        pos = pos[ghost]
        out = ((pos < 1) | (pos > n))
        ok_axes = ~(out & ~np.array(self.periodic)).any(axis=1)  # only periodic crossings
        pos = pos[ok_axes]
        gidx = pos[:, 2] * self.sz + pos[:, 1] * self.sy + pos[:, 0]
        wrapped = (pos - 1) % n + 1
        widx = wrapped[:, 2] * self.sz + wrapped[:, 1] * self.sy + wrapped[:, 0]
        dst, src = [], []
        for p in range(1, 19):
            x = pos - C[p]
            inside = ((x >= 1) & (x <= n)).all(axis=1)
            dst.append(p * self.np_ + gidx[inside])
            src.append(p * self.np_ + widx[inside])
        return np.concatenate(dst).astype(np.int64), np.concatenate(src).astype(np.int64)

    def _step_functions(self):
        names = ("aa_odd", "aa_even") if self.streaming == "aa" else ("step_ab", "step_ba")
        suffix = ("_f32" if self.dtype == np.float32 else "") + ("" if self.threads > 1 else "_serial")
        return tuple(getattr(self.mod, nm + suffix) for nm in names)

    def steps(self, n, force=0.0, rho_in=1.0, rho_out=1.0):
        """Advance ``n`` time steps (AA layout: ``n`` must be even)."""
        f, NP = self.f, self.np_
        nz, ny, nx = self.shape
        t = self.dtype.type
        args = (*self.rows, t(0.0), t(0.0), t(force), t(self.wp), t(self.wm), t(self.nl))
        first, second = self._step_functions()
        px, py, pz = self.periodic
        anyp = px or py or pz
        q_ptr, cell, b, c = self.links
        if self.streaming == "aa":
            if n % 2:
                raise ValueError(f"the AA layout advances in pairs of steps, got n={n}")
            if not hasattr(self, "_pairs"):
                self._pairs = self._ghost_pairs()
            ghost, image = self._pairs
            for _ in range(n // 2):
                _kernels._copy_slots(f, ghost, image)  # fill ghosts
                _kernels._apply_links_aa(f, NP, self.shifts, q_ptr, cell, b, c, 0)
                first(f, *args)  # odd: neighbours in, neighbours out
                _kernels._copy_slots(f, image, ghost)  # fold what went to the ghosts
                _kernels._apply_links_aa(f, NP, self.shifts, q_ptr, cell, b, c, 1)
                second(f, *args)  # even: own cell in, own cell out (reversed)
                self.step_count += 2
            return
        for _ in range(n):
            off = 0 if self.step_count % 2 == 0 else 19 * NP
            if anyp:
                _kernels._fill_periodic(f, off, nx, ny, nz, px, py, pz)
            if self.drive == "pressure":
                _kernels._neem_planes(f, off, nx, ny, nz, rho_in, rho_out, self.nl)
            _kernels._apply_links(f, off, NP, self.shifts, q_ptr, cell, b, c)
            (first if off == 0 else second)(f, *args)
            self.step_count += 1

    @property
    def offset(self):
        """Start of the lattice holding the latest post-collision populations."""
        if self.streaming == "aa":
            return 0
        return 0 if self.step_count % 2 == 0 else 19 * self.np_

    @property
    def _rev(self):
        return -1.0 if self.streaming == "aa" else 1.0

    def monitor(self, force=0.0):
        """(sum j_z, sum |u_z|, sum drho) over fluid cells."""
        nz, ny, nx = self.shape
        return _kernels._monitor(self.f, self.offset, nx, ny, nz, *self.fluid_rows, force,
                                 self._rev)

    def fields(self, force=0.0):
        """(rho [z, y, x], u [3, z, y, x]) on the interior in lattice units."""
        nz, ny, nx = self.shape
        rho = np.empty(self.shape)
        u = np.empty((3,) + self.shape)
        _kernels._fields(self.f, self.offset, nx, ny, nz, self.fluid, 0.0, 0.0, force,
                         self._rev, rho, u)
        return rho, u

    def monitor_ahead(self, force=0.0, fields=False):
        """:meth:`monitor` one step later, without taking the step (AA layout only): from the
        populations the next odd step pulls.  With ``fields``, also (rho, u) of that time as
        :meth:`fields` gives them.  The mean of a quantity now and one step ahead cancels
        the period-2 modes a warm start excites (:mod:`porosim_lbm.warmstart`)."""
        if self.streaming != "aa":
            raise ValueError("monitor_ahead needs the AA layout: with two lattices take the step")
        nz, ny, nx = self.shape
        if not hasattr(self, "_pairs"):
            self._pairs = self._ghost_pairs()
        ghost, image = self._pairs
        q_ptr, cell, b, c = self.links
        _kernels._copy_slots(self.f, ghost, image)  # as the next step does: idempotent
        _kernels._apply_links_aa(self.f, self.np_, self.shifts, q_ptr, cell, b, c, 0)
        sums = np.zeros((nz, 3))
        out = np.zeros((4, nz, ny, nx) if fields else (4, 0, 0, 0))
        _kernels._pulled_moments(self.f, nx, ny, nz, *self.fluid_rows, float(force), sums, out)
        totals = tuple(float(v) for v in sums.sum(axis=0))
        if not fields:
            return totals
        rho = np.where(self.fluid, 1.0 + out[0], 1.0)
        u = np.where(self.fluid, out[1:] / rho, 0.0)
        return totals, (rho, u)

    def mean_fields(self, force=0.0, rho_in=1.0, rho_out=1.0):
        """(rho, u) as :meth:`fields`, the mean of this time and the next: with two lattices
        the next step is taken, in the AA layout it is read ahead (:meth:`monitor_ahead`)."""
        rho, u = self.fields(force)
        if self.streaming == "aa":
            rho1, u1 = self.monitor_ahead(force, fields=True)[1]
        else:
            self.steps(1, force, rho_in, rho_out)
            rho1, u1 = self.fields(force)
        rho += rho1
        rho *= 0.5
        u += u1
        u *= 0.5
        return rho, u

    def populations(self):
        """Post-collision deviations g[q, z, y, x] of the interior (either layout)."""
        nz, ny, nx = self.shape
        lat = self.f[self.offset: self.offset + 19 * self.np_].reshape(19, nz + 2, ny + 2, nx + 2)
        g = lat[:, 1:-1, 1:-1, 1:-1]
        return g[OPPOSITE] if self.streaming == "aa" else g


def remaining_change(k_hist) -> float:
    """Estimated remaining absolute change of k from its last three values: the last change,
    extrapolated geometrically when the changes shrink (the ``permeability`` criterion)."""
    d1 = abs(k_hist[-1] - k_hist[-2])
    d0 = abs(k_hist[-2] - k_hist[-3])
    est = d1
    if d0 > 0 and d1 < d0:
        r = d1 / d0
        est = max(d1, d1 * r / (1 - r))
    return est


def _divergence(k_hist, min_checks: int, *, at_end: bool, settled: bool = True, scale=1.0,
                unit="cells^2") -> str | None:
    """What a diverging k history looks like, or None.

    * k negative and larger in magnitude than any earlier value: an oscillation that grows
      (a decaying acoustic transient never exceeds its first swing);
    * at the end of a run that did not converge (``at_end``), once the flow has had time
      to settle (``settled``: ten sound crossings of the lattice) and with at least nine
      checks: k still growing - |k| more than doubled over the last third of the history.
      A stable run from rest approaches its steady k from below along a concave curve,
      which grows by at most 3/2 over the last third of any history starting at 0 (1.83
      with a superposed oscillation of 10 % of k), however slowly it converges.
    """
    n = len(k_hist)
    if n < max(min_checks, 2):
        return None
    k = k_hist[-1]
    before = max(abs(x) for x in k_hist[:-1])
    if k < 0 and abs(k) > before:
        return (f"k turned negative and grew to {k * scale:.6g} {unit} (largest earlier |k| "
                f"{before * scale:.6g} {unit})")
    if at_end and settled and n >= max(min_checks, 9):
        third = n // 3
        k0 = k_hist[-third - 1]
        if abs(k) > 2.0 * abs(k0):
            return (f"k still growing: |k| went from {abs(k0) * scale:.6g} to {abs(k) * scale:.6g} "
                    f"{unit} over the last {third} of {n} checks (a converging run grows by at "
                    "most 3/2 there)")
    return None


class _ConvergenceBar:
    """tqdm bar of the way to convergence: the criterion's measure from its first value to
    ``tolerance``, on a log scale (per cent); the postfix shows k in ``k_unit``."""

    def __init__(self, tolerance, k_scale, k_unit, max_steps):
        from tqdm.auto import tqdm
        self.tol, self.scale, self.unit = tolerance, k_scale, k_unit
        self.first = None
        self.bar = tqdm(total=100, desc="lbm converging", unit="%", leave=False,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed} {postfix}")
        self.max_steps = max_steps

    def update(self, step, k, measure):
        """``measure``: the criterion's current value (relative for ``permeability``)."""
        done = 0.0
        if measure is not None and math.isfinite(measure):
            if measure <= self.tol:
                done = 1.0
            elif measure > 0:
                if self.first is None or measure > self.first:
                    self.first = max(measure, 10 * self.tol)
                done = math.log(self.first / measure) / math.log(self.first / self.tol)
        n = int(100 * min(max(done, 0.0), 1.0))
        if n > self.bar.n:
            self.bar.update(n - self.bar.n)
        post = f"k={k * self.scale:.6g} {self.unit}, step {step}/{self.max_steps}"
        if measure is not None:
            post += f", change {measure:.2g} (goal {self.tol:g})"
        self.bar.set_postfix_str(post, refresh=True)

    def close(self):
        self.bar.close()


def solve(problem: FlowProblem, *, force=1e-6, drho=1e-4, sample=None, tolerance=1e-6,
          criterion="permeability", max_steps=100000, check_every=50, min_steps=None,
          progress=False, callback=None, k_scale=1.0, k_unit="cells^2", start=None,
          pair_mean=False):
    """Run ``problem`` to steady state; return a dict with the lattice permeability.

    ``start``: None (the forced rest state), (drho, j) (:meth:`FlowProblem.initialise`), or
    ``"initialised"`` (the caller has initialised the problem).

    Raises :class:`Diverged` when the populations become non-finite, when k turns negative
    and larger than any earlier value, or when k is still growing at
    ``max_steps`` (see :func:`_divergence`).  ``progress`` shows a bar of the way to the
    convergence criterion, with k scaled by ``k_scale`` and labelled ``k_unit`` (the solver
    passes dx^2 and "m2").

    Permeability (lattice units, cells^2):
      force drive:    k = nu <j_z> / F, <.> over all cells (Darcy velocity);
      pressure drive: k = nu q L / (cs2 (rho(z0) - rho(z1))) with q the Darcy flux,
                      L = z1 - z0 the sample length and rho at the sample's end faces
                      extrapolated linearly from the two nearest open buffer planes.
    ``criterion="permeability"`` stops when the estimated remaining relative change of k
    (last change, extrapolated geometrically) is below ``tolerance``; ``"paper"`` stops when
    sum |u_z| changes by less than ``tolerance`` (absolute, lattice units) over 50 steps.

    ``pair_mean``: every check measures k (and the sums) as the mean of two consecutive
    steps, which cancels the period-2 (staggered) modes a warm start excites and which
    otherwise decay only as a power law (:mod:`porosim_lbm.warmstart`); one process only.
    The stopping rule must then hold at two checks in a row (a warm start's k can turn).
    """
    p = problem
    nz, ny, nx = p.global_shape
    ncell = nx * ny * nz
    if p.drive == "force":
        F, rho_in, rho_out = float(force), 1.0, 1.0
    else:
        F, rho_in, rho_out = 0.0, 1.0 + 0.5 * drho, 1.0 - 0.5 * drho
        z0, z1 = sample if sample is not None else (0, nz)
    if criterion == "paper":
        check_every = 50
    if p.streaming == "aa":  # the AA layout advances in pairs of steps
        check_every += check_every % 2
        max_steps -= max_steps % 2
    if min_steps is None:
        min_steps = 3 * check_every
    old_threads = numba.get_num_threads()
    numba.set_num_threads(max(1, min(p.threads, numba.config.NUMBA_NUM_THREADS)))
    if start is None:
        p.initialise(F)
    elif not isinstance(start, str):
        p.initialise(F, start)
    elif start != "initialised":
        raise ValueError(f"start={start!r}: give (drho, j), None or 'initialised'")
    steps_hist, k_hist, s_hist = [], [], []
    mass0 = p.monitor(F)[2]
    bar = _ConvergenceBar(tolerance, k_scale, k_unit, max_steps) if progress else None
    min_checks = -(-min_steps // check_every)
    converged = False
    clock = KernelClock().start()   # MLUPS and wall time without numba's compile time
    k = 0.0
    # a warm start's k need not approach monotonically: a turning point has a small last
    # change, so there the rule must hold at two checks in a row
    confirm, streak = (2 if pair_mean else 1), 0

    def k_and_sums():
        """(k, (sum j_z, sum |u_z|, sum drho)) of the current state."""
        sums = p.monitor(F)
        if p.drive == "force":
            return (p.nu * (sums[0] / ncell) / F if F else 0.0), sums
        dr = _face_drho(p, z0, -1) - _face_drho(p, z1, +1)
        return (p.nu * (sums[0] / ncell) * (z1 - z0) / (CS2 * dr) if dr > 0 else 0.0), sums

    try:
        while p.step_count < max_steps:
            n = min(check_every, max_steps - p.step_count)
            if pair_mean and p.streaming != "aa":   # two lattices: measure at n - 1 and n
                p.steps(n - 1, F, rho_in, rho_out)
                k0, sums0 = k_and_sums()
                p.steps(1, F, rho_in, rho_out)
                k, sums = k_and_sums()
            else:
                p.steps(n, F, rho_in, rho_out)
                k, sums = k_and_sums()
                if pair_mean:                        # AA: read one step ahead
                    sums0 = p.monitor_ahead(F)
                    k0 = p.nu * (sums0[0] / ncell) / F if F else 0.0
            if pair_mean:
                k = 0.5 * (k0 + k)
                sums = tuple(0.5 * (a + b) for a, b in zip(sums0, sums))
            sj, su, sr = sums
            if not (math.isfinite(sj) and math.isfinite(sr) and math.isfinite(k)):
                raise Diverged(f"populations became non-finite after {p.step_count} steps")
            steps_hist.append(p.step_count)
            k_hist.append(k)
            s_hist.append(su)
            why = _divergence(k_hist, min_checks, at_end=False, scale=k_scale, unit=k_unit)
            if why is not None:
                raise Diverged(f"{why} after {p.step_count} steps")
            measure = done = None
            if len(k_hist) >= 3:
                if criterion == "paper":
                    measure = abs(s_hist[-1] - s_hist[-2])
                    done = measure < tolerance
                else:
                    est = remaining_change(k_hist)
                    measure = est / abs(k) if k != 0 else (0.0 if est == 0 else math.inf)
                    done = est <= tolerance * abs(k) or (k == 0 and est == 0)
            if bar is not None:
                bar.update(p.step_count, k, measure)
            if callback is not None:
                callback(p.step_count, k)
            if p.step_count < min_steps or done is None:
                continue
            streak = streak + 1 if done else 0
            if streak >= confirm:
                converged = True
                break
        if not converged:
            settled = p.step_count >= 10 * math.sqrt(3.0) * max(p.global_shape)
            why = _divergence(k_hist, min_checks, at_end=True, settled=settled, scale=k_scale,
                              unit=k_unit)
            if why is not None:
                raise Diverged(f"{why} at max_steps={max_steps}")
    finally:
        if bar is not None:
            bar.close()
        numba.set_num_threads(old_threads)
    wall = clock.stop()
    mass1 = p.monitor(F)[2]
    return {
        "permeability": k,
        "steps": p.step_count,
        "converged": converged,
        "history_steps": np.array(steps_hist),
        "history_k": np.array(k_hist),
        "mass_change": float(mass1 - mass0),
        "wall_time": wall,
        "mlups": p.step_count * ncell / wall / 1e6 if wall > 0 else float("nan"),
        "force": F,
        "drho": (rho_in - rho_out),
    }


def _face_drho(p: FlowProblem, z: int, side: int) -> float:
    """Density deviation at the face at z (between planes z - 1 and z), extrapolated
    from the two buffer planes on ``side`` (-1: below, planes z-1, z-2; +1: planes z, z+1)."""
    if side < 0:
        a, b = p.plane_drho(z - 1), p.plane_drho(z - 2)
    else:
        a, b = p.plane_drho(z), p.plane_drho(z + 1)
    return a + 0.5 * (a - b)


def _plane_drho(p: FlowProblem, z: int) -> float:
    """Mean density deviation over the fluid cells of interior plane z (may be -1 or nz:
    the reservoir ghost planes)."""
    nz, ny, nx = p.shape
    NP = p.np_
    zz = z + 1
    plane = p.f[p.offset: p.offset + 19 * NP].reshape(19, nz + 2, ny + 2, nx + 2)[:, zz, 1:-1, 1:-1]
    if 0 <= z < nz:
        m = p.fluid[z]
    else:
        m = np.ones((ny, nx), dtype=bool)
    if not m.any():
        return 0.0
    return float(plane.sum(axis=0, dtype=np.float64)[m].mean())

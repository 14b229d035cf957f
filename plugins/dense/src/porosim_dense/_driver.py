"""Driver of the dense packer: plain arrays in, relaxed sphere centres out.

No porosim objects here. Lengths are in units of the mean diameter ``d`` of the drawn
radii (the packer scales), the box is ``[0, L)``. A state is the centres ``x`` with radii
``s * r`` (``r`` the drawn radii, ``s`` a common scale): growing ``s`` at fixed centres is
the same as shrinking the domain around fixed radii, so a packing jammed at ``s < 1``
holds too many spheres for the domain and one with ``s >= 1`` can be shown at the drawn
radii without overlap.

The protocol (O'Hern et al. 2003, Phys. Rev. E 68, 011306, Sec. II): minimise the soft
energy (FIRE) at a scale; if the minimum has no overlap, grow ``s`` by a step in volume
fraction; if it stays overlapped (forces balanced: jammed), go back to the last overlap-
free scale and halve the step; the jamming scale is known once the step is below
``ds_min`` (:func:`grow`). Jamming from above (:func:`jam`): minimise where the spheres
overlap (forces balance at a finite pressure), decompress by the mean overlap and
minimise again until the balanced overlaps vanish; started from random centres quenched
deep above jamming, this jams denser than growth (O'Hern et al. 2003, Sec. II, and
measured: see the packer).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from . import _kernels as K

#: Verlet skin (mean diameters).
SKIN = 0.25
#: Cells are sized for pairs of spheres up to this quantile of the radii (a log-normal
#: sigma 0.2 bed at 0.75: list build 11 -> 6.4 ms for 8500 spheres, against cells for the
#: largest)
CELL_QUANTILE = 0.9
#: ... unless those cells are wider than this fraction of the cells for the largest
#: spheres (then all use those): a tenth of the spheres searching 5^3 cells costs what all
#: searching 3^3 cells about 1.22 times wider do
CELL_NARROW = 0.8
#: FIRE time steps (units with unit contact stiffness and unit mass of a mean sphere).
DT_START = 0.1
DT_MAX = 0.6
#: Jammed when the rms net force is below this fraction of the rms contact force.
JAM_RATIO = 1e-2
#: Step (central differences) of the signed-distance gradient (mean diameters).
SDF_STEP = 1e-5
#: Tangent planes of a generic boundary are refreshed every this many iterations.
PLANE_REFRESH = 10
#: The last growth stage relaxes at ``s (1 + END_MARGIN tol_end)`` to overlaps below
#: ``tol_end`` (relative): overlap-free at ``s`` whenever ``END_MARGIN >= 1 / (1 - tol_end)``.
END_MARGIN = 1.25


@dataclasses.dataclass
class Stage:
    """One minimisation: scale, status and what it ended at."""

    scale: float
    status: int
    iterations: int
    energy: float
    max_overlap: float
    volume: float           # solid volume at this scale (box units cubed)
    spheres: int


class Engine:
    """Soft spheres in a box: centres, velocities, Verlet list, FIRE state.

    ``walls[a]``: plane walls at 0 and ``L[a]`` (domains that fill their bounds).
    ``sdf``: for other domains, the signed distance (negative inside) of (M, 3) points in
    the box's units, wrapped on periodic axes by the engine; ``None`` for planes only.
    """

    def __init__(self, x, r, L, periodic, walls, sdf: Callable | None = None,
                 skin: float = SKIN):
        self.x = np.array(x, dtype=float, order="C")
        self.r = np.ascontiguousarray(r, dtype=float)
        self.ids = np.arange(len(self.r))
        self.L = np.ascontiguousarray(L, dtype=float)
        self.per = np.array(periodic, dtype=np.bool_)
        self.wall = np.array(walls, dtype=np.bool_) & ~self.per
        self.sdf = sdf
        self.skin = float(skin)
        self.scale = 1.0
        n = len(self.r)
        self.v = np.zeros((n, 3))
        self.F = np.zeros((n, 3))
        self._no_planes()
        self.stats = np.zeros(6)
        self.fire = np.array([DT_START, K.FIRE_ALPHA0])
        self.fire_n = np.zeros(1, np.int64)
        self.nbr = np.empty(max(16, 16 * n), np.int64)
        self.start = np.zeros(n + 1, np.int64)
        self.xref = self.x.copy()
        self.list_scale = -1.0
        self.builds = 0
        self.iterations = 0
        self._set_radii()

    # --- bookkeeping ---------------------------------------------------------------
    def _no_planes(self) -> None:
        self.cand = np.zeros(0, np.int64)
        self.bg0 = np.zeros(0)
        self.bn = np.zeros((0, 3))
        self.bx0 = np.zeros((0, 3))

    @property
    def n(self) -> int:
        return len(self.r)

    def _set_radii(self) -> None:
        # the radius the cells are sized for (unscaled; sorting does not change it)
        self.r_cell = float(np.quantile(self.r, CELL_QUANTILE)) if self.n else 0.0
        self._set_mass()

    def _set_mass(self) -> None:
        # heavier large spheres: their many contacts would otherwise limit the time step
        self.inv_m = 1.0 / np.maximum(1.0, (2.0 * self.r) ** 2)

    @property
    def rs(self) -> np.ndarray:
        return self.scale * self.r

    def volume(self, scale: float = 1.0) -> float:
        return float(4.0 / 3.0 * math.pi * np.sum((scale * self.r) ** 3))

    def wrap(self, x: np.ndarray) -> np.ndarray:
        return np.where(self.per, np.mod(x, self.L), x)

    def remove(self, keep: np.ndarray) -> None:
        """Keep only the spheres ``keep`` (bool mask); the list is rebuilt."""
        for name in ("x", "r", "ids", "v", "F", "xref"):
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[keep]))
        self.start = np.zeros(self.n + 1, np.int64)
        self._set_radii()
        self._no_planes()
        self.list_scale = -1.0

    def snapshot(self) -> tuple:
        return self.x.copy(), self.r.copy(), self.ids.copy(), self.scale

    def restore(self, snap: tuple) -> None:
        x, r, ids, scale = snap
        self.x, self.r, self.ids, self.scale = x.copy(), r.copy(), ids.copy(), scale
        self.v = np.zeros_like(self.x)
        self._set_radii()
        self._no_planes()
        self.list_scale = -1.0

    # --- neighbour lists ------------------------------------------------------------
    def rebuild(self) -> None:
        K.wrap_into(self.x, self.L, self.per)
        rs = self.rs
        # cells for the bulk of the radii; the few larger spheres search wider stencils
        h = 2.0 * self.scale * self.r_cell + self.skin if self.n else 1.0
        h_all = 2.0 * float(rs.max()) + self.skin if self.n else 1.0
        if h > CELL_NARROW * h_all:
            # a narrow law: the few 'big' spheres' wider stencils (125 cells) would cost
            # more than cells for the largest sphere (27 cells for all)
            h = h_all
        ncell = np.maximum(1, np.floor(self.L / h)).astype(np.int64)
        while int(np.prod(ncell)) > 4 * self.n + 27:     # memory: a few cells per sphere
            h *= 1.25
            ncell = np.maximum(1, np.floor(self.L / h)).astype(np.int64)
        hc = self.L / ncell
        if self.n > 1:
            # spheres in cell order: memory locality, and the list builder's fast path
            _, order = K.cell_sort(self.x, ncell, hc)
            self.x, self.v = K.gather_rows(self.x, order), K.gather_rows(self.v, order)
            self.r, self.ids = self.r[order], self.ids[order]
            self._set_mass()
            rs = self.rs
        while True:
            start, m = K.verlet_build(self.x, rs, self.L, self.per, ncell, hc, self.skin,
                                      self.nbr)
            if m >= 0:
                break
            self.nbr = np.empty(2 * len(self.nbr), np.int64)
        self.start = start
        self.xref = self.x.copy()
        self.list_scale = self.scale
        self.builds += 1
        if self.sdf is not None:
            g = self.sdf(self.wrap(self.x))
            self.cand = np.flatnonzero(g + rs > -self.skin)
            self.refresh()

    def _budget2(self) -> float:
        grow = max(0.0, self.scale - self.list_scale) * float(self.r.max())
        b = 0.5 * (self.skin - 2.0 * grow)
        return b * b if b > 0 else -1.0

    # --- the generic boundary -------------------------------------------------------
    def refresh(self) -> None:
        """Tangent planes of the signed-distance boundary at the candidates' centres:
        value and unit gradient (central differences, step SDF_STEP)."""
        c = self.cand
        if len(c) == 0:
            self.bg0, self.bn, self.bx0 = np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
            return
        x0 = self.x[c].copy()
        p = self.wrap(x0)
        e = SDF_STEP
        pts = [p]
        for a in range(3):
            for sgn in (1.0, -1.0):
                q = p.copy()
                q[:, a] += sgn * e
                pts.append(q)
        g = np.asarray(self.sdf(np.concatenate(pts)), dtype=float).reshape(7, len(c))
        grad = np.stack([(g[1 + 2 * a] - g[2 + 2 * a]) / (2 * e) for a in range(3)], axis=1)
        norm = np.linalg.norm(grad, axis=1)
        grad /= np.where(norm > 0, norm, 1.0)[:, None]
        self.bg0, self.bn, self.bx0 = np.ascontiguousarray(g[0]), np.ascontiguousarray(grad), x0

    def _relax(self, max_iter: int, tol: float, jam_ratio: float, budget2: float):
        return K.relax(K.Motion(self.x, self.v, self.F, self.inv_m), self.rs,
                       K.Verlet(self.start, self.nbr, self.xref, float(budget2)),
                       K.Cell(self.L, self.per, self.wall),
                       K.Planes(self.cand, self.bg0, self.bn, self.bx0),
                       K.Fire(self.fire, self.fire_n, DT_MAX), max_iter, tol, jam_ratio, self.stats)

    # --- minimisation ---------------------------------------------------------------
    def minimise(self, scale: float, tol: float, max_iter: int,
                 jam_ratio: float = JAM_RATIO) -> Stage:
        """FIRE at radii ``scale * r`` until the largest relative overlap is below ``tol``
        (CONVERGED), the state is jammed (JAMMED) or ``max_iter`` iterations (MAX_ITER).

        A generic boundary enters by tangent planes refreshed every PLANE_REFRESH
        iterations; a state counts as converged or jammed only when checked with planes
        taken at that very state (exact signed distances at the centres).
        """
        self.scale = float(scale)
        self.v[:] = 0.0
        self.fire[:] = (DT_START, K.FIRE_ALPHA0)
        self.fire_n[0] = 0
        done = 0
        status = K.MAX_ITER
        while True:
            budget2 = self._budget2()
            if self.list_scale < 0 or budget2 < 0:
                self.rebuild()
                budget2 = self._budget2()
            elif self.sdf is not None:
                self.refresh()
            left = max(0, max_iter - done)
            chunk = left if self.sdf is None else min(PLANE_REFRESH, left)
            status, it = self._relax(chunk, tol, jam_ratio, budget2)
            done += it
            if status == K.REBUILD:
                self.rebuild()
                continue
            if status in (K.CONVERGED, K.JAMMED):
                if self.sdf is None or it == 0:
                    break
                continue
            if done >= max_iter:
                break
        self.iterations += done
        return Stage(self.scale, int(status), done, float(self.stats[0]), float(self.stats[1]),
                     self.volume(self.scale), self.n)

    def max_overlap(self, scale: float) -> float:
        """Largest relative overlap at radii ``scale * r`` for the current centres
        (exact: fresh list and planes)."""
        old = self.scale
        self.scale = float(scale)
        self.rebuild()
        self._relax(0, 0.0, 0.0, np.inf)
        self.scale = old
        return float(self.stats[1])


@dataclasses.dataclass
class Protocol:
    """Knobs of the growth protocol (volume-fraction steps are relative)."""

    tol_stage: float = 1e-3       # overlap tolerance of intermediate states
    tol_final: float = 2e-7       # of the final state (relative to the radii sum)
    tol_end: float = 2e-4         # of the last growth stage (at 1 + END_MARGIN tol_end)
    ds_start: float = 0.02        # first growth step of the volume fraction (relative)
    ds_min: float = 2e-4          # jamming is resolved to this relative step
    max_stage_iter: int = 5_000   # a stage not done by then counts as jammed
    phi_start: float = 0.5        # quench from random centres at most at this fraction
    phi_quench: float = 0.62      # targets up to this: one minimisation at the target
    jam_ratio: float = 3e-2       # balanced: rms net force / rms contact force below this
    jam_ratio_first: float = JAM_RATIO  # the same, for the first quench (random start):
    # the better that quench is relaxed, the denser the bed jams (measured: 1e-2 -> 0.6423,
    # 3e-2 -> 0.6402, 1e-1 -> 0.6384; N = 10^4 monodisperse quenched at 0.70), while the
    # decompression steps after it need less; the last one's force network is the bed's
    # contact graph (measured, 10^4 spheres quenched at 0.75, the whole jam: 1e-2: 0.6435,
    # 3305 iterations; 3e-2: 0.6433, 2674 iterations, mean coordination 5.81; 5e-2: 0.6427,
    # 1928, but 5.60 with 8.6 % rattlers, and 730 iterations more to balance the last state
    # to 2e-2)
    jam_goal: float = 3e-4        # jammed once the balanced overlaps are below this
    jam_tol: float = 1e-5         # a state this close to overlap-free has unjammed: taken
    # as it is (at s (1 - its largest overlap)) rather than crawled to zero (a last balance
    # of 10^4 monodisperse spheres that unjammed: 2462 iterations to 2e-7)
    jam_relax: float = 0.8        # decompress by this times the mean relative overlap
    jam_stage_iter: int = 3_000   # FIRE iterations per decompression step at most
    over_compression: float = 0.01  # relative, in volume fraction, to jam from above
    jam_fit: float = math.inf     # stop decompressing at the first balanced state that is
    # overlap-free at this scale or above (the jamming scale is then only bounded below)


@dataclasses.dataclass
class GrowResult:
    scale: float            # largest scale reached overlap-free (>= target when ok)
    ok: bool                # reached the target scale
    stages: list


def grow(eng: Engine, s_from: float, s_to: float, prm: Protocol,
         stages: list, progress: Callable[[float], None] | None = None) -> GrowResult:
    """Grow the scale from ``s_from`` towards ``s_to`` through relaxed states.

    Returns the last scale at which the centres relax free of overlaps (to a relative
    tolerance ``prm.tol_end`` at the last stage, so that they are exactly free of them at
    that scale over ``1 + 2.5 tol_end``) with ``ok`` when that is ``s_to``; otherwise the state
    jammed below ``s_to`` and the engine holds the centres of that last state.
    """
    # relaxing to overlaps below tol at s_to (1 + 2.5 tol) leaves none at s_to: no slow
    # tail of the minimisation towards zero overlap is needed
    s_to = s_to * (1.0 + END_MARGIN * prm.tol_end)
    s_from = s_to if s_from >= s_to / (1.0 + END_MARGIN * prm.tol_end) else s_from
    s = s_from
    s_ok = None
    snap = None
    ds = prm.ds_start
    while True:
        final = s >= s_to
        st = eng.minimise(s, prm.tol_end if final else prm.tol_stage, prm.max_stage_iter)
        stages.append(st)
        if st.status == K.CONVERGED:
            s_ok, snap = s, eng.snapshot()
            if progress is not None:
                progress(s)
            if final:
                return GrowResult(s, True, stages)
            s = min(s_to, s * (1.0 + ds) ** (1.0 / 3.0))
            continue
        ds *= 0.5
        if s_ok is None:            # overlapped from the start: decompress
            if ds < prm.ds_min * 1e-3:
                # the decompressions (8 % in volume at most) balance with overlaps left: the
                # centres jammed below s_from (big spheres against walls); like jam(), take
                # them at their exact overlap-free scale s (1 - largest overlap)
                return GrowResult(s * (1.0 - eng.max_overlap(s)), False, stages)
            s = s * (1.0 - 4.0 * ds) ** (1.0 / 3.0)
            continue
        if ds < prm.ds_min:
            eng.restore(snap)       # back to the last overlap-free state
            return GrowResult(s_ok, False, stages)
        s = s_ok * (1.0 + ds) ** (1.0 / 3.0)
        if final is False and s > s_to:
            s = s_to


@dataclasses.dataclass
class JamResult:
    scale: float            # largest overlap-free scale of the jammed centres
    pressure_scale: float   # scale of the last (overlapped, balanced) minimisation
    stages: list


def jam(eng: Engine, s_from: float, prm: Protocol, stages: list,
        progress: Callable[[float], None] | None = None) -> JamResult:
    """Jam the spheres from above: minimise at a scale where they overlap (forces
    balance at a finite pressure), then lower the scale by ``relax_factor`` times the
    mean relative overlap and minimise again, until the largest relative overlap of the
    balanced state is below ``prm.jam_goal``. A step that does not balance within
    ``prm.jam_stage_iter`` iterations is taken as it is (the overlap-free scale below is
    exact for any centres). The engine then holds the centres at the largest
    overlap-free scale ``s (1 - max overlap)`` of the last balanced state (O'Hern et al.
    2003, Sec. II: the jamming point is where the energy of the minimum vanishes).
    With a finite ``prm.jam_fit`` it stops at the first state overlap-free at that scale,
    and decompresses no lower than where a relaxed state fits (unless jammed there,
    balanced to ``JAM_RATIO``: a 3000-sphere log-normal bed balanced to 5e-2 with overlaps
    of 7e-5 there relaxed free of them at 1e-2).
    """
    s = s_from
    best = None
    first = True
    # with jam_fit: the lowest scale decompressed to, where a relaxed state fits
    floor = prm.jam_fit / (1.0 - prm.jam_tol)
    while True:
        ratio = prm.jam_ratio_first if first else prm.jam_ratio
        if s == floor:      # near jamming a loose balance is no proof of it
            ratio = min(ratio, JAM_RATIO)
        first = False
        st = eng.minimise(s, prm.jam_tol, prm.jam_stage_iter, ratio)
        stages.append(st)
        worst = float(eng.stats[1]) if eng.sdf is None else eng.max_overlap(s)
        s_in = s * (1.0 - worst)
        if st.status == K.CONVERGED:            # unjammed: not dense enough yet
            if best is None:
                s *= (1.0 + prm.over_compression) ** (1.0 / 3.0)
                continue
            # went below the jamming point: an overlap-free state at s_in is here
            if s_in > best[0]:
                best = (s_in, eng.snapshot())
            break
        mean = math.sqrt(float(eng.stats[2]) / max(float(eng.stats[3]), 1.0))
        if best is None or s_in > best[0]:
            best = (s_in, eng.snapshot())
        if progress is not None:
            progress(s_in)
        if worst < prm.jam_goal or s_in >= prm.jam_fit:
            break
        mean_rel = mean / (2.0 * float(np.mean(eng.rs)))
        s_next = s * (1.0 - prm.jam_relax * mean_rel)
        # not below the floor, unless the state stays jammed there (then it jams below
        # jam_fit: decompress on)
        s = floor if s_next < floor < s else s_next
    s_in, snap = best
    eng.restore(snap)
    eng.scale = s_in
    return JamResult(s_in, s, stages)


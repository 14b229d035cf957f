"""The ``dense`` packer: random close packing of non-equal spheres, lengths in metres."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

import porosim
from porosim.errors import PackingError, ParameterError
from porosim.validate import check_bool, check_fraction, check_int, check_positive

from . import _driver as D
from . import _kernels as K
from ._fit import draw_radii, inradius, quench_jamming_estimate

#: Relative overlap tolerance of the returned bed (pairs: of the radii sum; walls: of r).
OVERLAP_LIMIT = 1e-6
#: Target fractions are met to this absolute tolerance.
FRACTION_TOLERANCE = 0.002
#: Rounds of random removal and jamming at most (volume_fraction=None).
MAX_ROUNDS = 8
#: Compression (relative, in volume fraction) that re-jams a bed after a removal.
REJAM_COMPRESSION = 0.01
#: Jammed beds (volume_fraction=None) draw radii for this much below where the quench is
#: expected to jam (``quench_jamming_estimate``, good to about 0.0015): the bed then jams
#: at s >= 1 at once and needs no removal round, which jams lower (the rigid backbone of
#: the jammed bed keeps the holes: measured, removing 0.2-1.4 % of the spheres at random
#: and jamming again lost 0.0011-0.0017).
DRAW_BELOW = 0.002
#: ... with ``resolve_jamming=False``, whose quench jams about 0.001-0.002 lower
#: (measured, N = 10^4 periodic, seeds 1-3, monodisperse and log-normal sigma 0.2: the
#: decompression ended overlap-free at 0.6416-0.6421 and 0.6507-0.6534 for radii drawn
#: at 0.6409 and 0.6500).
DRAW_BELOW_FAST = 0.0025
#: The protocol of ``resolve_jamming=False`` (driver ``Protocol`` fields): the first quench
#: balanced less (rms net / contact force 2e-2, not 1e-2), the later ones to 5e-2 (not
#: 3e-2), decompressed by the whole mean overlap (not 0.8 of it), stopped at the first
#: balanced state the drawn radii fit. Measured, N = 10^4 periodic, seeds 1-3, CPU time
#: against the default: monodisperse 1.27-1.34 / 1.86-2.13 s, log-normal sigma 0.2
#: 1.21-1.34 / 1.93-2.19 s; N = 3000, 8 seeds of each, and the dense_dw laws: no removal.
FAST_PROTOCOL = {"jam_ratio_first": 2e-2, "jam_ratio": 5e-2, "jam_relax": 1.0}
#: Volume fraction of the quench from random centres that jams a bed from above.
QUENCH_FRACTION = 0.75
#: Extra volume (relative) removed when un-jamming, so that the next jam is at s >= 1.
UNJAM_MARGIN = 1e-3


class DensePacker(porosim.Packer):
    """Dense random packings up to jamming: soft spheres grown and relaxed by FIRE.

    Radii are draws from the law, never rescaled: the number of spheres is what adapts.
    For a target ``volume_fraction`` the packer draws radii until their volume is nearest
    ``volume_fraction`` times the domain's volume, places the centres uniformly at random
    in the domain and removes the overlaps by minimising the harmonic soft-sphere energy
    (O'Hern et al. 2003, Phys. Rev. E 68, 011306, eq. 1)

        U = 1/2 sum_ij max(0, r_i + r_j - |x_i - x_j|)^2 + 1/2 sum_i max(0, g(x_i) + r_i)^2

    (``g`` the domain's signed distance, planes for a domain that fills its bounds) with
    FIRE (Bitzek et al. 2006, Phys. Rev. Lett. 97, 170201; FIRE 2.0, Guénolé et al. 2020,
    Comput. Mater. Sci. 175, 109584). A target up to 0.62 is one minimisation at the
    target from the random centres, at radii inflated by ``1 + 1.25 tau`` until no overlap
    exceeds ``tau = 2e-4`` (then none is left at the drawn radii, without the minimiser's
    slow tail towards zero energy). Denser targets are reached by growth: every radius is
    scaled by a common factor ``s``, relaxed at ``s`` from a random start at a fraction of
    0.5, and ``s`` grows by steps of ``growth_step`` in volume fraction; a step after which
    the overlaps do not relax (the forces balance with overlaps left: jammed) is undone
    and halved (O'Hern et al. 2003, Sec. II). Reaching ``s = 1`` relaxed is success; a
    target the growth misses is jammed as below and met if that jams at ``s >= 1``.
    Spheres are never moved out of the domain.

    With ``volume_fraction=None`` the bed is as dense as it jams: the centres are quenched
    deep, relaxed at ``s`` where the spheres fill ``quench_fraction`` (0.75, above the
    jamming fraction of most laws: the minimum has balanced forces and overlaps; if the
    radii drawn fill more, they are quenched at that), then decompressed
    (``s`` lowered by 0.8 of the mean relative overlap and relaxed again) until the
    balanced overlaps are below 3e-4; the largest overlap-free scale ``s_J`` is where the
    bed jams. The deeper the quench, the denser the jam (measured, N = 10^4
    monodisperse: 0.636 quenched at the jamming estimate, 0.6423 at 0.70, 0.6433 at 0.75;
    crystal-like spheres stay below 1 %, ten Wolde q6 criterion). Radii are drawn for a
    little less than where that quench jams (Desmond & Weeks 2014, Phys. Rev. E 90,
    022204, eq. 5, plus the offset measured for this protocol, see
    ``_fit.quench_jamming_estimate``), so that ``s_J >= 1`` at once; when ``s_J < 1``,
    spheres picked at random (so the radii that stay are still draws from the law) are
    removed until their volume fits, and the bed is jammed again.

    Parameters
    ----------
    volume_fraction : float in (0, 1) or None
        Target solid volume / domain volume; ``None``: as dense as it jams.
    growth_step : float in (0, 0.2]
        First step of the growth, relative, in volume fraction (the compression rate).
    jamming_resolution : float in (0, 0.01]
        The jamming fraction is resolved to this relative step (a smaller one is denser
        and costs more).
    max_stage_iterations : int >= 100
        FIRE iterations at one scale after which the state counts as jammed.
    quench_fraction : float in (0, 1)
        Volume fraction of the deep quench that jams a bed from above (a larger one jams
        denser; the radii drawn for ``None`` assume 0.75).
    resolve_jamming : bool
        With ``volume_fraction=None``: ``True`` decompresses until the bed jams
        (``info["jamming_fraction"]`` is where it does); ``False`` is faster (about 0.6x
        the CPU time at N = 10^4) and about 0.0005 looser: it relaxes the quenches less,
        draws the radii ``DRAW_BELOW_FAST`` below the jamming estimate and stops the
        decompression at the first balanced state the drawn radii fit, so that
        ``info["jamming_fraction"]`` is only a lower bound (``info["jamming_resolved"]``).
    contact_tolerance : float >= 0, optional
        Gap (m) below which two spheres touch in ``Packing.contacts()``; by default the
        gap that the bed's contacts have at the drawn radii (see Notes).
    allow_partial : bool
        For a target above what the packer reaches, return the bed where its protocol
        stopped (jammed, ``info["target_reached"] = False``) instead of raising
        :class:`~porosim.errors.PackingError`. That bed is not always the densest reachable:
        a target far beyond jamming can end looser than a target just above it.

    Notes
    -----
    No pair overlaps by more than 1e-6 of its radii sum (checked exactly at the end,
    with a k-d tree); every sphere lies inside the domain (``domain.contains``).
    ``info``: ``volume_fraction_target``, ``volume_fraction_reached``, ``target_reached``,
    ``jamming_fraction`` (jammed beds: the fraction at the jamming scale ``s_J``),
    ``jamming_scale``, ``jamming_resolved``, ``removed`` (spheres taken out at random to un-jam), ``stages``,
    ``iterations``, ``list_builds``, ``fraction_history`` and ``energy_history`` (per
    minimisation, energy in units of the mean diameter squared), ``max_overlap``
    (largest pair overlap / radii sum), ``contact_tolerance`` (m), ``coordination``
    (mean contacts of the non-rattlers, walls included), ``rattlers`` (spheres with fewer
    than 4 contacts, removed recursively), ``dense_time`` (s).

    A bed relaxed at scale ``s >= 1`` and shown at ``s = 1`` has gaps of up to about
    ``(s - 1)(r_i + r_j)`` between the spheres that touch at ``s``: the default contact
    tolerance is that gap for the largest pair, so the contact graph of a jammed bed is
    its force network (mean coordination about 6, isostatic, for the non-rattlers).

    Examples
    --------
    >>> import porosim
    >>> from porosim import units
    >>> box = porosim.domain("box", lengths=(0.3 * units.mm,) * 3)
    >>> radii = porosim.distribution("uniform", low=20 * units.um, high=40 * units.um)
    >>> p = porosim.packer("dense", volume_fraction=0.5).pack(box, radii, seed=1)
    >>> abs(p.volume_fraction - 0.5) <= 0.002 + 4.2 * 40e-6**3 / 0.3e-3**3
    True
    """

    name = "dense"

    def __init__(self, *, volume_fraction: float | None = None, growth_step: float = 0.02,
                 jamming_resolution: float = 2e-4, max_stage_iterations: int = 5_000,
                 quench_fraction: float = QUENCH_FRACTION, resolve_jamming: bool = True,
                 contact_tolerance: float | None = None, allow_partial: bool = False) -> None:
        self.volume_fraction = (None if volume_fraction is None else
                                check_fraction("volume_fraction", volume_fraction))
        self.growth_step = _check_step("growth_step", growth_step, 0.2)
        self.jamming_resolution = _check_step("jamming_resolution", jamming_resolution, 0.01)
        self.max_stage_iterations = check_int("max_stage_iterations", max_stage_iterations,
                                              minimum=100)
        self.contact_tolerance = (None if contact_tolerance is None else
                                  check_positive("contact_tolerance", contact_tolerance,
                                                 allow_zero=True))
        self.allow_partial = check_bool("allow_partial", allow_partial)
        self.resolve_jamming = check_bool("resolve_jamming", resolve_jamming)
        self.quench_fraction = check_fraction("quench_fraction", quench_fraction)

    # --- the packing ----------------------------------------------------------------
    def _pack(self, domain, radii, rng, progress):
        t_start = time.perf_counter()
        lo, hi = (np.asarray(b, dtype=float) for b in domain.bounds)
        L = hi - lo
        if not np.all(np.isfinite(L)) or not np.all(L > 0):
            raise ParameterError(f"domain={domain!r} is invalid: its bounds must be finite "
                                 "with positive side lengths")
        per = tuple(bool(p) for p in domain.periodic)
        planes = bool(domain.fills_bounds)
        V = float(domain.volume)
        r_in = inradius(domain, lo, L, per, planes)
        r_low = float(radii.support[0])
        if r_low >= r_in:
            raise ParameterError(
                f"domain={domain!r} is smaller than one sphere: the largest sphere it holds "
                f"has radius {r_in:.4g} m, and the law {radii!r} draws radii >= {r_low:.4g} m")
        target = self.volume_fraction
        phi_draw = target if target is not None else quench_jamming_estimate(radii) - (
            DRAW_BELOW if self.resolve_jamming else DRAW_BELOW_FAST)
        r = draw_radii(radii, rng, phi_draw * V)
        big = r > r_in
        if big.any():
            raise PackingError(
                f"a drawn radius {float(r[big].max()):.4g} m exceeds the largest sphere the "
                f"domain holds (radius {r_in:.4g} m): no dense bed of this law fits in "
                f"{domain!r}")
        phi_drawn = float(np.sum(4.0 / 3.0 * math.pi * r**3)) / V
        if target is not None and abs(phi_drawn - target) > FRACTION_TOLERANCE:
            msg = (f"dense cannot meet volume_fraction={target:g} within "
                   f"{FRACTION_TOLERANCE}: the spheres are large for the domain, and the "
                   f"nearest count of drawn spheres ({len(r)}) fills {phi_drawn:.4f}")
            if not self.allow_partial:
                raise PackingError(msg + "; pass allow_partial=True to get that bed")
        unit = 2.0 * float(r.mean())
        Lu = L / unit
        skin = D.SKIN
        for a in range(3):
            # minimum image: half a periodic side must exceed the largest pair's reach
            if per[a] and Lu[a] < 2.0 * (2.1 * float(r.max()) / unit + skin):
                raise ParameterError(
                    f"domain={domain!r} is invalid for dense: its periodic side "
                    f"{'xyz'[a]} ({L[a]:.4g} m) must be at least about four of the largest "
                    f"drawn radii ({float(r.max()):.4g} m) long")
        sdf = None if planes else _scaled_distance(domain, lo, unit)
        x = self._centres(domain, lo, L, per, planes, len(r), rng) - lo
        eng = D.Engine(x / unit, r / unit, Lu, per, tuple(not p for p in per) if planes
                       else (False,) * 3, sdf=sdf, skin=skin)
        prm = D.Protocol(ds_start=self.growth_step, ds_min=self.jamming_resolution,
                         max_stage_iter=self.max_stage_iterations)
        eps = 5.0 * prm.tol_final
        if not self.resolve_jamming:
            prm = dataclasses.replace(prm, jam_fit=1.0 + eps, **FAST_PROTOCOL)
        bar = None
        goal = target if target is not None else phi_drawn
        if progress:
            from tqdm.auto import tqdm
            bar = tqdm(total=goal, unit="", desc="dense volume fraction",
                       bar_format="{l_bar}{bar}| {n:.4f}/{total:.4f} [{elapsed}]")

        def report(s: float) -> None:
            if bar is not None:
                bar.n = min(eng.volume(s) / (V / unit**3), goal)
                bar.refresh()

        stages: list = []
        removed = 0
        # above s_wall = r_in / r_max the largest sphere overlaps the walls wherever it is:
        # every state balances there whatever its pairs do, so no quench may start above
        # (a slab 1.001 diameters thick quenched at 1.05 kept 8 of 69 spheres)
        s_top = 1.0 + eps + 0.5 * (r_in / float(r.max()) - 1.0 - eps)
        try:
            if target is None:
                s_q = max(1.0 + eps, (self.quench_fraction / phi_drawn) ** (1.0 / 3.0))
                s_jam, s_press, removed = self._jam(eng, prm, stages, report, eps, rng,
                                                    min(s_q, s_top), s_top)
            else:
                s_jam, s_press, removed = self._target(eng, prm, stages, report, eps, rng,
                                                       target, phi_drawn, V / unit**3, s_top)
        finally:
            if bar is not None:
                bar.close()
        s_rel = self._settle(eng, prm, s_jam, s_press, eps, stages)
        positions = lo + eng.x * unit
        positions = domain.wrap(positions) if any(per) else positions
        out_r = eng.r * unit
        order = np.argsort(eng.ids, kind="stable")
        positions, out_r = positions[order], out_r[order]
        packing = porosim.Packing(positions=positions, radii=out_r, domain=domain)
        reached = float(np.sum(4.0 / 3.0 * math.pi * out_r**3)) / V
        tol = ((s_rel * (1.0 + 2.0 * prm.tol_final) - 1.0) * 2.0 * float(out_r.max())
               if self.contact_tolerance is None else self.contact_tolerance)
        tol = max(tol, 1e-9 * unit)
        pairs = packing.contact_pairs(tol)      # one search for the check and the contacts
        worst = self._check(packing, pairs)
        coord, rattlers = _coordination(packing, pairs, tol, planes)
        target_reached = (target is None) or abs(reached - target) <= FRACTION_TOLERANCE
        packing.info.update({
            "volume_fraction_target": target,
            "volume_fraction_reached": reached,
            "target_reached": bool(target_reached and (target is None or s_jam is None)),
            "jamming_fraction": None if s_jam is None else reached * s_jam**3,
            "jamming_scale": s_jam,
            "jamming_resolved": bool(s_jam is not None and self.resolve_jamming),
            "removed": removed,
            "stages": len(stages),
            "iterations": eng.iterations,
            "list_builds": eng.builds,
            "fraction_history": [st.volume / (V / unit**3) for st in stages],
            "energy_history": [st.energy for st in stages],
            "max_overlap": worst,
            "contact_tolerance": tol,
            "coordination": coord,
            "rattlers": rattlers,
            "dense_time": time.perf_counter() - t_start,
        })
        return packing

    # --- steps ----------------------------------------------------------------------
    @staticmethod
    def _centres(domain, lo, L, per, planes, n, rng):
        """``n`` centres uniform in the domain (rejection from its bounds)."""
        if planes:
            return lo + rng.random((n, 3)) * L
        out = np.empty((0, 3))
        for _ in range(1000):
            x = lo + rng.random((max(2 * (n - len(out)), 64), 3)) * L
            x = x[np.asarray(domain.signed_distance(x)) < 0]
            out = np.concatenate([out, x])[:n]
            if len(out) == n:
                return out
        raise PackingError(f"could not draw {n} centres inside {domain!r}: its signed "
                           "distance is negative almost nowhere in its bounds")

    def _target(self, eng, prm, stages, report, eps, rng, target, phi_drawn, volume, s_top):
        """Grow from a random start to the drawn radii; returns (jamming scale or None,
        scale relaxed at, removed). ``s_top``: no jam starts above this scale."""
        # sub-jamming targets: one quench at the target from the random centres
        s_from = (1.0 + eps if phi_drawn <= prm.phi_quench else
                  min(1.0 + eps, (prm.phi_start / phi_drawn) ** (1.0 / 3.0)))
        res = D.grow(eng, s_from, 1.0 + eps, prm, stages, report)
        if res.ok:
            return None, 1.0 + eps, 0
        # jammed on the way up: jam from above after a deep quench, as volume_fraction=None
        # does (a bed of 1000 spheres with walls jams at 0.5883 from 1 % above, at 0.5935
        # from 0.70)
        s_deep = min(s_top, max((1.0 + eps) * (1.0 + prm.over_compression) ** (1 / 3),
                                      (self.quench_fraction / phi_drawn) ** (1.0 / 3.0)))
        jr = D.jam(eng, s_deep, prm, stages, report)
        if jr.scale >= 1.0 + eps:
            return None, jr.pressure_scale, 0
        reached = eng.volume(jr.scale) / volume
        if not self.allow_partial:
            raise PackingError(
                f"dense could not reach volume_fraction={target:g}: the bed jammed at "
                f"{reached:.4f} ({eng.n} spheres at {jr.scale:.6f} of their radii). Lower "
                "volume_fraction, use volume_fraction=None for the densest bed, or pass "
                "allow_partial=True to get it.")
        return self._jam(eng, prm, stages, report, eps, rng, jr.scale, s_top)

    def _jam(self, eng, prm, stages, report, eps, rng, s_from, s_top):
        """Jam (from above), and while the jamming scale is below 1 remove random spheres
        and jam again; returns (jamming scale, scale of the balanced state, removed)."""
        removed = 0
        n0 = eng.n
        # measured: a 3-diameter box (r = 10 um in 60 x 61.5 x 60 um, periodic in x and z)
        # jammed at 0.991-0.993 of the radii from 34 spheres down to 26 (fraction 0.64 to
        # 0.49): removal at random does not help there, and the rounds end with the error
        res = D.jam(eng, s_from, prm, stages, report)
        for _ in range(MAX_ROUNDS):
            if res.scale >= 1.0 + eps:
                break
            removed += self._unjam(eng, res.scale / (1.0 + eps) * (1.0 - UNJAM_MARGIN), rng)
            res = D.jam(eng, min(s_top, (1.0 + eps) * (1.0 + REJAM_COMPRESSION) ** (1 / 3)),
                        prm, stages, report)
        if res.scale < 1.0 + eps:        # the last round's jam is checked too
            sides = eng.L / (2.0 * float(eng.r.max()))
            raise PackingError(
                f"dense did not settle the number of spheres in {MAX_ROUNDS} rounds: the "
                f"bed still jams at {res.scale:.6f} of the drawn radii after removing {removed}"
                f" of {n0} spheres at random; the domain's shortest side is "
                f"{float(sides.min()):.3g} largest diameters (a domain a few diameters across "
                "holds chains of spheres that jam whatever the density): use a larger domain")
        return res.scale, res.pressure_scale, removed

    @staticmethod
    def _unjam(eng, scale, rng) -> int:
        """Remove random spheres until the rest at full size fill the volume that all
        fill at ``scale`` (< 1); returns how many."""
        goal = eng.volume(scale)
        vol = 4.0 / 3.0 * math.pi * eng.r**3
        order = rng.permutation(eng.n)
        left = vol.sum() - np.cumsum(vol[order])
        k = int(np.searchsorted(-left, -goal)) + 1       # first k with left <= goal
        k = min(max(k, 1), eng.n - 1)
        keep = np.ones(eng.n, bool)
        keep[order[:k]] = False
        eng.remove(keep)
        return k

    @staticmethod
    def _settle(eng, prm, s_jam, s_press, eps, stages) -> float:
        """Make the bed overlap-free at the drawn radii; returns the scale at which its
        contacts touch (>= 1)."""
        if eng.max_overlap(1.0) <= 0.0:
            return max(s_press, 1.0 + eps)
        st = eng.minimise(1.0 + eps, prm.tol_final, 20 * prm.max_stage_iter)
        stages.append(st)
        if st.status != K.CONVERGED:
            raise PackingError(f"dense could not relax the bed free of overlaps (largest "
                               f"relative overlap {st.max_overlap:.3g})")
        return 1.0 + eps

    @staticmethod
    def _check(packing, pairs) -> float:
        """Exact final check: inside the domain, pair overlaps <= OVERLAP_LIMIT (``pairs``:
        ``contact_pairs`` of some tolerance >= 0)."""
        inside = packing.domain.contains(packing.positions, packing.radii)
        if not np.all(inside):
            raise PackingError(f"dense left {int((~inside).sum())} spheres outside the domain "
                               "(a bug: please report it)")
        i, j, gap = pairs
        if not np.any(gap < 0.0):
            return 0.0
        rel = -gap / (packing.radii[i] + packing.radii[j])
        worst = max(0.0, float(rel.max()))
        if worst > OVERLAP_LIMIT:
            raise PackingError(f"dense left an overlap of {worst:.3g} of a radii sum "
                               "(a bug: please report it)")
        return worst


def _scaled_distance(domain, lo, unit):
    """The domain's signed distance in the engine's units (box from 0, mean diameters)."""
    def sdf(p):
        return np.asarray(domain.signed_distance(lo + p * unit), dtype=float) / unit
    return sdf


def _check_step(name: str, value, high: float) -> float:
    x = check_positive(name, value)
    if x > high:
        raise ParameterError(f"{name}={value!r} is invalid: must be in (0, {high}]")
    return x


def _coordination(packing, pairs, tol: float, planes: bool) -> tuple[float, int]:
    """Mean contacts (spheres and walls within ``tol``; ``pairs`` the packing's
    ``contact_pairs(tol)``) of the non-rattlers, and the number of rattlers (fewer than 4
    contacts, removed recursively)."""
    n = len(packing)
    if n == 0:
        return 0.0, 0
    i, j, _ = pairs
    dom = packing.domain
    pos, rad = packing.positions, packing.radii
    walls = np.zeros(n, np.int64)
    if planes:
        lo, hi = dom.bounds
        for a, p in enumerate(dom.periodic):
            if not p:
                walls += (pos[:, a] - rad - lo[a] <= tol).astype(np.int64)
                walls += (hi[a] - pos[:, a] - rad <= tol).astype(np.int64)
    else:
        walls += (np.asarray(dom.signed_distance(pos)) + rad >= -tol).astype(np.int64)
    alive = np.ones(n, bool)
    while True:
        keep = alive[i] & alive[j]
        z = np.bincount(i[keep], minlength=n) + np.bincount(j[keep], minlength=n) + walls
        drop = alive & (z < 4)
        if not drop.any():
            break
        alive &= ~drop
    rattlers = int((~alive).sum())
    coord = float(z[alive].mean()) if alive.any() else 0.0
    return coord, rattlers

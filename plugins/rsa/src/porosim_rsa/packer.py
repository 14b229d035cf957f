"""The ``rsa`` packer: random sequential addition ("take-and-place"), lengths in metres."""

from __future__ import annotations

import math

import numpy as np

import porosim
from porosim.jit import KernelClock
from porosim.validate import check_bool, check_fraction, check_int, check_positive
from porosim.errors import PackingError, ParameterError

from ._driver import run_rsa

#: Volume fraction at which monodisperse RSA in 3-D saturates (jams).
MONODISPERSE_JAMMING = 0.384


class RSAPacker(porosim.Packer):
    """Random sequential addition: the "take-and-place" baseline.

    Spheres are added one at a time. Each sphere's radius is drawn from the radius law;
    then centres are drawn uniformly where the sphere fits between the walls of the
    domain's bounding box (anywhere along a periodic axis), and the first centre at which
    the sphere overlaps no placed sphere (and, for a domain other than a plain box, at
    which ``domain.contains`` holds) is kept. Placed spheres never move. This goes on
    until the solid volume reaches ``volume_fraction`` of the domain's volume, or until
    ``max_failures`` consecutive attempts have failed, or ``max_spheres`` are placed.

    Overlap tests use a hierarchy of cell lists (one per factor of two in radius, cells at
    least twice the largest radius of their level), so an attempt costs O(1) and only
    mildly more for wide size ratios; periodic axes use the minimum image. Once most attempts fail, a map
    of voxels, each with the radius from which it lies wholly inside some sphere's exclusion
    zone, rejects most of them with one memory read, and in a box the attempts certain to
    fail are counted by a geometric random number instead of drawn (same law of outcomes,
    ``info["skipped_attempts"]``). The whole accept/reject loop
    runs in numba; radii and centre coordinates are drawn in numpy in chunks from the
    packer's generator, so a seed fixes the packing.

    RSA saturates: monodisperse spheres jam near a volume fraction of 0.384, and
    polydisperse ones earlier for the largest spheres (with radii uniform in [a, 2a],
    a sphere of radius 2a can hardly ever be placed beyond about 0.29). Beyond that the
    failure budget runs out and :class:`~porosim.errors.PackingError` says the fraction
    reached, unless ``allow_partial``.

    Parameters
    ----------
    volume_fraction : float in (0, 1) or None
        Target solid volume / domain volume. None (the default): fill until
        ``max_failures`` consecutive attempts fail, i.e. as full as RSA gets with that
        budget in this domain, never an error. A fixed default cannot work everywhere:
        with walls a box a few diameters wide saturates far below the 0.38 of an open one
        (measured with radii uniform in [20, 40] um and the default budget: 0.17-0.22 in
        boxes of 120-180 um, 0.25-0.28 in 0.6-1 mm boxes).
    max_failures : int >= 1
        Budget of consecutive failed attempts (for one sphere, unless ``redraw_radius``);
        this bounds the work, so the packer never hangs.
    max_spheres : int >= 1, optional
        Stop after this many spheres (not an error; ``info["stop_reason"]`` says so).
    contact_tolerance : float >= 0, optional
        Gap (m) below which two spheres count as touching in ``Packing.contacts()``,
        stored in ``info["contact_tolerance"]``; by default 1e-9 of the mean diameter
        (RSA spheres touch only by chance).
    allow_partial : bool
        Return the packing reached, with ``info["target_reached"] = False``, instead of
        raising :class:`~porosim.errors.PackingError`.
    redraw_radius : bool
        After a failed attempt draw a new radius too. The default (False) keeps the
        radius until the sphere is placed — the classic take-and-place, whose radii follow
        the law exactly. With True small spheres fill the gaps the large ones cannot, the
        fraction climbs higher, but the placed radii are biased towards small ones.

    Notes
    -----
    ``info`` of the packing gets ``volume_fraction_reached``, ``target_reached``,
    ``stop_reason`` (``"target"``, ``"max_spheres"``, ``"max_failures"``), ``attempts``,
    ``acceptance`` (spheres / attempts), ``kernel_time`` (s, in numba), ``rate`` (spheres
    per second of wall time), ``contact_tolerance``, and, for non-box domains,
    ``domain_checks``.

    Examples
    --------
    >>> import porosim
    >>> from porosim import units
    >>> box = porosim.domain("box", lengths=(0.3 * units.mm,) * 3)
    >>> radii = porosim.distribution("uniform", low=20 * units.um, high=40 * units.um)
    >>> p = porosim.packer("rsa", volume_fraction=0.2).pack(box, radii, seed=1)
    >>> bool(p.info["target_reached"]) and p.volume_fraction >= 0.2
    True
    """

    name = "rsa"

    def __init__(self, *, volume_fraction: float | None = None, max_failures: int = 10_000,
                 max_spheres: int | None = None, contact_tolerance: float | None = None,
                 allow_partial: bool = False, redraw_radius: bool = False) -> None:
        self.volume_fraction = (None if volume_fraction is None
                                else check_fraction("volume_fraction", volume_fraction))
        self.max_failures = check_int("max_failures", max_failures, minimum=1)
        self.max_spheres = (None if max_spheres is None
                            else check_int("max_spheres", max_spheres, minimum=1))
        self.contact_tolerance = (None if contact_tolerance is None else
                                  check_positive("contact_tolerance", contact_tolerance,
                                                 allow_zero=True))
        self.allow_partial = check_bool("allow_partial", allow_partial)
        self.redraw_radius = check_bool("redraw_radius", redraw_radius)

    def _pack(self, domain, radii, rng, progress):
        lo, hi = (np.asarray(b, dtype=float) for b in domain.bounds)
        lengths = hi - lo
        if not np.all(np.isfinite(lengths)) or not np.all(lengths > 0):
            raise ParameterError(f"domain={domain!r} is invalid: its bounds must be finite "
                                 "with positive side lengths")
        saturate = self.volume_fraction is None
        target_volume = math.inf if saturate else self.volume_fraction * float(domain.volume)
        shown = 1.0 if saturate else self.volume_fraction   # the progress bar's full mark
        box = type(domain) is porosim.Box
        # the base Domain.contains is "signed distance <= -r": the kernel can apply it to
        # distances computed in bulk; an overridden contains is asked per candidate
        own_contains = type(domain).contains is not porosim.Domain.contains
        r_low, r_high = (float(v) for v in radii.support)
        bar = None
        if progress:
            from tqdm.auto import tqdm
            bar = tqdm(total=shown, unit="", desc="rsa volume fraction",
                       bar_format="{l_bar}{bar}| {n:.4f}/{total:.4f} [{elapsed}]")

        def report(volume: float) -> None:
            bar.n = min(volume / float(domain.volume), shown)
            bar.refresh()

        clock = KernelClock().start()   # the rate leaves numba's compile time out
        try:
            res = run_rsa(lo, lengths, domain.periodic, lambda n: radii.sample(n, rng), rng,
                          target_volume=target_volume, max_failures=self.max_failures,
                          max_spheres=self.max_spheres, redraw_radius=self.redraw_radius,
                          r_bound=r_high if math.isfinite(r_high) else math.inf,
                          r_floor=max(r_low, 0.0),
                          contains=domain.contains if (not box and own_contains) else None,
                          signed_distance=None if box else domain.signed_distance,
                          progress=report if bar is not None else None)
        finally:
            if bar is not None:
                bar.close()
        wall = clock.stop()
        reached = res.volume / float(domain.volume)
        n = len(res.radii)
        target_reached = res.reason == "target" or (saturate and res.reason == "max_failures")
        if not target_reached and res.reason == "max_failures" and not self.allow_partial:
            if r_low == r_high:
                hint = f"; monodisperse RSA saturates near {MONODISPERSE_JAMMING}"
            elif self.redraw_radius:
                hint = ""
            else:
                hint = (f"; the sphere being tried (radius {res.last_radius:.4g} m) found no "
                        "room: RSA jams earlier for the largest spheres of a law "
                        "(redraw_radius=True lets smaller ones fill in)")
            raise PackingError(
                f"rsa could not reach volume_fraction={self.volume_fraction:g}: it reached "
                f"{reached:.4f} with {n} spheres after {res.attempts} attempts, when "
                f"max_failures={self.max_failures} consecutive attempts failed{hint}. "
                "Lower volume_fraction, raise max_failures, or pass allow_partial=True "
                "to get the partial packing.")
        mean_d = 2.0 * float(res.radii.mean()) if n else 2.0 * float(radii.mean)
        tol = 1e-9 * mean_d if self.contact_tolerance is None else self.contact_tolerance
        info = {
            "volume_fraction_target": self.volume_fraction,
            "volume_fraction_reached": reached,
            "target_reached": target_reached,
            "stop_reason": res.reason,
            "attempts": res.attempts,
            "acceptance": n / res.attempts if res.attempts else 0.0,
            "consecutive_failures": res.failures,
            "kernel_time": res.kernel_time,
            "rsa_time": wall,
            "compile_time": clock.compile_time,
            "rate": n / wall if wall > 0 else 0.0,
            "index_levels": res.levels,
            "index_rebuilds": res.rebuilds,
            "exclusion_voxels": res.voxels,
            "level_map_voxels": res.level_voxels,
            "level_map_at_attempt": res.levels_at,
            "skipped_attempts": res.skipped,
            "contact_tolerance": tol,
        }
        if not box:
            info["domain_checks"] = res.domain_checks
        return porosim.Packing(positions=res.positions.reshape(-1, 3), radii=res.radii,
                               domain=domain, info=info)

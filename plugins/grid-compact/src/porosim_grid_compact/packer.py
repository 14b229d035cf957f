"""The grid-compact packer (Zhang, He, Wang, Zhang 2022, Materials 15:4733)."""
from __future__ import annotations

import math
import time

import numpy as np

import porosim
from porosim.errors import PackingError, ParameterError
from porosim.validate import (check_bool, check_fraction, check_inside, check_int, check_positive,
                              check_real)

from ._driver import IterationCapError, compact_bed
from ._filter import radius_weights, select

#: growth of the automatic overfill factor between attempts, and the number of attempts
AUTO_OVERFILL = (1.12, 1.25, 16)


class GridCompactPacker(porosim.Packer):
    """Stochastic filling by grid placement, local compaction and filtering.

    Zhang, He, Wang, Zhang (2022), *A stochastic filling and modeling algorithm of
    non-equal diameter particles with specified probability density for porous permeable
    materials*, Materials 15:4733.

    1. Radii are drawn from the radius law (any :class:`porosim.RadiusDistribution`).
    2. Algorithm 1: ``N_w = L_w / (2 r_avg + rho)`` spheres per axis, each scaled by the
       overfill factor, are placed row by row (x), rows layer by layer (y), layers upwards
       (z), each displaced by uniform noise ``u(0, init_noise)`` per axis.
    3. Algorithm 2: in the same order every sphere moves towards the planes bounding the
       sphere before it in its row (x), the previous row within ``n_neighbor`` columns (y)
       and the previous layer within ``n_neighbor`` columns and rows (z), by a third of the
       largest of the three distances, until all three are below ``rho``.  The planes see
       only a neighbourhood, so each compacted sphere is then checked against every earlier
       sphere with a cell list; on an overlap it is moved back along the segment towards
       its initial position, which never overlaps, to the last free point (solved exactly,
       one quadratic per neighbour).  Spheres sticking out of the domain are pruned.  The
       result never has two overlapping spheres.
    4. Algorithm 3: each sphere is kept with probability ``s = alpha v^2 f / v_g``, so the
       centres follow ``density`` and the volume fraction reaches ``volume_fraction``
       (volume-exact, and corrected for the size bias of pruning; see
       :mod:`porosim_grid_compact._filter`).  Where ``s`` would exceed 1, or the target
       exceeds what the bed holds, :class:`PackingError` gives the largest achievable
       volume fraction.

    Parameters
    ----------
    volume_fraction : float in (0, 1) or None
        Target solid volume fraction alpha.  ``None`` returns the compact bed unfiltered.
    density : porosim.SpatialDensity, str or None
        Density of centres the filter realises; default uniform.  A name is passed to
        :func:`porosim.density` with no parameters.
    rho : float > 0
        Upper bound of the gap between a sphere and its neighbour planes, **as a fraction
        of the mean radius** (so the same value works at every scale); default 0.05.
    n_neighbor : int >= 0
        Half-width of the neighbourhood (in grid columns/rows/layers) of the y and z planes.
        The paper asks for a "small positive integer"; the default is 0 (the plane of the
        one sphere right behind / below), because with 1 or more the planes are maxima over
        many spheres, every layer ends up flat and the centres are layered along z (a fine
        z-histogram varies 12-15 times more than for independent points at n_neighbor >= 1,
        about 2 times at 0), which fails a KS test along z.  The exact overlap check makes
        0 safe; it is also the denser bed.
    overfill : float > 1 or None
        The paper's f_ov.  ``None`` (default) starts at 1.12 and grows by 25 % along each
        axis the grid did not overflow, up to 16 attempts; an explicit value that does not
        fill the box raises :class:`PackingError` naming a value that would.
    init_noise : float >= 0
        Amplitude of the uniform placement noise, as a fraction of the mean radius;
        default 0.1.
    max_iterations : int >= 1
        Cap on the compaction moves of one sphere (the paper's 1000); exceeding it raises
        :class:`PackingError` instead of the paper's silent quit.
    base : None, str, dict or porosim.Packer
        The bed that Algorithm 3 filters.  ``None`` (default): the paper's own
        compaction (steps 2-3 above).  Otherwise any registered packer, found through
        :func:`porosim.packer` (no plugin imports another): a name (``base="dense"``), a
        table of its name and options (``base={"name": "dense", "volume_fraction":
        0.62}``, a TOML inline table ``base = {name = "dense"}``), or a
        :class:`porosim.Packer` instance.  The base packs the whole domain with the same
        radius law and the packer's random stream; ``rho``, ``n_neighbor``, ``overfill``,
        ``init_noise`` and ``max_iterations`` then play no part.  The largest fraction a
        density reaches is the base bed's fraction over the density's peak-to-mean ratio
        ``f_max v`` (about 0.64 / 3.6 for the paper's normal density on a jammed
        ``dense`` bed).
    debias_radii : bool
        Correct the size bias that pruning at the far walls causes (too few large spheres;
        see :func:`porosim_grid_compact._filter.radius_weights`), when a likelihood-ratio
        test finds it; ``False`` is the paper's filter as printed.

    Notes
    -----
    ``info`` of the result holds ``compact_fraction`` (volume fraction of the compact bed
    before filtering, or of the base bed), ``base`` (``None`` or the base packer's name,
    parameters and wall time), ``density_peak_to_mean`` (``f_max v`` over the bed's
    centres), ``max_volume_fraction`` (the largest target the filter can reach
    with this density), the sphere counts of every stage, ``stage_times`` (s) and
    ``contact_tolerance`` (= rho in metres).

    Examples
    --------
    >>> import porosim
    >>> from porosim import units
    >>> box = porosim.domain("box", lengths=(1 * units.mm,) * 3)
    >>> radii = porosim.distribution("uniform", low=40 * units.um, high=60 * units.um)
    >>> p = porosim.packer("grid-compact", volume_fraction=0.2).pack(box, radii, seed=0)
    >>> abs(p.volume_fraction - 0.2) < 0.01
    True
    """

    name = "grid-compact"

    def __init__(self, *, volume_fraction=None, density=None, rho=0.05, n_neighbor=0,
                 overfill=None, init_noise=0.1, max_iterations=1000, base=None,
                 debias_radii=True):
        if volume_fraction is not None:
            volume_fraction = check_fraction("volume_fraction", volume_fraction)
        if density is not None:
            if isinstance(density, str):
                density = porosim.density(density)
            if not isinstance(density, porosim.SpatialDensity):
                raise ParameterError(f"density={density!r} is invalid: must be a porosim "
                                     "SpatialDensity (porosim.density(...)), a name or None")
        if density is not None and volume_fraction is None:
            raise ParameterError(f"density={density!r} needs volume_fraction: the filter that "
                                 "realises a density also sets the volume fraction")
        self.volume_fraction = volume_fraction
        self.density = density
        self.rho = check_positive("rho", rho)
        self.n_neighbor = check_int("n_neighbor", n_neighbor, minimum=0)
        if overfill is not None:
            overfill = check_real("overfill", overfill)
            if not overfill > 1:
                raise ParameterError(f"overfill={overfill!r} is invalid: must be > 1 (or None)")
        self.overfill = overfill
        self.init_noise = check_positive("init_noise", init_noise, allow_zero=True)
        self.max_iterations = check_int("max_iterations", max_iterations, minimum=1)
        self.debias_radii = check_bool("debias_radii", debias_radii)
        self.base = base
        self._base_packer = _base_packer(base)

    # ------------------------------------------------------------------------------
    def _bed(self, domain, radii, rng):
        lo, hi = (np.asarray(b, float) for b in domain.bounds)
        r_mean = float(radii.mean)
        if not (math.isfinite(r_mean) and r_mean > 0):
            raise ParameterError(f"radii={radii!r} has mean {r_mean}: must be finite and > 0")
        kw = dict(rho_abs=self.rho * r_mean, noise_abs=self.init_noise * r_mean,
                  n_neighbor=self.n_neighbor, max_iterations=self.max_iterations)
        if self.overfill is None:
            f0, grow, tries = AUTO_OVERFILL
            f = np.full(3, f0)
        else:
            f, grow, tries = np.full(3, self.overfill), 1.0, 1
        spent = {"generate": 0.0, "place": 0.0, "compact": 0.0}
        for attempt in range(tries):
            try:
                bed = compact_bed(lo, hi, domain.periodic, radii.sample, r_mean,
                                  overfill=f, rng=rng, **kw)
            except IterationCapError as exc:
                raise PackingError(str(exc)) from None
            for k in spent:                      # stage times include failed attempts
                spent[k] += bed.times[k]
            if all(bed.filled):
                bed.times = spent
                bed.attempts = attempt + 1
                return bed, f
            # grow only along the axes the grid did not overflow
            f = np.where(bed.filled, f, f * grow)
        short = [a for a, ok in zip("xyz", bed.filled) if not ok]
        if self.overfill is None:
            raise PackingError(f"the grid did not overflow the box along {', '.join(short)} "
                               f"even with overfill={np.round(f / grow, 3).tolist()}; pass a "
                               "larger overfill")
        raise PackingError(
            f"overfill={self.overfill} is too small: the compacted grid {bed.shape} does not "
            f"fill the domain along {', '.join(short)} (spheres of the last slab are inside); "
            f"use overfill >= {self.overfill * 1.2:.3g} or overfill=None (automatic)")

    def _pack(self, domain, radii, rng, progress):
        bar = None
        if progress:
            from tqdm.auto import tqdm
            bar = tqdm(total=3, desc="grid-compact", unit="stage")
            bar.set_postfix_str("place + compact")
        try:
            return self._stages(domain, radii, rng, bar)
        finally:
            if bar is not None:
                bar.close()

    def _stages(self, domain, radii, rng, bar):
        if self._base_packer is not None:
            return self._stages_on_base(domain, radii, rng, bar)
        bed, f_ov = self._bed(domain, radii, rng)
        if bar is not None:
            bar.update()
            bar.set_postfix_str(f"prune ({bed.n_generated:,} generated)")
        t1 = time.perf_counter()
        pos, rad = bed.positions, bed.radii
        inside = domain.contains(pos, rad) if len(rad) else np.zeros(0, bool)
        n_domain_pruned = int(len(rad) - np.count_nonzero(inside))
        pos, rad = pos[inside], rad[inside]
        volume = float(domain.volume)
        vols = 4.0 / 3.0 * np.pi * rad ** 3
        v_g = float(vols.sum())
        compact_fraction = v_g / volume
        t2 = time.perf_counter()
        if bar is not None:
            bar.update()
            bar.set_postfix_str(f"filter ({len(rad):,} in the compact bed)")
        info = {
            "compact_fraction": compact_fraction,
            "compact_count": int(len(rad)),
            "generated_count": int(bed.n_generated),
            "grid_shape": [int(s) for s in bed.shape],
            "overfill_used": [float(v) for v in f_ov],
            "overfill_attempts": int(bed.attempts),
            "pruned_count": int(bed.n_pruned + n_domain_pruned),
            "moved_back_count": int(bed.n_moved_back),
            "deleted_count": int(bed.n_deleted),
            "compaction_moves": int(bed.moves),
            "rho_m": float(self.rho * radii.mean),
            "contact_tolerance": float(self.rho * radii.mean),
            "base": None,
        }
        times = {"generate": bed.times["generate"], "place": bed.times["place"],
                 "compact": bed.times["compact"], "prune": t2 - t1}
        return self._finish(domain, radii, pos, rad, vols, v_g, volume, rng, info, times, bar)

    def _stages_on_base(self, domain, radii, rng, bar):
        """Algorithm 3 on the bed of the ``base`` packer instead of the own compaction."""
        base = self._base_packer
        if bar is not None:
            bar.set_postfix_str(f"base bed ({base.name})")
        t0 = time.perf_counter()
        bed = base.pack(domain, radii, seed=rng)
        t1 = time.perf_counter()
        if bar is not None:
            bar.update(2)
            bar.set_postfix_str(f"filter ({len(bed):,} in the {base.name} bed)")
        pos = np.asarray(bed.positions, float)
        rad = np.asarray(bed.radii, float)
        volume = float(domain.volume)
        vols = 4.0 / 3.0 * np.pi * rad ** 3
        v_g = float(vols.sum())
        info = {
            "compact_fraction": v_g / volume,
            "compact_count": int(len(rad)),
            "base": {"packer": base.name, "parameters": base.describe_params(),
                     "wall_time": t1 - t0},
        }
        tol = bed.info.get("contact_tolerance")
        if tol is not None:
            info["contact_tolerance"] = float(tol)
        times = {"base": t1 - t0}
        return self._finish(domain, radii, pos, rad, vols, v_g, volume, rng, info, times, bar)

    def _finish(self, domain, radii, pos, rad, vols, v_g, volume, rng, info, times, bar):
        t2 = time.perf_counter()
        if self.volume_fraction is None:
            if len(rad) == 0:
                lo, hi = domain.bounds
                raise PackingError(
                    f"grid-compact (volume_fraction=None: as dense as compaction gives) reached "
                    f"volume fraction 0 with 0 spheres: no sphere of the law (mean radius "
                    f"{float(radii.mean):.4g} m) fits wholly inside {domain!r} (bounding box "
                    f"{(np.asarray(hi) - np.asarray(lo)).tolist()} m); use a larger domain or "
                    "smaller radii")
            mask = np.ones(len(rad), bool)
            info.update(max_volume_fraction=info["compact_fraction"],
                        radius_bias_beta=[0.0, 0.0], filter_scale=1.0, saturated_count=0)
        else:
            mask = self._filter(domain, radii, pos, rad, vols, v_g, volume, rng, info)
        times["filter"] = time.perf_counter() - t2
        if bar is not None:
            bar.update()
        info["stage_times"] = times
        info["volume_fraction_target"] = self.volume_fraction
        return check_inside(porosim.Packing(positions=pos[mask], radii=rad[mask], domain=domain,
                                            info=info), self.name)

    def _filter(self, domain, radii, pos, rad, vols, v_g, volume, rng, info):
        alpha = self.volume_fraction
        if v_g <= 0:
            raise PackingError(f"volume_fraction={alpha} is not achievable: the compact bed "
                               "holds no sphere (the domain is smaller than a sphere); "
                               "largest achievable volume_fraction = 0")
        density = self.density if self.density is not None else porosim.density("uniform")
        pdf = density.normalized(domain)
        f = np.asarray(pdf(pos), float)
        s = alpha * volume ** 2 * f / v_g
        peak = float(f.max()) * volume if len(f) else 0.0
        info["density_peak_to_mean"] = peak
        bed_name = ("compact bed" if self._base_packer is None
                    else f"{self._base_packer.name} base bed")
        limit = (f"the {bed_name}'s fraction {info['compact_fraction']:.4f} over the "
                 f"density's peak-to-mean ratio f_max v = {peak:.3g} at the bed's centres "
                 f"gives {info['compact_fraction'] / peak if peak > 0 else 0.0:.4g}")
        if self.debias_radii:
            u = np.clip(np.asarray(radii.cdf(rad), float), 0.0, 1.0)
            w, beta = radius_weights(u, weights=f)
            beta = [float(b) for b in beta]
        else:
            w, beta = np.ones(len(rad)), [0.0, 0.0]
        prob = s * w
        p_max = float(prob.max()) if len(prob) else 0.0
        alpha_max = alpha / p_max if p_max > 0 else 0.0
        info["max_volume_fraction"] = alpha_max
        info["radius_bias_beta"] = beta
        s_max = float(s.max()) if len(s) else 0.0
        info["max_volume_fraction_without_debias"] = alpha / s_max if s_max > 0 else 0.0
        if p_max > 1.0 + 1e-12:
            where = pos[int(np.argmax(prob))]
            hint = ""
            if self.debias_radii and s_max < p_max * 0.98:
                hint = (f" (radius de-biasing raises the keep probability of the largest "
                        f"spheres by up to {p_max / s_max:.2f}x; without it, debias_radii="
                        f"False, the largest achievable is "
                        f"{info['max_volume_fraction_without_debias']:.4g}, with too few "
                        "large radii)")
            remedy = ("a smaller rho or n_neighbor gives a denser compact bed"
                      if self._base_packer is None else
                      "a denser base bed or a flatter density reaches more")
            raise PackingError(
                f"volume_fraction={alpha} with density {density!r} is not achievable: the "
                f"keep probability s = alpha v^2 f / v_g reaches {p_max:.3g} > 1 near "
                f"{np.array2string(where, precision=4)} m (the density asks for more than the "
                f"{bed_name} holds there: {limit}); "
                f"largest achievable volume_fraction = {alpha_max:.4g}{hint}; {remedy}")
        mask, c = select(prob, vols, alpha * volume, rng)
        if not np.isfinite(c):
            reach = float(vols[prob > 0].sum()) / volume
            raise PackingError(
                f"volume_fraction={alpha} is not achievable with density {density!r}: keeping "
                f"every sphere of the {bed_name} the filter may keep gives {reach:.4g}; "
                f"largest achievable "
                f"volume_fraction = {min(reach, alpha_max):.4g}")
        info["filter_scale"] = c
        # spheres whose scaled keep probability c * s reached 1 (kept for sure): there the
        # density is met only as far as the bed allows; zero unless alpha is near the maximum
        info["saturated_count"] = int(np.count_nonzero(c * prob >= 1.0))
        return mask


def _base_packer(base):
    """The packer named by ``base`` (see :class:`GridCompactPacker`), or ``None``."""
    if base is None or isinstance(base, porosim.Packer):
        return base
    if isinstance(base, str):
        return porosim.packer(base)
    if isinstance(base, dict):
        options = dict(base)
        name = options.pop("name", None)
        if not isinstance(name, str):
            raise ParameterError(f"base={base!r} is invalid: a table of a base packer needs "
                                 "its registered name under 'name', e.g. {'name': 'dense', "
                                 "'volume_fraction': 0.62}")
        return porosim.packer(name, **options)
    raise ParameterError(f"base={base!r} is invalid: must be None (the own compaction), a "
                         "registered packer name, a table {'name': ..., options} or a "
                         "porosim.Packer")

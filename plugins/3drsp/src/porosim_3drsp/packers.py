"""The packers ``3drsp-method1`` and ``3drsp-method2``."""

from __future__ import annotations

import math
import time

import numpy as np
import porosim
from porosim import Box, Packer, Packing
from porosim.validate import check_bool, check_fraction, check_int
from porosim.errors import PackingError, ParameterError

from ._engine import TINY
from ._stages import contact_tolerance, fill_method1, fill_method2
from ._tiling import reflect, translate

def _check_bricks(bricks):
    try:
        b = tuple(bricks)
    except TypeError:
        b = ()
    if len(b) != 3:
        raise ParameterError(f"bricks={bricks!r} is invalid: must be three integers >= 1")
    return tuple(check_int(f"bricks[{a}]", v, minimum=1) for a, v in enumerate(b))


def face_lists(positions, radii, domain, tolerance):
    """Boolean arrays ``face_<name>``: spheres whose gap to the face is <= tolerance (m).

    On a periodic axis the min and max planes are one plane (images), measured with the
    minimum image, so both lists hold the spheres cut by or touching it.
    """
    out = {}
    lo, hi = domain.bounds
    per = domain.periodic
    for name in domain.faces:
        if name[:1] in "xyz" and name[1:] in ("min", "max") and per["xyz".index(name[0])]:
            a = "xyz".index(name[0])
            L = hi[a] - lo[a]
            t = np.mod(positions[:, a] - lo[a], L)
            d = np.minimum(t, L - t)
        else:
            d = domain.face_distance(name, positions)
        out[f"face_{name}"] = (d - radii) <= tolerance
    return out


def radius_ks(radii, law):
    """Kolmogorov-Smirnov distance between placed radii and the law's cdf."""
    from scipy import stats
    if len(radii) == 0:
        return float("nan")
    return float(stats.kstest(radii, law.cdf).statistic)


class _Base(Packer):
    """Shared parameters (the paper's names in brackets; lengths in mean radii r̄).

    Parameters
    ----------
    face_goal : float in (0, 1]
        [FaceGoal] fraction of each face's area covered by (projections of) spheres in
        contact with it; face filling stops there or when no further sphere fits.
    body_goal : float in (0, 1]
        [BodyGoal] fraction of the unit brick's volume filled by spheres.
    contact : float in [0, 1]
        [SphereContactParameter, epsilon] two spheres whose surface gap is <= contact * r̄
        are in contact (and a sphere within it of a face is on that face); 0 means
        tangent (gap <= 1e-9 r̄).
    parent : float in [0, 1]
        [ParentParameter, delta] spheres (and walls) within parent * r̄ of a front sphere
        are its potential parents.
    bricks : three integers >= 1
        [BrickNumbers] unit bricks along x, y, z; the unit brick is the domain divided by
        them.
    correct_bias : bool
        False: a radius that fits nowhere is discarded (the paper; biases towards small
        radii). True: it is deferred and retried first, and a stage ends once
        ``max_deferred`` radii wait, so the placed radii are the drawn ones minus at most
        ``max_deferred`` per stage.
    max_failures : int >= 1
        A stage ends when this many radii in a row fit nowhere ("no further sphere fits").
    max_deferred : int >= 1
        See ``correct_bias``.
    """

    def __init__(self, *, face_goal=0.8, body_goal=0.55, contact=0.2, parent=0.5,
                 bricks=(1, 1, 1), correct_bias=False, max_failures=10, max_deferred=20):
        self.face_goal = check_fraction("face_goal", face_goal, low=0.0, high=1.0, inclusive=True)
        if self.face_goal == 0:
            raise ParameterError("face_goal=0 is invalid: must be in (0, 1]")
        self.body_goal = check_fraction("body_goal", body_goal, low=0.0, high=1.0, inclusive=True)
        if self.body_goal == 0:
            raise ParameterError("body_goal=0 is invalid: must be in (0, 1]")
        self.contact = check_fraction("contact", contact, inclusive=True)
        self.parent = check_fraction("parent", parent, inclusive=True)
        self.bricks = _check_bricks(bricks)
        self.correct_bias = check_bool("correct_bias", correct_bias)
        self.max_failures = check_int("max_failures", max_failures, minimum=1)
        self.max_deferred = check_int("max_deferred", max_deferred, minimum=1)

    def _kw(self):
        return dict(face_goal=self.face_goal, body_goal=self.body_goal, contact=self.contact,
                    parent=self.parent, max_failures=self.max_failures,
                    correct_bias=self.correct_bias, max_deferred=self.max_deferred)

    def _info(self, law, unit_n, report, unit_radii, unit_volume, t_fill, t_tile):
        rbar = float(law.mean)
        stages = report["stages"]
        discarded = sum(v["discarded"] for v in stages.values() if isinstance(v, dict))
        deferred = sum(v["deferred"] for v in stages.values() if isinstance(v, dict))
        return {
            "unit_brick_spheres": int(unit_n),
            "bricks": list(self.bricks),
            "mean_radius": rbar,
            "contact_tolerance": contact_tolerance(self.contact, rbar),
            "overlap_tolerance": TINY * rbar,
            "unit_brick_fraction": float(np.sum(4 / 3 * math.pi * unit_radii ** 3) / unit_volume),
            "face_coverage": {k: float(v) for k, v in report["face_coverage"].items()},
            "stages": {k: (dict(v) if isinstance(v, dict) else int(v)) for k, v in stages.items()},
            "radii_drawn": int(report["radii_drawn"]),
            "radii_discarded": int(discarded),
            "radii_deferred": int(deferred),
            "radius_ks": radius_ks(unit_radii, law),
            "attempts": int(report["attempts"]),
            "stage_times": {"fill": t_fill, "tile": t_tile},
        }


class Method1Packer(_Base):
    """3DRSP Method 1: fill a walled unit brick, build the domain by reflections.

    Corners get a mean-radius sphere each, edges are filled with touching random spheres
    (each tangent to the previous one and the two walls), then each face (tangent to the
    face and two parents), then the volume (tangent to three parents, walls counting as
    parents). Bricks are mirrored about their faces to make the domain, so contacts across
    brick faces are real contacts. Works on any domain: on a
    :class:`~porosim.Box` (any ``bricks``), on a domain with spherical ``cavities`` (the
    ``hemisphere`` domain: the cavities are curved faces, filled like the planar ones),
    and on any other :class:`~porosim.Domain` through its signed distance (``bricks``
    must then be (1, 1, 1)). See ``docs/plugins/3drsp.md``.
    """

    name = "3drsp-method1"

    def _pack(self, domain, radii, rng, progress):
        if any(domain.periodic):
            raise ParameterError(f"domain={domain!r} is invalid for 3drsp-method1: it fills walled "
                                 "domains; use 3drsp-method2 for periodic cells")
        lo, hi = domain.bounds
        bricks = np.array(self.bricks)
        is_box = type(domain) is Box
        if not is_box and np.any(bricks != 1):
            raise ParameterError(f"bricks={self.bricks!r} is invalid for a {type(domain).__name__} "
                                 "domain: only a Box can be tiled; use (1, 1, 1)")
        unit = (hi - lo) / bricks
        rbar = float(radii.mean)
        if np.any(unit < 2 * rbar * (1 + 1e-9)):
            raise ParameterError(f"bricks={self.bricks!r} is invalid: the unit brick {unit.tolist()} m "
                                 f"must be at least one mean diameter ({2 * rbar!r} m) along each side")
        obstacles = []
        face_areas = None
        inside = None
        faces_present = None
        volume = float(np.prod(unit))
        if not is_box:
            volume = domain.volume
            faces_present = set(domain.faces)
            cav = getattr(domain, "cavities", None)
            if cav is not None:
                obstacles = [[*c, r] for c, r in cav]
                faces_present |= {f"hemisphere{k}" for k in range(len(obstacles))}
            if hasattr(domain, "face_area"):
                face_areas = {f: domain.face_area(f) for f in domain.faces}
            if type(domain).__name__ != "Hemisphere" or cav is None:
                inside = domain.contains
        t0 = time.perf_counter()
        pos, rad, stage, report = fill_method1(
            lo, lo + unit, radii, rng, obstacles=obstacles, face_areas=face_areas,
            inside=inside, volume=volume, faces_present=faces_present,
            domain=None if is_box else domain, **self._kw())
        t1 = time.perf_counter()
        if len(rad) == 0:
            raise PackingError("3drsp-method1 placed no sphere: the domain is too small for the radii")
        if is_box:
            allpos, brick = reflect(pos - lo, unit, self.bricks)
            allpos = allpos + lo
        else:
            allpos, brick = pos, np.zeros((len(pos), 3), np.int64)
        n_tot = len(allpos)
        allrad = np.tile(rad, n_tot // len(rad))
        arrays = {"brick": brick.astype(np.int64),
                  "stage": np.tile(stage, n_tot // len(rad))}
        arrays.update(face_lists(allpos, allrad, domain, contact_tolerance(self.contact, rbar)))
        t2 = time.perf_counter()
        info = self._info(radii, len(rad), report, rad, volume, t1 - t0, t2 - t1)
        return Packing(allpos, allrad, domain, info=info, arrays=arrays)


class Method2Packer(_Base):
    """3DRSP Method 2: a periodic unit brick, copied to make the domain.

    A mean-radius sphere is centred on the corner, one edge per direction is filled with
    touching spheres centred on it (its periodic images are the three parallel edges), the
    xy, yz and xz faces with spheres centred on them (their images are the opposite faces),
    then the volume. Every check uses periodic images, so copies of the brick meet
    seamlessly; each sphere is stored once, with its centre in ``[lo, hi)``, and the
    returned domain is the given box made periodic on all three axes (a periodic cell for
    the flow solver). See ``docs/plugins/3drsp.md``.
    """

    name = "3drsp-method2"

    def __init__(self, *, face_goal=1.0, body_goal=0.9, contact=0.1, parent=0.5,
                 bricks=(1, 1, 1), correct_bias=False, max_failures=10, max_deferred=20):
        super().__init__(face_goal=face_goal, body_goal=body_goal, contact=contact,
                         parent=parent, bricks=bricks, correct_bias=correct_bias,
                         max_failures=max_failures, max_deferred=max_deferred)

    def _pack(self, domain, radii, rng, progress):
        if not isinstance(domain, Box):
            raise ParameterError(f"domain={domain!r} is invalid for 3drsp-method2: it needs a "
                                 "porosim Box (use 3drsp-method1 for other domains)")
        lo, hi = domain.bounds
        unit = (hi - lo) / np.array(self.bricks)
        rbar = float(radii.mean)
        if np.any(unit < 2 * rbar * (1 + 1e-9)):
            raise ParameterError(f"bricks={self.bricks!r} is invalid: the unit brick {unit.tolist()} m "
                                 f"must be at least one mean diameter ({2 * rbar!r} m) along each side")
        t0 = time.perf_counter()
        pos, rad, stage, report = fill_method2(unit, radii, rng, **self._kw())
        t1 = time.perf_counter()
        allpos, brick = translate(pos, unit, self.bricks)
        allpos = allpos + lo
        cell = Box(lengths=hi - lo, origin=lo, periodic=(True, True, True))
        allpos = cell.wrap(allpos)
        n_tot = len(allpos)
        allrad = np.tile(rad, n_tot // len(rad))
        arrays = {"brick": brick.astype(np.int64), "stage": np.tile(stage, n_tot // len(rad))}
        arrays.update(face_lists(allpos, allrad, cell, contact_tolerance(self.contact, rbar)))
        t2 = time.perf_counter()
        info = self._info(radii, len(rad), report, rad, float(np.prod(unit)), t1 - t0, t2 - t1)
        return Packing(allpos, allrad, cell, info=info, arrays=arrays)

"""The packers ``3drsp-method1`` and ``3drsp-method2``."""

from __future__ import annotations

import math
import time
import warnings

import numpy as np
from porosim import Box, Packer, Packing
from porosim.validate import check_bool, check_fraction, check_inside, check_int
from porosim.errors import PackingError, ParameterError

from ._driver import TINY
from ._stages import contact_tolerance, fill_method1, fill_method2
from ._tiling import reflect, translate


def _unit_brick(name, domain, bricks, rbar):
    """The unit brick's sides (m): the domain's bounds over ``bricks``; refused when a side
    is under one mean diameter ``2 rbar``, naming the domain when no tiling was asked for."""
    lo, hi = domain.bounds
    unit = (hi - lo) / np.array(bricks)
    if np.any(unit < 2 * rbar * (1 + 1e-9)):
        if tuple(bricks) == (1, 1, 1):      # no tiling asked for: the domain itself is too small
            raise ParameterError(f"domain={domain!r} is too small for {name}: each side must be "
                                 f"at least one mean diameter ({2 * rbar!r} m)")
        raise ParameterError(f"bricks={tuple(bricks)!r} is invalid: the unit brick {unit.tolist()} m "
                             f"must be at least one mean diameter ({2 * rbar!r} m) along each side")
    return unit

class PartialPackingWarning(UserWarning):
    """Issued when a 3drsp packer returns a packing short of its ``body_goal``
    (``allow_partial=None``); the message gives the fraction reached."""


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
    """Kolmogorov-Smirnov distance between placed radii and the law's cdf: the statistic
    of ``scipy.stats.kstest`` (two-sided), computed as scipy does, without its p-value
    (which cost more than a small packing)."""
    if len(radii) == 0:
        return float("nan")
    x = np.sort(np.asarray(radii, float))
    u = np.asarray(law.cdf(x), float)
    n = len(x)
    d_plus = (np.arange(1.0, n + 1) / n - u).max()
    d_minus = (u - np.arange(0.0, n) / n).max()
    return float(max(d_plus, d_minus))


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
    allow_partial : bool or None
        What happens when the volume stage ends before ``body_goal`` (no further sphere
        fits; ``info["target_reached"]`` is then False): False raises
        :class:`~porosim.errors.PackingError` with the fraction reached (as ``rsa``
        does), True returns the packing reached, None (Method 1's default) returns it
        with a :class:`PartialPackingWarning` that says the fraction reached. Method 1's
        default goal (0.55) is at its saturation: bricks under about 20 r̄ stop short of
        it by up to 0.03 half the time. Method 2's default is True, since its usual
        ``body_goal`` (the paper's 0.9) is a cap above what a periodic brick jams at:
        "fill until no further sphere fits".
    """

    def __init__(self, *, face_goal=0.8, body_goal=0.55, contact=0.2, parent=0.5,
                 bricks=(1, 1, 1), correct_bias=False, max_failures=10, max_deferred=20,
                 allow_partial=None):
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
        self.allow_partial = None if allow_partial is None else check_bool("allow_partial",
                                                                           allow_partial)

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
            "target_reached": stages["volume"]["stop"] == "goal",
        }

    def _check_goal(self, report, unit_radii, unit_volume):
        """PackingError with the fraction reached when the volume stage stopped short of
        ``body_goal`` (unless ``allow_partial``)."""
        vol = report["stages"]["volume"]
        if vol["stop"] == "goal" or self.allow_partial:
            return
        reached = float(np.sum(4 / 3 * math.pi * unit_radii ** 3) / unit_volume)
        msg = (f"{self.name} could not reach body_goal={self.body_goal:g}: the volume stage "
               f"stopped ({vol['stop']}) at a solid fraction of {reached:.4f} with "
               f"{len(unit_radii)} spheres in the unit brick after {report['attempts']} "
               "attempts. Lower body_goal or raise max_failures; allow_partial=True returns the "
               "partial packing silently, allow_partial=False raises")
        if self.allow_partial is None:
            warnings.warn(msg, PartialPackingWarning, stacklevel=4)
            return
        raise PackingError(msg)


class Method1Packer(_Base):
    """3DRSP Method 1: fill a walled unit brick, build the domain by reflections.

    Corners get a mean-radius sphere each, edges are filled with touching random spheres
    (each tangent to the previous one and the two walls), then each face (tangent to the
    face and two parents), then the volume (tangent to three parents, walls counting as
    parents). Bricks are mirrored about their faces to make the domain, so contacts across
    brick faces are real contacts. Works on any domain through the capabilities the
    :class:`~porosim.Domain` ABC declares: a domain that ``fills_bounds`` (a
    :class:`~porosim.Box`) is tiled (any ``bricks``); a domain's ``cavities`` are exact
    obstacles whose surfaces are filled like the planar faces (the ``hemisphere``
    domain, which is ``bounds_minus_cavities``); any other domain is filled through
    ``contains`` and its curved faces through ``signed_distance`` (``bricks`` must then be
    (1, 1, 1)). See ``docs/plugins/3drsp.md``.
    """

    name = "3drsp-method1"

    def _pack(self, domain, radii, rng, progress):
        if any(domain.periodic):
            raise ParameterError(f"domain={domain!r} is invalid for 3drsp-method1: it fills walled "
                                 "domains; use 3drsp-method2 for periodic cells")
        lo, hi = domain.bounds
        bricks = np.array(self.bricks)
        # a domain that is its whole bounding box is a unit brick tiled by reflections
        tiled = domain.fills_bounds and not domain.cavities
        if not tiled and np.any(bricks != 1):
            raise ParameterError(f"bricks={self.bricks!r} is invalid for a {type(domain).__name__} "
                                 "domain: only a domain that fills its bounding box (a Box) can "
                                 "be tiled; use (1, 1, 1)")
        rbar = float(radii.mean)
        unit = _unit_brick(self.name, domain, self.bricks, rbar)
        obstacles, obstacle_faces = [], []
        face_areas = None
        inside = None
        faces_present = None
        volume = float(np.prod(unit))
        if not tiled:
            # the declared Domain capabilities: cavities are exact obstacles, the other
            # faces are planes of the box or curved (found through the signed distance)
            volume = domain.volume
            faces_present = set(domain.plane_faces) | {c.face for c in domain.cavities}
            obstacles = [[*c.centre, c.radius] for c in domain.cavities]
            obstacle_faces = [c.face for c in domain.cavities]
            face_areas = {f: domain.face_area(f) for f in domain.faces}
            if not domain.bounds_minus_cavities:
                inside = domain.contains
        t0 = time.perf_counter()
        pos, rad, stage, report = fill_method1(
            lo, lo + unit, radii, rng, obstacles=obstacles, obstacle_faces=obstacle_faces,
            face_areas=face_areas,
            inside=inside, volume=volume, faces_present=faces_present,
            domain=None if tiled else domain, **self._kw())
        t1 = time.perf_counter()
        if len(rad) == 0:
            raise PackingError("3drsp-method1 placed no sphere: the domain is too small for the radii")
        self._check_goal(report, rad, volume)
        if tiled:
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
        return check_inside(Packing(allpos, allrad, domain, info=info, arrays=arrays), self.name)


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
                 bricks=(1, 1, 1), correct_bias=False, max_failures=10, max_deferred=20,
                 allow_partial=True):
        super().__init__(face_goal=face_goal, body_goal=body_goal, contact=contact,
                         parent=parent, bricks=bricks, correct_bias=correct_bias,
                         max_failures=max_failures, max_deferred=max_deferred,
                         allow_partial=allow_partial)

    def _pack(self, domain, radii, rng, progress):
        if not (domain.fills_bounds and not domain.cavities):
            raise ParameterError(f"domain={domain!r} is invalid for 3drsp-method2: it needs a "
                                 "domain that fills its bounding box, a porosim Box (use "
                                 "3drsp-method1 for other domains)")
        lo, hi = domain.bounds
        rbar = float(radii.mean)
        unit = _unit_brick(self.name, domain, self.bricks, rbar)
        t0 = time.perf_counter()
        pos, rad, stage, report = fill_method2(unit, radii, rng, **self._kw())
        t1 = time.perf_counter()
        self._check_goal(report, rad, float(np.prod(unit)))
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
        return check_inside(Packing(allpos, allrad, cell, info=info, arrays=arrays), self.name)

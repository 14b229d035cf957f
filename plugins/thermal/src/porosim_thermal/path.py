"""Laser beam paths: a polyline scanned at constant speed, with the beam on or off per segment.

All lengths in metres, times in seconds, speeds in m/s. The beam moves in the x-y plane
(it shines straight down the -z axis).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree

from porosim.errors import ParameterError


__all__ = ["LaserPath", "raster", "exposure_intervals"]


class LaserPath:
    """A beam path made of straight segments, each travelled at constant speed.

    Parameters
    ----------
    points : (M, 2) array_like
        Vertices of the polyline (m). Only x and y are used (an (M, 3) array is accepted).
    speed : float
        Scan speed (m/s) on the segments where the beam is on.
    start_time : float
        Time (s) at which the beam is at ``points[0]``.
    on : sequence of bool, optional
        Beam on (True) or off (False) on each of the M - 1 segments; default all on.
    jump_speed : float, optional
        Speed (m/s) on the segments where the beam is off; default ``speed``.

    Examples
    --------
    >>> p = LaserPath([[0, 0], [1e-3, 0]], speed=1.0)
    >>> p.end_time
    0.001
    >>> p.position([0.0005]).tolist()
    [[0.0005, 0.0]]
    """

    def __init__(self, points, speed: float, *, start_time: float = 0.0, on=None,
                 jump_speed: float | None = None):
        try:
            pts = None if isinstance(points, (str, bytes)) else np.asarray(points, dtype=float)
        except (TypeError, ValueError):
            pts = None
        if pts is None or pts.ndim != 2 or pts.shape[1] not in (2, 3) or len(pts) < 2:
            shape = "not numeric" if pts is None else f"shape {pts.shape}"
            raise ParameterError(f"points={points!r} is invalid ({shape}): must be an (M, 2) array "
                                 "of numbers (m) with M >= 2")
        if not np.all(np.isfinite(pts)):
            raise ParameterError("points is invalid: must be finite")
        pts = pts[:, :2]
        speed = _positive("speed", speed)
        jump = speed if jump_speed is None else _positive("jump_speed", jump_speed)
        start_time = _finite("start_time", start_time)
        if start_time < 0:
            raise ParameterError(f"start_time={start_time!r} is invalid: must be >= 0")
        nseg = len(pts) - 1
        if on is None:
            on_arr = np.ones(nseg, dtype=bool)
        else:
            on_arr = np.asarray(on).reshape(-1)
            if on_arr.dtype != bool:
                raise ParameterError(f"on={on!r} is invalid: must be a sequence of True/False, one "
                                     f"per segment ({nseg})")
            if len(on_arr) != nseg:
                raise ParameterError(f"on has {len(on_arr)} entries: must have one per segment ({nseg})")
        lengths = np.linalg.norm(pts[1:] - pts[:-1], axis=1)
        dur = lengths / np.where(on_arr, speed, jump)
        t = start_time + np.concatenate([[0.0], np.cumsum(dur)])
        self._init(pts[:-1], pts[1:], t[:-1], t[1:], on_arr)
        self.points = pts
        self.speed = speed
        self.jump_speed = jump_speed
        self.start_time = start_time
        self.on = on_arr

    def _init(self, p0, p1, t0, t1, on):
        self.p0 = np.asarray(p0, float)
        self.p1 = np.asarray(p1, float)
        self.t0 = np.asarray(t0, float)
        self.t1 = np.asarray(t1, float)
        self.seg_on = np.asarray(on, bool)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def spot(cls, point, duration: float, *, start_time: float = 0.0) -> "LaserPath":
        """A beam that stays at ``point`` (m) for ``duration`` (s) from ``start_time``."""
        duration = _positive("duration", duration)
        p = _xy("point", point)
        start_time = _finite("start_time", start_time)
        if start_time < 0:
            raise ParameterError(f"start_time={start_time!r} is invalid: must be >= 0")
        self = cls.__new__(cls)
        self._init(p[None], p[None], [start_time], [start_time + duration], [True])
        self.points = np.vstack([p, p])
        self.speed = 0.0
        self.jump_speed = None
        self.start_time = start_time
        self.on = np.array([True])
        self._spot_duration = duration
        return self

    @classmethod
    def from_dict(cls, d: dict) -> "LaserPath":
        """Build from :meth:`as_dict` output, or from ``{"raster": {...keywords of raster}}``
        or ``{"spot": {"point": (x, y), "duration": s}}``.

        Keys are checked first: a missing or unknown one raises ParameterError naming the
        table and listing the keys it takes.
        """
        if not isinstance(d, dict):
            raise ParameterError(f"path={d!r} is invalid: must be a dict")
        d = dict(d)
        d.pop("@class", None)
        d.pop("@module", None)
        if "raster" in d:
            _keys("path", d, required=("raster",), optional=())
            args = _table("path.raster", d["raster"], required=_RASTER_REQUIRED,
                          optional=_RASTER_OPTIONAL)
            return raster(**args)
        if "spot" in d:
            _keys("path", d, required=("spot",), optional=())
            s = _table("path.spot", d["spot"], required=("point", "duration"),
                       optional=("start_time",))
            return cls.spot(s["point"], s["duration"], start_time=s.get("start_time", 0.0))
        _keys("path", d, required=("points", "speed"), optional=("start_time", "on", "jump_speed"),
              forms=' (or a {"raster": {...}} or {"spot": {...}} table)')
        return cls(d["points"], d["speed"], start_time=d.get("start_time", 0.0), on=d.get("on"),
                   jump_speed=d.get("jump_speed"))

    @classmethod
    def coerce(cls, value, speed: float | None = None) -> "LaserPath":
        """Accept a LaserPath, a dict (see :meth:`from_dict`) or a sequence of (x, y) points (m).

        Anything else (a string, a number, a ragged list ...) raises ParameterError naming
        ``path`` and the accepted forms.
        """
        if isinstance(value, LaserPath):
            return value
        if isinstance(value, dict):
            return cls.from_dict(value)
        if speed is None:
            raise ParameterError("scan_speed is required when path is a list of points")
        must = ("must be a LaserPath, a dict (LaserPath.as_dict() output, {'raster': {...}} or "
                "{'spot': {...}}), a sequence of (x, y) points in m, or None")
        if isinstance(value, (str, bytes)) or np.ndim(value) == 0:
            raise ParameterError(f"path={value!r} is invalid: {must}")
        try:
            pts = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(f"path={value!r} is invalid: {must}") from None
        if pts.ndim != 2 or pts.shape[1] not in (2, 3) or len(pts) < 2:
            raise ParameterError(f"path={value!r} is invalid: a sequence of points must have shape "
                                 f"(M, 2) with M >= 2, got shape {pts.shape}")
        return cls(pts, speed)

    def as_dict(self) -> dict:
        if getattr(self, "_spot_duration", None) is not None:
            return {"spot": {"point": self.points[0].tolist(), "duration": self._spot_duration,
                             "start_time": self.start_time}}
        return {"@module": "porosim_thermal.path", "@class": "LaserPath",
                "points": self.points.tolist(), "speed": self.speed, "start_time": self.start_time,
                "on": self.on.tolist(), "jump_speed": self.jump_speed}

    # ------------------------------------------------------------------ queries
    @property
    def end_time(self) -> float:
        """Time (s) at which the path ends."""
        return float(self.t1[-1])

    @property
    def on_length(self) -> float:
        """Length (m) scanned with the beam on."""
        return float(np.sum(np.linalg.norm(self.p1 - self.p0, axis=1)[self.seg_on]))

    def events(self) -> np.ndarray:
        """Sorted times (s) at which the beam switches on or off."""
        ev = []
        state = False
        for t0, t1, on in zip(self.t0, self.t1, self.seg_on):
            if t1 <= t0:
                continue
            if on and not state:
                ev.append(t0)
            if not on and state:
                ev.append(t0)
            state = bool(on)
        if state:
            ev.append(self.t1[-1])
        return np.unique(np.asarray(ev, float))

    def position(self, t) -> np.ndarray:
        """Beam centre (x, y) in m at times ``t`` (clamped to the path's ends)."""
        t = np.atleast_1d(np.asarray(t, float))
        k = np.clip(np.searchsorted(self.t1, t, side="left"), 0, len(self.t0) - 1)
        span = self.t1[k] - self.t0[k]
        w = np.where(span > 0, np.clip((t - self.t0[k]) / np.where(span > 0, span, 1.0), 0, 1), 0.0)
        return self.p0[k] + w[:, None] * (self.p1[k] - self.p0[k])

    def is_on(self, t) -> np.ndarray:
        """True where the beam is on at times ``t``."""
        t = np.atleast_1d(np.asarray(t, float))
        out = np.zeros(t.shape, bool)
        for t0, t1, on in zip(self.t0, self.t1, self.seg_on):
            if on:
                out |= (t >= t0) & (t < t1)
        return out

    def __repr__(self) -> str:
        return (f"LaserPath({len(self.t0)} segments, on length {self.on_length:.3g} m, "
                f"{self.start_time:.3g}..{self.end_time:.3g} s)")


def _positive(name, value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}={value!r} is invalid: must be a positive number") from None
    if isinstance(value, bool) or not (math.isfinite(v) and v > 0):
        raise ParameterError(f"{name}={value!r} is invalid: must be a positive finite number")
    return v


_RASTER_REQUIRED = ("center", "side", "hatch")
_RASTER_OPTIONAL = ("speed", "angle", "serpentine", "turns_on", "jump_speed", "start_time", "layers")


def _keys(name, d, *, required, optional, forms=""):
    """Refuse a table with a missing or unknown key, naming it and listing the keys taken."""
    missing = [k for k in required if k not in d]
    unknown = [k for k in d if k not in required and k not in optional]
    if missing or unknown:
        what = "; ".join(x for x in (
            f"missing {', '.join(map(repr, missing))}" if missing else "",
            f"unknown {', '.join(map(repr, unknown))}" if unknown else "") if x)
        opt = f", optional {', '.join(optional)}" if optional else ""
        raise ParameterError(f"{name}={d!r} is invalid ({what}): must have the keys "
                             f"{', '.join(required)}{opt}{forms}")


def _table(name, value, *, required, optional):
    if not isinstance(value, dict):
        raise ParameterError(f"{name}={value!r} is invalid: must be a table (dict) of keywords "
                             f"{', '.join(required + optional)}")
    _keys(name, value, required=required, optional=optional)
    return dict(value)


def _finite(name, value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}={value!r} is invalid: must be a finite number") from None
    if isinstance(value, bool) or not math.isfinite(v):
        raise ParameterError(f"{name}={value!r} is invalid: must be a finite number")
    return v


def _flag(name, value):
    if not isinstance(value, (bool, np.bool_)):
        raise ParameterError(f"{name}={value!r} is invalid: must be True or False")
    return bool(value)


def _xy(name, value):
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        arr = None
    if isinstance(value, (str, bytes)) or arr is None or arr.size not in (2, 3) or not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name}={value!r} is invalid: must be a point (x, y) of finite numbers (m)")
    return arr[:2]


def raster(center: Sequence[float], side, hatch: float, speed: float = 1.0, *,
           angle: float = 0.0, serpentine: bool = True, turns_on: bool = False,
           jump_speed: float | None = None, start_time: float = 0.0, layers: int = 1) -> LaserPath:
    """Hatch a square or rectangle with parallel scan lines (the print of Section 5.2).

    Parameters
    ----------
    center : (x, y)
        Centre of the printed area (m).
    side : float or (width, height)
        Side length (m) of the square, or the rectangle's extent along the hatch lines and
        across them.
    hatch : float
        Distance (m) between neighbouring scan lines; the number of lines (passes) is
        ``floor(height / hatch) + 1``, centred across the rectangle.
    speed : float
        Scan speed (m/s).
    angle : float
        Rotation (radians) of the hatch direction from the x axis.
    serpentine : bool
        Alternate the scan direction (True) or always scan the same way (False).
    turns_on : bool
        Keep the beam on while moving from one line to the next (default off).
    jump_speed : float, optional
        Speed of the moves with the beam off; default ``speed``.
    layers : int
        Repeat the whole pattern this many times.

    Examples
    --------
    >>> p = raster((0.0, 0.0), 1e-3, 2.5e-4, speed=1.0)
    >>> int(p.seg_on.sum())   # five hatch lines
    5
    """
    center = _xy("center", center)
    if isinstance(side, (str, bytes)) or np.ndim(side) == 0:
        w = h = _positive("side", side)
    elif np.shape(side) == (2,):
        w, h = _positive("side", side[0]), _positive("side", side[1])
    else:
        raise ParameterError(f"side={side!r} is invalid: must be a length (m) or (width, height)")
    hatch = _positive("hatch", hatch)
    speed = _positive("speed", speed)
    angle = _finite("angle", angle)
    serpentine = _flag("serpentine", serpentine)
    turns_on = _flag("turns_on", turns_on)
    if isinstance(layers, bool) or not isinstance(layers, (int, np.integer)) or layers < 1:
        raise ParameterError(f"layers={layers!r} is invalid: must be an integer >= 1")
    n = int(math.floor(h / hatch + 1e-9)) + 1
    offs = (np.arange(n) - (n - 1) / 2.0) * hatch
    pts, on = [], []
    for _layer in range(int(layers)):
        for k, y in enumerate(offs):
            a, b = (-w / 2, w / 2)
            if serpentine and k % 2 == 1:
                a, b = b, a
            if pts:
                on.append(bool(turns_on) and serpentine)
            pts.append((a, y))
            pts.append((b, y))
            on.append(True)
    pts = np.asarray(pts, float)
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    pts = pts @ rot.T + center
    return LaserPath(pts, speed, start_time=start_time, on=on, jump_speed=jump_speed)


def exposure_intervals(path: LaserPath, xy: np.ndarray, beam_radius: float,
                       candidates: np.ndarray | None = None):
    """Time intervals during which each point lies inside the beam disc.

    For every segment with the beam on, a point ``c`` is under the beam while
    ``|b(t) - c| <= beam_radius``; with ``b(t)`` linear in ``t`` this is a quadratic
    inequality solved in closed form, so the intervals are exact.

    Returns ``(index, t_in, t_out)`` arrays sorted by ``t_in``.
    """
    xy = np.asarray(xy, float)[:, :2]
    idx_all = np.arange(len(xy)) if candidates is None else np.flatnonzero(candidates)
    out_i, out_a, out_b = [], [], []
    if len(idx_all) == 0:
        e = np.zeros(0)
        return np.zeros(0, np.int64), e, e
    tree = cKDTree(xy[idx_all])
    R = float(beam_radius)
    for p0, p1, t0, t1, on in zip(path.p0, path.p1, path.t0, path.t1, path.seg_on):
        if not on or t1 <= t0:
            continue
        mid = 0.5 * (p0 + p1)
        half = 0.5 * float(np.linalg.norm(p1 - p0))
        near = np.asarray(tree.query_ball_point(mid, half + R * (1 + 1e-12)), dtype=np.int64)
        if len(near) == 0:
            continue
        c = xy[idx_all[near]]
        dur = t1 - t0
        v = (p1 - p0) / dur
        d0 = p0[None, :] - c
        A = float(v @ v)
        B = 2.0 * d0 @ v
        Cq = np.einsum("ij,ij->i", d0, d0) - R * R
        if A == 0.0:
            inside = Cq <= 0
            lo = np.zeros(len(c))
            hi = np.full(len(c), dur)
        else:
            disc = B * B - 4 * A * Cq
            inside = disc > 0
            sq = np.sqrt(np.where(inside, disc, 0.0))
            lo = np.clip((-B - sq) / (2 * A), 0.0, dur)
            hi = np.clip((-B + sq) / (2 * A), 0.0, dur)
            inside &= hi > lo
        out_i.append(idx_all[near[inside]])
        out_a.append(t0 + lo[inside])
        out_b.append(t0 + hi[inside])
    if not out_i:
        e = np.zeros(0)
        return np.zeros(0, np.int64), e, e
    i = np.concatenate(out_i)
    a = np.concatenate(out_a)
    b = np.concatenate(out_b)
    order = np.argsort(a, kind="stable")
    return i[order].astype(np.int64), a[order], b[order]

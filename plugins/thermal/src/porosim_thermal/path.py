"""Laser beam paths: a polyline scanned at constant speed, with the beam on or off per segment.

All lengths in metres, times in seconds, speeds in m/s. The beam moves in the x-y plane
(it shines straight down the -z axis).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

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
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] not in (2, 3) or len(pts) < 2:
            raise ParameterError(f"points={pts.shape} is invalid: must be an (M, 2) array with M >= 2")
        if not np.all(np.isfinite(pts)):
            raise ParameterError("points is invalid: must be finite")
        pts = pts[:, :2]
        speed = _positive("speed", speed)
        jump = speed if jump_speed is None else _positive("jump_speed", jump_speed)
        start_time = float(start_time)
        if not math.isfinite(start_time) or start_time < 0:
            raise ParameterError(f"start_time={start_time!r} is invalid: must be >= 0")
        nseg = len(pts) - 1
        if on is None:
            on_arr = np.ones(nseg, dtype=bool)
        else:
            on_arr = np.asarray(on, dtype=bool).reshape(-1)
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
        self = cls.__new__(cls)
        p = np.asarray(point, float).reshape(-1)[:2]
        self._init(p[None], p[None], [float(start_time)], [float(start_time) + duration], [True])
        self.points = np.vstack([p, p])
        self.speed = 0.0
        self.jump_speed = None
        self.start_time = float(start_time)
        self.on = np.array([True])
        self._spot_duration = duration
        return self

    @classmethod
    def from_dict(cls, d: dict) -> "LaserPath":
        """Build from :meth:`as_dict` output, or from ``{"raster": {...keywords of raster}}``."""
        d = dict(d)
        d.pop("@class", None)
        d.pop("@module", None)
        if "raster" in d:
            return raster(**d["raster"])
        if "spot" in d:
            s = d["spot"]
            return cls.spot(s["point"], s["duration"], start_time=s.get("start_time", 0.0))
        return cls(d["points"], d["speed"], start_time=d.get("start_time", 0.0), on=d.get("on"),
                   jump_speed=d.get("jump_speed"))

    @classmethod
    def coerce(cls, value, speed: float | None = None) -> "LaserPath":
        """Accept a LaserPath, a dict (see :meth:`from_dict`) or a sequence of points."""
        if isinstance(value, LaserPath):
            return value
        if isinstance(value, dict):
            return cls.from_dict(value)
        if speed is None:
            raise ParameterError("scan_speed is required when path is a list of points")
        return cls(value, speed)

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
    if not (math.isfinite(v) and v > 0):
        raise ParameterError(f"{name}={value!r} is invalid: must be a positive finite number")
    return v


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
    w, h = (float(side), float(side)) if np.ndim(side) == 0 else (float(side[0]), float(side[1]))
    w = _positive("side", w)
    h = _positive("side", h)
    hatch = _positive("hatch", hatch)
    speed = _positive("speed", speed)
    if int(layers) < 1:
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
    pts = pts @ rot.T + np.asarray(center, float)[:2]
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

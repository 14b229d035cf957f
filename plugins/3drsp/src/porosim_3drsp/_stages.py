"""The stages of 3DRSP on one region: corners, edges, faces, volume (Sections 2.1, 3).

``fill_method1`` fills a walled region -- a unit brick, or a whole curved domain (box
walls, excluded balls, any extra signed-distance test) -- with spheres *inside* it that
touch its walls. ``fill_method2`` fills a periodic unit brick whose face spheres are
*centred on* the faces, one edge per direction and three faces filled, the rest being
their periodic images.
"""

from __future__ import annotations

import math
import weakref

import numpy as np

from porosim import RadiusDistribution
from porosim.errors import ParameterError

from ._driver import Engine

CORNER, EDGE, FACE, VOLUME, SEED = 0, 1, 2, 3, 4

#: A face stage gives up after FACE_PATIENCE * max_failures radii in a row fit nowhere
#: (a face holds far fewer spheres than the volume, so it can afford to be patient).
FACE_PATIENCE = 5


def contact_tolerance(contact, rbar):
    """Gap (m) up to which two spheres, or a sphere and a face, are in contact: epsilon
    times the mean radius, and never below 1e-9 r (so epsilon = 0 means tangent)."""
    return max(float(contact), 1e-9) * float(rbar)


_R_LOW: dict[int, tuple[weakref.ref, float]] = {}


def r_low_of(law) -> float:
    """The law's 0.1 % quantile (m), below which a radius lowers no cap (see ``_driver``);
    computed once per law object (laws are immutable; scipy's ``ppf`` costs about 80 us
    a call, as much as a few dozen placement attempts)."""
    key = id(law)
    hit = _R_LOW.get(key)
    if hit is not None and hit[0]() is law:
        return hit[1]
    value = float(law.ppf(1e-3))
    try:
        _R_LOW[key] = (weakref.ref(law, lambda _, key=key: _R_LOW.pop(key, None)), value)
    except TypeError:       # an object without weak references: not cached
        pass
    return value


class Draw:
    """Radii from the law, drawn in blocks (the Generator is called once per block).

    ``kd`` holds the next radius of ``buf`` to use and the number drawn; the stage kernel
    (``_kernels._grow``) reads and advances them too, and asks for :meth:`refill`.

    For a law that draws by inverse transform (:meth:`RadiusDistribution.sample`, the
    usual case) a block's ``block`` uniforms are drawn at once, as ``law.sample`` would,
    but the first ``first`` of them are turned into radii before the rest (scipy's
    ``ppf`` of a whole block of 4096 costs 130 us, of 1024 90 us, and a small brick draws
    500-1000 radii), so the radii and the Generator's stream are those of whole blocks
    (but for a radius of exactly 0, drawn again when met, with probability 2**-53 per
    radius).
    """

    def __init__(self, law, rng, block=4096, first=1024):
        self.law, self.rng, self.block = law, rng, block
        self.chunk = max(1, min(int(first), block))
        self.buf = np.empty(0)
        self.kd = np.zeros(2, np.int64)
        self._by_ppf = type(law).sample is RadiusDistribution.sample
        self._u = np.empty(0)        # the block's uniforms not yet turned into radii

    @property
    def drawn(self) -> int:
        return int(self.kd[1])

    @property
    def draws_from_rng(self) -> bool:
        """Whether the next :meth:`refill` draws from the Generator."""
        return not self._by_ppf or len(self._u) == 0

    def refill(self):
        if not self._by_ppf:
            self.buf = np.asarray(self.law.sample(self.block, self.rng), float)
        else:
            if len(self._u) == 0:
                self._u = self.rng.random(self.block)
            q, self._u = self._u[:self.chunk], self._u[self.chunk:]
            self.chunk = self.block
            r = np.asarray(self.law.ppf(q), float)
            bad = ~(r > 0)
            while bad.any():        # as RadiusDistribution.sample
                r[bad] = self.law.ppf(self.rng.random(int(bad.sum())))
                bad = ~(r > 0)
            self.buf = r
        self.kd[0] = 0

    def __call__(self) -> float:
        if self.kd[0] >= len(self.buf):
            self.refill()
        k = int(self.kd[0])
        self.kd[0] = k + 1
        self.kd[1] += 1
        return float(self.buf[k])


def _box_walls(lo, hi, periodic):
    """Walls of the box [lo, hi] on its non-periodic axes, and their face names."""
    walls, names = [], []
    for a, ax in enumerate("xyz"):
        if periodic[a]:
            continue
        n = np.zeros(3)
        n[a] = 1.0
        walls.append([*n, lo[a]])
        names.append(f"{ax}min")
        walls.append([*(-n), -hi[a]])
        names.append(f"{ax}max")
    return np.array(walls, float).reshape(-1, 4), names


def _fill_edges(eng, stage, edges, draw, max_failures, forward=1.0):
    """Spheres along edges (start, axis, req), one edge after the other: each touches the
    previous one and both required rows (one kernel call for all: :meth:`Engine.edges`).
    Returns the number placed on each edge."""
    placed = eng.edges(edges, draw, max_failures, forward)
    stage.extend([EDGE] * sum(placed))
    return placed


def fill_method1(lo, hi, law, rng, *, face_goal, body_goal, contact, parent, obstacles=(),
                 obstacle_faces=None, face_areas=None, inside=None, volume=None, max_failures=1000,
                 correct_bias=False, max_deferred=20, faces_present=None, domain=None):
    """Method 1 on the walled region [lo, hi] (minus ``obstacles`` balls, intersected with
    the exact test ``inside``; ``obstacle_faces`` names the face each ball makes, default
    ``hemisphere<k>``). Returns (positions, radii, stage, report)."""
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    rbar = float(law.mean)
    ctol = contact_tolerance(contact, rbar)
    walls, wall_names = _box_walls(lo, hi, (False,) * 3)
    obst = np.asarray(obstacles, float).reshape(-1, 4)
    obst_names = (list(obstacle_faces) if obstacle_faces is not None
                  else [f"hemisphere{o}" for o in range(len(obst))])
    eng = Engine(lo, hi, (False,) * 3, walls, obst, [], rbar, parent * rbar, inside=inside)
    draw = Draw(law, rng)
    r_low = r_low_of(law)
    stage: list[int] = []
    report = {"stages": {}}
    volume = float(np.prod(hi - lo)) if volume is None else float(volume)

    def grow_kw(patience=1):
        return dict(r_low=r_low, max_failures=patience * max_failures,
                    correct_bias=correct_bias, max_deferred=max_deferred)

    # corners: a mean-radius sphere in each corner (where it fits)
    corner_id = {}
    for c in range(8):
        bits = [(c >> a) & 1 for a in range(3)]
        x = np.where(bits, hi - rbar - eng.margin, lo + rbar + eng.margin)
        if eng.is_free(x, rbar):
            corner_id[tuple(bits)] = eng.add(x, rbar)
            stage.append(CORNER)
    if not corner_id:
        _seed_cluster(eng, rbar, rng, stage, inside, domain)
    report["stages"]["corners"] = len(stage)
    # edges: from each corner sphere along the three edges leaving it in +direction
    edges = [(j, a, [(1, 2 * b + bits[b]) for b in range(3) if b != a])
             for bits, j in corner_id.items() for a in range(3) if bits[a] == 0]
    report["stages"]["edges"] = sum(_fill_edges(eng, stage, edges, draw, max_failures))
    # faces: each wall, then each excluded ball
    coverage = {}
    surfaces = [(1, w, wall_names[w]) for w in range(len(walls))]
    surfaces += [(2, o, obst_names[o]) for o in range(len(obst))]
    for kind, idx, name in surfaces:
        if faces_present is not None and name not in faces_present:
            continue
        area = None if face_areas is None else face_areas.get(name)
        if area is None:
            if kind != 1:
                continue
            a = idx // 2
            area = float(np.prod(np.delete(hi - lo, a)))
        gap = _surface_gap(eng, kind, idx)
        touching = np.flatnonzero(gap <= ctol)
        covered = [float(np.sum(math.pi * eng.rad[touching] ** 2))]
        # front: spheres near enough the surface to be a parent of a sphere touching it
        near = np.flatnonzero(gap <= 2.0 * rbar + parent * rbar)
        if len(touching) == 0 and kind == 2:
            # nothing touches the curved face yet: start it at its rim
            seed = _rim_seed(eng, idx, rbar, rng)
            if seed is not None:
                stage.append(FACE)
                covered[0] += math.pi * rbar ** 2
                near = np.append(near, seed)
        if len(near) == 0 and domain is not None and inside is not None and name in domain.faces:
            from ._curved import seed_face
            near = np.array(seed_face(eng, domain, name, rbar, rng), np.int64)
            stage.extend([FACE] * len(near))
            covered[0] += math.pi * rbar ** 2 * len(near)
        if len(near) == 0:
            coverage[name] = covered[0] / area
            continue

        res = eng.grow(near, draw, rng, req=[(kind, idx)], goal=("area", face_goal * area),
                       covered=covered[0], **grow_kw(FACE_PATIENCE))
        stage.extend([FACE] * res["placed"])
        coverage[name] = res.pop("covered") / area
        report["stages"][f"face {name}"] = res
    # curved faces of a domain known only by its signed distance (e.g. a cylinder's side)
    if domain is not None and inside is not None:
        from ._curved import face_area, fill_curved_face
        for name in domain.curved_faces:
            area = face_area(domain, name, rng)
            if not area > 0:
                continue
            cov, res = fill_curved_face(eng, domain, name, goal=face_goal, area=area, draw=draw,
                                        rng=rng, rbar=rbar, ctol=ctol,
                                        patience=FACE_PATIENCE * max_failures, stage=stage,
                                        face_code=FACE)
            coverage[name] = cov
            report["stages"][f"face {name}"] = res
    report["face_coverage"] = coverage
    # volume
    res = eng.grow(np.arange(eng.n), draw, rng, goal=("volume", body_goal * volume), **grow_kw())
    res.pop("covered")
    stage.extend([VOLUME] * res["placed"])
    report["stages"]["volume"] = res
    report["radii_drawn"] = draw.drawn
    report["attempts"] = eng.attempts
    return eng.positions, eng.radii, np.array(stage, np.int8), report


def _rim_seed(eng, o, rbar, rng, tries=64):
    """A mean-radius sphere where excluded ball o meets the wall its centre lies on
    (touching both), so the curved face can grow from it; None if none fits."""
    c, R = eng.obst[o, :3], eng.obst[o, 3]
    for w in eng.walls:
        if abs(w[:3] @ c - w[3]) > 1e-9 * max(R, rbar):
            continue
        n = w[:3]
        e1 = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        h = rbar + eng.margin
        rho = math.sqrt((R + rbar + eng.margin) ** 2 - h ** 2)
        for t in rng.random(tries) * 2 * math.pi:
            x = c + h * n + rho * (math.cos(t) * e1 + math.sin(t) * e2)
            if eng.is_free(x, rbar):
                return eng.add(x, rbar)
    return None


def _surface_gap(eng, kind, idx):
    x = eng.pos[:eng.n]
    r = eng.rad[:eng.n]
    if kind == 1:
        w = eng.walls[idx]
        return x @ w[:3] - w[3] - r
    o = eng.obst[idx]
    return np.linalg.norm(x - o[:3], axis=1) - o[3] - r


def _seed_cluster(eng, rbar, rng, stage, inside, domain=None):
    """Three touching mean-radius spheres around the first of some random points lying at
    least 3 r̄ inside the region (from its walls, its excluded balls and, for a domain known
    by its signed distance, its boundary), so the cluster is inside whatever its turn.

    Raises :class:`~porosim.errors.ParameterError` naming the domain and the size that
    works when no point is deep enough."""
    span = eng.L
    pts = eng.lo + rng.random((4096, 3)) * span
    need = 3 * rbar
    depth = np.minimum(pts - eng.lo, eng.lo + span - pts).min(axis=1)
    for c in eng.obst:
        depth = np.minimum(depth, np.linalg.norm(pts - c[:3], axis=1) - c[3])
    ok = depth > need
    if inside is not None:
        ok &= inside(pts, np.full(len(pts), need))
        if domain is not None:
            depth = np.minimum(depth, -domain.signed_distance(pts))
    if not ok.any():
        deepest = float(depth.max())
        where = repr(domain) if domain is not None else f"the region {eng.L.tolist()} m"
        grow = 1.05 * need / deepest if deepest > 0 else float("inf")
        raise ParameterError(
            f"domain={where} is too small for 3drsp-method1 with mean radius {rbar:.4g} m: no "
            f"mean-radius sphere fits in a corner, and a seed of three needs a point {need:.4g} m "
            f"(3 r̄) inside, the deepest found being {deepest:.4g} m; the same domain scaled by "
            f"{grow:.3g} (bounding box {(eng.L * grow).tolist()} m) works, or use smaller radii")
    p = pts[np.flatnonzero(ok)[0]]
    e = rng.normal(size=3)
    e /= np.linalg.norm(e)
    f = np.cross(e, rng.normal(size=3))
    f /= np.linalg.norm(f)
    for x in (p, p + 2 * rbar * e, p + rbar * e + math.sqrt(3) * rbar * f):
        eng.add(x, rbar)
        stage.append(SEED)


def fill_method2(lengths, law, rng, *, face_goal, body_goal, contact, parent,
                 max_failures=1000, correct_bias=False, max_deferred=20):
    """Method 2 on the periodic unit brick [0, lengths). Returns (positions, radii,
    stage, report)."""
    L = np.asarray(lengths, float)
    rbar = float(law.mean)
    cplanes = np.array([[1, 0, 0, 0.0], [0, 1, 0, 0.0], [0, 0, 1, 0.0]])
    eng = Engine(np.zeros(3), L, (True,) * 3, [], [], cplanes, rbar, parent * rbar)
    draw = Draw(law, rng)
    r_low = r_low_of(law)
    stage = [CORNER]
    report = {"stages": {}}
    corner = eng.add(np.zeros(3), rbar)
    # one edge per direction; its periodic images are the three parallel edges
    edges = [(corner, a, [(3, b) for b in range(3) if b != a]) for a in range(3)]
    report["stages"]["edges"] = sum(_fill_edges(eng, stage, edges, draw, max_failures))
    # three faces (xy, yz, xz); their images are the opposite faces
    coverage = {}
    for a, name in ((2, "z"), (0, "x"), (1, "y")):
        on = np.flatnonzero(eng.pos[:eng.n, a] == 0.0)
        area = float(np.prod(np.delete(L, a)))
        covered = [float(np.sum(math.pi * eng.rad[on] ** 2))]

        res = eng.grow(on, draw, rng, req=[(3, a)], goal=("area", face_goal * area),
                       covered=covered[0], r_low=r_low,
                       max_failures=FACE_PATIENCE * max_failures,
                       correct_bias=correct_bias, max_deferred=max_deferred)
        stage.extend([FACE] * res["placed"])
        coverage[f"{name}min"] = coverage[f"{name}max"] = res.pop("covered") / area
        report["stages"][f"face {name}"] = res
    report["face_coverage"] = coverage
    volume = float(np.prod(L))
    res = eng.grow(np.arange(eng.n), draw, rng, goal=("volume", body_goal * volume),
                   r_low=r_low, max_failures=max_failures, correct_bias=correct_bias,
                   max_deferred=max_deferred)
    res.pop("covered")
    stage.extend([VOLUME] * res["placed"])
    report["stages"]["volume"] = res
    report["radii_drawn"] = draw.drawn
    report["attempts"] = eng.attempts
    return eng.positions, eng.radii, np.array(stage, np.int8), report

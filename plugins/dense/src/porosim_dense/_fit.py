"""What the packer decides before relaxing: the radii drawn, whether they fit, where
jamming is expected (lengths in metres)."""

from __future__ import annotations

import math

import numpy as np

#: Radii drawn per chunk.
CHUNK = 4096
#: Quantiles of the law used to estimate its polydispersity and skewness.
QUANTILES = 4096


def draw_radii(law, rng: np.random.Generator, volume: float) -> np.ndarray:
    """Radii drawn from ``law`` in order until their volume is nearest ``volume`` (m3):
    the first ``k`` draws whose total volume is closest to it (at least one)."""
    chunks: list[np.ndarray] = []
    total = 0.0
    while total < volume:
        r = np.asarray(law.sample(CHUNK, rng), dtype=float)
        chunks.append(r)
        total += float(np.sum(4.0 / 3.0 * math.pi * r**3))
    r = np.concatenate(chunks)
    cum = np.cumsum(4.0 / 3.0 * math.pi * r**3)
    k = int(np.searchsorted(cum, volume))           # cum[k] >= volume > cum[k - 1]
    if k > 0 and abs(cum[k - 1] - volume) <= abs(cum[k] - volume):
        k -= 1
    return r[:k + 1].copy()


def law_moments(law) -> tuple[float, float]:
    """Polydispersity ``delta`` (std / mean of the radii) and skewness ``S`` of the law,
    from quantiles."""
    q = (np.arange(QUANTILES) + 0.5) / QUANTILES
    r = np.asarray(law.ppf(q), dtype=float)
    m = float(r.mean())
    sd = float(r.std())
    delta = sd / m if m > 0 else 0.0
    skew = float(np.mean((r - m) ** 3)) / sd**3 if sd > 0 else 0.0
    return delta, skew


def jamming_estimate(law, rng=None) -> float:
    """Random close packing fraction of the law by Desmond & Weeks (2014, Phys. Rev. E
    90, 022204, eq. 5): ``0.634 + 0.0658 delta + 0.0857 S delta^2`` with ``delta`` the
    polydispersity (std / mean of the radii) and ``S`` their skewness, from quantiles."""
    delta, skew = law_moments(law)
    return 0.634 + 0.0658 * delta + 0.0857 * skew * delta**2


def quench_jamming_estimate(law) -> float:
    """Where the packer's deep quench (random centres relaxed at a volume fraction of
    0.75, then decompressed) jams: Desmond & Weeks (2014) plus the offset measured for
    that protocol, ``0.0045 + 0.0049 exp(-delta / 0.03) - 0.008 S delta - 0.01 delta^2``.

    Measured (N = 3000, periodic, one seed; ``benchmarks/dense_dw.py`` laws): +0.0094
    monodisperse; uniform delta 0.1-0.4: +0.0045, +0.0059, +0.0069, +0.0025; log-normal
    delta 0.1-0.4: +0.0047, +0.0050, +0.0039, +0.0004. The fit is below every one of them
    (by 0.0000-0.0033) but the uniform delta 0.4 (0.0004 above).
    """
    delta, skew = law_moments(law)
    offset = (0.0045 + 0.0049 * math.exp(-delta / 0.03) - 0.008 * skew * delta
              - 0.01 * delta**2)
    return jamming_estimate(law) + offset


def inradius(domain, lo: np.ndarray, L: np.ndarray, periodic, planes: bool,
             grid: int = 24) -> float:
    """Radius (m) of the largest sphere that fits in the domain (an estimate from below
    for a generic domain: the best of a grid of its signed distance, refined by a local
    search)."""
    if planes:
        walls = [0.5 * L[a] for a in range(3) if not periodic[a]]
        return float(min(walls)) if walls else math.inf
    t = (np.arange(grid) + 0.5) / grid
    g = np.stack(np.meshgrid(t, t, t, indexing="ij"), -1).reshape(-1, 3)
    pts = lo + g * L
    d = -np.asarray(domain.signed_distance(pts), dtype=float)
    best = pts[int(np.argmax(d))].copy()
    val = float(d.max())
    step = L / grid
    dirs = np.array([[a, b, c] for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)
                     if (a, b, c) != (0, 0, 0)], dtype=float)
    for _ in range(40):
        cand = best + dirs * step
        dc = -np.asarray(domain.signed_distance(cand), dtype=float)
        k = int(np.argmax(dc))
        if dc[k] > val:
            best, val = cand[k], float(dc[k])
        else:
            step = step * 0.5
    return val

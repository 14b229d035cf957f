"""Hypothesis strategies and slow reference checks, public for plugin authors.

>>> from porosim.testing import packings, brute_force_pairs   # doctest: +SKIP
"""

from __future__ import annotations

import numpy as np

from .domains import Box
from .neighbors import minimum_image
from .packing import Packing


def brute_force_pairs(p: Packing, tolerance: float) -> set[tuple[int, int]]:
    """All pairs i < j with gap <= tolerance, by checking every pair (slow, obviously right)."""
    lo, hi = p.domain.bounds
    out = set()
    for i in range(len(p)):
        d = minimum_image(p.positions[i + 1:] - p.positions[i], hi - lo, p.domain.periodic)
        gap = np.linalg.norm(d, axis=1) - p.radii[i] - p.radii[i + 1:]
        out.update((i, i + 1 + int(k)) for k in np.flatnonzero(gap <= tolerance))
    return out


def assert_valid_packing(p: Packing, overlap_tolerance: float = 0.0) -> None:
    """No overlaps deeper than ``overlap_tolerance`` (checked with cKDTree) and every sphere inside."""
    i, j, depth = p.overlaps(overlap_tolerance)
    assert len(i) == 0, f"{len(i)} overlapping pairs, deepest {depth.max():.3g} m"
    inside = p.domain.contains(p.positions, p.radii)
    assert inside.all(), f"{int((~inside).sum())} spheres outside the domain"


try:
    from hypothesis import strategies as st
    from hypothesis.extra.numpy import arrays
except ImportError:  # hypothesis is a test dependency only
    pass
else:
    @st.composite
    def boxes(draw, periodic: bool | None = None) -> Box:
        lengths = draw(arrays(np.float64, 3, elements=st.floats(1e-4, 1e-2)))
        origin = draw(arrays(np.float64, 3, elements=st.floats(-1e-2, 1e-2)))
        flags = (tuple(draw(st.lists(st.booleans(), min_size=3, max_size=3)))
                 if periodic is None else (periodic,) * 3)
        return Box(lengths, origin=origin, periodic=flags)

    @st.composite
    def packings(draw, max_spheres: int = 30, with_arrays: bool = True) -> Packing:
        """Random (possibly overlapping) packings with random per-sphere arrays and info."""
        box = draw(boxes())
        n = draw(st.integers(0, max_spheres))
        lo, hi = box.bounds
        unit = draw(arrays(np.float64, (n, 3), elements=st.floats(0, 1, exclude_max=True)))
        positions = lo + unit * (hi - lo)
        scale = float(box.lengths.min())
        radii = draw(arrays(np.float64, n, elements=st.floats(1e-3 * scale, 0.2 * scale)))
        arrays_ = {}
        if with_arrays and n:
            if draw(st.booleans()):
                arrays_["face_xmin"] = draw(arrays(np.bool_, n))
            if draw(st.booleans()):
                arrays_["temperature"] = draw(arrays(np.float64, n, elements=st.floats(0, 5000)))
            if draw(st.booleans()):
                arrays_["brick"] = draw(arrays(np.int64, (n, 3), elements=st.integers(-5, 5)))
        info = draw(st.fixed_dictionaries({}, optional={
            "packer": st.text(min_size=1, max_size=8),
            "seed": st.integers(0, 2**31),
            "contact_tolerance": st.floats(0, 1e-5),
            "stages": st.dictionaries(st.text(max_size=5), st.floats(allow_nan=False, allow_infinity=False),
                                      max_size=3),
            "bricks": st.tuples(st.integers(1, 4), st.integers(1, 4), st.integers(1, 4)),
        }))
        return Packing(positions, radii, box, info=info, arrays=arrays_)

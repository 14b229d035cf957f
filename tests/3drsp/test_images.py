"""Issue 15, item 1: no sphere overlaps its own periodic image (or its copy in the next
brick), and ``Packing.overlaps()`` sees such an overlap."""

from __future__ import annotations

import numpy as np
import scipy.stats
from hypothesis import given, settings
from hypothesis import strategies as st

import porosim

UM = 1e-6


def test_overlaps_lists_a_sphere_wider_than_a_period_with_itself():
    cell = porosim.domain("box", lengths=(4.0, 10.0, 10.0), periodic=(True, False, False))
    p = porosim.Packing(positions=[[2.0, 5.0, 5.0], [2.0, 2.0, 2.0]], radii=[2.5, 0.5], domain=cell)
    i, j, depth = p.overlaps()
    assert list(zip(i.tolist(), j.tolist())) == [(0, 0)]
    assert np.allclose(depth, [1.0])                    # 2 r - period
    assert len(p.overlaps(tolerance=1.5)[0]) == 0
    walled = porosim.Packing(p.positions, p.radii, porosim.domain("box", lengths=(4.0, 10.0, 10.0)))
    assert len(walled.overlaps()[0]) == 0               # no period, no image


def test_the_issue_case_has_no_overlap():
    # found by search (seed 118 of the issue's law and box): a face sphere of r = 2.59 um in
    # a 5 um wide unit brick overlapped its copy in the next brick by 0.17 um
    law = porosim.distribution(scipy.stats.lognorm(s=0.524, scale=0.872 * UM), low=0.3 * UM, high=3 * UM)
    box = porosim.domain("box", lengths=(10 * UM, 10 * UM, 9 * UM))
    for bricks in ((2, 1, 1), (1, 1, 1)):
        p = porosim.packer("3drsp-method2", face_goal=1, body_goal=0.5, bricks=bricks).pack(box, law, seed=118)
        assert len(p.overlaps(p.info["overlap_tolerance"])[0]) == 0
    unit = porosim.domain("box", lengths=(5 * UM, 10 * UM, 9 * UM))
    p = porosim.packer("3drsp-method2", face_goal=1, body_goal=0.5).pack(unit, law, seed=118)
    assert len(p.overlaps(p.info["overlap_tolerance"])[0]) == 0
    assert 2 * p.radii.max() <= 5 * UM + p.info["overlap_tolerance"]


@settings(max_examples=25)
@given(sigma=st.floats(0.2, 0.9), high=st.floats(1.5, 6.0),
       sides=st.tuples(st.floats(2.2, 7.0), st.floats(2.2, 7.0), st.floats(2.2, 7.0)),
       bricks=st.tuples(st.integers(1, 2), st.integers(1, 2), st.integers(1, 2)),
       seed=st.integers(0, 2**16))
def test_method2_never_overlaps_with_any_law_and_brick(sigma, high, sides, bricks, seed):
    """Radii up to ``high`` mean radii (wider than the brick when high > side / 2)."""
    law = porosim.distribution(scipy.stats.lognorm(s=sigma, scale=1.0 * UM), low=0.2 * UM, high=high * UM)
    unit = np.array(sides) * law.mean
    box = porosim.domain("box", lengths=(unit * np.array(bricks)).tolist())
    p = porosim.packer("3drsp-method2", face_goal=1, body_goal=0.5, bricks=bricks).pack(box, law, seed=seed)
    tol = p.info["overlap_tolerance"]
    i, j, depth = p.overlaps(tol)
    assert len(i) == 0, f"{len(i)} overlaps, {int((i == j).sum())} with an own image, deepest {depth.max()}"
    assert p.domain.contains(p.positions, p.radii).all()

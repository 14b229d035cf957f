"""Issue 15, item 9: grid-compact with spheres larger than the box and no volume fraction
asked (as dense as compaction gives) raises PackingError with what it reached, instead of
returning an empty packing; its results are checked inside their domain."""

from __future__ import annotations

import pytest

import porosim
from porosim.errors import PackingError


def test_spheres_larger_than_the_box_are_refused_with_the_value_reached():
    box = porosim.domain("box", lengths=(1e-5,) * 3)
    law = porosim.distribution("uniform", low=2e-5, high=3e-5)
    with pytest.raises(PackingError, match=r"grid-compact .* reached volume fraction 0 with 0 spheres.*Box"):
        porosim.packer("grid-compact").pack(box, law, seed=0)


def test_a_dense_bed_is_inside_its_domain():
    box = porosim.domain("box", lengths=(3e-4,) * 3)
    law = porosim.distribution("uniform", low=2e-5, high=3e-5)
    p = porosim.packer("grid-compact").pack(box, law, seed=0)
    assert len(p) > 50 and box.contains(p.positions, p.radii).all()

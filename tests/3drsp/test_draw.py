"""``_stages.Draw`` turns a block's uniforms into radii in two parts; the radii and the
Generator's stream must be those of drawing each block whole with ``law.sample``."""

from __future__ import annotations

import numpy as np
import scipy.stats
from hypothesis import given, settings, strategies as st

import porosim
from porosim_3drsp._stages import Draw

LAWS = [porosim.distribution(scipy.stats.weibull_min(3.55, scale=15.7e-6)),
        porosim.distribution(scipy.stats.norm(10e-6, 1e-6), low=7e-6, high=13e-6),
        porosim.FixedRadius(5e-6)]


class WholeBlocks:
    """The Draw before: ``law.sample(block, rng)`` at each refill."""

    def __init__(self, law, rng, block):
        self.law, self.rng, self.block, self.buf, self.k = law, rng, block, np.empty(0), 0

    def __call__(self):
        if self.k >= len(self.buf):
            self.buf, self.k = self.law.sample(self.block, self.rng), 0
        self.k += 1
        return float(self.buf[self.k - 1])


@settings(max_examples=40, deadline=None)
@given(law=st.sampled_from(range(len(LAWS))), block=st.integers(1, 64),
       first=st.integers(1, 80), seed=st.integers(0, 2**32 - 1),
       gaps=st.lists(st.integers(0, 5), min_size=1, max_size=150))
def test_radii_and_stream_as_whole_blocks(law, block, first, seed, gaps):
    law = LAWS[law]
    new_rng, old_rng = np.random.default_rng(seed), np.random.default_rng(seed)
    new, old = Draw(law, new_rng, block=block, first=first), WholeBlocks(law, old_rng, block)
    for g in gaps:          # other draws from the Generator between radii
        assert new() == old()
        assert np.array_equal(new_rng.random(g), old_rng.random(g))
    assert new.drawn == len(gaps)
    assert new_rng.random() == old_rng.random()

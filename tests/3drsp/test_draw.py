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


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), bitgen=st.sampled_from(["PCG64", "PCG64DXSM", "MT19937"]),
       steps=st.lists(st.tuples(st.sampled_from(["use", "other"]), st.integers(0, 3000)),
                      max_size=12),
       buffered=st.booleans())
def test_stage_uniforms_consume_the_stream_as_whole_blocks(seed, bitgen, steps, buffered):
    """``_driver.Uniforms`` (a block drawn in parts, the rest skipped by ``advance``) against
    blocks of ``STAGE_BLOCK`` drawn whole: the kernel sees the same uniforms, other draws
    from the Generator between them (radii, ``integers``) are the same, and so is the
    stream after the stage -- a buffered half of a 32-bit draw included."""
    from porosim_3drsp._driver import STAGE_BLOCK, Uniforms

    def gen():
        return np.random.Generator(getattr(np.random, bitgen)(seed))

    new_rng, old_rng = gen(), gen()
    if buffered:            # leaves half of a 64-bit word for the next 32-bit draw
        assert new_rng.integers(0, 9, dtype=np.int32) == old_rng.integers(0, 9, dtype=np.int32)
    nat = np.zeros(1, np.int64)
    u = Uniforms(new_rng, nat)
    old_block, old_at = old_rng.random(STAGE_BLOCK), 0
    for kind, k in steps:
        if kind == "use":               # the kernel reads k pairs, asking as it does
            for _ in range(k):
                if u.ui[0] + 2 > STAGE_BLOCK:        # NEED_UNIFORMS
                    u.next_block()
                    old_block, old_at = old_rng.random(STAGE_BLOCK), 0
                if u.ui[1] < u.ui[0] + 2:            # MORE_UNIFORMS
                    u.ui[2] = u.ui[0] + 2 * k
                    u.more()
                j = int(u.ui[0])
                assert u.draws.us[j] == old_block[old_at] and u.draws.us[j + 1] == old_block[old_at + 1]
                u.ui[0] += 2
                old_at += 2
        else:                           # something else draws from the Generator
            u.draw_rest()
            assert np.array_equal(new_rng.random(k % 7), old_rng.random(k % 7))
            assert np.array_equal(new_rng.integers(0, 1000, size=k % 5, dtype=np.int32),
                                  old_rng.integers(0, 1000, size=k % 5, dtype=np.int32))
    u.close()
    assert np.array_equal(new_rng.integers(0, 1000, size=3, dtype=np.int32),
                          old_rng.integers(0, 1000, size=3, dtype=np.int32))
    assert new_rng.random() == old_rng.random()

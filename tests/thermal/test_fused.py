"""The fused explicit kernel against the unfused reference one: the same temperatures, peaks
and bonds bit for bit, and the same energy budget up to the order of its sums - serially and
with the spheres cut into chunks stepped by numba threads (``threads``)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from porosim_thermal._driver import Physics, integrate, rows_layout
from porosim_thermal.assembly import Network
from porosim_thermal.path import raster
from porosim_thermal.source import Source, beam_source


def bed(rng, n, fixed):
    """A random connected network on random positions in a 0.3 mm square, 50 um deep."""
    r = rng.uniform(5e-6, 25e-6, n)
    pos = np.column_stack([rng.uniform(0, 3e-4, (n, 2)), rng.uniform(0, 5e-5, n)])
    C = 4 / 3 * np.pi * r ** 3 * 8000 * 500
    i = list(range(1, n))
    j = [int(rng.integers(0, q)) for q in range(1, n)]
    seen = set(zip(i, j))
    for _ in range(2 * n):
        a, b = (int(v) for v in rng.integers(0, n, 2))
        if a != b and (a, b) not in seen and (b, a) not in seen:
            seen.add((a, b))
            i.append(a)
            j.append(b)
    k = np.exp(rng.uniform(np.log(1e-6), np.log(3e-4), len(i)))
    free = np.ones(n, bool)
    if fixed:
        free[rng.integers(0, n, max(1, n // 10))] = False
    return Network(C, 5.8e-6, i, j, k, free, 300.0), pos, r


def run(net, src, ph, T0, h, steps, **kw):
    return integrate(net, src, ph, T0, duration=steps * h, dt=h, integrator="explicit",
                     output_times=np.linspace(0, steps * h, 7), check_limit=False, **kw)


@given(seed=st.integers(0, 2 ** 31), n=st.integers(2, 60), fixed=st.booleans(),
       radiation=st.booleans(), melting=st.booleans(), steps=st.integers(1, 40),
       threads=st.integers(1, 3))
@settings(max_examples=30, deadline=None)
def test_fused_equals_reference_bit_for_bit(seed, n, fixed, radiation, melting, steps, threads):
    rng = np.random.default_rng(seed)
    net, pos, r = bed(rng, n, fixed)
    src = beam_source(raster((1.5e-4, 1.5e-4), 2e-4, 5e-5, speed=2.0), pos, r,
                      laser_power=200.0, laser_radius=5e-5)
    ph = Physics(hr=0.3 * 5.67e-8 * 4 * np.pi * r ** 2 if radiation else None,
                 mL=4 / 3 * np.pi * r ** 3 * 8000 * 2.7e5 if melting else None,
                 bond_temperature=900.0)
    T0 = rng.uniform(300, 1200, n)
    h = 0.9 * net.explicit_limits()[1]
    steps = max(steps, int(np.ceil(2e-5 / h)))  # the beam reaches some spheres
    ref = run(net, src, ph, T0, h, steps, fused=False)
    new = run(net, src, ph, T0, h, steps, threads=threads)
    for name in ("temperature", "peak", "final", "bond_time", "sphere_bond_time"):
        np.testing.assert_array_equal(getattr(new, name), getattr(ref, name), err_msg=name)
    # stored and radiated energies are summed in another order: round-off of N terms
    scale = np.abs(ref.budget).max() + 1e-300
    np.testing.assert_allclose(new.budget, ref.budget, rtol=0, atol=4 * n * 2.3e-16 * scale)


def test_chunks_change_only_the_budget_round_off():
    """Without a beam a serial run sums in the reference order (the budget bit for bit);
    cut into chunks, the temperatures stay bit for bit and the budget moves by round-off."""
    rng = np.random.default_rng(7)
    net, _, _ = bed(rng, 200, True)
    T0 = rng.uniform(300, 1200, 200)
    h = 0.9 * net.explicit_limits()[1]
    ref = run(net, Source.none(200), Physics(), T0, h, 30, fused=False)
    for threads in (1, 2, 5):
        new = run(net, Source.none(200), Physics(), T0, h, 30, threads=threads)
        np.testing.assert_array_equal(new.temperature, ref.temperature)
        if threads == 1:
            np.testing.assert_array_equal(new.budget, ref.budget)
        else:
            scale = np.abs(ref.budget).max()
            np.testing.assert_allclose(new.budget, ref.budget, rtol=0, atol=4 * 200 * 2.3e-16 * scale)


def test_overflow_rows_give_the_same_result():
    """Rows wider than the fixed width go on in the overflow CSR, in the CSR's order."""
    rng = np.random.default_rng(4)
    net, pos, r = bed(rng, 50, True)
    deg = np.diff(net.indptr)
    assert deg.max() > 2
    layout = rows_layout(net, width=2)
    assert len(layout.xidx) == int(np.maximum(deg - 2, 0).sum()) > 0
    for width in (0, 2, int(deg.max()), int(deg.max()) + 3):
        layout = rows_layout(net, width=width)
        row = np.repeat(np.arange(net.n), deg)
        W = layout.W
        got = [list(layout.idx[q * W:(q + 1) * W][layout.k[q * W:(q + 1) * W] != 0])
               + list(layout.xidx[layout.xptr[q]:layout.xptr[q + 1]]) for q in range(net.n)]
        want = [list(net.indices[row == q]) for q in range(net.n)]
        assert got == want
    T0 = rng.uniform(300, 1200, 50)
    h = 0.9 * net.explicit_limits()[1]
    ref = run(net, Source.none(50), Physics(), T0, h, 25, fused=False)
    new = run(net, Source.none(50), Physics(), T0, h, 25)
    np.testing.assert_array_equal(new.final, ref.final)
    np.testing.assert_array_equal(new.budget, ref.budget)  # no beam: every sum in order


@pytest.mark.parametrize("steps", [1, 2, 7])
def test_state_after_odd_and_even_step_counts(steps):
    """The two temperature arrays swap roles each step; the result never depends on parity."""
    rng = np.random.default_rng(steps)
    net, _, _ = bed(rng, 30, False)
    T0 = rng.uniform(300, 1200, 30)
    h = 0.9 * net.explicit_limits()[1]
    ref = run(net, Source.none(30), Physics(), T0, h, steps, fused=False)
    new = run(net, Source.none(30), Physics(), T0, h, steps)
    np.testing.assert_array_equal(new.final, ref.final)
    np.testing.assert_array_equal(new.temperature, ref.temperature)

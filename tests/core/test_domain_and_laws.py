"""Box geometry, radius laws and centre densities: values and clear errors."""

import numpy as np
import pytest
import scipy.stats
from hypothesis import given, strategies as st

import porosim
from porosim import Box, ParameterError, units
from porosim.testing import boxes


@pytest.mark.parametrize("kwargs, match", [
    ({"lengths": (1, 1)}, "lengths"),
    ({"lengths": (1, 0, 1)}, "lengths"),
    ({"lengths": (1, -1, 1)}, "lengths"),
    ({"lengths": (1, np.nan, 1)}, "lengths"),
    ({"lengths": (1, 1, 1), "periodic": (True, False)}, "periodic"),
    ({"lengths": (1, 1, 1), "origin": (0, np.inf, 0)}, "origin"),
])
def test_box_rejects_empty_inverted_or_nan(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        porosim.domain("box", **kwargs)


@given(boxes(periodic=False))
def test_box_signed_distance_and_contains(box):
    lo, hi = box.bounds
    rng = np.random.default_rng(0)
    pts = lo + rng.random((50, 3)) * (hi - lo)
    d = box.signed_distance(pts)
    expect = -np.minimum(pts - lo, hi - pts).min(axis=1)
    assert np.allclose(d, expect, rtol=1e-12, atol=1e-15)
    r = 0.5 * -d
    assert box.contains(pts, r).all()
    assert not box.contains(pts, -d * 1.01).any()
    outside = hi + np.array([3.0, 4.0, 0.0]) * box.lengths.min()
    assert box.signed_distance(outside)[0] == pytest.approx(5.0 * box.lengths.min())
    for face in box.faces:
        assert box.face_distance(face, pts).min() >= 0


def test_periodic_axes_are_not_walls():
    cell = Box((1, 1, 1), periodic=(True, True, False))
    assert cell.contains([[0.0, 0.999, 0.5]], [0.4])[0]
    assert not cell.contains([[0.5, 0.5, 0.1]], [0.2])[0]
    assert not cell.contains([[1.0, 0.5, 0.5]], [0.1])[0]  # centre must lie in [lo, hi)
    assert np.allclose(cell.wrap([[1.25, -0.25, 0.5]]), [[0.25, 0.75, 0.5]])
    assert np.isneginf(Box((1, 1, 1), periodic=True).signed_distance([[5, 5, 5]])).all()


def test_domain_dict_round_trip():
    box = Box((1, 2, 3), origin=(-1, 0, 1), periodic=(True, False, True))
    assert porosim.Domain.from_dict(box.as_dict()) == box


def test_radius_laws_named_and_frozen():
    u = porosim.distribution("uniform", low=20 * units.um, high=40 * units.um)
    assert u.mean == pytest.approx(30e-6)
    w = porosim.distribution(scipy.stats.weibull_min(3.55, scale=15.7 * units.um))
    assert w.mean == pytest.approx(scipy.stats.weibull_min(3.55, scale=15.7e-6).mean())
    ln = porosim.distribution("lognormal", mean=10e-6, std=2e-6)
    assert ln.mean == pytest.approx(10e-6, rel=1e-9) and ln.std == pytest.approx(2e-6, rel=1e-9)
    c = porosim.distribution("constant", radius=5e-6)
    assert np.all(c.sample(4, 0) == 5e-6)


def test_truncation_follows_the_conditional_law():
    law = scipy.stats.norm(10e-6, 3e-6)
    d = porosim.distribution(law, low=8e-6, high=14e-6)
    r = d.sample(20000, np.random.default_rng(1))
    assert r.min() >= 8e-6 and r.max() <= 14e-6
    assert scipy.stats.kstest(r, d.cdf).pvalue > 1e-3
    exact = scipy.stats.truncnorm((8 - 10) / 3, (14 - 10) / 3, loc=10e-6, scale=3e-6)
    assert d.mean == pytest.approx(exact.mean(), rel=1e-8)
    assert d.std == pytest.approx(exact.std(), rel=1e-6)
    assert np.allclose(d.pdf([9e-6, 20e-6]), [exact.pdf(9e-6), 0.0])


@given(st.integers(0, 2**32 - 1))
def test_same_seed_same_radii(seed):
    d = porosim.distribution("gamma", shape=2.0, scale=5e-6)
    assert np.array_equal(d.sample(10, seed), d.sample(10, seed))
    assert np.all(d.sample(10, seed) > 0)


@pytest.mark.parametrize("make, match", [
    (lambda: porosim.distribution(scipy.stats.norm(1e-6, 1e-6)), "negative support"),
    (lambda: porosim.distribution("normal", mean=0.0, std=1e-6), "negative support"),
    (lambda: porosim.distribution("uniform", low=-1e-6, high=1e-6), "low"),
    (lambda: porosim.distribution("uniform", low=2e-6, high=1e-6), "high"),
    (lambda: porosim.distribution(scipy.stats.norm(1e-5, 1e-6), low=3e-5, high=2e-5), "low"),
    (lambda: porosim.distribution("weibull", shape=np.nan, scale=1.0), "shape"),
    (lambda: porosim.distribution("uniform", low=1e-6), "needs parameter"),
    (lambda: porosim.distribution("uniform", low=1e-6, high=2e-6, mean=3), "no parameter 'mean'"),
    (lambda: porosim.distribution("nope"), "known distributions: constant"),
])
def test_bad_radius_laws(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_negative_tail_too_small_to_matter_is_cut_at_zero():
    d = porosim.distribution(scipy.stats.norm(10e-6, 1e-6))
    assert d.support[0] == 0.0
    assert np.all(d.sample(1000, 0) > 0)


def test_density_normalisation_analytic_matches_quadrature():
    box = Box((4e-3, 2e-3, 1e-3))
    dens = porosim.density("normal", axis="x", mean=2.25e-3, std=0.5e-3) * porosim.density(
        "exponential", axis="z", scale=0.4e-3)
    pdf = dens.normalized(box)
    from porosim.densities import _quadrature_points
    pts, w = _quadrature_points(box, cells=96)
    assert pdf(pts).sum() * w == pytest.approx(1.0, rel=2e-3)
    wrapped = porosim.density(lambda p: dens(p, box))  # same law as a callable: quadrature path
    assert wrapped.integral(box) == pytest.approx(dens.integral(box), rel=2e-3)
    assert porosim.density("uniform").normalized(box)(pts).max() == pytest.approx(1 / box.volume)
    assert porosim.density("product", factors=[dens]).integral(box) == pytest.approx(dens.integral(box))


def test_density_errors():
    with pytest.raises(ParameterError, match="axis"):
        porosim.density("normal", axis="w", mean=0, std=1)
    with pytest.raises(ParameterError, match="std"):
        porosim.density("normal", axis="x", mean=0, std=-1)
    zero = porosim.density(lambda p: np.zeros(len(p)))
    with pytest.raises(ParameterError, match="integrates to 0"):
        zero.normalized(Box((1, 1, 1)))
    with pytest.raises(ParameterError, match="returned shape"):
        porosim.density(lambda p: np.ones(3))(np.zeros((5, 3)))

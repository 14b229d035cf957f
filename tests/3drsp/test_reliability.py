"""Issue 15, items 2 and 9: 3drsp-method1 in small curved domains (the seed cluster is
inside, a too-small domain is a ParameterError that names it and the size that works, a
zero hemisphere radius removes nothing), unreachable body goals are said, and every
result is checked inside its domain (``porosim.validate.check_inside``)."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
import scipy.stats

import porosim
from porosim.errors import PackingError, ParameterError
from porosim.validate import check_inside
from porosim_3drsp import PartialPackingWarning

UM = 1e-6
ONE_UM = porosim.distribution(scipy.stats.uniform(1 * UM, 1e-6 * UM))   # radius 1 um
WEIBULL = porosim.distribution(scipy.stats.weibull_min(3.55, scale=15.7e-6))


def test_seed_cluster_is_inside_when_no_corner_fits():
    # the hemispheres (radius 3.5 um) take every corner; the seed must avoid them too
    dom = porosim.domain("hemisphere", lengths=(20 * UM, 7 * UM, 7 * UM), radii=(3.5 * UM, 3.5 * UM))
    for seed in range(5):
        p = porosim.packer("3drsp-method1", face_goal=0.4, body_goal=0.3).pack(dom, ONE_UM, seed=seed)
        assert p.arrays["stage"][0] == 4                     # SEED: no corner sphere
        assert dom.contains(p.positions, p.radii).all()
        assert len(p.overlaps(p.info["overlap_tolerance"])[0]) == 0


def test_too_small_a_domain_names_it_and_the_size_that_works():
    dom = porosim.domain("hemisphere", lengths=(7 * UM,) * 3, radii=(3.5 * UM, 3.5 * UM))
    with pytest.raises(ParameterError, match=r"domain=Hemisphere\(.*too small.*scaled by") as e:
        porosim.packer("3drsp-method1").pack(dom, ONE_UM, seed=0)
    scale = float(re.search(r"scaled by ([0-9.]+)", str(e.value)).group(1))
    big = porosim.domain("hemisphere", lengths=(7 * UM * scale,) * 3,
                         radii=(3.5 * UM * scale, 3.5 * UM * scale))
    p = porosim.packer("3drsp-method1", face_goal=0.4, body_goal=0.3).pack(big, ONE_UM, seed=0)
    assert len(p) > 3 and big.contains(p.positions, p.radii).all()


def test_a_zero_hemisphere_radius_removes_nothing():
    L = 12 * WEIBULL.mean
    dom = porosim.domain("hemisphere", lengths=(L,) * 3, radii=(0.0, 0.4 * L))
    p = porosim.packer("3drsp-method1", face_goal=0.4, body_goal=0.4).pack(dom, WEIBULL, seed=0)
    assert [c.face for c in dom.cavities] == ["hemisphere1"]
    assert dom.contains(p.positions, p.radii).all()
    assert p.arrays["face_hemisphere0"].sum() == 0 and p.arrays["face_hemisphere1"].sum() > 0


def test_an_unreachable_body_goal_is_said():
    box = porosim.domain("box", lengths=(10 * WEIBULL.mean,) * 3)
    with pytest.warns(PartialPackingWarning, match=r"could not reach body_goal=0.9.*fraction of 0\.[45]"):
        p = porosim.packer("3drsp-method1", body_goal=0.9).pack(box, WEIBULL, seed=0)
    assert p.info["target_reached"] is False and p.info["unit_brick_fraction"] < 0.6
    with pytest.raises(PackingError, match=r"3drsp-method1 could not reach body_goal=0.9"):
        porosim.packer("3drsp-method1", body_goal=0.9, allow_partial=False).pack(box, WEIBULL, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        q = porosim.packer("3drsp-method1", body_goal=0.9, allow_partial=True).pack(box, WEIBULL, seed=0)
        assert np.array_equal(q.positions, p.positions)
        r = porosim.packer("3drsp-method1", body_goal=0.3).pack(box, WEIBULL, seed=0)
    assert r.info["target_reached"] is True
    # method 2: the paper's 0.9 is a cap ("until no further sphere fits"), silent by default
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m2 = porosim.packer("3drsp-method2").pack(box, WEIBULL, seed=0)
    assert m2.info["target_reached"] is False
    with pytest.raises(PackingError, match=r"3drsp-method2 could not reach body_goal=0.9"):
        porosim.packer("3drsp-method2", allow_partial=False).pack(box, WEIBULL, seed=0)
    with pytest.raises(ParameterError, match="allow_partial"):
        porosim.packer("3drsp-method1", allow_partial="yes")


def test_check_inside_refuses_a_sphere_outside():
    box = porosim.domain("box", lengths=(1.0, 1.0, 1.0))
    ok = porosim.Packing([[0.5, 0.5, 0.5]], [0.1], box)
    assert check_inside(ok, "mine") is ok
    bad = porosim.Packing([[0.5, 0.5, 0.5], [0.95, 0.5, 0.5]], [0.1, 0.1], box)
    with pytest.raises(PackingError, match=r"mine produced 1 of 2 spheres not inside Box.*sphere 1"):
        check_inside(bad, "mine")


def test_a_box_narrower_than_a_mean_diameter_names_the_domain_not_bricks():
    box = porosim.domain("box", lengths=(1.5 * WEIBULL.mean, 10 * WEIBULL.mean, 10 * WEIBULL.mean))
    for name in ("3drsp-method1", "3drsp-method2"):
        with pytest.raises(ParameterError, match=r"domain=Box\(.*too small for 3drsp-method.*one mean diameter"):
            porosim.packer(name).pack(box, WEIBULL, seed=0)
    with pytest.raises(ParameterError, match=r"bricks=\(2, 1, 1\) is invalid: the unit brick"):
        porosim.packer("3drsp-method2", bricks=(2, 1, 1)).pack(
            porosim.domain("box", lengths=(3 * WEIBULL.mean, 10 * WEIBULL.mean, 10 * WEIBULL.mean)),
            WEIBULL, seed=0)

"""The hemisphere domain (3DRSP Example 3): exact volume, signed distance, faces,
serialisation, validation, and 3drsp-method1 filling it."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats
from hypothesis import given
from hypothesis import strategies as st

import porosim
from porosim.errors import ParameterError

L = 1e-3


def make(radii=(0.5 * L, 0.5 * L), lengths=(L, L, L), origin=(0, 0, 0)):
    return porosim.domain("hemisphere", lengths=lengths, radii=radii, origin=origin)


def test_registered_and_a_domain():
    assert "hemisphere" in porosim.available("domains")
    dom = make()
    assert isinstance(dom, porosim.Domain)
    assert dom.faces == ("xmin", "xmax", "ymin", "ymax", "zmin", "zmax", "hemisphere0", "hemisphere1")
    assert dom.periodic == (False, False, False)


@given(st.floats(0.0, 0.5), st.floats(0.0, 0.5), st.floats(1.0, 1.5))
def test_volume_is_box_minus_two_half_balls(f0, f1, sx):
    lengths = (sx * L, L, L)
    dom = make((f0 * L, f1 * L), lengths)
    exact = sx * L ** 3 - 2 / 3 * math.pi * ((f0 * L) ** 3 + (f1 * L) ** 3)
    assert dom.volume == pytest.approx(exact, rel=1e-14)


def test_volume_agrees_with_monte_carlo():
    dom = make((0.2 * L, 0.4 * L), (1.3 * L, L, L))
    rng = np.random.default_rng(0)
    pts = rng.random((400_000, 3)) * dom.lengths
    frac = np.mean(dom.signed_distance(pts) <= 0)
    assert frac * np.prod(dom.lengths) == pytest.approx(dom.volume, rel=5e-3)


@given(st.floats(0.05, 0.5), st.floats(0.05, 0.5), st.integers(0, 1000))
def test_signed_distance_inside_is_exact(f0, f1, seed):
    """Inside, |sd| equals the distance to a dense sample of the boundary (to its spacing)."""
    dom = make((f0 * L, f1 * L))
    rng = np.random.default_rng(seed)
    p = rng.random((200, 3)) * L
    sd = dom.signed_distance(p)
    inside = sd < 0
    # boundary samples: box faces (outside the balls) and hemispheres (inside the box)
    g = np.linspace(0, L, 61)
    u, v = np.meshgrid(g, g, indexing="ij")
    u, v = u.ravel(), v.ravel()
    pts = []
    for a in range(3):
        for side in (0, L):
            q = np.zeros((len(u), 3))
            q[:, a] = side
            q[:, (a + 1) % 3], q[:, (a + 2) % 3] = u, v
            pts.append(q)
    for c, r in zip(dom.centres, dom.radii):
        w = rng.normal(size=(20000, 3))
        pts.append(c + r * w / np.linalg.norm(w, axis=1)[:, None])
    pts = np.concatenate(pts)
    pts = pts[np.abs(dom.signed_distance(pts)) <= 1e-12 * L]
    from scipy.spatial import cKDTree
    d, _ = cKDTree(pts).query(p[inside])
    assert np.all(-sd[inside] <= d + 1e-12 * L)          # never farther than a boundary point
    assert np.all(d + sd[inside] <= 0.03 * L)            # and close to the nearest sample


def test_contains_and_face_distance():
    dom = make()
    c = np.array([[0.5 * L, 0.1 * L, 0.1 * L], [0.1 * L, 0.5 * L, 0.5 * L], [0.05 * L, 0.05 * L, 0.05 * L]])
    assert dom.contains(c, [0.01 * L] * 3).tolist() == [True, False, True]
    mid = [[0.5 * L, 0.5 * L, 0.5 * L]]        # where the two hemispheres touch
    assert dom.signed_distance(mid)[0] == pytest.approx(0.0, abs=1e-15)
    assert dom.face_distance("hemisphere0", mid)[0] == pytest.approx(0.0, abs=1e-15)
    assert dom.face_distance("xmax", mid)[0] == pytest.approx(0.5 * L)
    assert dom.face_area("hemisphere1") == pytest.approx(2 * math.pi * (0.5 * L) ** 2)
    assert dom.face_area("xmin") == pytest.approx(L * L - math.pi * (0.5 * L) ** 2)
    with pytest.raises(ParameterError, match="face"):
        dom.face_distance("top", c)


def test_as_dict_round_trip_and_equality():
    dom = make((0.2 * L, 0.4 * L), (1.3 * L, L, L), (1e-3, 0, -1e-3))
    back = porosim.Domain.from_dict(dom.as_dict())
    assert back == dom and back.params == dom.params
    assert back.volume == dom.volume


@pytest.mark.parametrize("kw", [dict(radii=(0.6 * L, 0.1 * L)), dict(radii=(-1e-4, 0)),
                                dict(radii=(0.1 * L,)), dict(lengths=(L, 0, L))])
def test_bad_parameters(kw):
    args = dict(lengths=(L, L, L), radii=(0.1 * L, 0.1 * L))
    args.update(kw)
    with pytest.raises(ParameterError):
        porosim.domain("hemisphere", **args)


def test_method1_fills_it_touching_the_curved_faces():
    w = porosim.distribution(scipy.stats.weibull_min(3.55, scale=15.7e-6))
    side = 12 * w.mean
    dom = make((0.5 * side, 0.3 * side), (side, side, side))
    p = porosim.packer("3drsp-method1", face_goal=0.4, body_goal=0.4, contact=0.1).pack(dom, w, seed=0)
    assert p.domain is dom
    assert dom.contains(p.positions, p.radii).all()
    assert len(p.overlaps(tolerance=p.info["overlap_tolerance"])[0]) == 0
    tol = p.info["contact_tolerance"]
    for face in dom.faces:
        want = dom.face_distance(face, p.positions) - p.radii <= tol
        assert np.array_equal(p.arrays[f"face_{face}"], want)
    assert p.arrays["face_hemisphere0"].sum() > 5 and p.arrays["face_hemisphere1"].sum() > 5
    assert p.info["face_coverage"]["hemisphere0"] >= 0.4 or \
        p.info["stages"]["face hemisphere0"]["stop"] != "goal"


def test_it_declares_its_capabilities():
    dom = make((0.5 * L, 0.0), (L, L, L))           # only the xmin hemisphere cut out
    (cav,) = dom.cavities
    assert isinstance(cav, porosim.Cavity) and cav.face == "hemisphere0"
    assert cav.radius == 0.5 * L and np.allclose(cav.centre, [0, 0.5 * L, 0.5 * L])
    assert dom.bounds_minus_cavities and not dom.fills_bounds
    assert dom.plane_faces == ("xmin", "xmax", "ymin", "ymax", "zmin", "zmax")
    assert dom.curved_faces == ("hemisphere1",)     # radius 0: a face of no area
    other = make((0.0, 0.3 * L), (L, L, L))
    assert [c.face for c in other.cavities] == ["hemisphere1"]


def test_method1_names_the_faces_of_a_single_hemisphere_by_the_domain():
    """With R0 = 0 the only cavity is the ball at xmax, face hemisphere1: the packer
    fills and reports it under the name the domain declares (not by its list index)."""
    w = porosim.distribution(scipy.stats.weibull_min(3.55, scale=15.7e-6))
    side = 10 * w.mean
    dom = make((0.0, 0.4 * side), (side, side, side))
    p = porosim.packer("3drsp-method1", face_goal=0.4, body_goal=0.3, contact=0.1).pack(dom, w, seed=1)
    assert dom.contains(p.positions, p.radii).all()
    assert "face hemisphere1" in p.info["stages"] and "face hemisphere0" not in p.info["stages"]
    assert p.info["face_coverage"]["hemisphere1"] >= 0.4 - 1e-9
    assert p.arrays["face_hemisphere1"].sum() > 5

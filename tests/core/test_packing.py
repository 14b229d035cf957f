"""Packing invariants: slicing, copy, extend, contact graph, round trips (exact)."""

import ase.io
import numpy as np
import pytest
from hypothesis import given, strategies as st

import porosim
from porosim import Box, Packing, ParameterError
from porosim.testing import brute_force_pairs, packings


def test_contract_single_sphere_in_periodic_cell():
    L, a = 1e-4, 3e-5
    cell = porosim.domain("box", lengths=(L, L, L), periodic=(True, True, True))
    one = Packing(positions=[[L / 2] * 3], radii=[a], domain=cell)
    assert len(one) == 1
    assert one.volume_fraction == pytest.approx(4 / 3 * np.pi * a**3 / L**3, rel=1e-14)
    assert one.contacts().number_of_edges() == 0


@given(packings())
def test_contact_graph_equals_brute_force(p):
    tol = 0.05 * float(p.domain.lengths.min())
    g = p.contacts(tolerance=tol)
    assert set(g.nodes) == set(range(len(p)))
    assert {tuple(sorted(e)) for e in g.edges} == brute_force_pairs(p, tol)
    for i, j, data in g.edges(data=True):
        assert data["gap"] <= tol
    for k, data in g.nodes(data=True):
        assert data["radius"] == p.radii[k]
    z = p.coordination_numbers(tol)
    assert np.array_equal(z, np.array([g.degree(k) for k in range(len(p))], dtype=np.int64))


@given(packings())
def test_overlaps_are_negative_gaps(p):
    i, j, depth = p.overlaps()
    assert np.all(depth > 0)
    assert {(int(a), int(b)) for a, b in zip(i, j)} == {
        e for e in brute_force_pairs(p, 0.0)
        if np.linalg.norm(_min_image(p, e)) < p.radii[e[0]] + p.radii[e[1]]}


def _min_image(p, e):
    from porosim.neighbors import minimum_image
    lo, hi = p.domain.bounds
    return minimum_image((p.positions[e[1]] - p.positions[e[0]])[None], hi - lo, p.domain.periodic)


@given(packings(), st.data())
def test_slicing_remaps_arrays_and_keeps_info(p, data):
    mask = np.array(data.draw(st.lists(st.booleans(), min_size=len(p), max_size=len(p))), dtype=bool)
    q = p[mask]
    assert len(q) == int(mask.sum())
    assert np.array_equal(q.positions, p.positions[mask])
    assert np.array_equal(q.radii, p.radii[mask])
    for k, v in p.arrays.items():
        assert np.array_equal(q.arrays[k], v[mask])
    assert q.info == p.info and q.info is not p.info
    idx = list(np.flatnonzero(mask))[::-1]
    r = p[idx]
    assert np.array_equal(r.radii, p.radii[idx])
    if len(p):
        s = p[-1]
        assert s.index == len(p) - 1 and s.radius == p.radii[-1]


@given(packings(), packings())
def test_copy_and_extend(p, q):
    c = p.copy()
    assert c == p
    if len(c):
        moved = c.positions.copy()
        moved[0, 0] += 1.0
        c.positions = moved
        assert c != p
    n = len(p)
    if q.domain != p.domain:
        with pytest.raises(ParameterError, match="other.domain=.*must equal this packing's domain"):
            p + q
        q = Packing(q.positions, q.radii, p.domain, info=q.info, arrays=q.arrays)
    both = p + q
    assert len(both) == n + len(q)
    assert np.array_equal(both.radii[n:], q.radii)
    for k in set(p.arrays) | set(q.arrays):
        arr = both.arrays[k]
        assert len(arr) == n + len(q)
        if k not in p.arrays:
            assert not np.any(arr[:n])
        if k not in q.arrays:
            assert not np.any(arr[n:])


@given(packings())
def test_netcdf_round_trip_is_exact(tmp_path_factory, p):
    path = tmp_path_factory.mktemp("nc") / "bed.nc"
    p.write(path)
    q = Packing.read(path)
    assert q == p
    assert q.info == p.info  # tuples stay tuples, nested dicts survive
    assert all(q.arrays[k].dtype == v.dtype for k, v in p.arrays.items())


@given(packings())
def test_dict_and_atoms_round_trips_are_exact(p):
    assert Packing.from_dict(p.as_dict()) == p
    atoms = p.to_atoms()
    assert np.allclose(atoms.arrays["radii"], p.radii * 1e10)
    assert tuple(atoms.pbc) == p.domain.periodic
    assert Packing.from_atoms(atoms) == p


def test_from_atoms_follows_edits_made_in_ase():
    box = Box((1e-3,) * 3)
    p = Packing([[1e-4] * 3, [5e-4] * 3], [5e-5, 6e-5], box)
    atoms = p.to_atoms()
    atoms.positions[0] += 10.0  # 10 Å = 1 nm
    q = Packing.from_atoms(atoms)
    assert q.positions[0, 0] == pytest.approx(1e-4 + 1e-9, rel=1e-9)


@pytest.mark.parametrize("fmt", ["extxyz", "lammps-data"])
def test_ase_file_formats(tmp_path, fmt):
    box = Box((1e-4, 2e-4, 3e-4))
    p = Packing([[2e-5, 3e-5, 4e-5], [6e-5, 1e-4, 2e-4]], [1e-5, 2e-5], box)
    path = tmp_path / f"bed.{fmt}"
    ase.io.write(path, p.to_atoms(), format=fmt)
    back = ase.io.read(path, format=fmt)
    assert np.allclose(back.positions * 1e-10, p.positions, rtol=1e-7)
    if fmt == "extxyz":
        q = Packing.from_atoms(back, domain=box)
        assert np.allclose(q.radii, p.radii, rtol=1e-7)


def test_volume_fraction_counts_only_the_part_inside():
    box = Box((1.0, 1.0, 1.0))
    half = Packing([[0.5, 0.5, 0.0]], [0.2], box)  # centre on the zmin wall: half inside
    assert half.volume_fraction == pytest.approx(0.5 * 4 / 3 * np.pi * 0.2**3, rel=0.03)


@pytest.mark.parametrize("kwargs, match", [
    ({"positions": [[0, 0]], "radii": [1]}, "shape"),
    ({"positions": [[0, 0, 0]], "radii": [1, 2]}, "wrong length"),
    ({"positions": [[0, 0, np.nan]], "radii": [1]}, "NaN"),
    ({"positions": [[0, 0, 0]], "radii": [-1]}, "radii"),
    ({"positions": [[0, 0, 0]], "radii": [np.nan]}, "radii"),
    ({"positions": [[0, 0, 0]], "radii": [0.0]}, "radii"),
])
def test_bad_packing_input(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        Packing(domain=Box((1, 1, 1)), **kwargs)


def test_bad_arrays_and_domain():
    with pytest.raises(ParameterError, match="wrong length: 1 != 2"):
        Packing([[0, 0, 0], [1, 1, 1]], [1, 1], Box((2, 2, 2)), arrays={"t": [1.0]})
    with pytest.raises(ParameterError, match="domain"):
        Packing([[0, 0, 0]], [1], domain=None)

"""The public voxel image: its definition (cell centres, periodic wrap, partial volume),
its NumPy twin, and the LBM using exactly the core's voxelisation."""

import math

import numpy as np
import pytest
from hypothesis import given, strategies as st
from hypothesis.extra.numpy import arrays

import porosim
from porosim import ParameterError
from porosim.image import solid_fractions, to_image, voxelise


def naive_voxelise(centres, radii, shape, periodic):
    """Every cell against every sphere and each of its 27 periodic images (slow, plain)."""
    nz, ny, nx = shape
    z, y, x = np.meshgrid(*(np.arange(n) + 0.5 for n in shape), indexing="ij")
    solid = np.zeros(shape, bool)
    shifts = [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)
              if (periodic[0] or a == 0) and (periodic[1] or b == 0) and (periodic[2] or c == 0)]
    for (cx, cy, cz), r in zip(centres, radii):
        for a, b, c in shifts:
            d2 = (x - cx - a * nx) ** 2 + (y - cy - b * ny) ** 2 + (z - cz - c * nz) ** 2
            solid |= d2 < r * r
    return solid


@given(n=st.integers(0, 6), shape=st.tuples(*(st.integers(1, 12),) * 3),
       periodic=st.tuples(*(st.booleans(),) * 3), data=st.data())
def test_voxelise_matches_its_numpy_twin(n, shape, periodic, data):
    nz, ny, nx = shape
    unit = data.draw(arrays(np.float64, (n, 3), elements=st.floats(-0.2, 1.2)))
    centres = unit * np.array([nx, ny, nz])
    radii = data.draw(arrays(np.float64, n, elements=st.floats(0.1, 5.0)))
    got = voxelise(centres, radii, shape, periodic)
    assert np.array_equal(got, naive_voxelise(centres, radii, shape, periodic))


@given(n=st.integers(0, 6), shape=st.tuples(*(st.integers(1, 12),) * 3),
       periodic=st.tuples(*(st.booleans(),) * 3), axis=st.sampled_from("xyz"), data=st.data())
def test_voxelise_windows_are_slices_of_the_whole(n, shape, periodic, axis, data):
    # an MPI rank voxelises only its slab: window=(axis, a, b) is the whole mask's slice
    nz, ny, nx = shape
    centres = data.draw(arrays(np.float64, (n, 3), elements=st.floats(-0.2, 1.2))) * [nx, ny, nz]
    radii = data.draw(arrays(np.float64, n, elements=st.floats(0.1, 5.0)))
    whole = voxelise(centres, radii, shape, periodic)
    m = shape[2 - "xyz".index(axis)]
    a = data.draw(st.integers(0, m))
    b = data.draw(st.integers(a, m))
    cut = [slice(None)] * 3
    cut[2 - "xyz".index(axis)] = slice(a, b)
    got = voxelise(centres, radii, shape, periodic, window=(axis, a, b))
    assert np.array_equal(got, whole[tuple(cut)])


def test_voxelise_refuses_a_bad_window():
    with pytest.raises(ParameterError, match="window axis='w' is invalid"):
        voxelise([[1.0, 1, 1]], [1.0], (4, 4, 4), window=("w", 0, 2))
    with pytest.raises(ParameterError, match="window stop=5 is invalid"):
        voxelise([[1.0, 1, 1]], [1.0], (4, 4, 4), window=("z", 0, 5))
    with pytest.raises(ParameterError, match="window=3 is invalid"):
        voxelise([[1.0, 1, 1]], [1.0], (4, 4, 4), window=3)


@given(r=st.floats(0.5, 6.0), c=arrays(np.float64, 3, elements=st.floats(5.0, 11.0)))
def test_partial_volume_is_the_sphere_volume_and_brackets_the_binary_image(r, c):
    shape = (16, 16, 16)
    frac = solid_fractions(c[None], [r], shape, samples=8)
    assert frac.min() >= 0 and frac.max() <= 1
    # a sub-grid of 8^3 points per cell: the volume error is a surface term, O(r^2 / 8)
    assert abs(frac.sum() - 4 / 3 * math.pi * r**3) <= 4 * math.pi * r**2 * 0.1 + 0.05
    binary = voxelise(c[None], [r], shape)
    assert np.all(frac[binary] > 0)          # a solid centre means some solid in the cell
    full = frac == 1.0
    assert np.all(binary[full])              # a full cell has a solid centre


def test_to_image_coordinates_units_and_periodic_wrap():
    L = 1e-4
    cell = porosim.Box((L, L, 2 * L), periodic=(True, True, False))
    p = porosim.Packing([[0.0, 0.5 * L, L]], [0.3 * L], cell)  # crosses x = 0
    im = p.to_image(resolution=40)
    assert im.dims == ("z", "y", "x") and im.shape == (40, 20, 20)
    assert im.dtype == bool and im.attrs["voxel_size"] == pytest.approx(2 * L / 40)
    assert im["x"].attrs["units"] == "m" and im["x"][0] == pytest.approx(L / 40)
    assert np.allclose(np.diff(im["z"].values), 2 * L / 40)
    # both ends of the x axis hold half the sphere each (the periodic image)
    assert im.isel(x=0).sum() == im.isel(x=-1).sum() > 0
    vol = float(im.sum()) * im.attrs["voxel_size"] ** 3
    assert vol == pytest.approx(4 / 3 * math.pi * (0.3 * L) ** 3, rel=0.05)
    frac = p.to_image(resolution=40, partial_volume=True)
    assert frac.dtype == np.float32
    assert float(frac.sum()) * frac.attrs["voxel_size"] ** 3 == pytest.approx(
        4 / 3 * math.pi * (0.3 * L) ** 3, rel=0.01)


def test_walls_drop_what_is_beyond_them():
    box = porosim.Box((1e-4,) * 3)
    p = porosim.Packing([[0.0, 5e-5, 5e-5]], [3e-5], box)
    im = p.to_image(resolution=50)
    half = 0.5 * 4 / 3 * math.pi * 3e-5**3
    assert float(im.sum()) * im.attrs["voxel_size"] ** 3 == pytest.approx(half, rel=0.05)


def test_curved_domain_outside_counts_as_solid_by_default():
    L = 1e-3
    dom = porosim.domain("hemisphere", lengths=(L, L, L), radii=(0.3 * L, 0.3 * L))
    empty = porosim.Packing(np.zeros((0, 3)), [], dom)
    solid = empty.to_image(resolution=32)
    assert 0 < float(solid.mean()) < 1  # the two hemispheres
    assert float(solid.mean()) == pytest.approx(1 - dom.volume / L**3, abs=0.02)
    assert not empty.to_image(resolution=32, outside="pore").any()


@pytest.mark.parametrize("kwargs, name", [({"resolution": 0}, "resolution"),
                                           ({"resolution": 2.5}, "resolution"),
                                           ({"partial_volume": "yes"}, "partial_volume"),
                                           ({"samples": 0}, "samples"),
                                           ({"outside": "air"}, "outside")])
def test_bad_parameters_are_named(kwargs, name):
    p = porosim.Packing([[5e-5] * 3], [1e-5], porosim.Box((1e-4,) * 3))
    with pytest.raises(ParameterError, match=name):
        to_image(p, **{"resolution": 8, **kwargs})


def test_lbm_uses_the_core_voxelisation():
    from porosim_lbm import voxel
    from porosim_lbm.solver import LBMSolver  # noqa: F401
    assert voxel.voxelise is voxelise
    L = 1e-4
    cell = porosim.Box((L,) * 3, periodic=True)
    p = porosim.Packing([[0.2 * L, 0.5 * L, 0.9 * L], [0.7 * L, 0.3 * L, 0.4 * L]],
                        [0.25 * L, 0.2 * L], cell)
    solver = porosim.solver("lbm", resolution=24)
    _, _, solid, _, _ = solver.grid(p)
    assert np.array_equal(solid, p.to_image(resolution=24).values)

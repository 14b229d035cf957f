"""The voxel image of a packing: the public voxelisation (the LBM's, moved into the core).

Definition (also in ``docs/image.md``):

- Grid. The cell size is ``dx = max(L) / resolution`` (m), ``L`` the lengths of the domain's
  bounding box; an axis of length ``L_a`` has ``max(1, rint(L_a / dx))`` cells. Cell
  ``(i, j, k)`` has its centre at ``lo + (i + 1/2, j + 1/2, k + 1/2) dx``; the array is
  indexed ``[z, y, x]`` (z slowest, the order PoreSpy and the LBM use).
- Binary image (default). A cell is solid when its centre lies strictly inside a sphere.
- Periodic wrap. On a periodic axis a sphere that crosses the boundary also fills the
  cells of its periodic image; on a wall axis the part beyond the box is dropped.
- Partial volume (``partial_volume=True``). Each cell holds its solid fraction: cells a
  sphere surface may cut get ``samples**2`` lines along x through a regular (y, z)
  sub-grid of the cell, each adding the exact length of its chord inside the cell (the
  others are 0 or 1 exactly). Fractions of different
  spheres add, clipped at 1: exact for non-overlapping spheres up to the sub-grid error.
- Curved domains (``domain.fills_bounds`` false). With ``outside="solid"`` (default, as
  the LBM does) cells whose centre lies outside the domain count as solid; with
  ``outside="pore"`` they are left as they are.
"""

from __future__ import annotations

import math

try:  # numba is not a dependency of the bare core: it comes with every kernel plugin
    import numba
except ImportError as exc:  # pragma: no cover - numba is installed with any plugin
    raise ImportError(f"{__name__} compiles its kernel with numba, which is not installed: "
                      "pip install 'porosim[analysis]' (or any plugin that compiles kernels)") from exc
import numpy as np

from .errors import ParameterError
from .validate import check_choice, check_int

AXES = ("x", "y", "z")


@numba.njit(cache=True, inline="always")
def wrap_index(i, n, periodic):
    """Index i on an axis of n cells: wrapped when periodic, else -1 when outside."""
    if periodic:
        return i % n
    return i if 0 <= i < n else -1


@numba.njit(cache=True, inline="always")
def cell_span(c, r):
    """First and last cell index whose centre may lie within r of c."""
    return math.floor(c - r - 0.5), math.ceil(c + r - 0.5)


@numba.njit(cache=True, error_model="numpy")
def _voxelise(centres, radii, shape, periodic, axis, lo, solid):
    """Solid cells of the window ``lo : lo + m`` along ``axis`` (0 = x, 1 = y, 2 = z; m the
    extent of ``solid`` along it) of the grid ``shape``; the whole grid is axis 2, lo 0."""
    nz, ny, nx = shape[0], shape[1], shape[2]
    # per axis: the window's first cell and its width (the whole axis but along ``axis``);
    # a wrapped index outside the grid is -1, so one test per index drops both (along x
    # only for a window along x: the innermost loop of the whole image stays as it was)
    ox, oy, oz = (lo if axis == 0 else 0), (lo if axis == 1 else 0), (lo if axis == 2 else 0)
    mz, my, mx = solid.shape[0], solid.shape[1], solid.shape[2]
    for s in range(radii.size):
        cx, cy, cz = centres[s, 0], centres[s, 1], centres[s, 2]
        r = radii[s]
        r2 = r * r
        (x0, x1), (y0, y1), (z0, z1) = cell_span(cx, r), cell_span(cy, r), cell_span(cz, r)
        for k in range(z0, z1 + 1):
            kw = wrap_index(k, nz, periodic[2])
            if kw < 0:
                continue
            kw -= oz
            if kw < 0 or kw >= mz:
                continue
            dz = k + 0.5 - cz
            for j in range(y0, y1 + 1):
                jw = wrap_index(j, ny, periodic[1])
                if jw < 0:
                    continue
                jw -= oy
                if jw < 0 or jw >= my:
                    continue
                dy = j + 0.5 - cy
                rem = r2 - dy * dy - dz * dz
                if rem <= 0.0:
                    continue
                # only the chord of this row, with a cell of margin for rounding; the
                # test itself is unchanged (centre strictly inside)
                h = math.sqrt(rem)
                a0 = max(x0, math.floor(cx - h - 0.5) - 1)
                a1 = min(x1, math.ceil(cx + h - 0.5) + 1)
                if axis == 0:  # a window along x: the row's cells are checked
                    for i in range(a0, a1 + 1):
                        iw = wrap_index(i, nx, periodic[0]) - ox
                        if iw < 0 or iw >= mx:
                            continue
                        dx = i + 0.5 - cx
                        if dx * dx + dy * dy + dz * dz < r2:
                            solid[kw, jw, iw] = True
                    continue
                for i in range(a0, a1 + 1):  # the whole row (the loop of the whole image)
                    iw = wrap_index(i, nx, periodic[0])
                    if iw < 0:
                        continue
                    dx = i + 0.5 - cx
                    if dx * dx + dy * dy + dz * dz < r2:
                        solid[kw, jw, iw] = True
    return solid


@numba.njit(cache=True, error_model="numpy")
def _fractions(centres, radii, shape, periodic, samples, frac):
    """Solid fraction per cell: cells wholly inside (centre within r - sqrt(3)/2) count 1;
    cells a surface may cut get ``samples**2`` lines along x through their (y, z)
    sub-grid, each contributing the exact length of its chord inside the cell."""
    nz, ny, nx = shape[0], shape[1], shape[2]
    hd = 0.8660254037844386  # half the cell diagonal, sqrt(3)/2
    w = 1.0 / (samples * samples)
    for s in range(radii.size):
        cx, cy, cz = centres[s, 0], centres[s, 1], centres[s, 2]
        r = radii[s]
        r2 = r * r
        rin2 = (r - hd) * (r - hd) if r > hd else -1.0
        rout2 = (r + hd) * (r + hd)
        (x0, x1), (y0, y1), (z0, z1) = cell_span(cx, r + 0.5), cell_span(cy, r + 0.5), cell_span(cz, r + 0.5)
        for k in range(z0, z1 + 1):
            kw = wrap_index(k, nz, periodic[2])
            if kw < 0:
                continue
            dz = k + 0.5 - cz
            for j in range(y0, y1 + 1):
                jw = wrap_index(j, ny, periodic[1])
                if jw < 0:
                    continue
                dy = j + 0.5 - cy
                rem = rout2 - dy * dy - dz * dz
                if rem <= 0.0:
                    continue
                h = math.sqrt(rem)
                a0 = max(x0, math.floor(cx - h - 0.5) - 1)
                a1 = min(x1, math.ceil(cx + h - 0.5) + 1)
                for i in range(a0, a1 + 1):
                    iw = wrap_index(i, nx, periodic[0])
                    if iw < 0:
                        continue
                    dx = i + 0.5 - cx
                    d2 = dx * dx + dy * dy + dz * dz
                    if d2 >= rout2:
                        continue
                    if d2 < rin2:
                        frac[kw, jw, iw] += 1.0
                        continue
                    f = 0.0
                    for a in range(samples):
                        sz = k + (a + 0.5) / samples - cz
                        for b in range(samples):
                            sy = j + (b + 0.5) / samples - cy
                            c2 = r2 - sy * sy - sz * sz
                            if c2 <= 0.0:
                                continue
                            c = math.sqrt(c2)
                            lo = max(i - cx, -c)
                            hi = min(i + 1.0 - cx, c)
                            if hi > lo:
                                f += hi - lo
                    frac[kw, jw, iw] += f * w
    return frac


def voxelise(centres, radii, shape, periodic=(False, False, False), *, window=None):
    """Solid mask ``[z, y, x]`` of ``shape`` for spheres given in lattice units.

    ``centres`` (N, 3) are (x, y, z) positions measured from the grid origin in cells,
    ``radii`` (N,) in cells, ``periodic`` per axis (x, y, z). A cell is solid when its
    centre lies strictly inside a sphere.  ``window=(axis, start, stop)`` (axis "x", "y" or
    "z") gives only the cells ``start:stop`` along that axis - the same cells as the slice
    of the whole mask (an MPI rank's slab).
    """
    centres = np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 3)
    radii = np.ascontiguousarray(radii, dtype=np.float64).ravel()
    shape = tuple(int(s) for s in shape)
    axis, lo, hi = 2, 0, shape[0]
    if window is not None:
        try:
            name, lo, hi = window
        except (TypeError, ValueError):
            raise ParameterError(f"window={window!r} is invalid: give (axis, start, stop), e.g. "
                                 "('z', 0, 16)") from None
        axis = AXES.index(check_choice("window axis", name, AXES))
        n = shape[2 - axis]
        lo = check_int("window start", lo, minimum=0, maximum=n)
        hi = check_int("window stop", hi, minimum=lo, maximum=n)
    out = list(shape)
    out[2 - axis] = hi - lo
    solid = np.zeros(tuple(out), dtype=np.bool_)
    return _voxelise(centres, radii, np.array(shape, dtype=np.int64),
                     np.array(periodic, dtype=np.bool_), axis, lo, solid)


def solid_fractions(centres, radii, shape, periodic=(False, False, False), samples=4):
    """Solid fraction ``[z, y, x]`` (float32, in [0, 1]) of each cell, lattice units as
    :func:`voxelise`, from ``samples**2`` exact chords where a surface may cut the cell."""
    centres = np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 3)
    radii = np.ascontiguousarray(radii, dtype=np.float64).ravel()
    frac = np.zeros(tuple(int(s) for s in shape), dtype=np.float32)
    _fractions(centres, radii, np.array(shape, dtype=np.int64),
               np.array(periodic, dtype=np.bool_), int(samples), frac)
    np.minimum(frac, 1.0, out=frac)
    return frac


def grid(domain, resolution):
    """Cell size ``dx`` (m), shape ``(nz, ny, nx)`` and origin ``lo`` (m) of the image grid."""
    lo, hi = (np.asarray(b, dtype=float) for b in domain.bounds)
    lengths = hi - lo
    dx = float(lengths.max()) / resolution
    n = np.maximum(1, np.rint(lengths / dx).astype(int))
    return dx, (int(n[2]), int(n[1]), int(n[0])), lo


def to_image(packing, resolution=128, *, partial_volume=False, samples=4, outside="solid"):
    """The voxelised solid of ``packing`` as an ``xarray.DataArray`` (dims z, y, x; m).

    Parameters
    ----------
    resolution : int
        Cells along the longest side of the domain's bounding box (>= 1).
    partial_volume : bool
        False: boolean image (cell centre inside a sphere). True: float32 solid fraction.
    samples : int
        Sub-grid lines per axis (y and z) for the partial-volume estimate (1 to 16).
    outside : {"solid", "pore"}
        What cells whose centre lies outside a curved domain count as.

    Examples
    --------
    >>> import porosim
    >>> cell = porosim.Box(lengths=(1e-4,) * 3, periodic=True)
    >>> p = porosim.Packing(positions=[[5e-5] * 3], radii=[3e-5], domain=cell)
    >>> im = p.to_image(resolution=64)
    >>> im.dims, round(float(im.mean()), 3)       # sphere volume / box volume = 0.1131
    (('z', 'y', 'x'), 0.112)
    >>> round(float(p.to_image(resolution=64, partial_volume=True).mean()), 4)
    0.1131
    """
    import xarray as xr
    resolution = check_int("resolution", resolution, minimum=1)
    if not isinstance(partial_volume, (bool, np.bool_)):
        raise ParameterError(f"partial_volume={partial_volume!r} is invalid: must be True or False")
    samples = check_int("samples", samples, minimum=1, maximum=16)
    outside = check_choice("outside", outside, ("solid", "pore"))
    domain = packing.domain
    dx, shape, lo = grid(domain, resolution)
    if math.prod(shape) > 2**34:
        raise ParameterError(f"resolution={resolution} is invalid: the image would have "
                             f"{math.prod(shape)} cells (at most 2**34)")
    periodic = tuple(bool(p) for p in domain.periodic)
    centres = (np.asarray(packing.positions, dtype=float) - lo) / dx
    radii = np.asarray(packing.radii, dtype=float) / dx
    if partial_volume:
        data = solid_fractions(centres, radii, shape, periodic, samples)
    else:
        data = voxelise(centres, radii, shape, periodic)
    if outside == "solid" and not getattr(domain, "fills_bounds", False):
        z, y, x = (np.arange(s) + 0.5 for s in shape)
        yy, xx = np.meshgrid(y, x, indexing="ij")
        for k in range(shape[0]):
            pts = np.column_stack([xx.ravel(), yy.ravel(), np.full(xx.size, z[k])]) * dx + lo
            out = (domain.signed_distance(pts) > 0).reshape(shape[1], shape[2])
            data[k][out] = 1
    coords = {}
    for a, name in enumerate(AXES):
        n = shape[2 - a]
        coords[name] = (name, lo[a] + (np.arange(n) + 0.5) * dx,
                        {"units": "m", "long_name": f"{name} of the cell centre", "axis": name.upper()})
    attrs = {"units": "1",
             "long_name": "solid fraction of the cell" if partial_volume else "cell is solid",
             "voxel_size": dx, "voxel_size_units": "m", "resolution": resolution,
             "partial_volume": int(bool(partial_volume)), "outside": outside,
             "periodic": [int(p) for p in periodic]}
    if partial_volume:
        attrs["samples"] = samples
    return xr.DataArray(data, dims=("z", "y", "x"), coords=coords, name="solid", attrs=attrs)

"""Warm start (grid sequencing): begin a fine run from the converged solution of a coarser grid.

The packing is solved first at half the resolution (a lattice of an eighth of the cells).
Its pressure (SI, scaled to ``pressure_gradient``) is interpolated trilinearly to the fine
cell centres and converted to the fine lattice's density for the drive it will use.  Its
velocity is carried over divided by the distance to the nearest wall: in a pore the
velocity grows from zero at the wall as that distance does (Poiseuille in a tube,
u ~ d (2R - d)), so u / d is smooth and interpolates well across the two grids' different
staircase walls, and the fine velocity is that ratio times the fine cell's own exact
distance to the sphere surfaces.  The fine populations start as the post-collision
equilibrium of that density and momentum (:meth:`FlowProblem.initialise`).  Stokes flow is
linear in the drive, so the conversion is exact up to the fine drive's estimate in the
pressure drive (``CS2 drho / nz``).  Same idea as multigrid's full-multigrid start (Brandt
1977, Math. Comp. 31, 333); the stopping rule is unchanged.

Why the run then measures every check as the mean of two steps (``solve(pair_mean=True)``):
a start that is not the fine grid's own solution excites period-2 modes of the lattice, in
which the momentum alternates in sign from one cell to the next along its own direction and
from one step to the next.  The discrete continuity and viscous operators of the lattice
barely see them (near-invariants of streaming and bounce-back), so they decay only as a power
law: at 64^3 a warm start measured k 1.7e-3 above the cold value after 2000 steps, and
1.7e-3 below one step later.  The mean of two consecutive steps cancels them (to 2.5e-7 of
k at 64^3); an exactly converged fine field as the start excites none (measured: 2e-7).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scipy import ndimage

from .lattice import CS2

#: Wall distances below this (cells) are clipped when the coarse velocity is divided by them:
#: a cell centre a hair off a sphere has a velocity too small to carry a ratio.
MIN_DISTANCE = 0.1


def coarse_fields(solver, packing):
    """Run ``solver`` at half its resolution (one process); the Dataset.  The coarse run is
    itself warm-started where ``warm_start="auto"`` says so for its resolution (a 1024^3
    run starts from 512^3, which starts from 256^3)."""
    params = {**solver.get_params(), "resolution": max(4, solver.resolution // 2),
              "warm_start": "auto", "mpi": "off", "threads": solver.threads}
    coarse = type(solver)(**params)
    return coarse._run(packing, ("flow",), False)


def _resample(arr, shape, dtype=np.float64):
    """Trilinear interpolation of a cell-centred array [z, y, x] to ``shape`` (same box),
    values beyond the outer centres held (``mode="nearest"``).  Separable: one axis at a
    time, so the largest temporary is the result itself (at 512^3 a coordinate grid for
    ``ndimage.map_coordinates`` would take 3 GiB)."""
    out = np.asarray(arr, dtype=dtype)
    for axis, (n, m) in enumerate(zip(shape, arr.shape)):
        x = np.clip((np.arange(n) + 0.5) * (m / n) - 0.5, 0, m - 1)
        i0 = np.minimum(np.floor(x).astype(np.intp), m - 1)
        i1 = np.minimum(i0 + 1, m - 1)
        sh = [1, 1, 1]
        sh[axis] = n
        w = (x - i0).astype(dtype).reshape(sh)
        lo = np.take(out, i0, axis=axis)
        lo *= 1 - w
        lo += w * np.take(out, i1, axis=axis)
        out = lo
    return out


@numba.njit(cache=True, error_model="numpy")
def _sphere_distance(centres, radii, shape, periodic, reach, out):
    """out[z, y, x] = min(out, distance from the cell centre to the nearest sphere surface)
    (cells; negative inside), for the cells within ``reach`` of a sphere."""
    nz, ny, nx = shape[0], shape[1], shape[2]
    n = (nx, ny, nz)
    for s in range(radii.size):
        r = radii[s]
        span = r + reach
        lo = [0, 0, 0]
        hi = [0, 0, 0]
        for a in range(3):
            lo[a] = math.floor(centres[s, a] - span - 0.5)
            hi[a] = math.ceil(centres[s, a] + span - 0.5)
            if not periodic[a]:
                lo[a] = max(lo[a], 0)
                hi[a] = min(hi[a], n[a] - 1)
            else:  # every cell's nearest image of the centre lies within half a period
                lo[a] = max(lo[a], math.floor(centres[s, a] - 0.5 * n[a]) - 1)
                hi[a] = min(hi[a], math.ceil(centres[s, a] + 0.5 * n[a]) + 1)
        for k in range(lo[2], hi[2] + 1):
            dz = k + 0.5 - centres[s, 2]
            kw = k % nz
            for j in range(lo[1], hi[1] + 1):
                dy = j + 0.5 - centres[s, 1]
                jw = j % ny
                for i in range(lo[0], hi[0] + 1):
                    dxx = i + 0.5 - centres[s, 0]
                    d = math.sqrt(dxx * dxx + dy * dy + dz * dz) - r
                    iw = i % nx
                    if d < out[kw, jw, iw]:
                        out[kw, jw, iw] = d
    return out


def wall_distance(centres, radii, shape, periodic, walls=(), reach=None):
    """Distance (cells) from each cell centre [z, y, x] of ``shape`` to the nearest sphere
    surface or wall face, clipped to >= 0; spheres in cells from the grid origin.  ``walls``:
    the axes (0 = x) whose two faces are walls.  Beyond ``reach`` cells (default: a mean
    radius) of every sphere the distance is capped there."""
    radii = np.asarray(radii, dtype=np.float64).ravel()
    if reach is None:
        reach = float(radii.mean()) if radii.size else float(max(shape))
    out = np.full(tuple(int(s) for s in shape), float(reach))
    if radii.size:
        _sphere_distance(np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 3), radii,
                         np.array(out.shape, dtype=np.int64), np.array(periodic, dtype=np.bool_),
                         float(reach), out)
    for a in walls:
        n = out.shape[2 - a]
        face = np.minimum(np.arange(n) + 0.5, n - np.arange(n) - 0.5)
        sh = [1, 1, 1]
        sh[2 - a] = n
        np.minimum(out, face.reshape(sh), out=out)
    return np.maximum(out, 0.0)


def _fill_solids(values, holes):
    """``values`` with each hole (True) given its nearest non-hole's value."""
    if holes.any() and not holes.all():
        idx = ndimage.distance_transform_edt(holes, return_distances=False, return_indices=True)
        return values[tuple(idx)]
    return np.where(holes, 0.0, values)


def start_state(ds, shape, dx, solver, perm, order, nb, g_lat, fluid, spheres=None):
    """(drho, j) on the fine internal lattice (flow along internal z, ``nb`` buffer planes)
    from the coarse Dataset ``ds``: the density deviation of the coarse pressure and the
    momentum of its velocity, in lattice units.  ``g_lat`` is the fine lattice pressure
    gradient (the force, or its estimate in the pressure drive), ``fluid`` the fine internal
    mask, ``order`` the component order of the internal frame.  ``spheres`` = (centres,
    radii, periodic, walls) in fine cells (physical frame, :meth:`Solver._geometry`):
    the velocity is interpolated as u / (wall distance); without it, u itself."""
    s_p = solver.pressure_gradient * dx / g_lat        # Pa per lattice pressure unit
    p_phys = ds["pressure"].values
    holes = np.isnan(p_phys)
    # solids take their nearest pore's pressure, so the interpolation next to a wall does
    # not mix in a value that is no pressure at all
    p_phys = _fill_solids(np.nan_to_num(p_phys, nan=0.0), holes)
    p_int = (_resample(p_phys, shape) / s_p).transpose(perm)   # lattice pressure, internal frame
    if ds.attrs["drive"] == "force":
        # the force drive's density carries no mean gradient: p = CS2 drho - g (z - nz/2)
        zc = np.arange(p_int.shape[0]) + 0.5
        drho = (p_int + g_lat * (zc - p_int.shape[0] / 2)[:, None, None]) / CS2
        drho -= drho[fluid].mean() if fluid.any() else 0.0   # the cold start's mass
    else:
        drho = p_int / CS2
    nu = (solver.tau - 0.5) / 3.0
    s_u = dx * dx * solver.pressure_gradient * nu / (solver.viscosity * g_lat)  # m/s per lattice u
    u_phys = np.nan_to_num(ds["velocity"].values)
    dtype = np.float32 if solver.precision == "float32" else np.float64
    if spheres is not None:
        centres, radii, periodic, walls = spheres
        scale = dx / float(ds.attrs["lattice_spacing"])      # coarse cells per fine cell
        d_c = wall_distance(centres * scale, radii * scale, ds.pressure.shape, periodic, walls)
        d_f = wall_distance(centres, radii, shape, periodic, walls).astype(dtype)
        d_f *= scale / s_u                                    # coarse cells / lattice u
        ratio = u_phys / np.maximum(d_c, MIN_DISTANCE)
    else:
        d_f, ratio = None, u_phys / s_u
    j = np.empty((3,) + drho.shape, dtype=dtype)   # internal frame, one component at a time
    for i in range(3):
        u_i = _resample(_fill_solids(ratio[order[i]], holes) if d_f is not None
                        else ratio[order[i]], shape, dtype)
        if d_f is not None:
            u_i *= d_f
        j[i] = u_i.transpose(perm)
        j[i][~fluid[nb:fluid.shape[0] - nb] if nb else ~fluid] = 0.0
    del d_f, u_i
    if nb:
        # open buffer layers: the mean of the sample's end plane (they resist the flow little),
        # and its mean flux along the flow
        nz = drho.shape[0]
        ends = [float(drho[z][fluid[nb + z]].mean()) if fluid[nb + z].any() else 0.0
                for z in (0, nz - 1)]
        drho = np.concatenate([np.full((nb,) + drho.shape[1:], ends[0]), drho,
                               np.full((nb,) + drho.shape[1:], ends[1])], axis=0)
        pad = np.zeros((3, nb) + j.shape[2:])
        flux = [float(j[2, z][fluid[nb + z]].sum()) / j[2, z].size for z in (0, nz - 1)]
        j = np.concatenate([pad + np.array([0.0, 0.0, flux[0]])[:, None, None, None], j,
                            pad + np.array([0.0, 0.0, flux[1]])[:, None, None, None]], axis=1)
        j[:, ~fluid] = 0.0
    drho[~fluid] = 0.0
    return drho, j

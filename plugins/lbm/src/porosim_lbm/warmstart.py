"""Warm start (grid sequencing): begin a fine run from the converged flow of a coarser grid.

The packing is solved first at half the resolution (a lattice of an eighth of the cells);
its velocity and pressure fields (SI, scaled to ``pressure_gradient``) are interpolated
trilinearly to the fine cell centres, converted to the fine lattice's units for the drive
it will use, and the fine populations start from the post-collision state with that
density and momentum (:meth:`FlowProblem.initialise`).  Stokes flow is linear in the
drive, so the conversion is exact up to the fine drive's estimate in the pressure drive
(``CS2 drho / nz``).  The fine run then only removes the coarse grid's discretisation
error instead of building the flow from rest.  Same idea as multigrid's full-multigrid
start (Brandt 1977, Math. Comp. 31, 333); the stopping rule is unchanged.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .lattice import CS2


def coarse_fields(solver, packing):
    """Run ``solver`` at half its resolution (no warm start, one process); the Dataset."""
    params = {**solver.get_params(), "resolution": max(4, solver.resolution // 2),
              "warm_start": False, "mpi": "off", "threads": solver.threads}
    coarse = type(solver)(**params)
    return coarse._run(packing, ("flow",), False)


def _resample(arr, shape):
    """Trilinear interpolation of a cell-centred array [z, y, x] to ``shape`` (same box)."""
    coords = np.meshgrid(*[(np.arange(n) + 0.5) * (m / n) - 0.5 for n, m in zip(shape, arr.shape)],
                         indexing="ij")
    return ndimage.map_coordinates(arr, coords, order=1, mode="nearest")


def start_state(ds, shape, dx, solver, perm, order, nb, g_lat, fluid):
    """(drho, j) on the fine internal lattice (flow along internal z, ``nb`` buffer planes)
    from the coarse Dataset ``ds``; ``g_lat`` is the fine lattice pressure gradient (the
    force, or its estimate in the pressure drive), ``fluid`` the fine internal mask."""
    from .lattice import viscosity
    nu = viscosity(solver.tau)
    G = solver.pressure_gradient
    s_u = dx * dx * G * nu / (solver.viscosity * g_lat)
    s_p = G * dx / g_lat
    u_phys = ds["velocity"].values
    p_phys = ds["pressure"].values
    holes = np.isnan(p_phys)
    if holes.any() and not holes.all():  # solids take their nearest pore's pressure, so the
        # interpolation next to a wall does not mix in a value that is no pressure at all
        idx = ndimage.distance_transform_edt(holes, return_distances=False, return_indices=True)
        p_phys = p_phys[tuple(idx)]
    p_phys = np.nan_to_num(p_phys, nan=0.0)
    u = np.stack([_resample(u_phys[c], shape) for c in range(3)]) / s_u
    p_lat = _resample(p_phys, shape) / s_p
    # to the internal frame: arrays transposed by perm, components reordered
    p_int = p_lat.transpose(perm)
    u_int = np.stack([u[order[i]].transpose(perm) for i in range(3)])
    if ds.attrs["drive"] == "force":
        zc = np.arange(p_int.shape[0]) + 0.5
        drho = (p_int + g_lat * (zc - p_int.shape[0] / 2)[:, None, None]) / CS2
    else:
        drho = p_int / CS2
    if nb:
        drho = np.pad(drho, ((nb, nb), (0, 0), (0, 0)), mode="edge")
        u_int = np.pad(u_int, ((0, 0), (nb, nb), (0, 0), (0, 0)), mode="edge")
    j = (1.0 + drho)[None] * u_int * fluid[None]
    return np.where(fluid, drho, 0.0), j

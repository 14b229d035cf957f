"""Warm start (grid sequencing): begin a fine run from the converged pressure of a coarser grid.

The packing is solved first at half the resolution (a lattice of an eighth of the cells);
its pressure field (SI, scaled to ``pressure_gradient``) is interpolated trilinearly to the
fine cell centres, converted to the fine lattice's density for the drive it will use, and
the fine populations start at rest with that density (:meth:`FlowProblem.initialise`,
``j = 0``).  Stokes flow is linear in the drive, so the conversion is exact up to the fine
drive's estimate in the pressure drive (``CS2 drho / nz``).

Why the pressure and not the flow: a cold start has to build the pressure field by
pressure diffusion through the bed (diffusivity ~ k c_s^2 / (nu porosity) in lattice units,
so a number of steps that does not shrink with the grid), the flow only by viscous
build-up in each pore.  The coarse pressure removes the slow part.  Starting from the
interpolated momentum as well was measured to leave a slowly decaying error in k (about
1e-3 of k after 3000 steps at 64^3, a power-law tail; the same with a flux projection of
the momentum or a smoothed momentum; docs/plugins/lbm.md "Warm starts").  Same idea as
multigrid's full-multigrid start (Brandt 1977, Math. Comp. 31, 333); the stopping rule is
unchanged.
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
    from the coarse Dataset ``ds``: the density deviation of the coarse pressure, and j = 0.
    ``g_lat`` is the fine lattice pressure gradient (the force, or its estimate in the
    pressure drive), ``fluid`` the fine internal mask.  ``order`` (the component order of
    the internal frame) is not needed for the pressure and kept for the call's symmetry."""
    s_p = solver.pressure_gradient * dx / g_lat        # Pa per lattice pressure unit
    p_phys = ds["pressure"].values
    holes = np.isnan(p_phys)
    if holes.any() and not holes.all():  # solids take their nearest pore's pressure, so the
        # interpolation next to a wall does not mix in a value that is no pressure at all
        idx = ndimage.distance_transform_edt(holes, return_distances=False, return_indices=True)
        p_phys = p_phys[tuple(idx)]
    p_phys = np.nan_to_num(p_phys, nan=0.0)
    p_int = (_resample(p_phys, shape) / s_p).transpose(perm)   # lattice pressure, internal frame
    if ds.attrs["drive"] == "force":
        # the force drive's density carries no mean gradient: p = CS2 drho - g (z - nz/2)
        zc = np.arange(p_int.shape[0]) + 0.5
        drho = (p_int + g_lat * (zc - p_int.shape[0] / 2)[:, None, None]) / CS2
        drho -= drho[fluid].mean() if fluid.any() else 0.0   # the cold start's mass
    else:
        drho = p_int / CS2
    if nb:
        # open buffer layers: the mean of the sample's end plane (they resist the flow little)
        nz = drho.shape[0]
        ends = [float(drho[z][fluid[nb + z]].mean()) if fluid[nb + z].any() else 0.0
                for z in (0, nz - 1)]
        drho = np.concatenate([np.full((nb,) + drho.shape[1:], ends[0]), drho,
                               np.full((nb,) + drho.shape[1:], ends[1])], axis=0)
    j = np.zeros((3,) + drho.shape)
    return np.where(fluid, drho, 0.0), j

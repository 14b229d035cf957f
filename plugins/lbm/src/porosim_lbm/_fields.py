"""The result fields from the lattice's density and velocity: sums per plane, SI scaling.

Every number of the result that is a mean over cells (the pressure's mean, the Darcy and
pore velocities, the tortuosity, the lattice Reynolds number) is computed from sums per
plane across the flow (internal z): a plane lies wholly on one MPI rank, its sum is the
same numpy reduction in one process and on R ranks, and the planes' sums are added by
``math.fsum`` (exactly rounded, so independent of their order).  One process and any
decomposition thus give the same scalars and the same fields, bit for bit, from the same
populations.

The frames: the lattice is internal ``[z, y, x]`` with the flow along internal z and
velocity components in internal order; the result is physical ``[z, y, x]`` with
components (x, y, z) (``perm`` and ``order`` of :mod:`porosim_lbm.solver`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .lattice import CS2

#: columns of :func:`plane_sums`
_COLUMNS = ("fluid", "p_fluid", "uz_all", "uz_fluid", "abs_uz_fluid", "speed_fluid", "speed_max")


class Scale(NamedTuple):
    """Lattice-to-SI factors and the means the fields and scalars need (lattice units)."""
    g_lat: float        # lattice pressure gradient per cell along the flow
    s_u: float          # m/s per lattice velocity
    s_p: float          # Pa per lattice pressure
    p_mean: float       # mean lattice pressure over the fluid (subtracted)
    n_fluid: int        # fluid cells of the sample
    n_cells: int        # cells of the sample
    uz_all: float       # mean of u_z over all cells (lattice)
    uz_fluid: float     # mean of u_z over the fluid (lattice)
    abs_uz_fluid: float
    speed_fluid: float  # mean |u| over the fluid (lattice)
    speed_max: float    # max |u| (lattice)


def _lattice_pressure(rho, drive, g_lat, z_first, n_sample):
    """CS2 (rho - 1), minus the body force's linear part in the force drive (lattice)."""
    p = CS2 * (rho - 1.0)
    if drive == "force":
        zc = np.arange(z_first, z_first + rho.shape[0]) + 0.5
        p = p - g_lat * (zc - n_sample / 2)[:, None, None]
    return p


def force_gradient(force, k_lat):
    """The force drive's lattice pressure gradient: the force, or 1 when nothing ran."""
    return force if k_lat and k_lat > 0 else 1.0


def plane_sums(rho, u, fluid, drive, g_force, z_first, n_sample):
    """Per-plane sums (m, len(_COLUMNS)) of a slab of the sample (internal frame).

    ``rho`` (m, ny, nx), ``u`` (3, m, ny, nx), ``fluid`` (m, ny, nx) bool; ``z_first``: the
    sample plane of the slab's first plane, ``n_sample``: planes of the whole sample;
    ``g_force``: :func:`force_gradient` (read in the force drive only)."""
    m = rho.shape[0]
    if m == 0:  # a rank whose planes are all pressure buffers
        return np.zeros((0, len(_COLUMNS)))
    flat = fluid.reshape(m, -1)

    def s(a, mask=None):
        a = a.reshape(m, -1)
        return (np.where(mask, a, 0.0) if mask is not None else a).sum(axis=1)

    speed = np.sqrt(u[0] ** 2 + u[1] ** 2 + u[2] ** 2)
    out = np.empty((m, len(_COLUMNS)))
    out[:, 0] = flat.sum(axis=1)
    out[:, 1] = s(_lattice_pressure(rho, drive, g_force, z_first, n_sample), flat)
    out[:, 2] = s(u[2])
    out[:, 3] = s(u[2], flat)
    out[:, 4] = s(np.abs(u[2]), flat)
    out[:, 5] = s(speed, flat)
    out[:, 6] = speed.reshape(m, -1).max(axis=1)
    return out


def scale(sums, drive, force, k_lat, nu, dx, pressure_gradient, viscosity, n_cells):
    """:class:`Scale` from the per-plane sums of the whole sample (every plane once, any
    order).  ``k_lat``: lattice permeability (0 or None when nothing ran)."""
    sums = np.asarray(sums, dtype=float).reshape(-1, len(_COLUMNS))
    n_fluid = int(round(math.fsum(sums[:, 0])))
    tot = {c: math.fsum(sums[:, i]) for i, c in enumerate(_COLUMNS[1:6], start=1)}
    uz_all = tot["uz_all"] / n_cells if n_cells else 0.0
    if not k_lat or k_lat <= 0:
        g_lat = 1.0
    elif drive == "force":
        g_lat = force_gradient(force, k_lat)
    else:  # Darcy's nu q / k of the sample
        g_lat = nu * uz_all / k_lat
    nf = max(n_fluid, 1)
    return Scale(g_lat=g_lat,
                 s_u=dx * dx * pressure_gradient * nu / (viscosity * g_lat),
                 s_p=pressure_gradient * dx / g_lat,
                 p_mean=tot["p_fluid"] / nf if n_fluid else 0.0,
                 n_fluid=n_fluid, n_cells=int(n_cells), uz_all=uz_all,
                 uz_fluid=tot["uz_fluid"] / nf, abs_uz_fluid=tot["abs_uz_fluid"] / nf,
                 speed_fluid=tot["speed_fluid"] / nf,
                 speed_max=float(sums[:, 6].max()) if sums.size else 0.0)


def physical(rho, u, fluid, sc, drive, z_first, n_sample, perm, order):
    """(velocity [3, z, y, x] in m/s, pressure [z, y, x] in Pa relative to the fluid's mean,
    NaN in solids) of a slab, in the physical frame."""
    p_lat = _lattice_pressure(rho, drive, sc.g_lat, z_first, n_sample)
    p_lat = np.where(fluid, p_lat - sc.p_mean, np.nan)
    u_phys = np.empty_like(u)
    for i in range(3):
        u_phys[order[i]] = u[i]
    velocity = np.ascontiguousarray(u_phys.transpose((0,) + tuple(1 + p for p in perm)))
    velocity *= sc.s_u  # in place: at 512^3 each copy of the field is 3 GiB
    pressure = np.ascontiguousarray(p_lat.transpose(perm))
    pressure *= sc.s_p
    return velocity, pressure


def field_dataset(lo, dx, velocity, pressure, solid, axis, start=0):
    """The fields as an ``xarray.Dataset`` with CF attributes and cell-centre coordinates
    (m); a slab starts ``start`` cells along the flow ``axis`` from the origin ``lo``."""
    import xarray as xr
    nz, ny, nx = solid.shape
    first = dict.fromkeys("xyz", 0)
    first[axis] = int(start)

    def centre(name, n, a):
        return (name, lo[a] + (np.arange(first[name], first[name] + n) + 0.5) * dx,
                {"units": "m", "long_name": f"cell centre {name}", "axis": name.upper()})

    coords = {"x": centre("x", nx, 0), "y": centre("y", ny, 1), "z": centre("z", nz, 2),
              "component": ("component", ["x", "y", "z"], {"long_name": "velocity component"})}
    return xr.Dataset({
        "velocity": (("component", "z", "y", "x"), velocity,
                     {"units": "m s-1", "long_name": "fluid velocity"}),
        "pressure": (("z", "y", "x"), pressure,
                     {"units": "Pa", "long_name": "pressure relative to its mean (NaN in solids)"}),
        "solid": (("z", "y", "x"), solid, {"units": "1", "long_name": "voxel is solid (1) or pore (0)"}),
    }, coords=coords)

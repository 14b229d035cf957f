"""Pore-structure metrics of a packing, each an xarray object with CF units.

Exact from the spheres (no voxels): :func:`porosity_profile`, :func:`specific_surface`,
:func:`radial_distribution`, :func:`coordination_histogram`, :func:`radius_statistics`.
On the voxel image through PoreSpy (optional extra ``pip install porosim[analysis]``,
imported only when called): :func:`pore_size_distribution` (local thickness),
:func:`tortuosity` (tortuosity and formation factor of diffusion), :func:`extract_network`
(SNOW to an OpenPNM network). PoreSpy's images are True in the pore; porosim's
:func:`~porosim.image.to_image` is True in the solid — :func:`porespy_image` converts.

Importing this module imports neither PoreSpy nor OpenPNM.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import xarray as xr

from .errors import ParameterError
from .validate import check_choice, check_int, check_positive

AXES = ("x", "y", "z")
EXTRA = "pip install porosim[analysis]"


def _require(module: str):
    import importlib
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ImportError(f"{module} is needed for this analysis and is not installed: "
                          f"{EXTRA} (original error: {exc})") from exc


def _packing(p):
    """``p`` if it is a packing: spheres in a porosim Domain (checked without importing
    :mod:`porosim.packing`, whose methods call this module)."""
    from .domains import Domain
    if not isinstance(getattr(p, "domain", None), Domain) or not hasattr(p, "radii"):
        raise ParameterError(f"packing={type(p).__name__} is invalid: must be a porosim Packing")
    return p


def _coord(name, values, long_name):
    return xr.Variable((name,), np.asarray(values, dtype=float),
                       {"units": "m", "long_name": long_name, **({"axis": name.upper()} if name in AXES else {})})


# --- porosity profile -------------------------------------------------------------------
def _cap_below(u: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Volume (m3) of a sphere of radius r below the plane at height u above its centre."""
    u = np.clip(u, -r, r)
    return math.pi * (r * r * u - u**3 / 3.0 + 2.0 * r**3 / 3.0)


def _slab_solid(centre, radii, lo, length, nbins, periodic):
    """Solid volume (m3) of each of ``nbins`` equal slabs of [lo, lo + length) (exact)."""
    h = length / nbins
    out = np.zeros(nbins)
    if len(radii) == 0:
        return out
    c = centre - lo
    k0 = np.floor((c - radii) / h).astype(np.int64)
    k1 = np.floor((c + radii) / h).astype(np.int64)
    below = _cap_below(k0 * h - c, radii)
    for t in range(int((k1 - k0).max()) + 1):
        k = k0 + t
        live = k <= k1
        upper = _cap_below((k + 1) * h - c, radii)
        vol = np.where(live, upper - below, 0.0)
        below = upper
        if periodic:
            k = np.mod(k, nbins)
        else:
            live &= (k >= 0) & (k < nbins)
        out += np.bincount(k[live], weights=vol[live], minlength=nbins)
    return out


def _domain_slabs(domain, axis, nbins, points=96, layers=4):
    """Volume (m3) of the domain in each slab, by a midpoint grid where it is curved."""
    lo, hi = (np.asarray(b, dtype=float) for b in domain.bounds)
    lengths = hi - lo
    if getattr(domain, "fills_bounds", False):
        return np.full(nbins, float(np.prod(lengths)) / nbins)
    others = [b for b in range(3) if b != axis]
    t = [(np.arange(points) + 0.5) / points for _ in others]
    g0, g1 = np.meshgrid(*t, indexing="ij")
    vols = np.empty(nbins)
    for k in range(nbins):
        s = (k + (np.arange(layers) + 0.5) / layers) / nbins
        pts = np.empty((layers * g0.size, 3))
        pts[:, axis] = np.repeat(s, g0.size)
        pts[:, others[0]] = np.tile(g0.ravel(), layers)
        pts[:, others[1]] = np.tile(g1.ravel(), layers)
        inside = domain.signed_distance(lo + pts * lengths) <= 0
        vols[k] = inside.mean() * float(np.prod(lengths)) / nbins
    return vols


def porosity_profile(obj, axis: str = "z", bins: int | None = None) -> xr.DataArray:
    """Porosity of equal slabs across ``axis``: 1 - solid volume / domain volume in each.

    ``obj`` a Packing: exact sphere-segment volumes, ``V(u) = pi (r^2 u - u^3/3 + 2 r^3/3)``
    below a plane at height ``u`` above a centre (default 100 slabs); spheres crossing a
    periodic boundary are wrapped, parts beyond a wall dropped; the domain's slab volume
    is exact for boxes and a midpoint quadrature for curved domains.
    ``obj`` a voxel image from :func:`~porosim.image.to_image`: 1 - mean solid of each
    voxel layer (``bins`` must then be None), the same as PoreSpy's
    ``porespy.metrics.porosity_profile`` of :func:`porespy_image`.

    Returns a DataArray ``porosity`` (units 1) on the slab centres (m).
    """
    axis = check_choice("axis", axis, AXES)
    if isinstance(obj, xr.DataArray):
        if bins is not None:
            raise ParameterError(f"bins={bins!r} is invalid for a voxel image: the profile is per voxel layer")
        others = [d for d in obj.dims if d != axis]
        if axis not in obj.dims or len(obj.dims) != 3:
            raise ParameterError(f"image has dims {obj.dims}: must be a 3-D image with dim {axis!r}")
        phi = 1.0 - obj.astype(float).mean(dim=others)
        centres = obj[axis].values
    else:
        p = _packing(obj)
        bins = 100 if bins is None else check_int("bins", bins, minimum=1, maximum=10**7)
        a = AXES.index(axis)
        lo, hi = (np.asarray(b, dtype=float) for b in p.domain.bounds)
        solid = _slab_solid(p.positions[:, a], p.radii, lo[a], hi[a] - lo[a], bins,
                            bool(p.domain.periodic[a]))
        phi = 1.0 - solid / _domain_slabs(p.domain, a, bins)
        centres = lo[a] + (np.arange(bins) + 0.5) * (hi[a] - lo[a]) / bins
    return xr.DataArray(np.asarray(phi, dtype=float), dims=(axis,),
                        coords={axis: _coord(axis, centres, f"{axis} of the slab centre")},
                        name="porosity", attrs={"units": "1", "long_name": f"porosity along {axis}"})


# --- specific surface -------------------------------------------------------------------
def specific_surface(p) -> xr.DataArray:
    """Sphere surface per domain volume (m-1): ``sum 4 pi r^2 / V``, less the caps that
    overlapping pairs bury (``2 pi r_i h_i``, h the cap height); exact for
    non-overlapping spheres and wherever no point lies in three spheres."""
    p = _packing(p)
    area = float(np.sum(4 * math.pi * p.radii**2))
    i, j, gap = p.overlaps()
    if len(i):
        ri, rj = p.radii[i], p.radii[j]
        d = ri + rj - gap
        inside = d <= np.abs(ri - rj)  # one sphere wholly inside the other
        dd = np.where(inside, 1.0, d)
        hi = ri - (dd**2 + ri**2 - rj**2) / (2 * dd)
        hj = rj - (dd**2 + rj**2 - ri**2) / (2 * dd)
        buried = 2 * math.pi * (ri * hi + rj * hj)
        small = np.minimum(ri, rj)
        buried = np.where(inside, 4 * math.pi * small**2, buried)
        area -= float(buried.sum())
    return xr.DataArray(area / p.domain.volume, name="specific_surface",
                        attrs={"units": "m-1", "long_name": "sphere surface area per domain volume",
                               "overlapping_pairs": int(len(i))})


# --- radial distribution ----------------------------------------------------------------
def radial_distribution(p, r_max: float | None = None, bins: int = 100) -> xr.DataArray:
    """Pair correlation g(r) of the sphere centres, from a cell list (never all pairs).

    Minus-sampling estimator (Stoyan & Stoyan 1994, "Fractals, random shapes and point
    fields", Wiley): reference centres are those at least ``r_max`` from every wall; on
    periodic axes every centre is one (minimum image, ``r_max`` at most half the period).
    ``g(r) = dN(r) / (n_ref * rho * 4/3 pi (r1^3 - r0^3))`` with ``rho`` the centre density
    of the reference region. ``r_max`` (m) defaults to 10 mean radii, or to a quarter of the
    box (half the period) along its shortest side where that is less.

    Returns a DataArray ``g`` (units 1) on the bin centres ``r`` (m), attrs ``n_reference``.
    """
    from ._pair_histogram import pair_histogram
    p = _packing(p)
    bins = check_int("bins", bins, minimum=1, maximum=10**6)
    if len(p) < 2:
        raise ParameterError(f"packing has {len(p)} spheres: g(r) needs at least 2")
    lo, hi = (np.asarray(b, dtype=float) for b in p.domain.bounds)
    lengths = hi - lo
    periodic = p.domain.periodic
    if r_max is None:  # 10 mean radii, or less where the domain is small
        fits = [lengths[a] / 2 if periodic[a] else lengths[a] / 4 for a in range(3)]
        r_max = min(10 * float(p.radii.mean()), *fits)
    else:
        r_max = check_positive("r_max", r_max)
    x = p.positions - lo
    ref = np.ones(len(p), dtype=bool)
    ref_len = lengths.copy()
    for a in range(3):
        if periodic[a]:
            if r_max > lengths[a] / 2:
                raise ParameterError(f"r_max={r_max!r} is invalid: at most half the period "
                                     f"along {AXES[a]} ({lengths[a] / 2!r} m)")
            x[:, a] = np.mod(x[:, a], lengths[a])
        else:
            if 2 * r_max >= lengths[a]:
                raise ParameterError(f"r_max={r_max!r} is invalid: less than half the box "
                                     f"along {AXES[a]} ({lengths[a] / 2!r} m) is needed")
            ref &= (x[:, a] >= r_max) & (x[:, a] <= lengths[a] - r_max)
            ref_len[a] = lengths[a] - 2 * r_max
    n_ref = int(ref.sum())
    if n_ref == 0:
        raise ParameterError(f"r_max={r_max!r} is invalid: no centre lies that far from the walls")
    dn = pair_histogram(x, lengths, periodic, ref, r_max, bins).astype(float)
    edges = np.linspace(0.0, r_max, bins + 1)
    rho = n_ref / float(np.prod(ref_len))
    shell = 4.0 / 3.0 * math.pi * (edges[1:] ** 3 - edges[:-1] ** 3)
    g = dn / (n_ref * rho * shell)
    centres = 0.5 * (edges[1:] + edges[:-1])
    return xr.DataArray(g, dims=("r",), coords={"r": _coord("r", centres, "centre distance")},
                        name="g", attrs={"units": "1", "long_name": "radial distribution function",
                                         "n_reference": n_ref, "r_max": r_max,
                                         "number_density": rho, "number_density_units": "m-3"})


# --- contacts and radii -----------------------------------------------------------------
def coordination_histogram(p, tolerance: float | None = None) -> xr.DataArray:
    """Number of spheres with each coordination number (contacts within ``tolerance`` m,
    the packer's default when None); attrs ``mean`` coordination."""
    z = _packing(p).coordination_numbers(tolerance)
    counts = np.bincount(z, minlength=1)
    return xr.DataArray(counts, dims=("coordination",),
                        coords={"coordination": ("coordination", np.arange(len(counts)),
                                                 {"units": "1", "long_name": "contacts per sphere"})},
                        name="spheres", attrs={"units": "1", "long_name": "spheres with that many contacts",
                                               "mean": float(z.mean()) if len(z) else 0.0})


def radius_statistics(p, law=None, bins: int = 30) -> xr.Dataset:
    """Radius histogram (probability density, m-1) beside the law's pdf, the sample's
    mean and standard deviation, and the Kolmogorov-Smirnov distance to the law's cdf
    (with its p-value; exact for a law fixed in advance, not for one fitted to the radii)."""
    import scipy.stats
    p = _packing(p)
    bins = check_int("bins", bins, minimum=1)
    r = p.radii
    dens, edges = np.histogram(r, bins=bins, density=True)
    centres = 0.5 * (edges[1:] + edges[:-1])
    ds = xr.Dataset(coords={"radius": _coord("radius", centres, "sphere radius")})
    ds["density"] = ("radius", dens, {"units": "m-1", "long_name": "radius histogram (density)"})
    ds["mean"] = ((), float(r.mean()), {"units": "m", "long_name": "mean radius"})
    ds["std"] = ((), float(r.std(ddof=1)) if len(r) > 1 else 0.0, {"units": "m", "long_name": "radius standard deviation"})
    if law is not None:
        from .registry import distribution
        law = distribution(law) if not hasattr(law, "cdf") else law
        ds["pdf"] = ("radius", np.asarray(law.pdf(centres), dtype=float),
                     {"units": "m-1", "long_name": "probability density of the law"})
        ks = scipy.stats.kstest(r, lambda x: np.asarray(law.cdf(x), dtype=float))
        ds["ks_statistic"] = ((), float(ks.statistic), {"units": "1", "long_name": "Kolmogorov-Smirnov distance"})
        ds["ks_pvalue"] = ((), float(ks.pvalue), {"units": "1", "long_name": "Kolmogorov-Smirnov p-value"})
        ds["law_mean"] = ((), float(law.mean), {"units": "m", "long_name": "mean of the law"})
    return ds


# --- PoreSpy on the voxel image ---------------------------------------------------------
def _image(obj, resolution):
    if isinstance(obj, xr.DataArray):
        return obj
    return _packing(obj).to_image(resolution=resolution)


def porespy_image(image: xr.DataArray) -> np.ndarray:
    """PoreSpy's convention: a boolean array [z, y, x], True in the pore (a partial-volume
    image is thresholded at half solid)."""
    data = np.asarray(image.values)
    return ~data if data.dtype == np.bool_ else data < 0.5


def pore_size_distribution(obj, resolution: int = 128, bins: int = 25) -> xr.Dataset:
    """Pore-size distribution by local thickness (``porespy.filters.local_thickness``, then
    ``porespy.metrics.pore_size_distribution``): for each pore radius (m), the pdf (m-1),
    the cdf and the saturation of pore space in pores of at least that size.
    ``obj`` is a Packing (voxelised at ``resolution``) or an image from ``to_image``."""
    ps = _require("porespy")
    bins = check_int("bins", bins, minimum=2)
    image = _image(obj, check_int("resolution", resolution, minimum=4))
    dx = float(image.attrs["voxel_size"])
    lt = ps.filters.local_thickness(porespy_image(image))
    psd = ps.metrics.pore_size_distribution(lt, bins=bins, log=False, voxel_size=dx)
    ds = xr.Dataset(coords={"pore_radius": _coord("pore_radius", psd.bin_centers, "pore radius (local thickness)")})
    ds["pdf"] = ("pore_radius", np.asarray(psd.pdf, float), {"units": "m-1", "long_name": "pore size probability density"})
    ds["cdf"] = ("pore_radius", np.asarray(psd.cdf, float), {"units": "1", "long_name": "pore size cumulative fraction"})
    ds["saturation"] = ("pore_radius", np.asarray(psd.satn, float),
                        {"units": "1", "long_name": "pore volume fraction in pores of at least this radius"})
    ds.attrs.update(source="porespy.filters.local_thickness", voxel_size=dx)
    return ds


def tortuosity(obj, axis: str = "z", resolution: int = 128) -> xr.Dataset:
    """Tortuosity factor and formation factor of diffusion through the pore space along
    ``axis`` (``porespy.simulations.tortuosity_fd``: steady Fickian diffusion by finite
    differences on the voxel image), with the effective porosity it used."""
    ps = _require("porespy")
    axis = check_choice("axis", axis, AXES)
    image = _image(obj, check_int("resolution", resolution, minimum=4))
    im = porespy_image(image)
    dim = {"z": 0, "y": 1, "x": 2}[axis]
    res = ps.simulations.tortuosity_fd(im, axis=dim)
    eps = float(getattr(res, "effective_porosity", getattr(res, "porosity", np.mean(im))))
    tau = float(res.tortuosity)
    ff = float(getattr(res, "formation_factor", tau / eps))
    return xr.Dataset({
        "tortuosity": ((), tau, {"units": "1", "long_name": f"tortuosity factor along {axis}"}),
        "formation_factor": ((), ff, {"units": "1", "long_name": f"formation factor along {axis}"}),
        "effective_porosity": ((), eps, {"units": "1", "long_name": "porosity of the percolating pore space"}),
    }, attrs={"source": "porespy.simulations.tortuosity_fd", "axis": axis,
              "voxel_size": float(image.attrs["voxel_size"])})


def extract_network(obj, resolution: int = 128, sigma: float = 0.4, r_max: int = 4,
                    boundary_width: int = 3) -> Any:
    """Pore network by SNOW (Gostick 2017, Phys. Rev. E 96, 023307) through
    ``porespy.networks.snow2``, returned as an ``openpnm.network.Network`` in metres.

    ``pore.coords`` are moved into the packing's frame (PoreSpy measures them from the
    corner of the image padded by ``boundary_width`` voxels, in which it puts the boundary
    pores labelled ``pore.xmin`` ... ``pore.zmax``; those lie just outside the domain)."""
    ps = _require("porespy")
    op = _require("openpnm")
    image = _image(obj, check_int("resolution", resolution, minimum=4))
    dx = float(image.attrs["voxel_size"])
    width = check_int("boundary_width", boundary_width, minimum=0)
    snow = ps.networks.snow2(porespy_image(image), voxel_size=dx, boundary_width=width,
                             sigma=check_positive("sigma", sigma), r_max=check_int("r_max", r_max, minimum=1))
    net = op.io.network_from_porespy(snow.network)
    # image axes are (z, y, x): PoreSpy's coordinate columns follow them
    lo = np.array([float(image[a][0]) for a in ("z", "y", "x")])
    coords = np.asarray(net["pore.coords"], dtype=float)
    coords = coords - width * dx + lo
    net["pore.coords"] = coords[:, ::-1]  # to (x, y, z), the packing's order
    return net

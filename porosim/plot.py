"""Pictures of a packing and of its flow.

Quick looks with matplotlib (:func:`slab`, :func:`radius_histogram`,
:func:`porosity_profile`, :func:`overview`) and 3-D renders with PyVista, off screen
(:func:`render_bed`, :func:`render_contacts`, :func:`render_flow`; optional extra
``pip install porosim[viz]``). Lengths on the axes are in millimetres; colours by radius
(µm) or speed (m/s). Importing this module imports neither matplotlib nor PyVista.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .errors import ParameterError
from .validate import check_choice

AXES = ("x", "y", "z")
VIZ = "pip install porosim[viz]"


def _plt():
    import matplotlib.pyplot as plt  # picks a non-interactive backend when there is no display
    return plt


def _pv():
    try:
        import pyvista as pv
    except ImportError as exc:
        raise ImportError(f"pyvista is needed for 3-D renders and is not installed: {VIZ} "
                          f"(original error: {exc})") from exc
    pv.OFF_SCREEN = True
    return pv


# --- matplotlib ---------------------------------------------------------------------------
def slab(p, axis: str = "z", position: float | None = None, ax=None):
    """The circles in which the plane ``axis = position`` (m; default the middle) cuts the
    spheres, coloured by sphere radius (µm), periodic images included."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle
    plt = _plt()
    axis = check_choice("axis", axis, AXES)
    a = AXES.index(axis)
    u, v = [b for b in range(3) if b != a]
    lo, hi = (np.asarray(b, dtype=float) for b in p.domain.bounds)
    pos = 0.5 * (lo[a] + hi[a]) if position is None else float(position)
    if not lo[a] <= pos <= hi[a]:
        raise ParameterError(f"position={position!r} is invalid: must lie in [{lo[a]!r}, {hi[a]!r}] m")
    c, r = p.positions, p.radii
    shifts = [0.0]
    if p.domain.periodic[a]:
        shifts = [-(hi[a] - lo[a]), 0.0, hi[a] - lo[a]]
    circles, colours = [], []
    for s in shifts:
        d = c[:, a] + s - pos
        cut = np.abs(d) < r
        rho = np.sqrt(r[cut] ** 2 - d[cut] ** 2)
        for (x, y), rr, R in zip(c[cut][:, [u, v]], rho, r[cut]):
            for du in ([-1, 0, 1] if p.domain.periodic[u] else [0]):
                for dv in ([-1, 0, 1] if p.domain.periodic[v] else [0]):
                    circles.append(Circle(((x + du * (hi[u] - lo[u])) * 1e3,
                                           (y + dv * (hi[v] - lo[v])) * 1e3), rr * 1e3))
                    colours.append(R * 1e6)
    if ax is None:
        _, ax = plt.subplots(figsize=(4.5, 4.5))
    coll = PatchCollection(circles, cmap="viridis", edgecolor="k", linewidth=0.3)
    coll.set_array(np.asarray(colours))
    ax.add_collection(coll)
    ax.set_xlim(lo[u] * 1e3, hi[u] * 1e3)
    ax.set_ylim(lo[v] * 1e3, hi[v] * 1e3)
    ax.set_aspect("equal")
    ax.set_xlabel(f"{AXES[u]} (mm)")
    ax.set_ylabel(f"{AXES[v]} (mm)")
    ax.set_title(f"slab {axis} = {pos * 1e3:.3g} mm ({len(circles)} cuts)")
    if circles:
        ax.figure.colorbar(coll, ax=ax, label="sphere radius (µm)", shrink=0.8)
    return ax


def radius_histogram(p, law=None, bins: int = 30, ax=None):
    """Histogram of the radii (density, µm) against the law's pdf when ``law`` is given
    (default ``p.info["radii"]`` if it describes one)."""
    from .analysis import radius_statistics
    plt = _plt()
    law = law if law is not None else _law_of(p)
    ds = radius_statistics(p, law=law, bins=bins)
    if ax is None:
        _, ax = plt.subplots(figsize=(4.5, 3.5))
    r_um = ds["radius"].values * 1e6
    width = (r_um[1] - r_um[0]) if len(r_um) > 1 else 1.0
    ax.bar(r_um, ds["density"].values * 1e-6, width=width, alpha=0.6, label=f"sample (N={len(p)})")
    if "pdf" in ds:
        lo, hi = p.radii.min(), p.radii.max()
        x = np.linspace(lo, hi, 200)
        ax.plot(x * 1e6, np.asarray(law.pdf(x)) * 1e-6, "k-", label="law pdf")
        ax.set_title(f"KS distance {float(ds['ks_statistic']):.3f}")
    ax.set_xlabel("radius (µm)")
    ax.set_ylabel("probability density (1/µm)")
    ax.legend()
    return ax


def _law_of(p):
    spec = p.info.get("radii") if isinstance(p.info, dict) else None
    if isinstance(spec, dict) and "@class" in spec:
        try:
            from .distributions import RadiusDistribution
            return RadiusDistribution.from_dict(spec)
        except Exception:  # a law porosim cannot rebuild: the histogram alone
            return None
    return None


def porosity_profile(p, axis: str = "z", bins: int = 100, ax=None):
    """The exact porosity profile (:func:`porosim.analysis.porosity_profile`) along ``axis``."""
    from .analysis import porosity_profile as profile
    plt = _plt()
    prof = profile(p, axis=axis, bins=bins)
    if ax is None:
        _, ax = plt.subplots(figsize=(4.5, 3.5))
    ax.plot(prof[axis].values * 1e3, prof.values, "-")
    ax.axhline(1 - p.volume_fraction, color="k", lw=0.8, ls="--", label="mean")
    ax.set_xlabel(f"{axis} (mm)")
    ax.set_ylabel("porosity")
    ax.set_ylim(0, 1)
    ax.legend()
    return ax


def overview(p, path: Any = None, axis: str = "z", law=None):
    """One figure of three panels (slab, radius histogram, porosity profile); written to
    ``path`` (PNG, PDF, SVG by suffix) when given. Returns the figure."""
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    slab(p, axis=axis, ax=axes[0])
    radius_histogram(p, law=law, ax=axes[1])
    porosity_profile(p, axis=axis, ax=axes[2])
    fig.suptitle(f"{len(p)} spheres, solid fraction {p.volume_fraction:.3f}"
                 + (f", packer {p.info['packer']}" if "packer" in p.info else ""))
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig


def flow_slice(ds, axis: str = "y", ax=None):
    """Speed (m/s) of an lbm result on the middle plane normal to ``axis``, solid in grey."""
    plt = _plt()
    axis = check_choice("axis", axis, AXES)
    if "velocity" not in ds:
        raise ParameterError("ds has no 'velocity' variable: pass an lbm result Dataset")
    speed = np.sqrt((ds["velocity"] ** 2).sum("component"))
    mid = speed.sizes[axis] // 2
    plane = speed.isel({axis: mid})
    solid = ds["solid"].isel({axis: mid}) if "solid" in ds else None
    u, v = [a for a in AXES if a != axis]
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 4.2))
    ext = [float(plane[u][0]) * 1e3, float(plane[u][-1]) * 1e3,
           float(plane[v][0]) * 1e3, float(plane[v][-1]) * 1e3]
    img = ax.imshow(plane.transpose(v, u).values, origin="lower", extent=ext, cmap="inferno")
    if solid is not None:
        mask = np.ma.masked_where(solid.transpose(v, u).values == 0, solid.transpose(v, u).values)
        ax.imshow(mask, origin="lower", extent=ext, cmap="Greys", vmin=0, vmax=2, alpha=0.8)
    ax.set_xlabel(f"{u} (mm)")
    ax.set_ylabel(f"{v} (mm)")
    ax.set_title(f"speed on {axis} = {float(plane[axis]) * 1e3:.3g} mm")
    ax.figure.colorbar(img, ax=ax, label="speed (m/s)", shrink=0.8)
    return ax


def write_pictures(obj, path: Any) -> list[Path]:
    """Pictures beside ``path`` (its stem + suffix): for a Packing ``_overview.png`` and,
    with PyVista, ``_bed.png`` and ``_contacts.png``; for an lbm result ``_flow_slice.png``
    and, with PyVista, ``_flow.png``. Returns the paths written."""
    import xarray as xr
    plt = _plt()
    path = Path(path)
    stem = path.with_suffix("")
    out = []
    try:
        import pyvista  # noqa: F401
        viz = True
    except ImportError:
        viz = False
    if not isinstance(obj, xr.Dataset):  # a Packing
        out.append(Path(f"{stem}_overview.png"))
        overview(obj, out[-1])
        if viz and len(obj):
            out.append(render_bed(obj, f"{stem}_bed.png"))
            out.append(render_contacts(obj, f"{stem}_contacts.png"))
    elif "velocity" in getattr(obj, "data_vars", {}):
        out.append(Path(f"{stem}_flow_slice.png"))
        ax = flow_slice(obj)
        ax.figure.savefig(out[-1], dpi=110)
        plt.close(ax.figure)
        if viz:
            out.append(render_flow(obj, f"{stem}_flow.png"))
    else:
        raise ParameterError("nothing to draw: pass a Packing or an lbm result with 'velocity'")
    if not viz:
        print(f"porosim: 3-D renders skipped: pyvista is not installed ({VIZ})")
    return out


# --- PyVista --------------------------------------------------------------------------------
def _spheres(p, resolution: int):
    pv = _pv()
    cloud = pv.PolyData(np.asarray(p.positions, dtype=float))
    cloud.point_data["diameter"] = 2 * p.radii
    cloud.point_data["radius (um)"] = p.radii * 1e6
    geom = pv.Sphere(radius=0.5, theta_resolution=resolution, phi_resolution=resolution)
    return cloud.glyph(scale="diameter", orient=False, geom=geom)


def _outline(pv, p):
    lo, hi = (np.asarray(b, dtype=float) for b in p.domain.bounds)
    return pv.Box(bounds=(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])).outline()


def render_bed(p, path: Any, window_size=(900, 700), sphere_resolution: int = 16):
    """Spheres as glyphs coloured by radius (µm), with the domain's outline, to a PNG."""
    pv = _pv()
    if len(p) == 0:
        raise ParameterError("packing has no spheres: nothing to render")
    plotter = pv.Plotter(off_screen=True, window_size=list(window_size))
    plotter.add_mesh(_spheres(p, sphere_resolution), scalars="radius (um)", cmap="viridis",
                     smooth_shading=True)
    plotter.add_mesh(_outline(pv, p), color="black")
    plotter.camera_position = "iso"
    plotter.screenshot(str(path))
    plotter.close()
    return Path(path)


def render_contacts(p, path: Any, tolerance: float | None = None, window_size=(900, 700)):
    """The contact graph: centres as points coloured by coordination number, contacts as
    lines (minimum image across periodic faces is not drawn), to a PNG."""
    pv = _pv()
    i, j, _ = p.contact_pairs(tolerance)
    z = np.bincount(np.concatenate([i, j]), minlength=len(p))
    lo, hi = (np.asarray(b, dtype=float) for b in p.domain.bounds)
    span = np.abs(p.positions[j] - p.positions[i])
    near = np.all(span < 0.5 * (hi - lo), axis=1)  # drop edges that wrap around
    lines = np.column_stack([np.full(near.sum(), 2), i[near], j[near]]).ravel()
    graph = pv.PolyData(np.asarray(p.positions, dtype=float), lines=lines if len(lines) else None)
    nodes = pv.PolyData(np.asarray(p.positions, dtype=float))
    nodes.point_data["coordination"] = z
    plotter = pv.Plotter(off_screen=True, window_size=list(window_size))
    if len(lines):
        plotter.add_mesh(graph, color="gray", line_width=1)
    plotter.add_mesh(nodes, scalars="coordination", point_size=6, render_points_as_spheres=True,
                     cmap="plasma")
    plotter.add_mesh(_outline(pv, p), color="black")
    plotter.camera_position = "iso"
    plotter.screenshot(str(path))
    plotter.close()
    return Path(path)


def flow_grid(ds):
    """The lbm result ``ds`` as a ``pyvista.ImageData`` (cell data: speed m/s, velocity,
    pressure Pa, solid), origin and spacing in metres."""
    pv = _pv()
    for name in ("velocity", "solid"):
        if name not in ds:
            raise ParameterError(f"ds has no {name!r} variable: pass an lbm result Dataset")
    nz, ny, nx = ds["solid"].shape
    dx = float(ds.attrs["lattice_spacing"])
    origin = [float(ds[c][0]) - dx / 2 for c in ("x", "y", "z")]
    grid = pv.ImageData(dimensions=(nx + 1, ny + 1, nz + 1), spacing=(dx,) * 3, origin=origin)
    vel = np.moveaxis(np.asarray(ds["velocity"].values, float), 0, -1)  # z, y, x, 3
    grid.cell_data["velocity"] = vel.reshape(-1, 3)  # x fastest, as VTK orders cells
    grid.cell_data["speed"] = np.linalg.norm(vel, axis=-1).ravel()
    grid.cell_data["solid"] = np.asarray(ds["solid"].values, np.int8).ravel()
    if "pressure" in ds:
        grid.cell_data["pressure"] = np.nan_to_num(np.asarray(ds["pressure"].values, float)).ravel()
    return grid


def render_flow(ds, path: Any, packing=None, window_size=(900, 700)):
    """The LBM velocity field: speed (m/s) on three orthogonal slices through the middle,
    the solid as a translucent surface (or the packing's spheres when given), to a PNG."""
    pv = _pv()
    grid = flow_grid(ds)
    plotter = pv.Plotter(off_screen=True, window_size=list(window_size))
    slices = grid.cell_data_to_point_data().slice_orthogonal()
    plotter.add_mesh(slices, scalars="speed", cmap="inferno",
                     scalar_bar_args={"title": "speed (m/s)"})
    if packing is not None and len(packing):
        plotter.add_mesh(_spheres(packing, 12), color="lightsteelblue", opacity=0.25)
    else:
        solid = grid.threshold(0.5, scalars="solid")
        if solid.n_cells:
            plotter.add_mesh(solid.extract_surface(), color="lightsteelblue", opacity=0.25)
    plotter.add_mesh(grid.outline(), color="black")
    plotter.camera_position = "iso"
    plotter.screenshot(str(path))
    plotter.close()
    return Path(path)

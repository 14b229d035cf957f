"""Pack a bed, look at it, analyse its pore structure, simulate flow through it.

1. Pack: random sequential addition of spheres with radii uniform in [30, 60] µm in a
   1 mm box, to a solid fraction of 0.2.
2. Look: a matplotlib overview (slab, radius histogram against the law, porosity
   profile), files for ParaView (``bed.vtp``), OVITO (``bed.xyz``) and LAMMPS
   (``bed.data``), and a 3-D render with PyVista when ``porosim[viz]`` is installed.
3. Analyse: exact metrics from the spheres (porosity profile, specific surface, g(r),
   coordination), the voxel image as xarray, and PoreSpy's pore-size distribution and
   tortuosity when ``porosim[analysis]`` is installed.
4. Simulate: lattice Boltzmann permeability along z, and a picture of the flow.
"""

import importlib.util
import os

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402

import porosim  # noqa: E402
from porosim import analysis, units  # noqa: E402

quick = os.environ.get("POROSIM_QUICK") == "1"
viz = importlib.util.find_spec("pyvista") is not None
pores = importlib.util.find_spec("porespy") is not None

# 1. pack ------------------------------------------------------------------------------
box = porosim.domain("box", lengths=(1 * units.mm,) * 3)
law = porosim.distribution("uniform", low=30 * units.um, high=60 * units.um)
bed = porosim.packer("rsa", volume_fraction=0.2).pack(box, law, seed=1)
print(bed)

# 2. look ------------------------------------------------------------------------------
porosim.plot.overview(bed, "bed_overview.png", law=law)
for name in ("bed.nc", "bed.vtp", "bed.xyz", "bed.data"):
    bed.write(name)  # the suffix picks the format; ParaView: Glyph filter, scale by "diameter"
print("wrote bed_overview.png, bed.nc, bed.vtp (ParaView), bed.xyz (OVITO), bed.data (LAMMPS)")
assert porosim.Packing.read("bed.vtp") == bed  # exact round trip, info and arrays included
if viz:
    porosim.plot.render_bed(bed, "bed_3d.png")
    print("wrote bed_3d.png")

# 3. analyse ---------------------------------------------------------------------------
profile = analysis.porosity_profile(bed, axis="z", bins=50)
print(f"porosity along z: mean {float(profile.mean()):.3f}, near the walls "
      f"{float(profile[0]):.3f} and {float(profile[-1]):.3f} (spheres cannot cross them)")
s = analysis.specific_surface(bed)
print(f"specific surface {float(s):.1f} {s.attrs['units']} "
      f"(= sum 4 pi r^2 / V exactly: {np.sum(4 * np.pi * bed.radii**2) / box.volume:.1f})")
# g(r) wants many centres far from walls: a periodic cell of equal spheres, against the
# Percus-Yevick fluid at the same solid fraction (RSA is less ordered at contact)
from porosim.theory import percus_yevick_g  # noqa: E402
a = 30 * units.um
cell = porosim.domain("box", lengths=(1 * units.mm,) * 3, periodic=(True, True, True))
fluid = porosim.packer("rsa", volume_fraction=0.25).pack(cell, porosim.FixedRadius(a), seed=2)
g = analysis.radial_distribution(fluid, r_max=3 * 2 * a, bins=30)
py = percus_yevick_g(g["r"].values, 2 * a, fluid.volume_fraction)
peak = int(np.argmax(g.values))
print(f"g(r) of {len(fluid)} RSA spheres: first peak {float(g[peak]):.2f} at "
      f"r/d = {float(g['r'][peak]) / (2 * a):.2f}; Percus-Yevick there {py[peak]:.2f}")
hist = analysis.coordination_histogram(bed, tolerance=2 * units.um)
print(f"spheres within 2 µm of each other: mean coordination {hist.attrs['mean']:.2f}")
stats = analysis.radius_statistics(bed, law=law)
print(f"radii: mean {float(stats['mean']) / units.um:.1f} µm (law {law.mean / units.um:.1f}), "
      f"Kolmogorov-Smirnov distance to the law {float(stats['ks_statistic']):.3f}")
image = bed.to_image(resolution=48 if quick else 96)
print(f"voxel image {dict(image.sizes)}, voxel {image.attrs['voxel_size'] / units.um:.1f} µm, "
      f"solid fraction {float(image.mean()):.3f} vs exact {bed.volume_fraction:.3f}")
if pores:
    psd = analysis.pore_size_distribution(image, bins=10)
    median = float(psd["pore_radius"][int(np.argmin(np.abs(psd["cdf"].values - 0.5)))])
    print(f"PoreSpy local thickness: median pore radius {median / units.um:.0f} µm")
    tau = analysis.tortuosity(image, axis="z")
    print(f"PoreSpy diffusive tortuosity along z {float(tau['tortuosity']):.3f}, "
          f"formation factor {float(tau['formation_factor']):.3f}")

# 4. simulate --------------------------------------------------------------------------
ds = porosim.Scene(bed, effects=["flow"], lbm={"resolution": 24 if quick else 48, "axis": "z"}).run()
print(f"permeability {float(ds['permeability']):.3e} m2, voxel porosity {float(ds['porosity']):.3f}")
ax = porosim.plot.flow_slice(ds, axis="y")
ax.figure.savefig("flow_slice.png", dpi=110)
print("wrote flow_slice.png")
if viz:
    porosim.plot.render_flow(ds, "flow_3d.png", packing=bed)
    print("wrote flow_3d.png")

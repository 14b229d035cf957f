"""Write a packer and a solver of your own and use them through the registry and a Scene.

For an installable plugin (its own pyproject.toml and entry points) see docs/plugins.md;
here both are registered at run time, which is how you try an idea in a notebook.
Run: python tutorials/write_a_plugin.py
"""

import numpy as np
import xarray as xr

import porosim
from porosim import units
from porosim.validate import check_positive


class JitteredLattice(porosim.Packer):
    """Spheres on a cubic lattice of spacing ``spacing`` (m), each moved by up to ``jitter``
    of the free room around it, so that no two overlap."""

    name = "jittered-lattice"

    def __init__(self, *, spacing: float, jitter: float = 0.5):
        self.spacing = check_positive("spacing", spacing)
        self.jitter = check_positive("jitter", jitter, allow_zero=True)

    def _pack(self, domain, radii, rng, progress):
        lo, hi = domain.bounds
        axes = [np.arange(lo[a] + self.spacing / 2, hi[a], self.spacing) for a in range(3)]
        centres = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        r = np.minimum(radii.sample(len(centres), rng), 0.5 * self.spacing)
        room = (0.5 * self.spacing - r)[:, None]
        centres = centres + self.jitter * room * rng.uniform(-1, 1, centres.shape)
        keep = domain.contains(centres, r)
        return porosim.Packing(centres[keep], r[keep], domain,
                               info={"contact_tolerance": 1e-3 * self.spacing})


class SpecificSurface(porosim.Solver):
    """Specific surface area (m2 of sphere surface per m3 of domain), overlaps ignored."""

    name = "surface"
    effects = {"surface": ("specific_surface",)}

    def _run(self, packing, effects, progress):
        area = 4 * np.pi * np.sum(packing.radii**2) / packing.domain.volume
        return xr.Dataset({"specific_surface": xr.DataArray(
            area, attrs={"units": "m-1", "long_name": "specific surface area"})})


porosim.register("packers", "jittered-lattice", JitteredLattice)
porosim.register("solvers", "surface", SpecificSurface)

box = porosim.domain("box", lengths=(0.5 * units.mm,) * 3)
bed = porosim.packer("jittered-lattice", spacing=50 * units.um).pack(
    box, porosim.distribution("normal", mean=20 * units.um, std=2 * units.um), seed=3)
assert len(bed.overlaps()[0]) == 0
print(bed, "\nprovenance:", {k: bed.info[k] for k in ("packer", "parameters", "seed")})

scene = porosim.Scene(bed, effects=["surface"])
print(scene.plan())
ds = scene.run()
print(f"specific surface {float(ds['specific_surface']):.4g} {ds['specific_surface'].attrs['units']}")

# a built solver works as well as a name (registered or not)
same = porosim.Scene(bed, effects=["surface"], surface=SpecificSurface()).run()
assert float(same["specific_surface"]) == float(ds["specific_surface"])


class Forgetful(SpecificSurface):
    """Promises specific_surface but returns nothing: the core refuses the result."""

    def _run(self, packing, effects, progress):
        return xr.Dataset()


try:
    Forgetful().run(bed, ["surface"])
except porosim.errors.OutputMissingError as exc:
    print("a solver must deliver what its effects promise:", exc)

try:
    porosim.packer("jittered-lattice", spacing=-1.0)
except ValueError as exc:
    print("bad input is refused:", exc)

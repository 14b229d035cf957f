"""porosim: random packings of non-equal spheres and the physics asked of them.

>>> import porosim
>>> from porosim import units
>>> box = porosim.domain("box", lengths=(1 * units.mm,) * 3)
>>> radii = porosim.distribution("uniform", low=20 * units.um, high=40 * units.um)
"""

from __future__ import annotations

from ._version import __version__

from . import units
from .densities import SpatialDensity
from .distributions import FixedRadius, RadiusDistribution
from .domains import Box, Cavity, Domain
from .errors import (ConvergenceError, EffectWarning, FileFormatError, OutputMissingError, PackingError,
                     ParameterError, PluginError, PorosimError, SceneError, UnknownNameError,
                     WriteError)
from .io import open_result, write_result
from .packing import Packing
from .registry import available, density, distribution, domain, packer, register, solver
from .roles import Packer, Solver
from .scene import Plan, Scene


def __getattr__(name: str):
    if name in ("study", "analysis", "plot", "image", "exchange"):
        # imported on first use: they pull in dask, porespy, matplotlib, pyvista only when asked
        import importlib
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'porosim' has no attribute {name!r}")


__all__ = [
    "__version__", "units", "Packing", "Domain", "Box", "Cavity", "RadiusDistribution", "FixedRadius",
    "SpatialDensity", "Packer", "Solver", "Scene", "Plan", "available", "register", "packer",
    "domain", "solver", "distribution", "density", "open_result", "write_result",
    "PorosimError", "ParameterError", "PluginError", "UnknownNameError", "PackingError",
    "ConvergenceError", "FileFormatError", "SceneError", "OutputMissingError", "EffectWarning",
    "WriteError",
]

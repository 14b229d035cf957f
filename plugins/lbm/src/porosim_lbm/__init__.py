"""porosim-lbm: D3Q19 lattice Boltzmann permeability of packings (the ``lbm`` solver).

The numerical layers work on plain numpy masks and do not import porosim:
:mod:`porosim_lbm._driver` (the run), :mod:`porosim_lbm.voxel` (voxeliser, wall
fractions), :mod:`porosim_lbm._codegen` (the generated stream-collide kernel).
:class:`LBMSolver` (the porosim ``Solver``) is imported on first use.
"""

__version__ = "0.1.0"
__all__ = ["LBMSolver", "__version__"]


def __getattr__(name):
    if name == "LBMSolver":
        from .solver import LBMSolver

        return LBMSolver
    raise AttributeError(f"module 'porosim_lbm' has no attribute {name!r}")

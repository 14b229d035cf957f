"""What accuracy costs: sweep the knobs of a packer, a solver or any function.

:func:`sweep` runs a *case* - any callable ``case(seed=..., **knobs)`` returning numbers - at
every setting of the knobs and every seed, here or on Dask, into one ``xarray.Dataset``: the
outputs, their ``wall_time`` and their ``error`` against the reference the user gives (a
value, a function of the knobs, or the finest setting by name); with ``path=`` it is saved
after each case, and the same call resumes. :func:`plot` draws error against wall time and
:func:`summary` names the fastest setting that reaches the target error. :class:`PackerCase`
and :class:`SolverCase` sweep a packer's or a solver's parameters; ``porosim sweep
STUDY.toml`` runs a study file (:func:`load`).

>>> import porosim.study as study
>>> ds = study.sweep(study.example_quadrature, {"n": [4, 16, 64]}, reference={"n": 64})
>>> ds["error"].attrs["reference"], bool(ds["error"].sel(n=16, seed=0) < ds["error"].sel(n=4, seed=0))
('the run at n=64 with the same seed', True)
"""

from ._cases import PACKER_OUTPUTS, PackerCase, SolverCase, example_quadrature
from ._cli import add_sweep_command, load
from ._report import fastest, plot, summary
from ._sweep import sweep

__all__ = ["sweep", "PackerCase", "SolverCase", "example_quadrature", "plot", "summary", "fastest", "load",
           "add_sweep_command", "PACKER_OUTPUTS"]

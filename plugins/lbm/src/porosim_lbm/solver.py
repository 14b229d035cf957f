"""The porosim ``lbm`` solver: permeability of a packing by D3Q19 lattice Boltzmann.

Zhang, He, Wang & Zhang (2022), Materials 15:4733, Section 5: D3Q19, BGK with tau = 1,
pressure inlet/outlet along z, walls on the side faces, permeability from Darcy's law.
This solver runs that set-up (``drive="pressure"``) and, for periodic domains, the
body-force set-up (``drive="force"``), with TRT collision and interpolated bounce-back
for accuracy.  Units: SI throughout (m, s, Pa, kg); the lattice is an internal detail.
"""

from __future__ import annotations

import importlib.util
import math
import os
import time
import warnings
from typing import ClassVar

import numpy as np
import xarray as xr

import porosim
from porosim.validate import check_choice, check_int, check_positive
from porosim.errors import ConvergenceError, ParameterError

from . import _comm, _fields, connectivity
from ._driver import Diverged, FlowProblem, solve
from ._pores import PoreProblem
from .lattice import CS2, MAGIC, viscosity
from .reference import kozeny_carman
from .voxel import voxelise

_AXES = ("x", "y", "z")

# Cells per sphere diameter (Sauter mean) below which the solver warns (ResolutionWarning),
# from the accuracy study, docs/accuracy.md (one sphere in a periodic cube, c = 0.216, TRT):
# CLI 0.42 % at 17.87 cells per diameter and better above, 1.02 % at 11.91, 10 % at 5.96;
# half-way bounce-back never within 1 % (1.7-2.8 % from 23.8 to 35.7, its finest runs), so
# with it the warning is always given.  docs/benchmarks/lbm_validation.md: CLI within 1 %
# from 8-24 cells per diameter over c = 0.027-0.5236.
ONE_PERCENT_CELLS = {"cli": 17.5, "bouzidi": 17.5, "halfway": math.inf}
ADVISED_CELLS = 18.0  # the resolution advised in the warning gives at least this
# With TRT, steps to converge grow as tau -> 1/2 (about 0.5 / (tau - 0.5) times those at
# tau = 1): below this a SlowConvergenceWarning says so.  Measured fewest steps (24^3,
# tolerance 1e-5): tau = 1 in a 40-sphere periodic bed (200 steps; 650 at tau = 0.6) and
# in the pressure drive, tau = 2-4 in dilute sphere arrays; the main job's pressure-driven
# filter beds (48^3 and 128^3, tolerance 1e-4): tau = 0.6 for dense beds (850 steps at 0.63
# against 4000 at tau = 1), 1.5 for dilute ones (400 against 700).
NEAR_HALF = 0.6
FASTEST_TAU = 1.0

# fields="auto" (MPI) gathers the result fields on rank 0 up to this many bytes (33 per
# cell: velocity, pressure, solid), and above it leaves them in per-rank pieces.
GATHER_UP_TO = 2 ** 30

# kernel="auto" takes the pore list up to this porosity.  Measured (one core): on a 128^3
# bed of 16-cell grains at porosity 0.4 the list's time step is 2.1-2.4x shorter; on a
# 64^3 RSA bed at porosity 0.70 (CLI, the whole solver run) the two kernels took the same
# time (4.5-6.3 s of CPU each, interleaved).
PORES_UP_TO = 0.6

# warm_start="auto" (the default) starts from the coarse grid's solution from this
# resolution on: at 128^3 a warm start saved nothing (350 + 350 coarse steps against 400
# cold at tau 0.6), at 256^3 it took 0.53 of the cold run's CPU time (docs/benchmarks/
# lbm_warmstart.md).
WARM_FROM = 256
_PORES_PRESSURE = ("kernel='pores' is invalid with the pressure drive (the pore list has "
                   "the body-force drive only): use kernel='dense' or 'auto', or drive='force'")


class ResolutionWarning(UserWarning):
    """The spheres are resolved by fewer cells per diameter than the accuracy study needs
    for 1 % on k (``ONE_PERCENT_CELLS``)."""


class SlowConvergenceWarning(UserWarning):
    """tau is near 1/2 (slow convergence; with BGK also near the stability limit), or the
    run stopped at ``max_steps`` before converging."""
# internal grid has the flow along its z axis: transpose (z, y, x) arrays by these axes
_PERM = {"z": (0, 1, 2), "y": (1, 0, 2), "x": (2, 1, 0)}


class LBMSolver(porosim.Solver):
    """Permeability, velocity and pressure of the flow through a packing.

    The packing is voxelised at ``resolution`` cubic cells along the domain's longest side
    (a cell is solid when its centre is inside a sphere; the image's solid fraction is
    reported beside the packing's).  A D3Q19 lattice Boltzmann scheme then runs to steady
    Stokes flow along ``axis`` and Darcy's law gives the permeability k (m^2).

    Parameters
    ----------
    resolution : int
        Cells along the longest side of the domain (>= 4).  Below ``ONE_PERCENT_CELLS``
        cells per (Sauter mean) sphere diameter - 17.5 with ``cli`` or ``bouzidi``, and always
        with ``halfway`` - a :class:`ResolutionWarning` names the resolution the accuracy
        study needs for 1 % (docs/accuracy.md).  A lattice with nothing across the flow to resist
        it (no solid cell, periodic across) has an infinite permeability: ParameterError.
    axis : {"x", "y", "z"}
        Flow direction.
    collision : {"trt", "bgk"}
        ``trt`` (default) with Ginzburg's magic parameter 3/16: the permeability does not
        depend on ``tau``.  ``bgk`` is the paper's scheme; with half-way bounce-back its wall
        sits at a tau-dependent place (slit error (16 (tau - 1/2)^2 - 3) / (2 h^2 + 1)).
    tau : float
        Relaxation time (> 0.5; viscosity (tau - 1/2)/3 in lattice units).  With TRT it only
        sets how fast the run converges, and which tau is fastest depends on the bed
        (measured: tau = 1 in a 40-sphere periodic bed at 24^3; 0.6 for the main job's dense
        beds in the pressure drive at 48^3, 850 steps against 4000 at tau = 1; 1.5-4 for
        dilute beds and sphere arrays, porosim/data/default_scene.toml).  Below
        ``NEAR_HALF`` (0.6) a :class:`SlowConvergenceWarning` is given; the paper uses 1.
    tolerance : float
        Convergence: with ``criterion="permeability"``, the estimated remaining relative
        change of k (last change over ``check_every`` steps, extrapolated geometrically);
        with ``criterion="paper"``, the absolute change of sum |u_z| over 50 steps (the
        paper's 1e-4).
    criterion : {"permeability", "paper"}
    max_steps : int
        Stop there; the result then has ``converged = 0`` and a warning gives the estimated
        remaining change of k.  A negative, non-finite or still-growing k is a
        divergence: :class:`porosim.errors.ConvergenceError` says what was seen.
    precision : {"float64", "float32"}
        Population storage; float32 stores f - w so that k keeps about 1e-5 (tested: 1e-5
        on a plane slit, 1e-4 on a sphere array at 12 cells).
    threads : int or None
        Threads for the stream-collide kernel (None: all numba threads for grids of 64^3
        cells or more, one below that).
    boundary : {"cli", "bouzidi", "halfway"}
        Sphere surfaces: ``halfway`` bounce-back (staircase spheres), ``bouzidi`` (linear
        interpolated bounce-back, Bouzidi, Firdaouss & Lallemand 2001, Phys. Fluids 13,
        3452) or ``cli`` (central linear interpolation, Ginzburg, Verhaeghe & d'Humieres
        2008, Commun. Comput. Phys. 3, 427: like Bouzidi but, with TRT, independent of
        tau).  The wall fractions are analytic (ray-sphere intersections).  Walls on the
        domain faces are always exactly on the face.
    drive : {"auto", "force", "pressure"}
        ``force``: body force with periodic boundaries (needs a domain periodic along
        ``axis``); ``pressure``: the paper's set-up, pressure inlet/outlet with ``buffer``
        open layers at both ends and walls on the other faces.  ``auto`` picks ``force``
        when the domain is periodic along ``axis``, else ``pressure``.
    buffer : int or None
        Open fluid layers (>= 2) added before and after the sample in pressure drive (None:
        2 + resolution // 32).  The pressure at the sample's end faces is extrapolated
        from the two buffer planes next to each face.
    equilibrium : {"stokes", "navier-stokes"}
        ``stokes`` (default) uses the linear equilibrium: the scheme solves the Stokes
        equations, so k is exactly independent of the drive.  ``navier-stokes`` is the
        paper's quadratic equilibrium; the drive is then chosen to hold the pore Reynolds
        number at ``reynolds`` (the Darcy regime) and the achieved value is reported.
    reynolds : float
        Target lattice pore Reynolds number (mean pore speed x mean sphere diameter / nu).
    kernel : {"auto", "pores", "dense"}
        ``pores`` stores and updates only the fluid cells (a list with a neighbour table,
        in place, :mod:`porosim_lbm._pores`): memory per fluid cell instead of per cell of
        the box, and less than half the time of ``dense`` on a porosity-0.4 bed (measured
        2.1x with CLI links, 2.35x half-way; docs/benchmarks/lbm_speed.md); same numbers to
        round-off; body-force drive in one process only.  ``dense`` updates every cell of
        the box.  ``auto``: ``pores``
        for the force drive in one process when the porosity is at most
        ``PORES_UP_TO`` (0.6), else ``dense``.
    streaming : {"auto", "aa", "two"}
        ``aa``: one lattice updated in place (AA pattern, Bailey et al. 2009) - half the
        memory and two thirds of the memory traffic of ``two`` (two lattices, pull), same
        numbers; body-force drive only.  ``auto``: ``aa`` for the force drive, ``two`` for
        the pressure drive.
    check_every : int
        Steps between convergence checks (and entries of the k history).
    viscosity : float
        Dynamic viscosity of the fluid (Pa s), default water at 20 C.
    fluid_density : float
        Fluid density (kg/m^3), default water.
    pressure_gradient : float
        Mean pressure gradient (Pa/m) to which the velocity and pressure fields are scaled
        (Stokes flow is linear in it); also gives the physical Reynolds number.
    mpi : {"auto", "off"}
        ``auto``: when the program was started by an MPI launcher with R > 1 ranks
        (``mpiexec -n R porosim run scene.toml``, ``srun``) and mpi4py is installed
        (``pip install 'porosim-lbm[mpi]'``), the lattice is cut into R slabs along ``axis``
        and each rank runs one (:mod:`porosim_lbm.distributed`; same populations bitwise as
        one process).  ``off``: every rank runs the whole problem alone.
    mpi_timeout : float
        Seconds a rank waits for another (halo, sums, start-up) before it fails with
        :class:`porosim_lbm._comm.RankTimeout` - a dead or hung rank never hangs the others.
    decomposition : list of int or None
        Planes along ``axis`` per rank (with the pressure drive's buffer layers), each >= 1
        (the halo); None: cut to balance ``balance``.
    balance : {"fluid", "volume"}
        What the automatic cuts share equally between ranks: fluid cells (default) or
        planes.
    fields : {"auto", "gather", "pieces"}
        Where an MPI run's result fields (velocity, pressure, solid) live.  ``gather``: rank
        0 gathers them and every rank returns them in memory.  ``pieces``: every rank writes
        its slab to ``fields_folder/fields_<rank>.nc`` and every rank returns a Dataset that
        reads them lazily (dask, chunks of at most a slab and 64 MiB), so no process holds
        the whole fields.  ``auto``: ``pieces`` when the fields would exceed ``GATHER_UP_TO`` bytes
        (1 GiB, about 320^3 cells), else ``gather``.  One process: always in memory.
    fields_folder : str or None
        Folder for the pieces (created; its parent must exist).  Every rank must see it: on
        a cluster give a folder on the shared file system.  The pieces stay there (the
        Dataset reads them).  None: a new temporary folder (``$TMPDIR``), made by rank 0
        and removed when no rank's result reads it any more (:mod:`porosim_lbm._scratch`).
    warm_start : bool or "auto"
        ``True``: start from the converged solution at half the resolution, interpolated
        (:mod:`porosim_lbm.warmstart`); one process only.  ``"auto"`` (default): on from
        ``WARM_FROM`` (256) cells along the longest side in the force drive in one process;
        cold under MPI and in the pressure drive (docs/benchmarks/lbm_warmstart.md,
        docs/plugins/lbm.md "Warm starts").

    Notes
    -----
    The ``mlups`` attribute counts every cell of the box (``lattice_shape``, buffer layers
    included) for both kernels: steps x box cells / ``lbm_wall_time`` / 1e6.  The pore list
    updates only the fluid cells, so its rate per fluid cell is ``mlups / porosity``.
    """

    name = "lbm"
    effects: ClassVar[dict[str, tuple[str, ...]]] = {
        "flow": ("permeability", "porosity", "velocity", "pressure"),
    }

    quantities: ClassVar[dict[str, str]] = {"viscosity": "viscosity"}
    #: ``[output] formats = ["vti"]`` of a scene: the fields as VTK ImageData (ParaView)
    writers: ClassVar[dict[str, str]] = {"vti": "porosim_lbm.vtk:write_vti"}

    def __init__(self, *, resolution=64, axis="z", collision="trt", tau=1.0, tolerance=1e-5,
                 criterion="permeability", max_steps=200000, precision="float64",
                 threads=None, boundary="cli", drive="auto", buffer=None,
                 equilibrium="stokes", reynolds=0.01, kernel="auto", streaming="auto",
                 check_every=50,
                 viscosity=1.0016e-3, fluid_density=998.2, pressure_gradient=1.0e3,
                 mpi="auto", mpi_timeout=300.0, decomposition=None, balance="fluid",
                 fields="auto", fields_folder=None, warm_start="auto"):
        self.resolution = check_int("resolution", resolution, minimum=4)
        self.axis = check_choice("axis", axis, _AXES)
        self.collision = check_choice("collision", collision, ("trt", "bgk"))
        self.tau = check_positive("tau", tau)
        if self.tau <= 0.5:
            raise ParameterError(f"tau={tau!r} is invalid: must be > 0.5")
        self.tolerance = check_positive("tolerance", tolerance)
        self.criterion = check_choice("criterion", criterion, ("permeability", "paper"))
        self.max_steps = check_int("max_steps", max_steps, minimum=1)
        self.precision = check_choice("precision", precision, ("float64", "float32"))
        self.threads = None if threads is None else check_int("threads", threads, minimum=1)
        self.boundary = check_choice("boundary", boundary, ("cli", "bouzidi", "halfway"))
        self.drive = check_choice("drive", drive, ("auto", "force", "pressure"))
        self.buffer = None if buffer is None else check_int("buffer", buffer, minimum=2)
        self.equilibrium = check_choice("equilibrium", equilibrium, ("stokes", "navier-stokes"))
        self.reynolds = check_positive("reynolds", reynolds)
        self.kernel = check_choice("kernel", kernel, ("auto", "pores", "dense"))
        self.streaming = check_choice("streaming", streaming, ("auto", "aa", "two"))
        if self.kernel == "pores" and self.streaming == "two":
            raise ParameterError("kernel='pores' is invalid with streaming='two': the pore list "
                                 "is updated in place; use streaming='aa' or 'auto'")
        self.check_every = check_int("check_every", check_every, minimum=1)
        self.viscosity = check_positive("viscosity", viscosity)
        self.fluid_density = check_positive("fluid_density", fluid_density)
        self.pressure_gradient = check_positive("pressure_gradient", pressure_gradient)
        self.mpi = check_choice("mpi", mpi, ("auto", "off"))
        self.mpi_timeout = check_positive("mpi_timeout", mpi_timeout)
        if decomposition is not None:
            try:
                counts = [int(c) for c in decomposition]
            except (TypeError, ValueError):
                counts = None
            if counts is None or any(c != d for c, d in zip(counts, decomposition)):
                raise ParameterError(f"decomposition={decomposition!r} is invalid: give None or "
                                     "a list of whole plane counts, one per MPI rank")
            decomposition = counts
        self.decomposition = decomposition
        self.balance = check_choice("balance", balance, ("fluid", "volume"))
        self.fields = check_choice("fields", fields, ("auto", "gather", "pieces"))
        if self.fields == "pieces" and importlib.util.find_spec("dask") is None:
            raise ParameterError("fields='pieces' needs dask, which is not installed: pip "
                                 "install 'porosim-lbm[mpi]' (or dask), or use fields='gather'")
        if fields_folder is not None and not isinstance(fields_folder, (str, os.PathLike)):
            raise ParameterError(f"fields_folder={fields_folder!r} is invalid: give None or a "
                                 "folder path (str)")
        self.fields_folder = None if fields_folder is None else os.fspath(fields_folder)
        if not (warm_start is True or warm_start is False or warm_start == "auto"):
            raise ParameterError(f"warm_start={warm_start!r} is invalid: give True, False or "
                                 f"'auto' (on from resolution={WARM_FROM} in one process)")
        self.warm_start = warm_start

    def warm_starts(self, ranks=1):
        """Whether a run on ``ranks`` MPI ranks starts warm: ``True``/``False`` as given;
        ``"auto"`` from ``WARM_FROM`` cells along the longest side in one process (a parallel
        run starts cold; ``warm_start=True`` is refused there)."""
        if self.warm_start == "auto":
            return ranks == 1 and self.resolution >= WARM_FROM
        return bool(self.warm_start)

    # ------------------------------------------------------------------------------------
    def grid(self, packing):
        """Lattice spacing (m), interior shape ``(nz, ny, nx)`` and solid mask ``[z, y, x]``
        (physical axes), and the spheres in cells (centres from the grid origin, radii)."""
        dx, shape, (centres, radii), periodic = self._geometry(packing)
        domain = packing.domain
        lo = np.asarray(domain.bounds[0], dtype=float)
        solid = voxelise(centres, radii, shape, periodic)
        if not isinstance(domain, porosim.Box):  # curved domains: outside counts as solid
            z, y, x = (np.arange(s) + 0.5 for s in shape)
            for k in range(shape[0]):
                yy, xx = np.meshgrid(y, x, indexing="ij")
                pts = np.column_stack([xx.ravel(), yy.ravel(), np.full(xx.size, z[k])]) * dx + lo
                solid[k] |= (domain.signed_distance(pts) > 0).reshape(shape[1], shape[2])
        return dx, shape, solid, (centres, radii), periodic

    def _geometry(self, packing):
        """Lattice spacing (m), interior shape ``(nz, ny, nx)``, the spheres in cells and
        the periodicity per (x, y, z) - everything of :meth:`grid` but the voxels."""
        domain = packing.domain
        lo, hi = (np.asarray(b, dtype=float) for b in domain.bounds)
        lengths = hi - lo
        dx = float(lengths.max()) / self.resolution
        n = np.maximum(1, np.rint(lengths / dx).astype(int))
        periodic = tuple(bool(p) for p in domain.periodic)
        for a in range(3):
            if periodic[a] and abs(n[a] * dx - lengths[a]) > 1e-6 * dx:
                warnings.warn(f"lbm: periodic {_AXES[a]} length {lengths[a]:.6g} m is not a "
                              f"whole number of cells of {dx:.6g} m; the period is rounded to "
                              f"{n[a]} cells", stacklevel=4)
        centres = (np.asarray(packing.positions, dtype=float).reshape(-1, 3) - lo) / dx
        radii = np.asarray(packing.radii, dtype=float) / dx
        shape = (int(n[2]), int(n[1]), int(n[0]))
        return dx, shape, (centres, radii), periodic

    def check(self, effects=None, domain=None):
        """The effects, and the options that depend on the domain (the drive needs a
        domain periodic along ``axis`` for ``force``; ``streaming="aa"`` needs the force
        drive): refused before anything is packed or run."""
        effects = self.check_effects(effects)
        if domain is not None:
            drive = self._choose_drive(tuple(bool(p) for p in domain.periodic))
            if self.streaming == "aa" and drive != "force":
                raise ParameterError("streaming='aa' is invalid with the pressure drive: use "
                                     "streaming='two' or 'auto'")
            if self.kernel == "pores" and drive != "force":
                raise ParameterError(_PORES_PRESSURE)
        elif self.streaming == "aa" and self.drive == "pressure":
            raise ParameterError("streaming='aa' is invalid with drive='pressure': use "
                                 "streaming='two' or 'auto'")
        elif self.kernel == "pores" and self.drive == "pressure":
            raise ParameterError(_PORES_PRESSURE)
        return effects

    def _choose_drive(self, periodic):
        ax = _AXES.index(self.axis)
        if self.drive == "auto":
            return "force" if periodic[ax] else "pressure"
        if self.drive == "force" and not periodic[ax]:
            raise ParameterError(f"drive='force' is invalid for this packing: its domain is not "
                                 f"periodic along axis={self.axis!r}; use drive='pressure'")
        return self.drive

    def _check_lattice(self, packing, dx, solid, radii, periodic, drive):
        """Refuse an infinite permeability (before any work)."""
        walls = drive == "pressure" or not all(periodic[a] for a in range(3)
                                               if _AXES[a] != self.axis)
        if not solid.any() and not walls:
            across = [a for a in _AXES if a != self.axis]
            why = ("the packing has no spheres" if len(radii) == 0 else
                   f"no cell centre of the {solid.shape[2]} x {solid.shape[1]} x {solid.shape[0]} "
                   f"lattice lies inside a sphere (largest diameter {2 * float(np.max(radii)):.3g} "
                   f"cells at resolution={self.resolution})")
            raise ParameterError(f"packing is invalid for lbm: its permeability along "
                                 f"axis={self.axis!r} is infinite, nothing resists the flow: {why}, "
                                 f"and the domain is periodic across the flow ({across[0]} and "
                                 f"{across[1]}), so there are no walls; give it spheres"
                                 + (" or a finer resolution" if len(radii) else "")
                                 + " or walls across the flow")

    def _warn_accuracy(self, packing, dx, radii):
        """ResolutionWarning below ONE_PERCENT_CELLS; SlowConvergenceWarning for tau near 1/2
        (only for a run that happens: pores that do not connect give k = 0 exactly)."""
        if len(radii):
            d = 2.0 * radii  # diameters in cells
            d32 = float(np.sum(d ** 3) / np.sum(d ** 2))
            need = ONE_PERCENT_CELLS[self.boundary]
            if d32 < need:
                lengths = np.asarray(packing.domain.bounds[1], float) - np.asarray(
                    packing.domain.bounds[0], float)
                res = int(math.ceil(ADVISED_CELLS / d32 * self.resolution))
                if self.boundary == "halfway":
                    study = ("half-way bounce-back stays above 1 % error on k at every resolution "
                             "of the accuracy study (docs/accuracy.md: 1.7-2.8 % from 24 to 36 cells "
                             "per diameter); boundary='cli' reaches 1 % from 17.9 cells per diameter"
                             f" (resolution >= {res} here)")
                else:
                    study = ("the accuracy study (docs/accuracy.md, boundary='cli') reaches 1 % on k "
                             f"from 17.9 cells per diameter, i.e. resolution >= {res} here; it "
                             "measured 1.0 % at 11.9, 3.8 % at 8.9 and 10 % at 6")
                warnings.warn(f"lbm: the spheres are {d32:.3g} cells across (Sauter mean diameter "
                              f"{d32 * dx:.4g} m, lattice spacing {dx:.4g} m at resolution="
                              f"{self.resolution} over {float(lengths.max()):.4g} m): {study}",
                              ResolutionWarning, stacklevel=4)
        if self.tau < NEAR_HALF:
            if self.collision == "trt":
                msg = (f"tau={self.tau} is near 1/2: with collision='trt' k does not depend on tau, "
                       f"only the number of steps does (about {0.5 / (self.tau - 0.5):.3g} times "
                       f"those at tau={FASTEST_TAU:g}; the fewest steps were measured between tau=0.6 on "
                       "dense beds and 1.5 on dilute ones, docs/plugins/lbm.md)")
            else:
                msg = (f"tau={self.tau} is near 1/2, the stability limit of collision='bgk': the run "
                       f"is slow (about {0.5 / (self.tau - 0.5):.3g} times the steps at tau=1) and "
                       "may diverge; collision='trt' gives a tau-independent k, fastest at "
                       f"tau={FASTEST_TAU:g}")
            warnings.warn(f"lbm: {msg}", SlowConvergenceWarning, stacklevel=4)

    def _diverged(self, why, dx):
        hint = ""
        if self.tau < NEAR_HALF:
            hint = (f"; tau={self.tau} is near the stability limit 1/2: use tau={FASTEST_TAU:g}"
                    + (" or collision='trt'" if self.collision == "bgk" else ""))
        return ConvergenceError(f"lbm diverged: {why} (collision={self.collision!r}, tau={self.tau}, "
                                f"resolution={self.resolution}){hint}")

    def _run(self, packing, effects, progress):
        comm = _comm.world() if self.mpi == "auto" else None
        if comm is not None:
            from . import distributed
            return distributed.run(self, packing, progress, comm)
        dx, shape, solid, (centres, radii), periodic = self.grid(packing)
        drive = self._choose_drive(periodic)
        self._check_lattice(packing, dx, solid, radii, periodic, drive)
        perm = _PERM[self.axis]
        # internal frame: flow along internal z; (x, y, z) component order of that frame
        order = {"z": [0, 1, 2], "y": [0, 2, 1], "x": [2, 1, 0]}[self.axis]
        isolid = np.ascontiguousarray(solid.transpose(perm))
        iper = tuple(periodic[order[i]] for i in range(3))
        icentres = centres[:, order]
        nb = 0
        if drive == "pressure":
            nb = self.buffer if self.buffer is not None else 2 + self.resolution // 32
            pad = np.zeros((nb,) + isolid.shape[1:], dtype=bool)
            isolid = np.concatenate([pad, isolid, pad], axis=0)
            icentres = icentres + np.array([0.0, 0.0, nb])
        sample = (nb, isolid.shape[0] - nb)
        porosity = 1.0 - float(solid.mean())
        mean_d = 2.0 * float(np.mean(radii)) if len(radii) else float(min(shape))
        # the pressure drive puts walls on the side faces, whatever the domain says
        connected = connectivity.percolates(~isolid[sample[0]:sample[1]],
                                            iper if drive == "force" else (False,) * 3)
        nu = viscosity(self.tau)
        # lattice drive: hold the pore Reynolds number (Kozeny-Carman estimate of k)
        eps = max(porosity, 1e-3)
        k_est = kozeny_carman(min(eps, 0.999), mean_d)
        u_pore = min(self.reynolds * nu / mean_d, 0.01)
        force = u_pore * eps * nu / max(k_est, 1e-12)
        force = min(force, 1e-3)
        threads = self.threads
        if threads is None:  # small grids: thread barriers cost more than they give
            import numba
            threads = numba.config.NUMBA_NUM_THREADS if isolid.size >= 2 ** 18 else 1
        result = None
        if connected:
            self._warn_accuracy(packing, dx, radii)
            streaming = self.streaming
            if streaming == "auto":
                streaming = "aa" if drive == "force" else "two"
            if streaming == "aa" and drive != "force":
                raise ParameterError("streaming='aa' is invalid with the pressure drive: use "
                                     "streaming='two' or 'auto'")
            kernel = self.kernel
            if kernel == "auto":
                kernel = ("pores" if drive == "force" and streaming == "aa"
                          and porosity <= PORES_UP_TO else "dense")
            if kernel == "pores" and drive != "force":
                raise ParameterError(_PORES_PRESSURE)
            cls = PoreProblem if kernel == "pores" else FlowProblem
            problem = cls(isolid, iper, drive=drive, collision=self.collision, tau=self.tau,
                          magic=MAGIC, precision=self.precision, equilibrium=self.equilibrium,
                          kernel=kernel, spheres=(icentres, radii), boundary=self.boundary,
                          threads=threads, streaming=streaming)
            drho = min(force * isolid.shape[0] / CS2, 1e-2)
            start, warm = None, None
            # "auto" warm-starts the force drive only: in the pressure drive (64^3) the warm
            # start's k turned and stopped 3.7e-4 off at tolerance 1e-5
            if (self.warm_starts() and self.resolution // 2 >= 8
                    and (self.warm_start is True or drive == "force")):
                from . import warmstart
                t0 = time.perf_counter()
                coarse = warmstart.coarse_fields(self, packing)
                g_lat = force if drive == "force" else CS2 * drho / (sample[1] - sample[0])
                flow = _AXES.index(self.axis)
                walls = tuple(a for a in range(3) if a != flow
                              and (drive == "pressure" or not periodic[a]))
                # initialised here, so neither the start state nor the coarse fields stay
                # alive during the run (at 512^3 they are 3 GiB)
                problem.initialise(force if drive == "force" else 0.0, warmstart.start_state(
                    coarse, solid.shape, dx, self, perm, order, nb, g_lat, ~isolid,
                    (centres, radii, periodic, walls)))
                warm = (self.resolution // 2, int(coarse.attrs["steps"]),
                        time.perf_counter() - t0)
                start, coarse = "initialised", None
            try:
                result = solve(problem, force=force, drho=drho, sample=sample,
                               tolerance=self.tolerance, criterion=self.criterion,
                               max_steps=self.max_steps, check_every=self.check_every,
                               progress=progress, k_scale=dx * dx, k_unit="m2", start=start,
                               pair_mean=start is not None)
            except Diverged as exc:
                raise self._diverged(str(exc), dx) from exc
            k_last = result["permeability"]
            if not (math.isfinite(k_last) and k_last > 0):
                raise self._diverged(f"k = {k_last * dx * dx:.6g} m2 after {result['steps']} steps "
                                     "although the pores connect the ends: a permeability must be "
                                     "> 0", dx)
            if not result["converged"]:
                warnings.warn(self._not_converged(result, dx), SlowConvergenceWarning, stacklevel=3)
            result["streaming"] = problem.streaming
            result["kernel"] = problem.kernel
            result["warm"] = warm
            if start is None:
                rho, u = problem.fields(force if drive == "force" else 0.0)
            else:  # the warm start's period-2 modes cancel in the mean of two steps
                rho, u = problem.mean_fields(force if drive == "force" else 0.0,
                                             1.0 + 0.5 * drho, 1.0 - 0.5 * drho)
            problem = None  # free the populations before the result's fields are built
        else:
            warnings.warn("lbm: the pore space has no connected path along "
                          f"axis={self.axis!r}: permeability is 0", stacklevel=3)
            rho = np.ones(isolid.shape)
            u = np.zeros((3,) + isolid.shape)
        return self._dataset(packing, dx, solid, porosity, drive, sample, nb, perm, order,
                             rho, u, result, force, nu, mean_d, connected)

    def _not_converged(self, result, dx):
        k = result["permeability"]
        hist = result["history_k"]
        msg = (f"lbm: not converged after max_steps={self.max_steps} steps (last k = {k * dx * dx:.6g} "
               "m2")
        if len(hist) >= 3:
            from ._driver import remaining_change
            msg += (f", estimated remaining change {remaining_change(hist) / abs(k):.2g} of k against "
                    f"tolerance={self.tolerance:g}")
        msg += "); raise max_steps or tolerance"
        if self.tau < NEAR_HALF:
            msg += (f", or use tau={FASTEST_TAU:g}" + (" (with TRT k does not depend on tau)"
                                                      if self.collision == "trt" else ""))
        return msg

    # ------------------------------------------------------------------------------------
    def _dataset(self, packing, dx, solid, porosity, drive, sample, nb, perm, order, rho, u,
                 result, force, nu, mean_d, connected):
        """The result of one process: fields and scalars from the whole lattice."""
        z0, z1 = sample
        rho, u = rho[z0:z1], u[:, z0:z1]
        fluid = ~solid.transpose(perm)
        k_lat = result["permeability"] if result else 0.0
        n = rho.shape[0]
        sums = _fields.plane_sums(rho, u, fluid, drive, _fields.force_gradient(force, k_lat), 0, n)
        sc = self._scale(sums, drive, force, k_lat, nu, dx, fluid.size)
        velocity, pressure = _fields.physical(rho, u, fluid, sc, drive, 0, n, perm, order)
        lo = np.asarray(packing.domain.bounds[0], dtype=float)
        fields = _fields.field_dataset(lo, dx, velocity, pressure, solid.astype(np.int8), self.axis)
        return self._assemble(packing, dx, fields, sc, porosity, drive, nb, result, force, nu,
                              mean_d, connected)

    def _scale(self, sums, drive, force, k_lat, nu, dx, n_cells):
        return _fields.scale(sums, drive, force, k_lat, nu, dx, self.pressure_gradient,
                             self.viscosity, n_cells)

    def _assemble(self, packing, dx, fields, sc, porosity, drive, nb, result, force, nu, mean_d,
                  connected):
        """The Dataset: ``fields`` (velocity, pressure, solid: in memory or lazy) and the
        scalars of :class:`porosim_lbm._fields.Scale` ``sc``."""
        k_lat = result["permeability"] if result else 0.0
        k = k_lat * dx * dx
        u_axis = sc.s_u * sc.uz_fluid if sc.n_fluid else 0.0
        darcy = sc.s_u * sc.uz_all
        speed = sc.s_u * sc.speed_fluid if sc.n_fluid else 0.0
        tort = float(speed / u_axis) if u_axis > 0 else float("nan")
        hist_steps = result["history_steps"] if result else np.zeros(0, dtype=int)
        hist_k = result["history_k"] * dx * dx if result else np.zeros(0)
        reynolds_phys = self.fluid_density * float(u_axis) * mean_d * dx / self.viscosity
        umax_lat = sc.speed_max if result else 0.0
        re_lat = sc.abs_uz_fluid * mean_d / nu if result and sc.n_fluid else 0.0
        if self.equilibrium == "navier-stokes" and (re_lat > 0.1 or umax_lat > 0.1):
            warnings.warn(f"lbm: lattice pore Reynolds number {re_lat:.3g}, Mach "
                          f"{umax_lat / math.sqrt(CS2):.3g}: beyond the Darcy regime; lower "
                          "reynolds (or use equilibrium='stokes')", stacklevel=4)
        ds = xr.Dataset(
            {
                "permeability": ((), k, {"units": "m2", "long_name": "permeability along "
                                         f"{self.axis} (Darcy's law)"}),
                "porosity": ((), porosity, {"units": "1", "long_name": "porosity of the voxel image"}),
                "packing_porosity": ((), 1.0 - float(packing.volume_fraction),
                                     {"units": "1", "long_name": "porosity of the packing (exact)"}),
                "velocity": fields["velocity"],
                "pressure": fields["pressure"],
                "solid": fields["solid"],
                "darcy_velocity": ((), float(darcy), {"units": "m s-1",
                                                      "long_name": f"superficial velocity along {self.axis}"}),
                "mean_pore_velocity": ((), float(u_axis), {"units": "m s-1",
                                                           "long_name": f"mean pore velocity along {self.axis}"}),
                "tortuosity": ((), tort, {"units": "1", "long_name": "hydraulic tortuosity "
                                          "<|u|> / <u_axis> over the pores"}),
                "permeability_history": (("step",), hist_k, {"units": "m2",
                                                            "long_name": "permeability during the run"}),
            },
            coords={"step": ("step", hist_steps, {"units": "1", "long_name": "time step"})},
        )
        ds.attrs.update({
            "Conventions": "CF-1.8",
            "title": "lattice Boltzmann permeability (porosim lbm)",
            "steps": int(result["steps"]) if result else 0,
            "converged": int(result["converged"]) if result else 1,
            "mlups": float(result["mlups"]) if result else 0.0,
            "lbm_wall_time": float(result["wall_time"]) if result else 0.0,
            "connected": int(connected),
            "drive": drive,
            "lattice_spacing": dx,
            "lattice_shape": [int(v) for v in fields["solid"].shape],
            "buffer_layers": int(nb),
            "lattice_force": float(force) if drive == "force" else 0.0,
            "lattice_density_drop": float(result["drho"]) if result and drive == "pressure" else 0.0,
            "lattice_viscosity": nu,
            "lattice_max_speed": umax_lat,
            "lattice_mach": umax_lat / math.sqrt(CS2),
            "lattice_reynolds": re_lat,
            "reynolds": reynolds_phys,
            "mass_change": float(result["mass_change"]) if result else 0.0,
            "warm_start_resolution": int(result["warm"][0]) if result and result.get("warm") else 0,
            "warm_start_steps": int(result["warm"][1]) if result and result.get("warm") else 0,
            "warm_start_wall_time": float(result["warm"][2]) if result and result.get("warm") else 0.0,
            "voxel_solid_fraction": (sc.n_cells - sc.n_fluid) / sc.n_cells,
            "packing_volume_fraction": float(packing.volume_fraction),
            "method": (f"D3Q19 {self.collision.upper()} (magic 3/16)" if self.collision == "trt"
                       else "D3Q19 BGK") + f", tau={self.tau}, {self.equilibrium} equilibrium, "
                       f"{self.boundary} bounce-back, {drive} drive, {self.precision}"
                       + (f", {result['streaming']} streaming, {result['kernel']} kernel" if result else ""),
        })
        return ds

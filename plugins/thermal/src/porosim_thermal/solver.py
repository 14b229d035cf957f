"""The ``thermal`` solver: laser powder-bed heating and sintered bonds on a porosim Packing.

Model (Black & Cheviakov 2022, SoftwareX, Section 5.1, after Steuben, Iliopoulos &
Michopoulos 2016), every sphere a lumped thermal mass m_i c_p with m_i = 4/3 pi rho r_i^3:

    m_i c_p dT_i/dt = q_laser,i + k_b (T_R - T_i) + sum_j k_t (T_j - T_i)
                      [+ eps sigma 4 pi r_i^2 (T_R^4 - T_i^4)]          (radiation)

and a bond forms, for good, between two touching spheres once both exceed T_S.
Units: SI throughout (m, s, K, kg, W, J).
"""

from __future__ import annotations

import math
import warnings
from typing import Any, ClassVar

import networkx as nx
import numpy as np
import xarray as xr

import porosim
from porosim.errors import EffectWarning, ParameterError
from porosim.validate import check_choice, check_int, check_positive

from .assembly import Network
from ._driver import ACC_NAMES, INTEGRATORS, Physics, integrate
from .path import LaserPath, raster
from .source import Source, beam_source

__all__ = ["ThermalSolver", "bond_graph", "section52_path", "SIGMA", "EffectWarning"]

SIGMA = 5.670374419e-8  # Stefan–Boltzmann constant, W/(m2 K4)

_COMMON = ("temperature", "peak_temperature", "max_temperature", "mean_temperature",
           "stored_energy", "energy_residual", "time_step",
           "steps", "stability_limit", "monotone_limit", "integrator_wall_time", "integrator_cpu_time",
           "particle_steps_per_second")


def section52_path(domain, *, laser_radius: float = 50e-6, scan_speed: float = 1.0,
                   hatch: float | None = None, fraction: float = 0.2) -> LaserPath:
    """The print of Section 5.2: a serpentine raster of a small square in the middle of the bed.

    The square's side is ``fraction`` of the bed's smaller x-y side; the hatch spacing
    defaults to the beam radius (neighbouring passes overlap by half a beam width).
    The paper's Fig. 7(b) is not in the text; this is the reading we defend.
    """
    lo, hi = domain.bounds
    side = fraction * float(min(hi[0] - lo[0], hi[1] - lo[1]))
    center = 0.5 * (lo[:2] + hi[:2])
    return raster(center, side, laser_radius if hatch is None else hatch, scan_speed)


class ThermalSolver(porosim.Solver):
    """Laser heating, conduction, convection, radiation, melting and bonding of a powder bed.

    Parameters (all keyword-only; defaults are the paper's values in SI units)
    ----------
    path : LaserPath, dict, sequence of (x, y) or None
        Beam path. A sequence of points is scanned at ``scan_speed``; a dict is
        ``LaserPath.as_dict()`` output or ``{"raster": {...raster keywords}}``; None prints the
        Section 5.2 square (:func:`section52_path`) in the middle of the packing's domain.
    scan_speed : float
        Scan speed (m/s) for a path given as points or the default path (default 1 m/s; the
        paper does not state it).
    duration : float or None
        Simulated time (s); default the end of the beam path.
    dt : float or None
        Largest time step (s). Default: implicit integrators r_l / (10 v), at most
        duration / 200; explicit 0.9 x the monotone limit (or that default, if smaller).
        An explicit ``dt`` above the stability limit 2 / lambda_max raises ParameterError.
    integrator : {"backward-euler", "crank-nicolson", "explicit", "bdf"}
        Backward Euler (default) is stable and monotone at any step; Crank–Nicolson is
        second order and stable at any step, monotone below twice the explicit monotone
        limit; "explicit" is the paper's forward Euler; "bdf" is SciPy's adaptive BDF
        restarted at every beam event with max_step = dt (a validation reference).
    output_times : int or sequence of float
        Number of evenly spaced output times over [0, duration] (default 51), or the times (s).
    linear_solver : {"auto", "splu", "cg"}
        Sparse LU (SuperLU) factorised once per step size, or Jacobi-preconditioned
        conjugate gradients (numba, warm-started, rtol 1e-12); "auto" takes LU up to
        200 000 free spheres (memory for its fill grows faster than N), CG above.
    laser_power : float
        Q, total beam power (W), default 100.
    laser_radius : float
        r_l, beam radius (m), default 50e-6.
    absorptivity : float
        Fraction of the beam power absorbed (default 1, as the paper).
    laser_model : {"seed", "conserving"}
        "seed": q_i = A Q r_i^3 / r_l^3 for every sphere under the beam (the paper);
        "conserving": A Q shared among spheres under the beam by projected area.
    beam_selection : {"centre", "visible"}
        "centre": spheres whose centre lies within r_l of the beam axis (the paper's reading);
        "visible": of those, only the ones whose top is not hidden from above.
    gas_conductivity, solid_conductivity : float
        tau_a = 0.262 and tau_s = 15 W/(m K).
    heat_capacity : float
        c_p, 500 J/(kg K) (0.5 J/(g K)).
    density : float
        rho, 8000 kg/m3 (8e-12 g/um^3).
    ambient_temperature, sintering_temperature : float
        T_R = 300 K and T_S = 1000 K.
    mean_radius : float or None
        r_avg in k_b and k_t; default the packing's mean radius (14.14 um in the paper).
    convection_conductance : float or None
        k_b (W/K) per sphere; default pi tau_a r_avg / 2 (5.82e-6 W/K at r_avg = 14.14 um; the
        paper prints 2.909e-6, which is pi tau_a r_avg / 4 — we follow its formula).
    contact_conductance : float or None
        k_t (W/K) per contact for ``contact_model="seed"``; default pi tau_s r_avg / 2
        (3.33e-4 W/K, the paper's value).
    contact_model : {"seed", "batchelor-obrien"}
        "seed": k_t on every contact; "batchelor-obrien": 2 tau_s a_c with a_c the contact
        radius — the lens radius of overlapping spheres, at least
        ``contact_radius_ratio`` x r_i r_j / (r_i + r_j).
    contact_radius_ratio : float
        a_c / r_eff for touching spheres in the Batchelor–O'Brien model (default 0.1).
    emissivity : float
        eps for the ``radiation`` effect (default 0.4, oxidised 316L powder).
    solidus_temperature, liquidus_temperature, latent_heat : float
        Melting of the ``melting`` effect (316L: 1658 K, 1723 K, 2.7e5 J/kg); apparent heat
        capacity c_p + L / (T_l - T_s) between solidus and liquidus.
    fixed_spheres : sequence of int, bool mask or None
        Spheres held at their initial temperature (e.g. a cold base plate): sphere indices
        or a boolean mask with one entry per sphere.
    initial_temperature : float or None
        Uniform start temperature (K); default ``packing.arrays["temperature"]`` if present,
        else the ambient.
    contact_tolerance : float or None
        Gap (m, >= 0, at most the mean sphere diameter) up to which two spheres touch;
        default the packing's.  ``conduction`` and ``bonding`` act only on touching pairs:
        with none, an :class:`EffectWarning` names the smallest gap in the bed.

    A requested effect that cannot act on the packing (no contacts, a beam that never comes
    within ``laser_radius`` of a sphere before ``duration``, a zero coefficient, bonding
    that no sphere can reach) gives an :class:`EffectWarning` before the run.
    max_steps : int
        Refuse runs that would need more steps than this.
    threads : int
        Numba threads of the explicit integrator's sphere pass (>= 1; capped at
        ``NUMBA_NUM_THREADS``): the spheres are cut into that many chunks stepped in
        parallel. Temperatures, peaks and bonds are the same bit for bit for any value; the
        energy budget's sums differ by round-off. The implicit integrators ignore it.
    """

    name = "thermal"
    effects = {
        "laser": _COMMON + ("absorbed_energy", "beam_x", "beam_y", "beam_on"),
        "conduction": _COMMON + ("boundary_energy",),
        "convection": _COMMON + ("convected_energy",),
        "radiation": _COMMON + ("radiated_energy",),
        "bonding": _COMMON + ("bond_i", "bond_j", "bond_time", "bonded", "first_bond_time",
                              "bonded_fraction", "bond_count"),
        "melting": _COMMON + ("melt_fraction", "peak_melt_fraction"),
    }

    quantities: ClassVar[dict[str, str]] = {
        "duration": "time", "dt": "time", "output_times": "time", "laser_power": "power",
        "laser_radius": "length", "mean_radius": "length", "contact_tolerance": "length",
        "ambient_temperature": "temperature", "sintering_temperature": "temperature",
        "solidus_temperature": "temperature", "liquidus_temperature": "temperature",
        "initial_temperature": "temperature"}

    def __init__(self, *, path: Any = None, scan_speed: float = 1.0, duration: float | None = None,
                 dt: float | None = None, integrator: str = "backward-euler",
                 output_times: Any = 51, linear_solver: str = "auto",
                 laser_power: float = 100.0, laser_radius: float = 50e-6, absorptivity: float = 1.0,
                 laser_model: str = "seed", beam_selection: str = "centre",
                 gas_conductivity: float = 0.262, solid_conductivity: float = 15.0,
                 heat_capacity: float = 500.0, density: float = 8000.0,
                 ambient_temperature: float = 300.0, sintering_temperature: float = 1000.0,
                 mean_radius: float | None = None, convection_conductance: float | None = None,
                 contact_conductance: float | None = None, contact_model: str = "seed",
                 contact_radius_ratio: float = 0.1, emissivity: float = 0.4,
                 solidus_temperature: float = 1658.0, liquidus_temperature: float = 1723.0,
                 latent_heat: float = 2.7e5, fixed_spheres: Any = None,
                 initial_temperature: float | None = None, contact_tolerance: float | None = None,
                 max_steps: int = 100_000_000, threads: int = 1) -> None:
        self.path = path
        self.scan_speed = check_positive("scan_speed", scan_speed)
        self._path = None if path is None else LaserPath.coerce(path, self.scan_speed)
        self.duration = None if duration is None else check_positive("duration", duration)
        self.dt = None if dt is None else check_positive("dt", dt)
        self.integrator = check_choice("integrator", integrator, INTEGRATORS)
        if isinstance(output_times, (int, np.integer)) and not isinstance(output_times, bool):
            self.output_times = check_int("output_times", output_times, minimum=1)
        else:
            try:
                bad = (isinstance(output_times, (bool, str, bytes, dict)) or np.ndim(output_times) != 1
                       or np.asarray(output_times).dtype == bool)
                arr = np.zeros(0) if bad else np.asarray(output_times, float).ravel()
            except (TypeError, ValueError):
                arr = np.zeros(0)
            if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise ParameterError(f"output_times={output_times!r} is invalid: must be an integer "
                                     ">= 1 or a sequence of times >= 0")
            self.output_times = [float(x) for x in arr]
        self.linear_solver = check_choice("linear_solver", linear_solver, ("auto", "splu", "cg"))
        self.laser_power = check_positive("laser_power", laser_power, allow_zero=True)
        self.laser_radius = check_positive("laser_radius", laser_radius)
        self.absorptivity = check_positive("absorptivity", absorptivity, allow_zero=True)
        if self.absorptivity > 1:
            raise ParameterError(f"absorptivity={absorptivity!r} is invalid: must be in [0, 1]")
        self.laser_model = check_choice("laser_model", laser_model, ("seed", "conserving"))
        self.beam_selection = check_choice("beam_selection", beam_selection, ("centre", "visible"))
        self.gas_conductivity = check_positive("gas_conductivity", gas_conductivity, allow_zero=True)
        self.solid_conductivity = check_positive("solid_conductivity", solid_conductivity, allow_zero=True)
        self.heat_capacity = check_positive("heat_capacity", heat_capacity)
        self.density = check_positive("density", density)
        self.ambient_temperature = check_positive("ambient_temperature", ambient_temperature)
        self.sintering_temperature = check_positive("sintering_temperature", sintering_temperature)
        self.mean_radius = None if mean_radius is None else check_positive("mean_radius", mean_radius)
        self.convection_conductance = (None if convection_conductance is None else
                                       check_positive("convection_conductance", convection_conductance,
                                                      allow_zero=True))
        self.contact_conductance = (None if contact_conductance is None else
                                    check_positive("contact_conductance", contact_conductance,
                                                   allow_zero=True))
        self.contact_model = check_choice("contact_model", contact_model, ("seed", "batchelor-obrien"))
        self.contact_radius_ratio = check_positive("contact_radius_ratio", contact_radius_ratio)
        self.emissivity = check_positive("emissivity", emissivity, allow_zero=True)
        if self.emissivity > 1:
            raise ParameterError(f"emissivity={emissivity!r} is invalid: must be in [0, 1]")
        self.solidus_temperature = check_positive("solidus_temperature", solidus_temperature)
        self.liquidus_temperature = check_positive("liquidus_temperature", liquidus_temperature)
        if self.liquidus_temperature <= self.solidus_temperature:
            raise ParameterError(f"liquidus_temperature={liquidus_temperature!r} is invalid: must be > "
                                 f"solidus_temperature={solidus_temperature!r}")
        self.latent_heat = check_positive("latent_heat", latent_heat, allow_zero=True)
        self.fixed_spheres = fixed_spheres
        self._fixed = _check_fixed(fixed_spheres)
        self.initial_temperature = (None if initial_temperature is None else
                                    check_positive("initial_temperature", initial_temperature))
        if contact_tolerance is not None:
            contact_tolerance = check_positive("contact_tolerance", contact_tolerance, allow_zero=True)
        self.contact_tolerance = contact_tolerance
        self.max_steps = check_int("max_steps", max_steps, minimum=1)
        self.threads = check_int("threads", threads, minimum=1)
        self._bonds = None
        self._bond_graph = None

    @property
    def bond_graph_(self) -> nx.Graph | None:
        """Bond graph of the last run with bonding: nodes are spheres (``radius``, ``pos``),
        edges the bonds (``time`` formed, s). None before such a run. Built on first access."""
        if self._bonds is None:
            return None
        if self._bond_graph is None:
            radii, pos, bi, bj, bt = self._bonds
            g = nx.Graph()
            g.add_nodes_from((int(s), {"radius": float(rr), "pos": tuple(map(float, pp))})
                             for s, (rr, pp) in enumerate(zip(radii, pos)))
            g.add_edges_from((int(a), int(b), {"time": float(tt)}) for a, b, tt in zip(bi, bj, bt))
            self._bond_graph = g
        return self._bond_graph

    # ---------------------------------------------------------------------------- plan
    def check(self, effects: Any = None, domain: Any = None) -> tuple[str, ...]:
        """The effects, and options that need them: without ``laser`` a ``duration`` is
        required. Refused before anything is packed or run."""
        effects = self.check_effects(effects)
        if self.duration is None and "laser" not in effects:
            raise ParameterError("duration=None is invalid without the laser effect: give duration (s)")
        return effects

    def plan(self, effects: Any = None) -> list[str]:
        effects = self.check_effects(effects)
        terms = ["heat capacity m_i c_p"]
        if "laser" in effects:
            terms.append(f"laser source ({self.laser_model}, beam selection {self.beam_selection}), "
                         "integrated exactly over each step")
        if "conduction" in effects:
            terms.append(f"contact conduction ({self.contact_model}) on the contact graph")
        if "convection" in effects:
            terms.append("convection k_b (T_R - T_i)")
        if "radiation" in effects:
            terms.append("radiation eps sigma A (T_R^4 - T^4) (split, implicit per sphere)")
        if "melting" in effects:
            terms.append("melting: apparent heat capacity (enthalpy form)")
        if "bonding" in effects:
            terms.append(f"bonds between touching spheres both above T_S={self.sintering_temperature} K")
        terms.append(f"integrator {self.integrator}")
        return terms

    # ---------------------------------------------------------------------------- helpers
    def _fixed_mask(self, n: int) -> np.ndarray:
        fixed = np.zeros(n, bool)
        if self._fixed is None:
            return fixed
        arr = self._fixed
        if arr.dtype == bool:
            if arr.shape != (n,):
                raise ParameterError(f"fixed_spheres mask has shape {arr.shape}: must be ({n},), one "
                                     "entry per sphere")
            return arr.copy()
        if len(arr) and (arr.min() < -n or arr.max() >= n):
            raise ParameterError(f"fixed_spheres={self.fixed_spheres!r} is invalid: indices "
                                 f"must be in [-{n}, {n}) for this packing of {n} spheres")
        fixed[arr] = True
        return fixed

    def _check_contacts(self, packing, r) -> float | None:
        """The contact tolerance to use; refuses one wider than the mean diameter (every
        near pair would conduct, and the pair search would grow as N^2)."""
        tol = self.contact_tolerance
        if tol is not None and tol > 2.0 * float(r.mean()):
            raise ParameterError(f"contact_tolerance={tol!r} is invalid for this packing: must be <= "
                                 f"the mean sphere diameter ({2.0 * float(r.mean()):.4g} m); it is a "
                                 "gap up to which two spheres count as touching")
        return tol

    def _conductances(self, packing, i, j, gap, r_avg):
        if self.contact_model == "seed":
            kt = (math.pi * self.solid_conductivity * r_avg / 2 if self.contact_conductance is None
                  else self.contact_conductance)
            return np.full(len(i), kt)
        r = packing.radii
        ri, rj = r[i], r[j]
        d = ri + rj + gap
        reff = ri * rj / (ri + rj)
        a = np.zeros(len(i))
        ov = gap < 0
        if np.any(ov):
            x = (d[ov] ** 2 + ri[ov] ** 2 - rj[ov] ** 2) / (2 * d[ov])
            a[ov] = np.sqrt(np.maximum(ri[ov] ** 2 - x ** 2, 0.0))
        a = np.maximum(a, self.contact_radius_ratio * reff)
        return 2.0 * self.solid_conductivity * a

    def _warn_idle_effects(self, effects, kb, k, T0, heated) -> None:
        """EffectWarning for each requested effect whose coefficient makes it do nothing."""
        idle = []
        if "laser" in effects and self.laser_power * self.absorptivity == 0:
            idle.append(("laser", f"laser_power x absorptivity = {self.laser_power} x "
                                  f"{self.absorptivity} = 0 W"))
        if "conduction" in effects and len(k) and not np.any(k > 0):
            idle.append(("conduction", "every contact conductance is 0 W/K (contact_conductance or "
                                       "solid_conductivity is 0)"))
        if "convection" in effects and not np.any(np.asarray(kb) > 0):
            idle.append(("convection", "the convection conductance k_b is 0 W/K "
                                       "(convection_conductance or gas_conductivity is 0)"))
        if "radiation" in effects and self.emissivity == 0:
            idle.append(("radiation", "emissivity=0"))
        if ("bonding" in effects and not (heated and self.laser_power * self.absorptivity > 0)
                and float(np.max(T0)) < self.sintering_temperature):
            idle.append(("bonding", f"no heat source and every sphere starts below "
                                    f"sintering_temperature={self.sintering_temperature} K "
                                    f"(hottest {float(np.max(T0)):.6g} K): no sphere can reach it"))
        for effect, why in idle:
            warnings.warn(f"thermal: the effect {effect!r} cannot act on this run: {why}",
                          EffectWarning, stacklevel=5)

    def default_dt(self, duration: float, laser: bool) -> float:
        """The implicit default step: a tenth of the beam-radius crossing time, at most duration/200."""
        speed = self._path.speed if (self._path is not None and self._path.speed > 0) else self.scan_speed
        dt = duration / 200.0
        if laser:
            dt = min(dt, self.laser_radius / speed / 10.0)
        return dt

    # ---------------------------------------------------------------------------- run
    def _run(self, packing, effects: tuple[str, ...], progress: bool = False) -> xr.Dataset:
        n = len(packing)
        if n == 0:
            raise ParameterError("packing is invalid: it has no spheres")
        pos = np.asarray(packing.positions, float)
        r = np.asarray(packing.radii, float)
        T_R = self.ambient_temperature
        r_avg = float(r.mean()) if self.mean_radius is None else self.mean_radius
        C = 4.0 / 3.0 * math.pi * self.density * r ** 3 * self.heat_capacity
        kb = 0.0
        if "convection" in effects:
            kb = (math.pi * self.gas_conductivity * r_avg / 2 if self.convection_conductance is None
                  else self.convection_conductance)
        need_pairs = "conduction" in effects or "bonding" in effects
        if need_pairs:
            tol = self._check_contacts(packing, r)
            i, j, gap = packing.contact_pairs(tol)
            if len(i) == 0:
                _warn_no_contacts(packing, effects, tol, r)
        else:
            i = j = np.zeros(0, np.int64)
            gap = np.zeros(0)
        k = self._conductances(packing, i, j, gap, r_avg) if "conduction" in effects else np.zeros(len(i))
        fixed = self._fixed_mask(n)
        free = ~fixed
        net = Network(C, kb, i, j, k, free, T_R)
        if not np.any(free):
            raise ParameterError("fixed_spheres is invalid: it holds every sphere fixed, nothing would evolve")
        if self.initial_temperature is not None:
            T0 = np.full(n, self.initial_temperature)
        elif "temperature" in packing.arrays:
            T0 = np.asarray(packing.arrays["temperature"], float)
            if T0.size != n:
                raise ParameterError(f"packing.arrays['temperature'] has {T0.size} values: must have one "
                                     f"per sphere ({n})")
            T0 = T0.reshape(n).copy()
        else:
            T0 = np.full(n, T_R)
        if not (np.all(np.isfinite(T0)) and np.all(T0 > 0)):
            raise ParameterError("initial temperatures are invalid: must be finite and > 0 K")
        path = None
        if "laser" in effects:
            path = self._path if self._path is not None else section52_path(
                packing.domain, laser_radius=self.laser_radius, scan_speed=self.scan_speed)
        duration = self.duration
        if duration is None:
            if path is None:
                raise ParameterError("duration=None is invalid without the laser effect: give duration (s)")
            duration = path.end_time
        if path is not None:
            src = beam_source(path, pos, r, laser_power=self.laser_power, laser_radius=self.laser_radius,
                              absorptivity=self.absorptivity, laser_model=self.laser_model,
                              beam_selection=self.beam_selection, free=free, t_end=duration)
            if len(src.iv_part) == 0:
                _warn_beam_misses(packing, path, free, duration, self.laser_radius)
        else:
            src = Source.none(n)
        self._warn_idle_effects(effects, kb, k, T0, path is not None)
        ph = Physics(
            hr=self.emissivity * SIGMA * 4 * math.pi * r ** 2 if "radiation" in effects else None,
            mL=(4.0 / 3.0 * math.pi * self.density * r ** 3 * self.latent_heat) if "melting" in effects else None,
            solidus=self.solidus_temperature, liquidus=self.liquidus_temperature,
            bond_temperature=self.sintering_temperature if "bonding" in effects else None)
        dt = self.dt
        if dt is None:
            dt = self.default_dt(duration, path is not None)
            if self.integrator == "explicit":
                stab, mono, _ = net.explicit_limits()
                dt = min(dt, 0.9 * mono)
        if isinstance(self.output_times, int):
            out_t = np.linspace(0.0, duration, self.output_times) if self.output_times > 1 else np.array([duration])
        else:
            out_t = np.asarray(self.output_times, float)
        res = integrate(net, src, ph, T0, duration=duration, dt=dt, integrator=self.integrator,
                        output_times=out_t, linear_solver=self.linear_solver, max_steps=self.max_steps,
                        progress=progress, threads=self.threads)
        return self._dataset(packing, effects, res, net, path, i, j, duration)

    def _dataset(self, packing, effects, res, net, path, i, j, duration) -> xr.Dataset:
        pos = packing.positions
        t = res.times
        coords = {
            "time": ("time", t, {"units": "s", "long_name": "time", "axis": "T", "standard_name": "time"}),
            "sphere": ("sphere", np.arange(len(packing)), {"long_name": "sphere index", "units": "1"}),
            "sphere_x": ("sphere", pos[:, 0], {"units": "m", "long_name": "sphere centre x"}),
            "sphere_y": ("sphere", pos[:, 1], {"units": "m", "long_name": "sphere centre y"}),
            "sphere_z": ("sphere", pos[:, 2], {"units": "m", "long_name": "sphere centre z"}),
            "sphere_radius": ("sphere", packing.radii, {"units": "m", "long_name": "sphere radius"}),
        }
        B = dict(zip(ACC_NAMES, res.budget.T))   # energy budget columns (J) by name
        v: dict[str, Any] = {
            "temperature": (("time", "sphere"), res.temperature,
                            {"units": "K", "long_name": "sphere temperature"}),
            "peak_temperature": ("sphere", res.peak, {"units": "K", "long_name": "peak sphere temperature"}),
            "stored_energy": ("time", B["stored"], {"units": "J", "long_name":
                              "energy stored in the free spheres above ambient (sensible + latent)"}),
            "time_step": ((), float(res.info["dt"]), {"units": "s", "long_name": "largest time step"}),
            "steps": ((), int(res.info["steps"]), {"units": "1", "long_name": "number of time steps"}),
            "stability_limit": ((), res.info["stability_limit"], {"units": "s", "long_name":
                                "explicit Euler stability limit 2/lambda_max"}),
            "monotone_limit": ((), res.info["monotone_limit"], {"units": "s", "long_name":
                               "explicit Euler maximum-principle limit min C_i/A_ii"}),
            "integrator_wall_time": ((), res.info["integrator_wall_time"], {"units": "s", "long_name":
                                     "wall time of the time integration"}),
            "integrator_cpu_time": ((), res.info["integrator_cpu_time"], {"units": "s", "long_name":
                                    "CPU time of the time integration (this process)"}),
            "particle_steps_per_second": ((), res.info["particle_steps_per_second"], {"units": "s-1",
                                          "long_name": "sphere updates per second of wall time"}),
        }
        C = 4.0 / 3.0 * math.pi * self.density * self.heat_capacity * np.asarray(packing.radii) ** 3
        v["max_temperature"] = ((), float(res.peak.max()), {"units": "K", "long_name":
                                "highest temperature any sphere reached"})
        v["mean_temperature"] = ((), float(C @ res.final / C.sum()), {"units": "K", "long_name":
                                 "heat-capacity-weighted mean temperature at the end"})
        balance = B["absorbed"] - B["convected"] - B["radiated"] - B["boundary"]
        resid = (B["stored"] - B["stored"][0]) - balance + balance[0]
        v["energy_residual"] = ("time", resid, {"units": "J", "long_name":
                                "stored - (absorbed - convected - radiated - to fixed spheres) since t=0"})
        if "laser" in effects:
            v["absorbed_energy"] = ("time", B["absorbed"], {"units": "J", "long_name": "laser energy absorbed since t=0"})
            xy = path.position(t)
            v["beam_x"] = ("time", xy[:, 0], {"units": "m", "long_name": "beam centre x"})
            v["beam_y"] = ("time", xy[:, 1], {"units": "m", "long_name": "beam centre y"})
            v["beam_on"] = ("time", path.is_on(t).astype(np.int8), {"units": "1", "long_name": "beam on (1) or off (0)"})
        if "convection" in effects:
            v["convected_energy"] = ("time", B["convected"], {"units": "J", "long_name": "energy lost to the gas since t=0"})
        if "radiation" in effects:
            v["radiated_energy"] = ("time", B["radiated"], {"units": "J", "long_name": "energy radiated since t=0"})
        if "conduction" in effects:
            v["boundary_energy"] = ("time", B["boundary"], {"units": "J", "long_name":
                                    "energy conducted into the fixed spheres since t=0"})
        if "melting" in effects:
            f = np.clip((res.temperature - self.solidus_temperature) /
                        (self.liquidus_temperature - self.solidus_temperature), 0, 1)
            v["melt_fraction"] = (("time", "sphere"), f, {"units": "1", "long_name": "molten mass fraction"})
            v["peak_melt_fraction"] = ("sphere", np.clip((res.peak - self.solidus_temperature) /
                                       (self.liquidus_temperature - self.solidus_temperature), 0, 1),
                                       {"units": "1", "long_name": "largest molten mass fraction"})
        if "bonding" in effects:
            ok = ~np.isnan(res.bond_time)
            order = np.argsort(res.bond_time[ok], kind="stable")
            bi, bj, bt = i[ok][order], j[ok][order], res.bond_time[ok][order]
            v["bond_i"] = ("bond", bi.astype(np.int64), {"units": "1", "long_name": "first sphere of a bond"})
            v["bond_j"] = ("bond", bj.astype(np.int64), {"units": "1", "long_name": "second sphere of a bond"})
            v["bond_time"] = ("bond", bt, {"units": "s", "long_name": "time the bond formed"})
            sbt = res.sphere_bond_time
            v["bonded"] = ("sphere", (~np.isnan(sbt)).astype(np.int8), {"units": "1", "long_name":
                           "sphere bonded to at least one neighbour (1) or not (0)"})
            v["first_bond_time"] = ("sphere", sbt, {"units": "s", "long_name": "time of the sphere's first bond"})
            with np.errstate(invalid="ignore"):
                frac = np.array([(np.nan_to_num(sbt, nan=np.inf) <= tt).mean() for tt in t])
            v["bonded_fraction"] = ("time", frac, {"units": "1", "long_name": "fraction of spheres bonded"})
            v["bond_count"] = ("time", np.searchsorted(bt, t, side="right").astype(np.int64),
                               {"units": "1", "long_name": "number of bonds formed"})
            self._bonds = (np.asarray(packing.radii).copy(), np.asarray(pos).copy(), bi, bj, bt)
            self._bond_graph = None
        ds = xr.Dataset(v, coords=coords)
        info = res.info
        ds.attrs.update({
            "Conventions": "CF-1.8",
            "title": "laser powder-bed heating and bonding (lumped spheres)",
            "source": f"porosim-thermal {_version()} (Black & Cheviakov 2022, Section 5)",
            "integrator": self.integrator,
            "linear_solver": info.get("linear_solver", "none"),
            "factorizations": int(info.get("factorizations", 0)),
            "cg_iterations": int(info.get("cg_iterations", 0)),
            "cg_solves": int(info.get("cg_solves", 0)),
            "contacts": int(len(i)),
            "duration": float(duration),
            "converged": 1,
        })
        if info.get("cn_monotone") is False:
            ds.attrs["warning"] = ("Crank-Nicolson step above twice the explicit monotone limit: "
                                   "stiff spheres may oscillate around their neighbours' temperature")
        return ds


def _check_fixed(value):
    """``fixed_spheres``: None, sphere indices (int array) or a boolean mask (checked
    against the packing's size at run time)."""
    if value is None:
        return None
    must = ("must be None, a sequence of sphere indices (integers) or a boolean mask with one "
            "entry per sphere")
    if isinstance(value, (str, bytes, dict)) or np.ndim(value) != 1:
        raise ParameterError(f"fixed_spheres={value!r} is invalid: {must}")
    arr = np.asarray(value)
    if arr.dtype == bool:
        return arr.copy()
    if arr.size == 0:
        return np.zeros(0, np.int64)
    if arr.dtype.kind not in "iu":
        raise ParameterError(f"fixed_spheres={value!r} is invalid: {must}")
    return arr.astype(np.int64)


def _smallest_gap(packing, r) -> float | None:
    """Smallest surface gap (m) in the bed within one mean diameter, or None."""
    i, j, gap = packing.contact_pairs(2.0 * float(r.mean()))
    return float(gap.min()) if len(gap) else None


def _warn_no_contacts(packing, effects, tol, r) -> None:
    which = [e for e in ("conduction", "bonding") if e in effects]
    used = packing.default_tolerance() if tol is None else tol
    origin = (f"the packing's default, from packer {packing.info.get('packer', '?')!r}" if tol is None
              else "contact_tolerance")
    g = _smallest_gap(packing, r)
    hint = (f"the closest pair has a gap of {g:.4g} m: pass contact_tolerance >= {g:.4g} to count "
            "it as a contact" if g is not None else
            "no two spheres are within a mean diameter of each other")
    warnings.warn(f"thermal: the effect(s) {', '.join(map(repr, which))} cannot act on this packing: "
                  f"no two spheres touch at a gap tolerance of {used:.4g} m ({origin}); {hint}",
                  EffectWarning, stacklevel=5)


def _warn_beam_misses(packing, path, free, duration, laser_radius) -> None:
    xy = np.asarray(packing.positions, float)[:, :2]
    pts = np.vstack([path.p0, path.p1])
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    plo, phi = pts.min(axis=0), pts.max(axis=0)
    why = (f"the beam path (x {plo[0]:.4g}..{phi[0]:.4g} m, y {plo[1]:.4g}..{phi[1]:.4g} m, "
           f"{path.start_time:.4g}..{path.end_time:.4g} s) never comes within laser_radius="
           f"{laser_radius:.4g} m of a sphere centre (x {lo[0]:.4g}..{hi[0]:.4g} m, y "
           f"{lo[1]:.4g}..{hi[1]:.4g} m)")
    if not np.all(free):
        why += " that is not fixed"
    if duration < path.end_time:
        why += f" before duration={duration:.4g} s"
    warnings.warn(f"thermal: the effect 'laser' cannot act on this packing: {why}; no energy is "
                  "absorbed", EffectWarning, stacklevel=5)


def _version() -> str:
    from . import __version__
    return __version__


def bond_graph(ds: xr.Dataset) -> nx.Graph:
    """The bond graph of a thermal Dataset: nodes are spheres, edges bonds (attribute ``time``, s)."""
    g = nx.Graph()
    g.add_nodes_from(range(ds.sizes["sphere"]))
    if "bond_i" in ds:
        g.add_edges_from((int(a), int(b), {"time": float(t)}) for a, b, t in
                         zip(ds["bond_i"].values, ds["bond_j"].values, ds["bond_time"].values))
    return g

"""Warm start against cold start: steps and wall time to the same tolerance, side by side.

    nice -n 10 .venv/bin/python benchmarks/lbm_warmstart.py 32 force

A periodic RSA bed (solid fraction 0.3, force drive) or a walled one (0.25, pressure drive),
tolerance 1e-5; the warm run's coarse solve (half the resolution) is counted in its wall.
"""

import sys
import time
import warnings

import porosim


def main(n, drive):
    warnings.simplefilter("ignore")
    L = 1e-3
    per = (True,) * 3 if drive == "force" else (False,) * 3
    box = porosim.domain("box", lengths=(L, L, L), periodic=per)
    radii = porosim.distribution("uniform", low=0.06e-3, high=0.1e-3)
    p = porosim.packer("rsa", volume_fraction=0.3 if drive == "force" else 0.25,
                       redraw_radius=True).pack(box, radii, seed=1)
    for warm in (False, True):
        t0, c0 = time.perf_counter(), time.process_time()
        ds = porosim.solver("lbm", resolution=n, drive=drive, tolerance=1e-5,
                            warm_start=warm).run(p, ["flow"])
        print(f"n={n} {drive} warm={warm}: k={float(ds.permeability):.6e} "
              f"steps={ds.attrs['steps']} coarse_steps={ds.attrs['warm_start_steps']} "
              f"coarse_wall={ds.attrs['warm_start_wall_time']:.1f} s "
              f"lbm_wall={ds.attrs['lbm_wall_time']:.1f} s total_wall={time.perf_counter() - t0:.1f} s "
              f"cpu={time.process_time() - c0:.1f} s", flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]), sys.argv[2])

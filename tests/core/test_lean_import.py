"""``import porosim`` and listing plugins import no plugin, no numba and none of the heavy
libraries (they are imported where used), compile nothing, and take a fraction of a second."""

import json
import subprocess
import sys
import textwrap

HEAVY = ("numba", "scipy", "xarray", "networkx", "pandas", "matplotlib", "netCDF4", "ase",
         "dask", "llvmlite")

CODE = textwrap.dedent("""
    import json, sys, time
    t0 = time.perf_counter()
    import numpy                      # the one library the core needs at import
    t1 = time.perf_counter()
    import porosim
    names = porosim.available("packers") + porosim.available("solvers")
    t2 = time.perf_counter()
    print(json.dumps({"numpy": t1 - t0, "porosim": t2 - t1, "names": names,
                      "modules": sorted({m.split(".")[0] for m in sys.modules})}))
""")


def run_clean() -> dict:
    out = subprocess.run([sys.executable, "-X", "frozen_modules=on", "-c", CODE],
                         capture_output=True, text=True, timeout=120, check=True)
    return json.loads(out.stdout)


def test_import_and_listing_stay_lean():
    got = run_clean()
    assert "rsa" in got["names"] and "lbm" in got["names"]  # the plugins are installed ...
    plugins = [m for m in got["modules"] if m.startswith("porosim_")]
    assert plugins == [], f"listing imported plugins {plugins}"  # ... and none was imported
    heavy = [m for m in HEAVY if m in got["modules"]]
    assert heavy == [], f"import porosim pulled in {heavy}"


def test_import_and_listing_take_well_under_a_second():
    """Best of three clean processes. The machine is shared, so the yardstick is numpy's
    own import in the same process: porosim on top of it must cost less than numpy itself
    or 0.5 s (measured here: 0.25-0.34 s beside numpy's 0.42-0.62 s; before the heavy
    imports were deferred, 5-7 s)."""
    runs = [run_clean() for _ in range(3)]
    best = min(runs, key=lambda r: r["porosim"])
    assert best["porosim"] < max(0.5, best["numpy"]), (
        f"import porosim + available() took {best['porosim']:.2f} s "
        f"(numpy alone {best['numpy']:.2f} s)")

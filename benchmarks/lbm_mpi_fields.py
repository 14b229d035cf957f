"""Peak memory of each MPI rank with the result fields gathered or left in pieces.

Runs ``mpiexec -n 2 python benchmarks/lbm_mpi_fields.py --child N STEPS MODE FOLDER`` for
MODE = gather, pieces (interleaved, twice): a periodic RSA bed (solid fraction 0.3) in the
force drive, a fixed number of steps, then what ``porosim run`` and a script do with the
result: rank 0 writes ``result.nc`` and every rank writes the parallel VTK image
(``write_pvti``).  Each rank reports its peak resident memory of the run (``getrusage``
ru_maxrss) and the extra peak of the result phase and of the writes (VmHWM reset per
phase through ``/proc/self/clear_refs``; the result phase is the solver's
``porosim_lbm._results.dataset``, wrapped here to be measured).  The whole fields are 33 bytes per cell (velocity,
pressure, solid); a rank's half of the lattice is 2 x 19 x 8 bytes per cell of its slab.

    nice -n 19 .venv/bin/python benchmarks/lbm_mpi_fields.py 128 20

Prints a table and writes docs/benchmarks/lbm_mpi_fields.md.
"""

import json
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path


def _peak_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB on Linux


def _status_mb(key):
    """VmRSS / VmHWM of this process (MB), from /proc/self/status."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024.0
    raise KeyError(key)


def _reset_peak():
    """Reset VmHWM to the current RSS (Linux >= 4.0: write 5 to /proc/self/clear_refs)."""
    Path("/proc/self/clear_refs").write_text("5")


class Phase:
    """Resident memory at the start of a phase and its peak during it (MB)."""

    def __enter__(self):
        _reset_peak()
        self.start = _status_mb("VmRSS")
        return self

    def __exit__(self, *exc):
        self.peak = _status_mb("VmHWM")
        self.extra = self.peak - self.start


def child(n, steps, mode, folder):
    import porosim
    from mpi4py import MPI
    from porosim_lbm import _results  # instrumented: the result phase of the solver
    from porosim_lbm.vtk import write_pvti
    warnings.simplefilter("ignore")
    phases = {}
    inner = _results.dataset

    def timed_dataset(*args, **kw):
        with Phase() as ph:
            ds = inner(*args, **kw)
        phases["result"] = ph
        return ds

    _results.dataset = timed_dataset
    comm = MPI.COMM_WORLD
    rank = comm.Get_rank()
    folder = Path(folder)
    L = 1e-3
    box = porosim.domain("box", lengths=(L, L, L), periodic=(True, True, True))
    radii = porosim.distribution("uniform", low=0.06e-3, high=0.1e-3)
    p = porosim.packer("rsa", volume_fraction=0.3, redraw_radius=True).pack(box, radii, seed=1)
    ds = porosim.solver("lbm", resolution=n, drive="force", streaming="two", threads=1, tolerance=1e-14,
                        max_steps=steps, check_every=steps, balance="volume", fields=mode,
                        fields_folder=str(folder / "fields")).run(p, ["flow"])
    after_run = _peak_mb()
    with Phase() as ph:
        if rank == 0:
            porosim.write_result(ds, folder / "result.nc")
        write_pvti(ds, folder / "flow.pvti")
    res = phases["result"]
    rows = comm.gather({"rank": rank, "run": after_run, "result_start": res.start,
                        "result_extra": res.extra, "write_extra": ph.extra,
                        "lazy": type(ds["velocity"].data).__module__.startswith("dask")}, root=0)
    if rank == 0:
        cells = n ** 3
        print("RESULT " + json.dumps({"mode": mode, "n": n, "rows": rows,
                                      "fields_mb": 33 * cells / 2 ** 20,
                                      "lattice_mb_per_rank": 2 * 19 * 8 * cells / 2 / 2 ** 20,
                                      "k": float(ds["permeability"])}), flush=True)


def main(n, steps, repeats=2):
    mpiexec = Path(sys.executable).parent / "mpiexec"
    best = {}
    for _ in range(repeats):
        for mode in ("gather", "pieces"):
            tmp = tempfile.mkdtemp(prefix="lbm-fields-bench-")
            try:
                cmd = [str(mpiexec), "-n", "2", sys.executable, __file__, "--child", str(n),
                       str(steps), mode, tmp]
                out = subprocess.run(cmd, capture_output=True, text=True, check=True)
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
            line = [x for x in out.stdout.splitlines() if x.startswith("RESULT ")][0]
            row = json.loads(line[7:])
            extra = row["rows"][0]["result_extra"]
            if mode not in best or extra < best[mode]["rows"][0]["result_extra"]:
                best[mode] = row  # the least of the repeats
    g, pc = best["gather"], best["pieces"]
    lines = [
        "# lbm on 2 MPI ranks: memory of the result, gathered or in pieces",
        "",
        f"Periodic RSA bed (force drive) at {n}^3 (solid fraction 0.3), {steps} steps, 2 ranks; "
        f"whole fields {g['fields_mb']:.0f} MB (33 B per cell), each rank's half lattice "
        f"{g['lattice_mb_per_rank']:.0f} MB. Per rank: the peak resident memory of the whole "
        "run (ru_maxrss, the lattice phase), and the peak above the resident memory at the "
        "start of each later phase (VmHWM reset through /proc/self/clear_refs): the result "
        "phase (the lattice freed, fields built, gathered or written to pieces; the solver's "
        "`_results.dataset`, instrumented) and the writes (rank 0 writes result.nc, every "
        f"rank its piece of the parallel VTK image). The lower of {repeats} interleaved runs; "
        f"k equal in both modes: {g['k'] == pc['k']}.",
        "",
        "| fields | rank | lazy Dataset | run peak (MB) | result phase: start, extra peak (MB) | writes: extra peak (MB) |",
        "| --- | --- | --- | ---: | ---: | ---: |",
    ]
    for row in (g, pc):
        for r in row["rows"]:
            lines.append(f"| {row['mode']} | {r['rank']} | {r['lazy']} | {r['run']:.0f} | "
                         f"{r['result_start']:.0f}, +{r['result_extra']:.0f} | "
                         f"+{r['write_extra']:.0f} |")
    g0, p0 = g["rows"][0], pc["rows"][0]
    lines += ["", f"Rank 0's extra memory for the result: gathered +{g0['result_extra']:.0f} MB "
              f"({g0['result_extra'] / g['fields_mb']:.1f} x the whole fields), in pieces "
              f"+{p0['result_extra']:.0f} MB ({p0['result_extra'] / g['fields_mb']:.1f} x); "
              f"for the writes +{g0['write_extra']:.0f} MB and +{p0['write_extra']:.0f} MB.", "",
              f"Command: `nice -n 19 .venv/bin/python benchmarks/lbm_mpi_fields.py {n} {steps}` "
              f"on {platform.node()}, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}."]
    text = "\n".join(lines) + "\n"
    print(text)
    out = Path(__file__).resolve().parents[1] / "docs" / "benchmarks" / "lbm_mpi_fields.md"
    out.write_text(text)


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(int(sys.argv[2]), int(sys.argv[3]), sys.argv[4], sys.argv[5])
    else:
        main(int(sys.argv[1]) if len(sys.argv) > 1 else 128,
             int(sys.argv[2]) if len(sys.argv) > 2 else 20)

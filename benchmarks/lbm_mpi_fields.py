"""Peak memory of each MPI rank with the result fields gathered or left in pieces.

Runs ``mpiexec -n 2 python benchmarks/lbm_mpi_fields.py --child N STEPS MODE FOLDER`` for
MODE = gather, pieces (interleaved, twice): a periodic RSA bed (solid fraction 0.3) in the
force drive, a fixed number of steps, then what ``porosim run`` and a script do with the
result: rank 0 writes ``result.nc`` and every rank writes the parallel VTK image
(``write_pvti``).  Each rank reports its peak resident memory (``getrusage`` ru_maxrss)
after the run and after the writes.  The whole fields are 33 bytes per cell (velocity,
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


def child(n, steps, mode, folder):
    import porosim
    from mpi4py import MPI
    from porosim_lbm.vtk import write_pvti
    warnings.simplefilter("ignore")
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
    if rank == 0:
        porosim.write_result(ds, folder / "result.nc")
    write_pvti(ds, folder / "flow.pvti")
    after_write = _peak_mb()
    rows = comm.gather({"rank": rank, "run": after_run, "write": after_write,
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
            peak = max(r["write"] for r in row["rows"])
            if mode not in best or peak < max(r["write"] for r in best[mode]["rows"]):
                best[mode] = row  # the least of the repeats (same numbers expected)
    g, pc = best["gather"], best["pieces"]
    lines = [
        "# lbm on 2 MPI ranks: peak memory with the result gathered or in pieces",
        "",
        f"Periodic RSA bed (force drive) at {n}^3 (solid fraction 0.3), {steps} steps, 2 ranks; "
        f"whole fields {g['fields_mb']:.0f} MB (33 B per cell), each rank's half lattice "
        f"{g['lattice_mb_per_rank']:.0f} MB. Peak resident memory (ru_maxrss) of each rank "
        "after the solver returned and after rank 0 wrote result.nc and every rank its "
        "piece of the parallel VTK image; the lower of "
        f"{repeats} interleaved runs. k equal: {g['k'] == pc['k']}.",
        "",
        "| fields | rank | lazy Dataset | peak after run (MB) | peak after writes (MB) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for row in (g, pc):
        for r in row["rows"]:
            lines.append(f"| {row['mode']} | {r['rank']} | {r['lazy']} | {r['run']:.0f} | "
                         f"{r['write']:.0f} |")
    g0 = g["rows"][0]["write"]
    p0 = pc["rows"][0]["write"]
    lines += ["", f"Rank 0: {g0:.0f} MB gathered, {p0:.0f} MB in pieces: {g0 - p0:.0f} MB less "
              f"({(g0 - p0) / g['fields_mb']:.2f} x the whole fields).", "",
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

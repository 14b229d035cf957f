"""Strong and weak scaling of the lbm's MPI decomposition, 1 -> 2 ranks, side by side in one run.

Runs ``mpiexec -n R python benchmarks/lbm_mpi_scaling.py --child N STEPS`` for R = 1, 2 one
after the other: the same periodic RSA bed (solid fraction 0.3, radii redrawn when jammed), force drive, CLI walls,
two-lattice streaming, one thread per rank, a fixed number of steps (the tolerance is out of
reach).  Prints MLUPS (whole lattice), per-rank MLUPS, the halo wait and the efficiency, and
keeps them in ``docs/benchmarks/lbm_mpi_{strong,weak}_N.json`` (one file per grid) for
``benchmarks/lbm_mpi_model.py``, which writes the docs section.

    nice -n 10 .venv/bin/python benchmarks/lbm_mpi_scaling.py 192 40          # strong
    nice -n 10 .venv/bin/python benchmarks/lbm_mpi_scaling.py 256 40          # strong
    nice -n 10 .venv/bin/python benchmarks/lbm_mpi_scaling.py 96 40 --weak    # weak

Each is run twice, interleaved (1, 2, 1, 2 ranks); the faster of each is kept.

Weak: R ranks solve a bed R times as long along the flow (R x 96 cells), the same
subdomain per rank.
"""

import json
import platform
import subprocess
import sys
import time
import warnings
from pathlib import Path


def child(n, steps, weak=False):
    import porosim
    from mpi4py import MPI
    warnings.simplefilter("ignore")
    L = 1e-3
    ranks = MPI.COMM_WORLD.Get_size()
    long = ranks if weak else 1
    n = n * long
    box = porosim.domain("box", lengths=(L, L, long * L), periodic=(True, True, True))
    radii = porosim.distribution("uniform", low=0.06e-3, high=0.1e-3)
    p = porosim.packer("rsa", volume_fraction=0.3, redraw_radius=True).pack(box, radii, seed=1)
    def solve(steps):
        return porosim.solver("lbm", resolution=n, drive="force", streaming="two", threads=1,
                              tolerance=1e-14, max_steps=steps, check_every=max(1, steps // 3),
                              balance="volume").run(p, ["flow"])

    solve(3)  # compile (or load from numba's cache) the kernels of this slab shape
    cpu0 = time.process_time()
    ds = solve(steps)
    cpu = time.process_time() - cpu0
    cpus = MPI.COMM_WORLD.allgather(cpu) if MPI.COMM_WORLD.Get_size() > 1 else [cpu]
    if MPI.COMM_WORLD.Get_rank() == 0:
        print("RESULT " + json.dumps({
            "ranks": MPI.COMM_WORLD.Get_size(), "mlups": ds.attrs["mlups"],
            "lbm_wall": ds.attrs["lbm_wall_time"], "steps": ds.attrs["steps"],
            "per_rank": ds.attrs.get("mpi_mlups_per_rank", [ds.attrs["mlups"]]),
            "halo_wait": ds.attrs.get("mpi_halo_wait_time", [0.0]), "cpu": cpus,
            "k": float(ds["permeability"])}), flush=True)


def main(n, steps, weak=False, repeats=2):
    mpiexec = Path(sys.executable).parent / "mpiexec"
    best = {}
    for _ in range(repeats):  # interleaved 1, 2, 1, 2 ...: the best of each (least disturbed)
        for r in (1, 2):
            cmd = [str(mpiexec), "-n", str(r), sys.executable, __file__, "--child", str(n),
                   str(steps), *(["--weak"] if weak else [])]
            out = subprocess.run(cmd, capture_output=True, text=True, check=True)
            line = [x for x in out.stdout.splitlines() if x.startswith("RESULT ")][0]
            row = json.loads(line[7:])
            if r not in best or row["mlups"] > best[r]["mlups"]:
                best[r] = row
    rows = [best[1], best[2]]
    kind = "weak" if weak else "strong"
    record = {"kind": kind, "n": n, "steps": steps, "rows": rows, "repeats": repeats,
              "command": f"nice -n 10 .venv/bin/python benchmarks/lbm_mpi_scaling.py {n} {steps}"
                         + (" --weak" if weak else ""),
              "host": platform.node(), "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    out = Path(__file__).resolve().parents[1] / "docs" / "benchmarks" / f"lbm_mpi_{kind}_{n}.json"
    out.write_text(json.dumps(record, indent=1))
    base = rows[0]["mlups"]
    print(f"| ranks | MLUPS (lattice) | MLUPS per rank | halo wait (s) | LBM wall (s) | "
          f"efficiency | k (m2) |\n|---|---|---|---|---|---|---|")
    for row in rows:
        eff = row["mlups"] / (base * row["ranks"])  # weak: the same formula (rate per rank)
        print(f"| {row['ranks']} | {row['mlups']:.2f} | "
              f"{', '.join(f'{v:.2f}' for v in row['per_rank'])} | "
              f"{', '.join(f'{v:.2f}' for v in row['halo_wait'])} | {row['lbm_wall']:.1f} | "
              f"{eff:.2f} | {row['k']:.6e} |")
    kind = (f"weak: {n} x {n} x (ranks x {n})" if weak else f"strong: {n}^3")
    print(f"{kind}, {rows[0]['steps']} steps, force drive, CLI, float64, two lattices")


if __name__ == "__main__":
    weak = "--weak" in sys.argv
    args = [a for a in sys.argv[1:] if a != "--weak"]
    if args[0] == "--child":
        child(int(args[1]), int(args[2]), weak)
    else:
        main(int(args[0]), int(args[1]), weak)

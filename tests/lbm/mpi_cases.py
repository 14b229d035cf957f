"""Small lbm problems run both on MPI ranks and in one process (tests/lbm/test_mpi.py).

Run as a program under ``mpiexec -n R`` it solves every case named on the command line
(default: all) and rank 0 saves each result as ``<out>/<case>.nc``; the test solves the same
case in one process and compares.  ``fault=hang`` / ``fault=die`` make rank 1 sleep or
exit instead of solving (the others must fail with a timeout, not hang).
"""

import os
import sys
import tempfile
import time
import warnings

import porosim

L = 1.0e-3
COMMON = {"resolution": 16, "tolerance": 1e-6, "max_steps": 4000, "balance": "volume"}

#: name -> (drive, solver options); every boundary scheme with each drive, the three axes,
#: float32, balance by fluid cells and a one-plane slab among 3 ranks
CASES = {
    "force-cli": ("force", {"boundary": "cli"}),
    "force-bouzidi-x": ("force", {"boundary": "bouzidi", "axis": "x"}),
    "force-halfway-y": ("force", {"boundary": "halfway", "axis": "y"}),
    "pressure-cli": ("pressure", {"boundary": "cli"}),
    "pressure-bouzidi-y": ("pressure", {"boundary": "bouzidi", "axis": "y"}),
    "pressure-halfway-x": ("pressure", {"boundary": "halfway", "axis": "x"}),
    "force-f32": ("force", {"boundary": "cli", "precision": "float32"}),
    "pressure-fluid-balance": ("pressure", {"boundary": "cli", "balance": "fluid"}),
    "force-walls-xy": ("walls", {"boundary": "cli"}),
    "pressure-sealed": ("sealed", {"boundary": "cli"}),
}
THREE_RANKS = {"force-thin-slab": ("force", {"boundary": "cli", "decomposition": [9, 1, 6]}),
               # ranks 0 and 2 hold only the pressure drive's buffer planes (2 each)
               "pressure-buffer-slabs": ("pressure", {"boundary": "cli", "buffer": 2,
                                                      "decomposition": [2, 16, 2]})}


def packing(drive):
    """A seeded RSA bed: periodic cube (force), walled cube (pressure), or periodic only
    along the flow (walls across it, force drive)."""
    if drive == "sealed":  # a layer of overlapping spheres closes the pores at z = L/2
        import numpy as np
        box = porosim.domain("box", lengths=(L, L, L))
        g = (np.arange(4) + 0.5) * L / 4
        x, y = np.meshgrid(g, g)
        pos = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, L / 2)])
        return porosim.Packing(positions=pos, radii=np.full(len(pos), 0.19 * L), domain=box)
    per = {"force": (True, True, True), "pressure": (False, False, False),
           "walls": (False, False, True)}[drive]
    box = porosim.domain("box", lengths=(L, L, L), periodic=per)
    radii = porosim.distribution("uniform", low=0.12e-3, high=0.2e-3)
    return porosim.packer("rsa", volume_fraction=0.2).pack(box, radii, seed=3)


def options(name):
    drive, opts = {**CASES, **THREE_RANKS}[name]
    return {**COMMON, **opts, "drive": {"walls": "force", "sealed": "pressure"}.get(drive, drive)}


def solve(name, **extra):
    drive = {**CASES, **THREE_RANKS}[name][0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        solver = porosim.solver("lbm", **{**options(name), **extra})
        return solver.run(packing(drive), ["flow"])


def main(argv):
    out = argv[1]
    args = [a for a in argv[2:] if "=" not in a]
    kw = dict(a.split("=", 1) for a in argv[2:] if "=" in a)
    from mpi4py import MPI
    rank = MPI.COMM_WORLD.Get_rank()
    fault = kw.pop("fault", None)
    extra = {k: float(v) for k, v in kw.items()}
    if fault == "pieces":
        return pieces(out, rank)
    if fault == "unseeded":  # every rank packs its own spheres
        import numpy as np
        box = porosim.domain("box", lengths=(L, L, L), periodic=(True,) * 3)
        p = porosim.Packing(positions=np.random.default_rng().random((3, 3)) * L,
                            radii=np.full(3, 0.1 * L), domain=box)
        porosim.solver("lbm", resolution=8).run(p, ["flow"])
        return
    if fault == "refusals":  # options a parallel run refuses, before any work
        from porosim.errors import ParameterError
        for opts in ({"warm_start": True}, {"streaming": "aa"}, {"kernel": "pores"},
                     {"decomposition": [16, 0]},
                     {"decomposition": [3, 3, 10]}):
            try:
                solve("force-cli", **opts)
            except ParameterError as exc:
                if rank == 0:
                    print(f"refused {opts}: {exc}", flush=True)
        return
    if fault and rank == 1:
        if fault == "hang":
            time.sleep(120)
        os._exit(7)
    for name in args or list(CASES):
        ds = solve(name, **extra)
        if rank == 0:
            ds.to_netcdf(os.path.join(out, f"{name}.nc"))


PIECES = {"force-cli": "pieces", "pressure-halfway-x": "gather"}
KEPT = None


def pieces(out, rank):
    """Each case of PIECES with its fields gathered or left in pieces, written as a parallel
    VTK image (``<case>.pvti``); rank 0 saves the Dataset (``<case>.nc``) and what it held
    (``<case>.json``).  Then failures, each printed by every rank: a fields folder under a
    file, and a piece that rank 1 cannot write (a file-size limit, as a full disk)."""
    import json
    import resource
    from pathlib import Path
    from porosim.errors import WriteError
    from porosim_lbm.vtk import write_pvti
    out = Path(out)
    for name, fields in PIECES.items():
        ds = solve(name, fields=fields, fields_folder=str(out / f"{name}-fields"))
        write_pvti(ds, out / f"{name}.pvti")
        if rank == 0:
            data = ds["velocity"].data
            held = {"type": f"{type(data).__module__}.{type(data).__name__}",
                    "chunks": [list(c) for c in getattr(data, "chunks", ())],
                    "mpi_fields": ds.attrs["mpi_fields"],
                    "bounds": [int(b) for b in ds.attrs["mpi_piece_bounds"]]}
            (out / f"{name}.json").write_text(json.dumps(held))
            ds.to_netcdf(out / f"{name}.nc")
    default_folder(out, rank)
    global KEPT  # a result alive until the interpreter exits: its folder goes at exit
    KEPT = solve("force-cli", fields="pieces")
    if rank == 0:
        (out / "default-kept.json").write_text(json.dumps(
            {"folder": KEPT.attrs["fields_folder"],
             "exists": Path(KEPT.attrs["fields_folder"]).is_dir()}))
    blocker = out / "blocker"
    if rank == 0:
        blocker.write_text("a file, not a folder")
    from mpi4py import MPI
    MPI.COMM_WORLD.Barrier()
    try:
        solve("force-cli", fields="pieces", fields_folder=str(blocker / "fields"), max_steps=1)
    except WriteError as exc:
        print(f"rank {rank} refused: {exc}", flush=True)
    (out / "full").mkdir(exist_ok=True)
    if rank == 1:  # rank 1's disk is "full": writes beyond 4 kB fail
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
    try:
        write_pvti(ds, out / "full" / "flow.pvti")
    except WriteError as exc:
        print(f"rank {rank} failed: {exc}", flush=True)
    try:  # the default folder of a run whose pieces rank 1 cannot write: removed at once
        solve("force-cli", fields="pieces", max_steps=1)
    except WriteError as exc:
        print(f"rank {rank} failed pieces: {exc}", flush=True)
    MPI.COMM_WORLD.Barrier()
    if rank == 0:
        left = sorted(p.name for p in Path(tempfile.gettempdir()).glob("porosim-lbm-fields-*")
                      if str(p) != KEPT.attrs["fields_folder"])
        (out / "default-failed.json").write_text(json.dumps(left))


def default_folder(out, rank):
    """fields_folder=None: the pieces in a temporary folder, held while anything of the
    result reads it; rank 0 saves what it saw (``default-folder.json``)."""
    import gc
    import json
    from pathlib import Path
    from mpi4py import MPI
    lazy = solve("force-cli", fields="pieces")
    folder = Path(lazy.attrs["fields_folder"])
    seen = {"folder": str(folder), "with_result": sorted(p.name for p in folder.iterdir())}
    part = lazy["velocity"].isel(z=slice(4, 12))  # lazy, across both ranks' pieces
    del lazy
    gc.collect()
    MPI.COMM_WORLD.Barrier()
    seen["after_result"] = folder.is_dir()
    seen["part_sum"] = float(part.sum())  # still read from the pieces
    del part
    gc.collect()
    MPI.COMM_WORLD.Barrier()  # both ranks let go: the folder is gone
    seen["after_part"] = folder.exists()
    if rank == 0:
        (Path(out) / "default-folder.json").write_text(json.dumps(seen))


if __name__ == "__main__":
    main(sys.argv)

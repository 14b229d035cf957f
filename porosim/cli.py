"""The ``porosim`` command: ``run``, ``plugins``, ``info``, ``sweep``, ``warm``."""

from __future__ import annotations

import argparse
import sys
import time
from importlib.resources import files
from pathlib import Path

DEFAULT_SCENE = "default_scene.toml"


def _summary_packing(p) -> list[str]:
    import numpy as np
    lines = [f"spheres            {len(p)}",
             f"volume fraction    {p.volume_fraction:.4f}",
             f"domain             {p.domain!r}"]
    if len(p):
        r = p.radii
        lines.append(f"radii (um)         mean {r.mean() * 1e6:.3f}, min {r.min() * 1e6:.3f}, "
                     f"max {r.max() * 1e6:.3f}")
        i, j, _ = p.contact_pairs()
        z = np.bincount(np.concatenate([i, j]), minlength=len(p))
        lines.append(f"contacts           {len(i)} (mean coordination {z.mean():.3f}, "
                     f"tolerance {p.default_tolerance():.3g} m)")
    for key in ("packer", "seed", "wall_time"):
        if key in p.info:
            lines.append(f"{key:<18} {p.info[key]}")
    return lines


def _summary_result(ds) -> list[str]:
    lines = []
    for name, var in ds.data_vars.items():
        if var.ndim == 0:
            lines.append(f"{name:<18} {var.values.item():.6g} {var.attrs.get('units', '')}")
        else:
            dims = ", ".join(f"{d}={n}" for d, n in var.sizes.items())
            lines.append(f"{name:<18} ({dims}) {var.attrs.get('units', '')}")
    for key in ("solver", "effects", "wall_time", "converged", "steps"):
        if key in ds.attrs:
            lines.append(f"{key:<18} {ds.attrs[key]}")
    return lines


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in label.lower()).strip("-") or "case"


def _run_case(label: str, config: dict, out: Path, progress: bool, tag: str) -> dict:
    """Pack and simulate one case; write its files; return its scalar results."""
    from .config import scene_parts
    from .io import write_result
    from .scene import Scene
    start = time.perf_counter()
    packing, effects, options, writers = scene_parts(config, progress=progress)
    scene = Scene(packing, effects=effects, **options)
    packing_file = out / f"packing{tag}.nc"
    scene.packing.write(packing_file)
    print("\n".join(_summary_packing(scene.packing)))
    print(f"wrote {packing_file}")
    row = {"spheres": float(len(scene.packing)), "volume_fraction": scene.packing.volume_fraction}
    if scene.effects:
        print(scene.plan())
        ds = scene.run(progress=progress)
        result_file = out / f"result{tag}.nc"
        if _launcher_rank() == 0:  # the other ranks' copies would only go to scratch
            write_result(ds, result_file)
        print("\n".join(_summary_result(ds)))
        print(f"wrote {result_file}")
        row.update({name: float(v.values) for name, v in ds.data_vars.items()
                    if v.ndim == 0 and v.dtype.kind in "fiu"})
        row["_units"] = {name: v.attrs.get("units", "") for name, v in ds.data_vars.items()}
        if "permeability" in row and len(scene.packing):
            row["kozeny_carman"] = _kozeny_carman(scene.packing)
            row["_units"]["kozeny_carman"] = "m2"
        row["_result"] = ds
    if _launcher_rank() == 0:
        _write_formats(writers, scene.packing, row.get("_result"), out, tag)
    row["_packing"] = scene.packing
    row["wall_time"] = time.perf_counter() - start
    return row


def _with_results(packing, ds):
    """``packing`` with the result's per-sphere variables (dimension ``sphere`` only, e.g.
    thermal's peak temperature) as arrays, for the ``.vtp`` a ParaView user colours by."""
    if ds is None or "sphere" not in ds.dims or ds.sizes["sphere"] != len(packing):
        return packing
    from .packing import Packing
    arrays = dict(packing.arrays)
    for name, var in ds.data_vars.items():
        if var.dims == ("sphere",) and var.dtype.kind in "fiub" and not name.startswith("sphere_"):
            arrays[name if name not in arrays else f"result_{name}"] = var.values
    return Packing(packing.positions, packing.radii, packing.domain, info=packing.info,
                   arrays=arrays)


def _write_formats(writers: dict, packing, ds, out: Path, tag: str) -> None:
    """The scene's ``[output] formats``: ``vtp`` the packing (with per-sphere results) for
    ParaView, any other the solver's writer of its result (``Solver.writers``)."""
    from .registry import _import_string
    for fmt, writer in writers.items():
        if writer is None:                           # the core's own: the packing
            path = out / f"packing{tag}.{fmt}"
            _with_results(packing, ds).write(path)
        else:
            if ds is None:
                continue
            path = out / f"result{tag}.{fmt}"
            (_import_string(writer) if isinstance(writer, str) else writer)(ds, path)
        print(f"wrote {path}")


def _kozeny_carman(p) -> float:
    """Kozeny-Carman k = d^2 e^3 / (180 (1 - e)^2) (m2), d the Sauter mean diameter
    2 <r^3> / <r^2> of the packing, e its porosity (Carman 1937, Trans. Inst. Chem. Eng.)."""
    import numpy as np
    d = 2.0 * float(np.sum(p.radii ** 3) / np.sum(p.radii ** 2))
    e = 1.0 - float(p.volume_fraction)
    return d * d * e ** 3 / (180.0 * (1.0 - e) ** 2) if e < 1 else float("inf")


def _write_plots(rows: dict[str, dict], out: Path) -> None:
    """permeability.png (k against solid fraction, Kozeny-Carman beside it), bed.png (a
    slab of the densest bed: the spheres cut by the mid-plane y = L/2) and the flow through
    the densest bed (densest_flow_slice.png, and densest_flow.png with PyVista)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    flows = {l: r for l, r in rows.items() if "permeability" in r}
    if len(flows) >= 2:
        fig, ax = plt.subplots(figsize=(5.5, 3.8))
        by_packer: dict[str, list] = {}
        for label, r in flows.items():
            by_packer.setdefault(r["_packing"].info.get("packer", "?"), []).append(r)
        for packer, rs in by_packer.items():
            rs = sorted(rs, key=lambda r: r["volume_fraction"])
            x = [r["volume_fraction"] for r in rs]
            ax.plot(x, [r["permeability"] for r in rs], "o-" if len(rs) > 1 else "o",
                    label=f"LBM, {packer} beds")
        rs = sorted(flows.values(), key=lambda r: r["volume_fraction"])
        ax.plot([r["volume_fraction"] for r in rs], [r["kozeny_carman"] for r in rs], "k--",
                lw=1, label="Kozeny-Carman")
        ax.set_yscale("log")
        ax.set_xlabel("solid volume fraction")
        ax.set_ylabel("permeability k (m$^2$)")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "permeability.png", dpi=120)
        plt.close(fig)
        print(f"wrote {out / 'permeability.png'}")
    beds = [r["_packing"] for r in rows.values() if len(r["_packing"])]
    if beds:
        from matplotlib.collections import PatchCollection
        from matplotlib.patches import Circle
        p = max(beds, key=lambda q: q.volume_fraction)
        lo, hi = (np.asarray(b, float) for b in p.domain.bounds)
        y0 = 0.5 * (lo[1] + hi[1])
        h = np.abs(p.positions[:, 1] - y0)
        cut = h < p.radii
        rc = np.sqrt(p.radii[cut] ** 2 - h[cut] ** 2)
        fig, ax = plt.subplots(figsize=(4.6, 4.2))
        xz, L = p.positions[cut][:, [0, 2]], hi - lo
        shifts = [(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)
                  if (a == 0 or p.domain.periodic[0]) and (b == 0 or p.domain.periodic[2])]
        circles = [Circle(((x + a * L[0]) * 1e3, (z + b * L[2]) * 1e3), r * 1e3)
                   for a, b in shifts for (x, z), r in zip(xz, rc)]   # periodic images
        ax.add_collection(PatchCollection(circles, facecolor="0.55", edgecolor="0.2", lw=0.4))
        ax.set_xlim(lo[0] * 1e3, hi[0] * 1e3)
        ax.set_ylim(lo[2] * 1e3, hi[2] * 1e3)
        ax.set_aspect("equal")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("z (mm)")
        ax.set_title(f"bed at y = {y0 * 1e3:.2f} mm: {len(p)} spheres, solid fraction "
                     f"{p.volume_fraction:.3f}", fontsize=9)
        fig.tight_layout()
        fig.savefig(out / "bed.png", dpi=120)
        plt.close(fig)
        print(f"wrote {out / 'bed.png'}")
    flowing = [r for r in rows.values() if "velocity" in getattr(r.get("_result"), "data_vars", {})]
    if flowing:
        from .plot import write_pictures
        densest = max(flowing, key=lambda r: r["volume_fraction"])
        for path in write_pictures(densest["_result"], out / "densest.nc"):
            print(f"wrote {path}")


def _write_summary(rows: dict[str, dict], references: dict[str, dict], out: Path) -> None:
    """Table (markdown + netCDF) of the variants' scalar results beside their references."""
    import numpy as np
    import xarray as xr
    from .io import write_result
    labels = list(rows)
    units = {}
    for r in rows.values():
        units.update(r.pop("_units", {}))
    names = [n for n in dict.fromkeys(k for r in rows.values() for k in r) if not n.startswith("_")]
    ds = xr.Dataset(coords={"variant": labels})
    for n in names:
        ds[n] = ("variant", np.array([rows[l].get(n, np.nan) for l in labels]),
                 {"units": units.get(n, "s" if n == "wall_time" else "1"), "long_name": n.replace("_", " ")})
    for n in sorted({k for ref in references.values() for k in ref}):
        ds[f"{n}_reference"] = ("variant", np.array([references[l].get(n, np.nan) for l in labels]),
                                                {"units": units.get(n, "1"), "long_name": f"{n} (reference)"})
    write_result(ds, out / "summary.nc")
    header = "| variant | " + " | ".join(names + [f"{n} (reference)" for n in
                                                    sorted({k for r in references.values() for k in r})]) + " |"
    lines = [header, "|" + " --- |" * (header.count("|") - 1)]
    for l in labels:
        vals = [f"{rows[l].get(n, float('nan')):.4g}" for n in names]
        vals += [f"{references[l].get(n, float('nan')):.4g}" for n in
                 sorted({k for r in references.values() for k in r})]
        lines.append(f"| {l} | " + " | ".join(vals) + " |")
    notes = [f"- {l}: {rows[l]['_note']}" for l in labels if rows[l].get("_note")]
    lines += [""] + notes if notes else []
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def _launcher_rank() -> int:
    """This process's rank when an MPI launcher started several (``mpiexec -n R``, ``srun``),
    from the launcher's environment (MPICH/Intel PMI, Open MPI, PMIx, Slurm); else 0."""
    import os
    for name in ("PMI_RANK", "OMPI_COMM_WORLD_RANK", "PMIX_RANK"):
        try:
            return int(os.environ[name])
        except (KeyError, ValueError):
            continue
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    """Run a scene; under ``mpiexec -n R`` every rank runs it (a parallel solver shares the
    work) and only rank 0 prints and writes: the others write to a scratch folder, removed."""
    rank = _launcher_rank()
    if rank == 0:
        return _cmd_run(args)
    import contextlib
    import io
    import shutil
    import tempfile
    scratch = tempfile.mkdtemp(prefix=f"porosim-rank{rank}-")
    try:
        args = argparse.Namespace(**{**vars(args), "output": scratch})
        with contextlib.redirect_stdout(io.StringIO()):
            return _cmd_run(args)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _cmd_run(args: argparse.Namespace) -> int:
    from .config import check_case, expand_variants, load_toml
    if args.scene is None:
        config = load_toml((files("porosim") / "data" / DEFAULT_SCENE).read_text())
        name = "the default scene"
    else:
        config = load_toml(Path(args.scene))
        name = args.scene
    cases = expand_variants(config)
    for label, case in cases:  # every case's whole scene is checked before any work
        try:
            check_case(case)
        except (ValueError, FileNotFoundError) as exc:
            if len(cases) == 1:
                raise
            from .errors import SceneError
            raise SceneError(f"variant {label!r}: {exc}") from exc
    out = Path(args.output or config.get("output", {}).get("folder", "porosim-output"))
    out.mkdir(parents=True, exist_ok=True)
    progress = not args.quiet
    title = config.get("title")
    print(f"porosim: running {name}{f' ({title})' if title else ''}; output folder {out.resolve()}")
    start = time.perf_counter()
    rows, references = {}, {}
    for label, case in cases:
        if len(cases) > 1:
            print(f"\n== {label} ==")
        tag = "" if len(cases) == 1 else f"_{_slug(label)}"
        reference = dict(case.get("reference", {}))
        note = reference.pop("note", "")
        rows[label] = _run_case(label, case, out, progress, tag)
        references[label] = reference
        rows[label]["_note"] = note
    if len(cases) > 1:
        print()
        _write_plots(rows, out)
        _write_summary(rows, references, out)
    print(f"done in {time.perf_counter() - start:.1f} s")
    return 0


def cmd_plugins(args: argparse.Namespace) -> int:
    from .registry import GROUPS, available, effect_providers, provider
    for group in GROUPS:
        print(f"{group}:")
        for name in available(group):
            print(f"  {name:<18} {provider(group, name)}")
    print("effects:")
    for effect, solvers in effect_providers().items():
        print(f"  {effect:<18} {', '.join(solvers)}")
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    from .errors import FileFormatError
    from .io import _load, packing_from_dataset
    from .packing import Packing
    ds = _load(args.file)
    kind = ds.attrs.get("porosim_format")
    print(f"{args.file}: porosim {kind or 'unknown'} file, {ds.attrs.get('source', '')}")
    if kind == "packing":
        packing = packing_from_dataset(ds, Packing, repr(args.file))
        print("\n".join(_summary_packing(packing)))
    elif kind == "result":
        print("\n".join(_summary_result(ds)))
    else:
        raise FileFormatError(f"{args.file!r} is not a porosim file (no 'porosim_format' attribute)")
    if args.plot:
        from .plot import write_pictures
        for path in write_pictures(packing if kind == "packing" else ds, Path(args.file)):
            print(f"wrote {path}")
    return 0


def cmd_warm(args: argparse.Namespace) -> int:
    from .jit import warm
    start = time.perf_counter()
    times = warm(args.names or None)
    print(f"porosim warm: {len(times)} compiled in {time.perf_counter() - start:.1f} s")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from ._version import __version__
    parser = argparse.ArgumentParser(prog="porosim", description=__doc__)
    parser.add_argument("--version", action="version", version=f"porosim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scene file (the default scene without one)")
    run.add_argument("scene", nargs="?", help="scene TOML file")
    run.add_argument("-o", "--output", help="output folder (default: the scene's, or porosim-output)")
    run.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    run.set_defaults(func=cmd_run)
    plugins = sub.add_parser("plugins", help="list plugins by group, with the distribution of each")
    plugins.set_defaults(func=cmd_plugins)
    info = sub.add_parser("info", help="summarise a porosim netCDF file")
    info.add_argument("file")
    info.add_argument("--plot", action="store_true",
                      help="also write pictures beside the file (overview PNG; 3-D renders with porosim[viz])")
    info.set_defaults(func=cmd_info)
    warm = sub.add_parser("warm", help="compile every installed plugin's numba kernels now "
                          "(cached on disk; make install runs it), so first runs take seconds")
    warm.add_argument("names", nargs="*", help="warm only these (default: the core and every plugin)")
    warm.set_defaults(func=cmd_warm)
    from .study import add_sweep_command
    add_sweep_command(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from .errors import PorosimError
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (PorosimError, ValueError, FileNotFoundError) as exc:
        print(f"porosim: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

"""porosim's ``dense`` packer beside PackingGeneration (Baranau; C++, FBA) in one run.

The peer's case: N = 10^4 spheres in a periodic cube, monodisperse and log-normal
(sigma 0.2 of the log of the diameter), FBA with contraction rate 1e-4. porosim packs a
periodic cube sized for about N spheres at jamming, ``volume_fraction=None`` (as dense as
it jams), radii drawn from the same law and never rescaled. Writes
``docs/benchmarks/dense_peer.md`` and ``.json``.

The peer is found through ``--peer`` or the environment variable ``POROSIM_PACKGEN``
(the path of its ``packgen.py``); without it the peer columns are left empty.

Usage::

    .venv/bin/python benchmarks/dense_peer.py [--peer PATH] [--n 10000] [--seeds 1]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.stats

import porosim
from porosim import units

UM = units.um
OUT = Path(__file__).resolve().parents[1] / "docs" / "benchmarks"


def laws():
    """(name, radius law, relative diameters for the peer given n and a generator)."""
    r0 = 10 * UM
    return [
        ("monodisperse", porosim.FixedRadius(r0), lambda n, rng: np.ones(n)),
        ("log-normal sigma 0.2", porosim.distribution(scipy.stats.lognorm(0.2, scale=r0)),
         lambda n, rng: np.exp(0.2 * rng.standard_normal(n))),
    ]


#: porosim's variants: the default (decompressed until the bed jams) and the faster
#: ``resolve_jamming=False`` (stops once the drawn radii fit: the jamming fraction is a
#: lower bound).
VARIANTS = (("porosim dense", {}), ("porosim dense, resolve_jamming=False",
                                    {"resolve_jamming": False}))


def run_ours(law, n: int, seed: int, **kw) -> dict:
    phi_guess = 0.64 if law.std == 0 else 0.65
    side = (n * law.mean_volume / phi_guess) ** (1 / 3)
    cell = porosim.domain("box", lengths=(side,) * 3, periodic=(True, True, True))
    t, c = time.perf_counter(), time.process_time()
    p = porosim.packer("dense", **kw).pack(cell, law, seed=seed)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    i = p.info
    return {"n": len(p), "phi": p.volume_fraction, "jamming_fraction": i["jamming_fraction"],
            "jamming_resolved": i["jamming_resolved"],
            "wall": wall, "cpu": cpu, "iterations": i["iterations"], "removed": i["removed"],
            "coordination": i["coordination"], "rattlers": i["rattlers"],
            "max_overlap": i["max_overlap"],
            "ks_pvalue": (float(scipy.stats.kstest(p.radii, law.cdf).pvalue)
                          if law.std > 0 else None)}


def run_peer(peer: str, diameters: np.ndarray, contraction: float, seed: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        dfile = Path(tmp) / "d.txt"
        dfile.write_text("\n".join(f"{d:.12g}" for d in diameters) + "\n")
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        out = subprocess.run([sys.executable, peer, str(len(diameters)), "--algorithm", "fba",
                              "--contraction", f"{contraction:g}", "--seed", str(seed),
                              "--diameters", str(dfile), "--keep", str(Path(tmp) / "run")],
                             capture_output=True, text=True, check=True)
        wall = time.perf_counter() - t
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    n, phi, peer_wall, _ = out.stdout.split()
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"n": int(n), "phi": float(phi), "wall": float(peer_wall), "cpu": cpu,
            "wall_with_wrapper": wall}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--peer", default=os.environ.get("POROSIM_PACKGEN"),
                    help="path of PackingGeneration's packgen.py (or POROSIM_PACKGEN)")
    ap.add_argument("--n", type=int, default=10_000)
    ap.add_argument("--contraction", type=float, default=1e-4)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--out", default=str(OUT / "dense_peer.md"))
    args = ap.parse_args(argv)
    peer = args.peer if args.peer and Path(args.peer).exists() else None

    t = time.perf_counter()     # compile (or load from the cache) the numba kernels
    porosim.packer("dense").pack(porosim.domain("box", lengths=(150 * UM,) * 3,
                                                periodic=(True,) * 3),
                                 porosim.FixedRadius(10 * UM), seed=0)
    warm = time.perf_counter() - t

    rows = []
    for name, law, diam in laws():
        for seed in range(1, args.seeds + 1):
            ours = {label: run_ours(law, args.n, seed, **kw) for label, kw in VARIANTS}
            theirs = (run_peer(peer, diam(args.n, np.random.default_rng(seed)),
                               args.contraction, 340 + seed) if peer else None)
            rows.append({"case": name, "seed": seed, "porosim": ours, "peer": theirs})
            print(name, seed, json.dumps(ours), json.dumps(theirs), flush=True)

    head = ("| case | seed | code | spheres | volume fraction | jamming fraction | wall (s) "
            "| CPU (s) | CPU time / peer's | coordination (non-rattlers) | rattlers |")
    lines = [head, "|" + "---|" * 11]
    for row in rows:
        q = row["peer"]
        for label, o in row["porosim"].items():
            ratio = f"{o['cpu'] / q['cpu']:.3f}" if q else ""
            jf = ("" if o["jamming_resolved"] else ">= ") + f"{o['jamming_fraction']:.4f}"
            lines.append(f"| {row['case']} | {row['seed']} | {label} | {o['n']} | "
                         f"{o['phi']:.4f} | {jf} | {o['wall']:.1f} | {o['cpu']:.2f} | {ratio} "
                         f"| {o['coordination']:.2f} | {o['rattlers']} |")
        if q:
            lines.append(f"| {row['case']} | {row['seed']} | PackingGeneration fba "
                         f"{args.contraction:g} | {q['n']} | {q['phi']:.4f} | | {q['wall']:.1f} "
                         f"| {q['cpu']:.1f} | 1 | | |")
        else:
            lines.append(f"| {row['case']} | {row['seed']} | PackingGeneration | not found "
                         "| | | | | | | |")
    table = "\n".join(lines)
    print(table)
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    text = f"""# Dense packings: porosim `dense` beside PackingGeneration

Generated by `benchmarks/dense_peer.py --n {args.n} --seeds {args.seeds}` on {stamp}
({platform.machine()}, {os.cpu_count()} logical cores shared with other jobs, Python
{platform.python_version()}, numba {__import__('numba').__version__}). Do not edit by hand:
re-run the script.

Both single-threaded, in one run, one after the other for each case. CPU time
(`time.process_time` for porosim, `getrusage` of the child for the peer) is the fairer
measure on a shared machine; wall time includes waiting for cores other jobs hold.
porosim: periodic cube sized for about {args.n} spheres at jamming, `volume_fraction=None`,
radii drawn from the law and kept (the count adapts: random spheres are removed until the
bed is jammed at the drawn radii); numba kernels compiled or loaded beforehand
({warm:.1f} s). "jamming fraction" is where the bed jams (the fraction at the largest
overlap-free scale of its radii); the bed returned has the drawn radii and the volume
fraction of the column before. `resolve_jamming=False` relaxes the quenches less,
draws the radii 0.0005 looser and stops decompressing once they fit: its jamming fraction
is only a lower bound (">="). The peer: FBA, contraction rate {args.contraction:g},
diameters from the same law (it rescales all of them by one factor at the end); its
reported final fraction.

{table}
"""
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    out.with_suffix(".json").write_text(json.dumps({"generated": stamp, "n": args.n,
                                                    "contraction": args.contraction,
                                                    "rows": rows}, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()

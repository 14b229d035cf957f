"""CPU time of rsa on the cases of rsa_vs_packlab.py: this checkout against another one
(an older commit's rsa plugin), interleaved in one run.

For each seed two fresh worker processes, one per checkout, each warmed up (kernels
compiled or loaded from numba's cache), pack every case with that seed in turn -- old
then new for even seeds, new then old for odd ones -- so both see the same load on a
shared machine (fresh processes for every seed: a long-lived worker kept a bias of up to
6 % between two copies of the same code, measured, from where the scheduler put it);
each pack is timed by ``time.process_time`` in its worker (``Packer.pack`` alone, no
process start). The table
gives the median CPU time per case, the median of the per-seed ratios new / old with
their range, how many seeds gave the same packing bit for bit in both (a SHA-1 of
positions and radii), and in how many runs this checkout built its level map.

    .venv/bin/python benchmarks/rsa_old_new.py --other-commit 36a3ef3 [--seeds 8]
    .venv/bin/python benchmarks/rsa_old_new.py --other-src ../old/plugins/rsa/src \\
        --other-label 36a3ef3 [--other ../old/.venv/bin/python]

``--other-commit`` exports that commit's ``plugins/rsa/src`` into a temporary folder,
``--other-src`` names a folder; either is put first on the other worker's ``PYTHONPATH``
(its ``porosim_rsa`` then shadows this checkout's); ``--other`` is its interpreter
(default: this one); see ``_old_new.py``.  Writes ``docs/benchmarks/rsa_old_new.md``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import statistics
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve()
sys.path.insert(0, str(HERE.parent))
import _old_new  # noqa: E402
from rsa_vs_packlab import CASES as PACKLAB_CASES, porosim_case  # noqa: E402

CASES = PACKLAB_CASES


def worker():
    """Read ``case seed`` lines from stdin, pack, answer one JSON line each."""
    import warnings

    import porosim_rsa.warmup
    warnings.simplefilter("ignore")
    porosim_rsa.warmup.warmup()

    def pack(k, seed):
        box, radii, packer = porosim_case(*CASES[k][1:])
        c = time.process_time()
        p = packer.pack(box, radii, seed=seed)
        cpu = time.process_time() - c
        digest = hashlib.sha1(p.positions.tobytes() + p.radii.tobytes()).hexdigest()[:12]
        return {"cpu": cpu, "kernel": p.info["kernel_time"], "n": len(p),
                "attempts": p.info["attempts"], "sha": digest,
                "levels": int(p.info.get("level_map_at_attempt", 0) > 0)}

    print(json.dumps({"rsa": porosim_rsa.__file__}), flush=True)
    for line in sys.stdin:
        k, seed = map(int, line.split())
        print(json.dumps(pack(k, seed)), flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    _old_new.add_arguments(ap, "plugins/rsa/src", "rsa_old_new.md")
    ap.add_argument("--seeds", type=int, default=8)
    args = ap.parse_args(argv)
    if not (args.other_src or args.other_commit) and args.other == sys.executable:
        ap.error("give the other side: --other-commit, --other-src or --other")
    res = {k: {"old": [], "new": []} for k in range(len(CASES))}
    with _old_new.other_side(args) as other_path:
        for seed in range(args.seeds):  # fresh workers for every seed
            plugin = {}
            for tag in _old_new.turns(seed):
                w = (_old_new.Worker(HERE, args.other, other_path) if tag == "old"
                     else _old_new.Worker(HERE))
                plugin[tag] = w.read()["rsa"]
                if seed == 0:
                    print(tag, "worker uses", plugin[tag], flush=True)
                for k in range(len(CASES)):
                    res[k][tag].append(w.ask(f"{k} {seed}"))
                w.close()
            if plugin["old"] == plugin["new"]:
                raise SystemExit(f"both workers import the same rsa plugin ({plugin['new']}): "
                                 "check --other-src")
            print(f"seed {seed + 1}/{args.seeds} done", flush=True)
    new_label = _old_new.this_label()
    lines = _old_new.header("RSA: CPU time against an older commit", "rsa_old_new.py",
                            args.other_label)
    lines += ["The cases of `benchmarks/rsa_vs_packlab.py` (100,000 consecutive failures, "
              f"`allow_partial=True`), seeds 0-{args.seeds - 1}, packed by the rsa plugin "
              f"of {args.other_label} and of {new_label} (this checkout), each in its own warmed-up "
              "worker process started afresh for every seed, interleaved (old, new, new, old, ...); "
              "CPU time of `Packer.pack` "
              "(`time.process_time`, one thread). \"new / old\": the median over the seeds of the "
              "per-seed ratio, and its range. \"same packing\": the seeds whose positions and radii "
              "are identical bit for bit in both. \"level map built\": the runs of this checkout "
              "that built it (the others ran the bitmap loop throughout).", "",
              f"| case | CPU {args.other_label} (s) | CPU {new_label} (s) | new / old | range "
              "| kernel new / old | same packing | level map built |",
              "|---|---|---|---|---|---|---|---|"]
    for k, case in enumerate(CASES):
        o, n = res[k]["old"], res[k]["new"]
        ratio = [b["cpu"] / a["cpu"] for a, b in zip(o, n)]
        kern = [b["kernel"] / a["kernel"] for a, b in zip(o, n)]
        same = sum(a["sha"] == b["sha"] for a, b in zip(o, n))
        built = sum(b["levels"] for b in n)
        lines.append(f"| {case[0]} | {statistics.median(a['cpu'] for a in o):.3f} "
                     f"| {statistics.median(b['cpu'] for b in n):.3f} "
                     f"| {statistics.median(ratio):.3f} "
                     f"| {min(ratio):.2f}-{max(ratio):.2f} | {statistics.median(kern):.3f} "
                     f"| {same}/{len(o)} | {built}/{len(n)} |")
    _old_new.write_page(args.out, "\n".join(lines) + "\n")


if __name__ == "__main__":
    _old_new.run(worker, main)

"""CPU time of 3drsp packs of the paper's examples: this checkout against another one
(an older commit in its own worktree and venv), interleaved in one run.

Two worker processes, one per checkout's interpreter, each warmed up (kernels compiled or
loaded from numba's cache), take the same packs in turn -- old, new, old, new, ... -- so
both see the same load on a shared machine; each pack is timed by ``time.process_time``
in its worker (the pack alone, no process start). The table gives the median CPU time per
example and the ratio new / old, and whether the two packings are the same bit for bit
(a SHA-1 of positions and radii): a speed comparison of the same numbers.

    .venv/bin/python benchmarks/3drsp_old_new.py --other ../old/.venv/bin/python \\
        --other-label a63c136 [--repeats 5] [--method 2] [--cases paper|peer|all]
    .venv/bin/python benchmarks/3drsp_old_new.py --other-commit a63c136

``--other`` runs another checkout's interpreter (its core and plugins);
``--other-commit`` exports that commit's ``plugins/3drsp/src`` into a temporary folder
first on the other worker's ``PYTHONPATH`` (its plugin, this checkout's core), and
``--other-src`` names such a folder (see ``_old_new.py``).
``--cases peer`` times the cubes of the spherical-cow table instead (see ``PEER_CUBES``).

Writes ``docs/benchmarks/3drsp_old_new.md``.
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

#: (label, method, law, brick side factors x std_length, std_length / r̄, bricks, eps) of
#: benchmarks/3drsp_examples.py (face and body goals: Method 1 0.8 / 0.55, Method 2 1 / 0.9)
CASES = [
    ("2, 15 r (Table 2)", 2, "gamma", (1, 1, 1), 15, (2, 2, 1), 0.1),
    ("Method 2 Weibull 15 r (Table 3)", 2, "weibull", (1, 1, 1), 15, (2, 2, 1), 0.1),
    ("2 (Table 2)", 2, "gamma", (1, 1, 1), 30, (2, 2, 1), 0.1),
    ("Method 2 Weibull 30 r (Table 3)", 2, "weibull", (1, 1, 1), 30, (2, 2, 1), 0.1),
    ("5.2 powder bed", 2, "weibull", (1, 1, 0.12), 30, (6, 6, 1), 0.1),
    ("1A (Table 1)", 1, "weibull", (1, 1, 1), 15, (2, 2, 1), 0.2),
    ("1B, eps 0.2 (Table 1)", 1, "weibull", (1, 1, 1), 30, (2, 2, 1), 0.2),
]
#: the cubes of the spherical-cow table (docs/benchmarks/3drsp_peer.md: sides 15, 30, 45 r̄,
#: face goal 0.8, body goal spherical-cow's fill there) and the fixed-cost cube of 2.2 r̄;
#: the eighth field overrides the goals
PEER_CUBES = [
    ("peer cube 2.2 r (fixed cost)", 1, "weibull", (1, 1, 1), 2.2, (1, 1, 1), 0.1,
     dict(face_goal=0.8, body_goal=0.4, allow_partial=True)),
    ("peer cube 15 r", 1, "weibull", (1, 1, 1), 15, (1, 1, 1), 0.1,
     dict(face_goal=0.8, body_goal=0.420, allow_partial=True)),
    ("peer cube 30 r", 1, "weibull", (1, 1, 1), 30, (1, 1, 1), 0.1,
     dict(face_goal=0.8, body_goal=0.497, allow_partial=True)),
    ("peer cube 45 r", 1, "weibull", (1, 1, 1), 45, (1, 1, 1), 0.1,
     dict(face_goal=0.8, body_goal=0.533, allow_partial=True)),
]
CASES = CASES + PEER_CUBES


def worker():
    """Read case indices from stdin, pack them, answer one JSON line each."""
    import warnings

    import numpy as np
    import scipy.stats

    import porosim
    import porosim_3drsp
    warnings.simplefilter("ignore")
    laws = {"weibull": porosim.distribution(scipy.stats.weibull_min(3.55, scale=15.7e-6)),
            "gamma": porosim.distribution(scipy.stats.gamma(2.0, scale=7e-6))}

    def pack(k):
        label, method, lawname, factors, std, bricks, eps = CASES[k][:7]
        law = laws[lawname]
        unit = np.array(factors) * std * law.mean
        dom = porosim.domain("box", lengths=(unit * np.array(bricks)).tolist())
        goals = dict(face_goal=0.8, body_goal=0.55) if method == 1 else dict(face_goal=1.0, body_goal=0.9)
        goals.update(CASES[k][7] if len(CASES[k]) > 7 else {})
        packer = porosim.packer(f"3drsp-method{method}", contact=eps, parent=0.5, bricks=bricks,
                                **goals)
        c = time.process_time()
        p = packer.pack(dom, law, seed=0)
        cpu = time.process_time() - c
        digest = hashlib.sha1(p.positions.tobytes() + p.radii.tobytes()).hexdigest()[:12]
        return {"cpu": cpu, "n": int(p.info["unit_brick_spheres"]), "total": len(p), "sha": digest}

    for line in sys.stdin:
        k = int(line.split()[0])
        if k < 0:     # warm-up: every case asked for once
            for j in map(int, line.split()[1:]):
                pack(j)
            print(json.dumps({"3drsp": porosim_3drsp.__file__}), flush=True)
            continue
        print(json.dumps(pack(k)), flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    _old_new.add_arguments(ap, "plugins/3drsp/src", "3drsp_old_new.md")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--method", type=int, default=None, help="only this method's cases")
    ap.add_argument("--cases", choices=("paper", "peer", "all"), default="paper",
                    help="the paper's examples, the cubes of the spherical-cow table, or both")
    args = ap.parse_args(argv)
    if not (args.other_src or args.other_commit) and args.other == sys.executable:
        ap.error("give the other side: --other, --other-commit or --other-src")
    peer = {k for k, c in enumerate(CASES) if c in PEER_CUBES}
    wanted = {"paper": set(range(len(CASES))) - peer, "peer": peer, "all": set(range(len(CASES)))}[args.cases]
    cases = [k for k, c in enumerate(CASES) if args.method in (None, c[1]) and k in wanted]
    if args.cases == "peer" and args.out.name == "3drsp_old_new.md":
        args.out = args.out.with_name("3drsp_old_new_peer.md")
    with _old_new.other_side(args) as other_path:
        workers = {"old": _old_new.Worker(HERE, args.other, other_path),
                   "new": _old_new.Worker(HERE)}
        plugin = {tag: w.ask(" ".join(map(str, [-1] + cases)))["3drsp"]
                  for tag, w in workers.items()}
        print("workers use", plugin, flush=True)
        if plugin["old"] == plugin["new"]:
            raise SystemExit(f"both workers import the same 3drsp plugin ({plugin['new']}): "
                             "check --other, --other-src or --other-commit")
        res = {k: {"old": [], "new": []} for k in cases}
        for rep in range(args.repeats):
            for k in cases:
                for tag in _old_new.turns(rep):
                    res[k][tag].append(workers[tag].ask(k))
            print(f"repeat {rep + 1}/{args.repeats} done", flush=True)
        for w in workers.values():
            w.close()
    new_label = _old_new.this_label()
    lines = _old_new.header("3DRSP: CPU time against an older commit", "3drsp_old_new.py",
                            args.other_label)
    lines += [(f"The paper's examples (seed 0, `parent=0.5`, Method 1 goals 0.8 / 0.55, Method 2 1 / 0.9) "
               if args.cases != "peer" else
               "The cubes of the spherical-cow table (seed 0, `contact=0.1`, face goal 0.8, body goal "
               "spherical-cow's fill; 2.2 r̄: the fixed-cost pack, 9 spheres) ")
              + f"packed by commit {args.other_label} and by {new_label} (this checkout), each in its own "
              "warmed-up worker process, interleaved (old, new, new, old, ...), "
              f"{args.repeats} times each; median CPU time of the pack (`time.process_time`, one thread). "
              "\"same packing\": positions and radii identical bit for bit in both.", "",
              f"| example | method | N (unit brick) | total | CPU {args.other_label} (s) | CPU {new_label} (s) "
              "| new / old | same packing |",
              "|---|---|---|---|---|---|---|---|"]
    ratios = []
    for k in cases:
        label, method = CASES[k][:2]
        o, n = res[k]["old"], res[k]["new"]
        to = statistics.median(r["cpu"] for r in o)
        tn = statistics.median(r["cpu"] for r in n)
        same = len({r["sha"] for r in o + n}) == 1
        ratios.append(tn / to)
        lines.append(f"| {label} | {method} | {n[0]['n']} | {n[0]['total']} | {to:.3f} | {tn:.3f} | "
                     f"{tn / to:.2f} | {'yes' if same else 'no'} |")
    lines += ["", f"Geometric mean of new / old: {statistics.geometric_mean(ratios):.2f}.", ""]
    if any(len({r["sha"] for r in res[k]["old"] + res[k]["new"]}) > 1 for k in cases):
        lines += ["A \"no\" is a packing the commits in between changed on purpose (their log says "
                  "which: e.g. 18e16c0 orders an attempt's parents by a total order instead of a "
                  "quicksort whose order among tied keys depended on the cell list, which changes "
                  "every pack with faces or a volume; b87a098 made a Method 2 radius wider than a "
                  "period fit nowhere before any attempt); its times compare packs of about the same "
                  "size and the same statistics, not the same pack.", ""]
    _old_new.write_page(args.out, "\n".join(lines))


if __name__ == "__main__":
    _old_new.run(worker, main)

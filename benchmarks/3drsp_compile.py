"""Compile time of the 3drsp kernels: ``porosim_3drsp.warmup`` in a fresh process with an
empty numba cache (a user's first call on a fresh machine), then again in a second fresh
process with the cache it left (every later first call), per checkout.

Each run is a child process with ``NUMBA_CACHE_DIR`` pointed at its own temporary folder
(so every numba kernel it calls compiles, the core's too) and one thread. It listens to
numba's ``numba:compile`` events and reports, per 3drsp dispatcher, the time of its own
compilations with those of the kernels it compiled on the way taken out (exclusive time;
``numba:compile`` events nest), and the process CPU time of the whole warm-up
(``time.process_time``: compiling is single-threaded). With ``--other`` the checkouts are
measured in turn, ``--repeats`` times each, interleaved (this, others, others reversed,
this, ...); ``--other`` and ``--other-label`` may be given several times.

    .venv/bin/python benchmarks/3drsp_compile.py [--other ../old/.venv/bin/python \\
        --other-label 49218a4 ...] [--repeats 2] [--top 12]

Writes ``docs/benchmarks/3drsp_compile.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve()
PLUGIN = "porosim_3drsp"


def child():
    """Run the warm-up under a compile-event listener; print one JSON line."""
    import warnings

    from numba.core import event

    stack = []        # [start time, time of nested compilations] per open compile event
    own = {}          # qualname -> [exclusive seconds, compilations]

    class Listener(event.Listener):
        def on_start(self, ev):
            stack.append([time.process_time(), 0.0])

        def on_end(self, ev):
            t0, inner = stack.pop()
            dt = time.process_time() - t0
            if stack:
                stack[-1][1] += dt
            disp = ev.data["dispatcher"]
            name = f"{disp.py_func.__module__}.{disp.py_func.__qualname__}"
            rec = own.setdefault(name, [0.0, 0])
            rec[0] += dt - inner
            rec[1] += 1

    import porosim_3drsp.warmup as warmup
    c0, w0 = time.process_time(), time.perf_counter()
    with event.install_listener("numba:compile", Listener()), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        warmup.warmup()
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    print(json.dumps({"cpu": cpu, "wall": wall, "own": own, "where": warmup.__file__}), flush=True)


def run(python, cache):
    """One fresh child of ``python`` with numba's cache in ``cache``."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1")
    out = subprocess.run([python, str(HERE), "--child"], env=env, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure(python):
    """(cold run, warm run): the first with an empty cache, the second with its cache."""
    cache = Path(tempfile.mkdtemp(prefix="3drsp-compile-"))
    try:
        return run(python, cache), run(python, cache)
    finally:
        shutil.rmtree(cache, ignore_errors=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--other", action="append", default=[], help="python of another checkout's venv")
    ap.add_argument("--other-label", action="append", default=[],
                    help="its name in the table (a commit), one per --other")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--top", type=int, default=12, help="dispatchers listed (by exclusive time)")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "benchmarks" / "3drsp_compile.md")
    args = ap.parse_args(argv)
    label = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                           text=True).stdout.strip() or "this checkout"
    if subprocess.run(["git", "diff", "--quiet", "HEAD", "--", "porosim", "plugins"], cwd=ROOT).returncode:
        label += " + changes"
    if len(args.other_label) not in (0, len(args.other)):
        ap.error(f"--other-label given {len(args.other_label)} times: must be once per --other "
                 f"({len(args.other)}) or not at all")
    labels = args.other_label or [f"other {k + 1}" for k in range(len(args.other))]
    pythons = {label: sys.executable, **dict(zip(labels, args.other))}
    res = {k: [] for k in pythons}
    for rep in range(args.repeats):
        order = list(pythons) if rep % 2 == 0 else list(pythons)[::-1]
        for k in order:
            cold, warm = measure(pythons[k])
            res[k].append((cold, warm))
            print(f"{k}: cold {cold['cpu']:.1f} s CPU, cached {warm['cpu']:.2f} s ({cold['where']})",
                  flush=True)
    lines = ["# 3DRSP: compile time of the kernels", "",
             f"Generated by `benchmarks/3drsp_compile.py` on "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} ({platform.machine()}, "
             f"{os.cpu_count()} logical cores shared with other jobs, Python {platform.python_version()}, "
             f"{args.repeats} run(s) per checkout). Do not edit by hand: re-run the script.", "",
             "`porosim_3drsp.warmup` (what `porosim warm` runs for 3drsp: one Method 1 and two "
             "Method 2 packs of a small box) in a fresh process with an empty numba cache "
             "(`NUMBA_CACHE_DIR` a new folder: every kernel compiles, as on a fresh machine), then in "
             "a second fresh process with the cache the first one left. CPU time of the warm-up "
             "(`time.process_time`, median); \"3drsp kernels\": the compile time of the 3drsp "
             "dispatchers alone (numba's `numba:compile` events, nested compilations counted once; "
             "a helper declared `inline=\"always\"` is no dispatcher call: numba inlines its IR, and "
             "the time is its caller's).",
             "", "| checkout | first call, empty cache (s CPU) | of it 3drsp kernels (s) "
             "| compilations | cached (s CPU) |", "|---|---|---|---|---|"]
    for k, runs in res.items():
        cold = statistics.median(c["cpu"] for c, _ in runs)
        mine = statistics.median(sum(v[0] for n, v in c["own"].items() if n.startswith(PLUGIN))
                                 for c, _ in runs)
        ncomp = sum(v[1] for n, v in runs[0][0]["own"].items() if n.startswith(PLUGIN))
        warm = statistics.median(w["cpu"] for _, w in runs)
        lines.append(f"| {k} | {cold:.1f} | {mine:.1f} | {ncomp} | {warm:.2f} |")
    for k, runs in res.items():
        own = runs[0][0]["own"]
        top = sorted(((v[0], v[1], n) for n, v in own.items() if n.startswith(PLUGIN)), reverse=True)
        lines += ["", f"Slowest 3drsp dispatchers at {k} (first run; exclusive seconds, "
                  "compilations = type signatures):", "",
                  "| dispatcher | s | compilations |", "|---|---|---|"]
        lines += [f"| `{n[len(PLUGIN) + 1:]}` | {t:.1f} | {c} |" for t, c, n in top[:args.top]]
    lines.append("")
    text = "\n".join(lines)
    print(text)
    tmp = args.out.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(args.out)
    print("wrote", args.out)


if __name__ == "__main__":
    if "--child" in sys.argv:
        child()
    else:
        sys.exit(main())

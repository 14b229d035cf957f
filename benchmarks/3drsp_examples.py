"""3DRSP benchmark: the paper's examples side by side with its numbers, growth in N,
the spherical-cow peer, the epsilon/delta study and radius fidelity.

Black & Cheviakov, SoftwareX 2022 (3DRSP): Examples 1A, 1B, 1C, 2, 3A, 3B and the
Section 5.2 bed (Tables 1-3). Writes ``docs/benchmarks/3drsp.md`` and PNGs next to it.

    .venv/bin/python benchmarks/3drsp_examples.py            # everything (~10 min)
    .venv/bin/python benchmarks/3drsp_examples.py --quick    # small sizes, seconds
    .venv/bin/python benchmarks/3drsp_examples.py --only examples,scaling

The spherical-cow peer (Rust, crates.io) is built with cargo in the system's temporary
directory (``porosim-scow``) when cargo is on the PATH; it is never part of porosim's runtime.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.stats

import porosim

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "benchmarks"
WEIBULL = porosim.distribution(scipy.stats.weibull_min(3.55, scale=15.7e-6))
GAMMA = porosim.distribution(scipy.stats.gamma(2.0, scale=7e-6))
PAPER_HW = ("Matlab 2021a on a Dell workstation, two Xeon processors (32 logical), 128 GB "
            "(the paper: a 4-thread i7 laptop took 1.5-3x longer)")

# (label, method, law, brick side factors x std_length, std_length/rbar, bricks, eps,
#  face, body, paper minutes, paper N per unit brick, hemisphere radii / std_length)
EXAMPLES = [
    ("1A (Table 1)", 1, "weibull", (1, 1, 1), 15, (2, 2, 1), 0.2, 0.8, 0.55, 2, 412, None),
    ("1A, eps 0.1 (Table 1)", 1, "weibull", (1, 1, 1), 15, (2, 2, 1), 0.1, 0.8, 0.55, 6, 450, None),
    ("1B (Table 1)", 1, "weibull", (1, 1, 1), 30, (2, 2, 1), 0.1, 0.8, 0.55, 187, 3075, None),
    ("1B, eps 0.2 (Table 1)", 1, "weibull", (1, 1, 1), 30, (2, 2, 1), 0.2, 0.8, 0.55, 40, 2867, None),
    ("1C (32 bricks)", 1, "weibull", (1.2, 1.7, 1), 15, (4, 4, 2), 0.2, 0.8, 0.55, 10, None, None),
    ("1C (4 large bricks)", 1, "weibull", (1.2, 1.7, 1), 30, (2, 2, 1), 0.2, 0.8, 0.55, 160, None, None),
    ("2 (Table 2)", 2, "gamma", (1, 1, 1), 30, (2, 2, 1), 0.1, 1.0, 0.9, 14, 1757, None),
    ("2, eps 0.2 (Table 2)", 2, "gamma", (1, 1, 1), 30, (2, 2, 1), 0.2, 1.0, 0.9, 15, 1771, None),
    ("2, 15 r (Table 2)", 2, "gamma", (1, 1, 1), 15, (2, 2, 1), 0.1, 1.0, 0.9, 7 / 60, 160, None),
    ("2, 15 r, eps 0.2 (Table 2)", 2, "gamma", (1, 1, 1), 15, (2, 2, 1), 0.2, 1.0, 0.9, 11 / 60, 178, None),
    ("Method 2 Weibull 15 r (Table 3)", 2, "weibull", (1, 1, 1), 15, (2, 2, 1), 0.1, 1.0, 0.9, 4, 591, None),
    ("Method 2 Weibull 15 r, eps 0.2 (Table 3)", 2, "weibull", (1, 1, 1), 15, (2, 2, 1), 0.2, 1.0, 0.9, 4, 594, None),
    ("Method 2 Weibull 30 r (Table 3)", 2, "weibull", (1, 1, 1), 30, (2, 2, 1), 0.1, 1.0, 0.9, 32, 3332, None),
    ("Method 2 Weibull 30 r, eps 0.2 (Table 3)", 2, "weibull", (1, 1, 1), 30, (2, 2, 1), 0.2, 1.0, 0.9, 38, 3606, None),
    ("3A (hemispheres)", 1, "weibull", (1, 1, 1), 30, (1, 1, 1), 0.1, 0.4, 0.4, 49, None, (0.5, 0.5)),
    ("3B (hemispheres)", 1, "weibull", (1.3, 1, 1), 30, (1, 1, 1), 0.2, 0.4, 0.4, 41, None, (0.2, 0.4)),
    ("5.2 powder bed", 2, "weibull", (1, 1, 0.12), 30, (6, 6, 1), 0.1, 1.0, 0.9, 5, None, None),
]


def law_of(name):
    return WEIBULL if name == "weibull" else GAMMA


def run_example(ex, seed=0, correct_bias=False, scale=1.0):
    label, method, lawname, factors, std, bricks, eps, face, body, _, _, hemi = ex
    law = law_of(lawname)
    std_length = std * law.mean * scale
    unit = np.array(factors) * std_length
    if hemi is not None:
        dom = porosim.domain("hemisphere", lengths=unit.tolist(),
                             radii=[h * std_length for h in hemi])
    else:
        dom = porosim.domain("box", lengths=(unit * np.array(bricks)).tolist())
    packer = porosim.packer(f"3drsp-method{method}", face_goal=face, body_goal=body, contact=eps,
                            parent=0.5, bricks=bricks, correct_bias=correct_bias)
    p = packer.pack(dom, law, seed=seed)
    return p


def summary(p):
    info = p.info
    cov = list(info["face_coverage"].values())
    return {"n_unit": info["unit_brick_spheres"], "n_total": len(p),
            "fill": info["unit_brick_fraction"], "face": float(np.mean(cov)) if cov else float("nan"),
            "ks": info["radius_ks"], "time": info["wall_time"],
            "coord": float(p.coordination_numbers().mean()) if len(p) < 400_000 else float("nan")}


# --- sections ---------------------------------------------------------------------------
def section_examples(quick):
    rows = []
    for ex in EXAMPLES:
        scale = 0.5 if quick else 1.0
        if quick and ex[0].startswith("5.2"):
            ex = ex[:5] + ((2, 2, 1),) + ex[6:]   # the thin bed cannot be halved
            scale = 1.0
        p = run_example(ex, scale=scale)
        s = summary(p)
        s.update(label=ex[0], method=ex[1], law=ex[2], std=ex[4] * scale, bricks=ex[5], eps=ex[6],
                 paper_min=ex[9], paper_n=ex[10], factors=ex[3], hemi=ex[11])
        rows.append(s)
        print(f"{ex[0]:42s} N={s['n_unit']:6d} total={s['n_total']:7d} fill={s['fill']:.3f} "
              f"face={s['face']:.3f} t={s['time']:.2f}s (paper {ex[9]:.3g} min)", flush=True)
    return rows


def section_scaling(quick):
    sides = (10, 15, 20) if quick else (15, 20, 30, 40, 60, 80, 100)
    rows = []
    for method in (1, 2):
        for side in sides:
            law = WEIBULL
            L = side * law.mean
            box = porosim.domain("box", lengths=(L,) * 3)
            kw = dict(face_goal=0.8, body_goal=0.55, contact=0.1) if method == 1 else \
                dict(face_goal=1.0, body_goal=0.9, contact=0.1)
            p = porosim.packer(f"3drsp-method{method}", **kw).pack(box, law, seed=0)
            row = {"method": method, "side": side, "n": len(p), "time": p.info["wall_time"],
                   "fill": p.info["unit_brick_fraction"], "attempts": p.info["attempts"]}
            rows.append(row)
            print(f"scaling method {method} side {side:4d} r: N={len(p):7d} t={row['time']:.2f}s "
                  f"({row['n'] / row['time']:.0f} spheres/s)", flush=True)
    return rows


SCOW_MAIN = r'''
use rand_distr::Weibull;
use spherical_cow::shapes::Cuboid;
use std::time::Instant;
fn cpu_seconds() -> f64 {
    // CPU time of this process (s): the fair measure on a machine shared with other jobs
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut t) };
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let half: f64 = args[1].parse().unwrap();
    let scale: f64 = args[2].parse().unwrap();
    let shape: f64 = args[3].parse().unwrap();
    let boundary = Cuboid::new(half as f32, half as f32, half as f32).unwrap();
    let mut sizes = Weibull::new(scale, shape).unwrap();
    let c = cpu_seconds();
    let t = Instant::now();
    let spheres = spherical_cow::pack_spheres(&boundary, &mut sizes).unwrap();
    let dt = t.elapsed().as_secs_f64();
    let dc = cpu_seconds() - c;
    let vol: f64 = spheres.iter().map(|s| 4.0 / 3.0 * std::f64::consts::PI * (s.radius as f64).powi(3)).sum();
    let side = 2.0 * half;
    println!("{} {} {} {}", spheres.len(), dt, vol / (side * side * side), dc);
}
'''
SCOW_TOML = '''[package]
name = "scow-bench"
version = "0.1.0"
edition = "2021"
[dependencies]
spherical-cow = "=0.1.4"
rand = "0.8"
rand_distr = "0.4"
nalgebra = "0.24"
libc = "0.2"
[profile.release]
opt-level = 3
'''


def scow_binary():
    """The spherical-cow benchmark binary, (re)built with cargo when its source changed."""
    src = Path(tempfile.gettempdir()) / "porosim-scow"
    exe = src / "target" / "release" / "scow-bench"
    if shutil.which("cargo") is None:
        return exe if exe.exists() else None
    (src / "src").mkdir(parents=True, exist_ok=True)
    for path, text in ((src / "Cargo.toml", SCOW_TOML), (src / "src" / "main.rs", SCOW_MAIN)):
        if not path.exists() or path.read_text() != text:
            path.write_text(text)
    r = subprocess.run(["cargo", "build", "--release", "-q"], cwd=src, capture_output=True, text=True)
    return exe if r.returncode == 0 and exe.exists() else None


#: a spherical-cow run whose fill stays below this died early (its front emptied); when all
#: three runs of a size did, three more are made
SCOW_DIED = 0.3


#: runs of spherical-cow per cube (by half side in mean radii; its pack takes 0.01 s at
#: 7.5 and 26 s at 45) and seeds of ours: small cubes vary most from run to run
PEER_RUNS = {7.5: 9, 15: 7, 22.5: 5, 32: 3, 45: 3}


def _median_rate(runs):
    """Median, lowest and highest of N / CPU s over ``runs`` [(N, CPU s), ...]."""
    rates = sorted(n / c for n, c in runs if c > 0)
    return float(np.median(rates)), rates[0], rates[-1]


def section_peer(quick):
    """spherical-cow and 3drsp-method1 on the same cube with the same Weibull law.

    spherical-cow fills to saturation (its fill is what it reaches); it uses its own
    thread_rng and its front sometimes dies early, so each size runs ``PEER_RUNS`` times
    (three more when all stayed below a fill of ``SCOW_DIED``); the runs that did not die
    give its median rate and fill. 3drsp-method1 then runs to that fill (``body_goal``),
    which gives about the same N, with as many seeds (each the median of three calls),
    and also to saturation (``body_goal=1``)."""
    exe = scow_binary()
    halves = (6, 10) if quick else (7.5, 15, 22.5, 32, 45)
    lam = float(15.7e-6 / WEIBULL.mean)   # Weibull scale in mean radii
    rows = []
    for h in halves:
        row = {"side": 2 * h}
        L = 2 * h * WEIBULL.mean
        box = porosim.domain("box", lengths=(L,) * 3)
        goal = 0.55
        nruns = 2 if quick else PEER_RUNS.get(h, 3)
        if exe is not None:
            runs = []
            while len(runs) < nruns or (len(runs) < nruns + 3 and max(r[2] for r in runs) < SCOW_DIED):
                out = subprocess.run([str(exe), str(h), str(lam), "3.55"], capture_output=True,
                                     text=True, timeout=900)
                n, t, fill, c = out.stdout.split()
                runs.append((int(n), float(t), float(fill), float(c)))
            alive = [r for r in runs if r[2] >= SCOW_DIED] or runs
            n, t, fill, c = max(runs)
            med, low, high = _median_rate([(r[0], r[3]) for r in alive])
            row.update(scow_n=n, scow_time=t, scow_fill=fill, scow_cpu=c,
                       scow_runs=[r[0] for r in runs], scow_alive=len(alive),
                       scow_rate=med, scow_rate_low=low, scow_rate_high=high,
                       scow_fill_median=float(np.median([r[2] for r in alive])))
            goal = min(max(row["scow_fill_median"], 0.05), 0.58)
        pk = porosim.packer("3drsp-method1", face_goal=0.8, body_goal=goal, contact=0.1,
                            allow_partial=True)
        ours = []
        for seed in range(nruns):
            cpus = []
            for _ in range(3):      # the same pack three times: the median CPU time
                c0 = time.process_time()
                p = pk.pack(box, WEIBULL, seed=seed)
                cpus.append(time.process_time() - c0)
            ours.append((len(p), float(np.median(cpus)), p.info["unit_brick_fraction"]))
            if seed == 0:
                row.update(n=len(p), time=p.info["wall_time"], cpu=float(np.median(cpus)),
                           fill=p.info["unit_brick_fraction"])
        med, low, high = _median_rate([(n, c) for n, c, _ in ours])
        row.update(goal=goal, seeds=len(ours), rate=med, rate_low=low, rate_high=high,
                   n_median=float(np.median([o[0] for o in ours])),
                   cpu_median=float(np.median([o[1] for o in ours])))
        s = porosim.packer("3drsp-method1", face_goal=1.0, body_goal=1.0, contact=0.1,
                           allow_partial=True).pack(box, WEIBULL, seed=0)
        row.update(sat_n=len(s), sat_time=s.info["wall_time"], sat_fill=s.info["unit_brick_fraction"])
        rows.append(row)
        print("peer", row, flush=True)
    return {"rows": rows, "fixed": fixed_cost(), "breakdown": breakdown(halves[0])}, exe is not None


def breakdown(half, repeats=30):
    """Where the CPU time of a small pack goes: ``3drsp-method1`` on the first cube of the
    peer table (fill 0.38, about 300 spheres), each step timed by wrapping the function
    that runs it (``time.process_time``; the wrappers add a few microseconds per call),
    the mean over ``repeats`` packs after warm calls. Returns (total ms, [(step, ms)])."""
    import collections
    import porosim_3drsp._driver as D
    import porosim_3drsp._edges as E
    import porosim_3drsp._kernels as K
    import porosim_3drsp._stages as S
    import porosim_3drsp.packer as P
    acc = collections.defaultdict(float)
    steps = [(K, "_grow_call", "fill stages: numba kernel (faces, volume)"),
             (E, "_edges_call", "edge stage: numba kernel"),
             (D.Engine, "grow", "fill stages: kernel + Python around it"),
             (S, "_fill_edges", "edge stage: kernel + Python around it"),
             (P, "fill_method1", "all stages (corners, edges, faces, volume)"),
             (P, "radius_ks", "KS statistic of the radii (scipy cdf)"),
             (S.Draw, "refill", "drawing radii (blocks of 4096 uniforms, 1024 turned into radii first)"),
             (P, "reflect", "tiling (reflections)"),
             (P, "face_lists", "face lists"),
             (P, "check_inside", "Packing and its checks")]
    saved = []
    for mod, name, key in steps:
        f = getattr(mod, name)
        saved.append((mod, name, f))

        def timed(*a, _f=f, _key=key, **k):
            c = time.process_time()
            try:
                return _f(*a, **k)
            finally:
                acc[_key] += time.process_time() - c
        setattr(mod, name, timed)
    try:
        box = porosim.domain("box", lengths=(2 * half * WEIBULL.mean,) * 3)
        pk = porosim.packer("3drsp-method1", face_goal=0.8, body_goal=0.38, contact=0.1,
                            allow_partial=True)
        for _ in range(3):
            pk.pack(box, WEIBULL, seed=0)
        acc.clear()
        c0 = time.process_time()
        for _ in range(repeats):
            p = pk.pack(box, WEIBULL, seed=0)
        total = (time.process_time() - c0) / repeats
    finally:
        for mod, name, f in saved:
            setattr(mod, name, f)
    return {"n": len(p), "attempts": p.info["attempts"], "total": total * 1e3,
            "steps": [(key, acc[key] / repeats * 1e3) for _, _, key in steps]}


def fixed_cost(repeats=7):
    """The fixed per-call cost of ``3drsp-method1`` (CPU s): a pack of a cube of 2.2 r̄,
    which holds only its corner spheres (set-up, allocation, Python, the stage kernels'
    dispatch, the result's checks), the median of ``repeats`` after a warm call; and, in a
    fresh process, the first such call (loading the kernels from numba's disk cache)
    against the second."""
    box = porosim.domain("box", lengths=(2.2 * WEIBULL.mean,) * 3)
    pk = porosim.packer("3drsp-method1", face_goal=0.8, body_goal=0.4, contact=0.1, allow_partial=True)
    pk.pack(box, WEIBULL, seed=0)
    ts = []
    for _ in range(repeats):
        c0 = time.process_time()
        n = len(pk.pack(box, WEIBULL, seed=0))
        ts.append(time.process_time() - c0)
    code = ("import time, scipy.stats, porosim\n"
            "w = porosim.distribution(scipy.stats.weibull_min(3.55, scale=15.7e-6))\n"
            "box = porosim.domain('box', lengths=(2.2 * w.mean,) * 3)\n"
            "pk = porosim.packer('3drsp-method1', body_goal=0.4, allow_partial=True)\n"
            "out = []\n"
            "for _ in range(2):\n"
            "    c0 = time.process_time(); pk.pack(box, w, seed=0); out.append(time.process_time() - c0)\n"
            "print(*out)\n")
    first, second = map(float, subprocess.run([sys.executable, "-c", code], capture_output=True,
                                              text=True, check=True).stdout.split())
    attempts = pk.pack(box, WEIBULL, seed=0).info["attempts"]
    return {"n": n, "attempts": attempts, "cpu": float(np.median(ts)), "first_call": first,
            "second_call": second}


def section_study(quick):
    side = 15 if quick else 30
    L = side * WEIBULL.mean
    box = porosim.domain("box", lengths=(L,) * 3)
    rows = []
    for knob, values in (("contact", (0.0, 0.05, 0.1, 0.2, 0.4)), ("parent", (0.1, 0.25, 0.5, 0.75, 1.0))):
        for v in values:
            kw = dict(face_goal=0.8, body_goal=0.55, contact=0.1, parent=0.5)
            kw[knob] = v
            for method in (1, 2):
                if method == 2:
                    kw.update(face_goal=1.0, body_goal=0.9)
                p = porosim.packer(f"3drsp-method{method}", **kw).pack(box, WEIBULL, seed=0)
                s = summary(p)
                s.update(knob=knob, value=v, method=method)
                rows.append(s)
                print(f"study {knob}={v} method {method}: N={s['n_unit']} fill={s['fill']:.3f} "
                      f"coord={s['coord']:.2f} t={s['time']:.2f}", flush=True)
    return rows


def section_fidelity(quick):
    rows = []
    picks = [EXAMPLES[0], EXAMPLES[2], EXAMPLES[6], EXAMPLES[12]]
    hist = {}
    for ex in picks:
        for cb in (False, True):
            p = run_example(ex, correct_bias=cb, scale=0.5 if quick else 1.0)
            s = summary(p)
            s.update(label=ex[0], correct_bias=cb, discarded=p.info["radii_discarded"],
                     deferred=p.info["radii_deferred"], drawn=p.info["radii_drawn"])
            rows.append(s)
            hist[(ex[0], cb)] = (p.radii[:p.info["unit_brick_spheres"]], law_of(ex[2]))
            print(f"fidelity {ex[0]} correct_bias={cb}: KS={s['ks']:.3f} N={s['n_unit']} "
                  f"fill={s['fill']:.3f}", flush=True)
    return rows, hist


# --- plots and page -----------------------------------------------------------------------
def plot_hist(hist, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    labels = sorted({k[0] for k in hist}, key=lambda s: [e[0] for e in EXAMPLES].index(s))
    fig, axes = plt.subplots(1, len(labels), figsize=(4 * len(labels), 3.2))
    for ax, label in zip(np.atleast_1d(axes), labels):
        for cb, color in ((False, "C0"), (True, "C1")):
            radii, law = hist[(label, cb)]
            ax.hist(radii * 1e6, bins=30, density=True, alpha=0.5, color=color,
                    label="correct_bias" if cb else "paper rule")
        x = np.linspace(0, radii.max() * 1.1, 200)
        ax.plot(x * 1e6, law.pdf(x) / 1e6, "k", lw=2, label="law")
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("radius (um)")
    np.atleast_1d(axes)[0].set_ylabel("pdf (1/um)")
    np.atleast_1d(axes)[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_bricks(path, quick):
    """Example 1B as the paper's Figures 2-3: unit brick, the spheres on the x faces, the
    2x2x1 build seen from above, and the contact graph of the slab z = (0.6 +- 0.3) L."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ex = EXAMPLES[2]
    p = run_example(ex, scale=0.5 if quick else 1.0)
    n = p.info["unit_brick_spheres"]
    L = p.domain.lengths[2]
    um = 1e6
    fig = plt.figure(figsize=(13, 3.6))
    ax = fig.add_subplot(1, 4, 1, projection="3d")
    u = p[:n]
    ax.scatter(*(u.positions.T * um), s=(u.radii / u.radii.max() * 6) ** 2, c=u.positions[:, 2], cmap="viridis")
    ax.set_title("unit brick", fontsize=9)
    ax = fig.add_subplot(1, 4, 2, projection="3d")
    Lx = p.domain.lengths[0] / p.info["bricks"][0]
    tol = p.info["contact_tolerance"]
    x, r = p.positions[:n, 0], p.radii[:n]
    for face, col, m in (("xmin", "C0", x - r <= tol), ("xmax", "C3", Lx - x - r <= tol)):
        ax.scatter(*(p.positions[:n][m].T * um), s=(p.radii[:n][m] / p.radii.max() * 6) ** 2, c=col, label=face)
    ax.legend(fontsize=7)
    ax.set_title("unit brick: spheres on its x faces", fontsize=9)
    ax = fig.add_subplot(1, 4, 3)
    ax.scatter(p.positions[:, 0] * um, p.positions[:, 1] * um, s=1, c=p.arrays["brick"][:, 0] + 2 * p.arrays["brick"][:, 1], cmap="tab10")
    ax.set_aspect("equal")
    ax.set_title("2x2x1 build, top view (mirror bricks)", fontsize=9)
    ax = fig.add_subplot(1, 4, 4)
    slab = np.flatnonzero(np.abs(p.positions[:n, 2] - 0.6 * L) <= 0.3 * L)
    keep = set(slab.tolist())
    i, j, _ = p.contact_pairs()
    for a, b in zip(i, j):
        if a in keep and b in keep:
            ax.plot(p.positions[[a, b], 0] * um, p.positions[[a, b], 1] * um, "k-", lw=0.3)
    ax.scatter(p.positions[slab, 0] * um, p.positions[slab, 1] * um, s=2, c="C1")
    ax.set_aspect("equal")
    ax.set_title("contact graph, slab z = (0.6 +- 0.3) L", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_scaling(rows, peer, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for m, marker in ((1, "o"), (2, "s")):
        r = [x for x in rows if x["method"] == m]
        ax.loglog([x["n"] for x in r], [x["time"] for x in r], marker + "-", label=f"3drsp-method{m}")
    if peer and "scow_n" in peer[0]:
        ax.loglog([x["scow_n"] for x in peer], [x["scow_time"] for x in peer], "^--", label="spherical-cow")
        ax.loglog([x["n"] for x in peer], [x["time"] for x in peer], "v:", label="method1, same fill")
    ax.set_xlabel("spheres in the brick")
    ax.set_ylabel("wall time (s)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def slope(rows, method):
    r = [x for x in rows if x["method"] == method and x["n"] > 1000]
    if len(r) < 2:
        return float("nan")
    return float(np.polyfit(np.log([x["n"] for x in r]), np.log([x["time"] for x in r]), 1)[0])


def fmt(x, spec=".3g"):
    if x is None:
        return "–"
    if isinstance(x, float) and not np.isfinite(x):
        return "–"
    return format(x, spec)


def write_page(res, quick, cmd):
    lines = ["# 3DRSP benchmarks (`3drsp-method1`, `3drsp-method2`)", "",
             "Generated by `benchmarks/3drsp_examples.py`; do not edit by hand.", "",
             f"- Command: `{cmd}`" + (" (**quick mode: halved sizes, not the paper's**)" if quick else ""),
             f"- Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} logical "
             f"cores shared with other jobs, Python {platform.python_version()}, numpy {np.__version__}; "
             "one core used. Wall times on this shared machine move by 2-3x from run to run.",
             f"- Paper: {PAPER_HW}. Paper times are minutes, ours seconds.",
             f"- Date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}", ""]
    header = list(lines)
    if "examples" in res:
        lines += ["## The paper's examples", "",
                  "N is spheres in one unit brick (the paper's UnitBrickNSpheres), total the whole "
                  "domain. Fill is the unit brick's solid fraction (Method 2: spheres cut by the "
                  "periodic faces count once, whole). Face: mean covered fraction of the faces. KS: "
                  "Kolmogorov-Smirnov distance of the unit brick's radii from the law. Seed 0, "
                  "`parent=0.5`, defaults otherwise (`max_failures=10`).", "",
                  "| example | method | law | brick (r̄) | bricks | ε | paper N | N | total | fill | face | KS | paper time | time (s) | speed-up |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in res["examples"]:
            brick = "×".join(fmt(f * r["std"], ".3g") for f in r["factors"])
            if r["hemi"]:
                brick += f" − hemispheres {r['hemi'][0]}, {r['hemi'][1]}"
            paper_t = f"{r['paper_min']:.3g} min"
            speed = r["paper_min"] * 60 / r["time"]
            lines.append(f"| {r['label']} | {r['method']} | {r['law']} | {brick} | "
                         f"{'×'.join(map(str, r['bricks']))} | {r['eps']} | {fmt(r['paper_n'], 'd') if r['paper_n'] else '–'} | "
                         f"{r['n_unit']} | {r['n_total']} | {r['fill']:.3f} | {r['face']:.3f} | {r['ks']:.3f} | "
                         f"{paper_t} | {r['time']:.2f} | {speed:,.0f}× |")
        lines += ["", "Example 1B as the paper's Figures 2-3 (unit brick, spheres on the x faces, the "
                  "2×2×1 build from above, contact graph of a slab):", "",
                  "![Example 1B](3drsp_example1b.png)", ""]
    if "scaling" in res:
        rows = res["scaling"]
        lines += ["## Growth in N (one brick, Weibull radii)", "",
                  "Method 1: `face_goal=0.8, body_goal=0.55`; Method 2: `face_goal=1, body_goal=0.9` "
                  "(runs until no further sphere fits), `contact=0.1`, seed 0.", "",
                  "| method | side (r̄) | N | fill | attempts | time (s) | spheres/s |", "|---|---|---|---|---|---|---|"]
        for r in rows:
            lines.append(f"| {r['method']} | {r['side']} | {r['n']} | {r['fill']:.3f} | {r['attempts']} | "
                         f"{r['time']:.2f} | {r['n'] / r['time']:,.0f} |")
        lines += ["", f"Fitted growth (N > 1000): time ∝ N^{slope(rows, 1):.2f} (Method 1), "
                  f"N^{slope(rows, 2):.2f} (Method 2).", "",
                  "![time against N](3drsp_scaling.png)", ""]
    start = len(lines)
    if "peer" in res:
        peer, have = res["peer"]
        rows, fixed = peer["rows"], peer["fixed"]
        lines += ["## Side by side with spherical-cow 0.1.4", "",
                  "spherical-cow (Rust, crates.io; advancing front, tangent to three, volume only) fills a "
                  "cube to saturation with the same Weibull law (in mean radii). It seeds its own random "
                  "generator, so each cube ran several times (the runs column: 9 at the smallest cube, "
                  f"3 at the largest); its front sometimes dies early (a fill below {SCOW_DIED}: such runs "
                  "are left out of its median, and three more are made when all died). "
                  "`3drsp-method1` (ε 0.1, `face_goal=0.8`) then fills the same cube to spherical-cow's "
                  "median fill (`body_goal`), hence about the same N, with as many seeds (0, 1, ...), "
                  "and also to saturation (`face_goal=1, body_goal=1`, seed 0). Built with cargo (release) "
                  "in a temporary directory; benchmark only, never a porosim dependency."]
        if not have:
            lines += ["", "cargo or the crate was not available on this run: only our side is shown."]
        lines += ["", "Rates are spheres per second of CPU time, both one thread: spherical-cow's "
                  "from the process CPU clock read around `pack_spheres` in the Rust binary (no process "
                  "start), ours from `time.process_time` around `pack()` (everything: set-up, the stages, "
                  "tiling, face lists, checks, the Packing; per seed the median of three calls). Each "
                  "side's rate is the median over its runs, its lowest and highest in brackets. Rate "
                  "ratio = our median rate / spherical-cow's (target: ≥ 2 at every size); \"worst "
                  "pairing\" = our lowest rate / spherical-cow's highest. spherical-cow's wall time (its "
                  "own `Instant` timer, of its run with the most spheres) is given too: on a machine "
                  "shared with other jobs it includes waiting for a core, so a rate from it would "
                  "understate spherical-cow.", "",
                  "The column \"ratio, fixed cost apart\" divides our median N by our median CPU time "
                  "less the fixed cost per call (below: set-up, Python, the checks and the Packing, "
                  "measured on a cube that holds 9 spheres), i.e. the rate of the placement work alone; "
                  "spherical-cow's time has no such part to take off (its timer starts at "
                  "`pack_spheres`).", "",
                  "| cube side (r̄) | spherical-cow N (runs) | median fill | wall (s), most N | rate (1/s, CPU) | method1 N, same fill (seeds) | CPU (s), median | rate (1/s, CPU) | rate ratio (CPU) | worst pairing | ratio, fixed cost apart | method1 to saturation: N | fill | time (s) |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            if "rate" not in r:       # a row from before the seeds: one run each
                r = dict(r, rate=r["n"] / r["cpu"], rate_low=r["n"] / r["cpu"], rate_high=r["n"] / r["cpu"],
                         n_median=r["n"], cpu_median=r["cpu"], seeds=1)
            work = r["cpu_median"] - fixed["cpu"]
            ours_work = r["n_median"] / work if work > 0 else float("nan")
            nseeds = f"{r['n_median']:.0f} ({r['seeds']})"
            ours = f"{r['rate']:,.0f} ({r['rate_low']:,.0f}-{r['rate_high']:,.0f})"
            if "scow_n" in r:
                theirs = r.get("scow_rate", r["scow_n"] / r["scow_cpu"])
                t_low = r.get("scow_rate_low", theirs)
                t_high = r.get("scow_rate_high", theirs)
                sc = (f"{r['scow_n']} ({', '.join(map(str, r['scow_runs']))}) | "
                      f"{r.get('scow_fill_median', r['scow_fill']):.3f} | {r['scow_time']:.3f} | "
                      f"{theirs:,.0f} ({t_low:,.0f}-{t_high:,.0f})")
                speed = (f"**{r['rate'] / theirs:.2f}×** | {r['rate_low'] / t_high:.2f}× | "
                         f"{ours_work / theirs:.2f}×")
            else:
                sc, speed = "– | – | – | –", "– | – | –"
            lines.append(f"| {r['side']:g} | {sc} | {nseeds} | {r['cpu_median']:.4f} | {ours} | {speed} | "
                         f"{r['sat_n']} | {r['sat_fill']:.3f} | {r['sat_time']:.2f} |")
        bd = peer.get("breakdown")
        if bd:
            lines += ["", f"Where the CPU time of the smallest pack goes ({bd['n']} spheres, "
                      f"{bd['attempts']} placement attempts; {bd['total']:.2f} ms per pack, mean of 30, "
                      "each step timed by wrapping the function that runs it; nested rows are "
                      "parts of the rows below them):", "",
                      "| step | CPU (ms) | share |", "|---|---|---|"]
            for key, ms in bd["steps"]:
                lines.append(f"| {key} | {ms:.2f} | {ms / bd['total']:.0%} |")
            kern = sum(ms for key, ms in bd["steps"] if "numba kernel" in key)
            lines += ["", f"The two numba kernels (the placement attempts themselves) take "
                      f"{kern:.2f} ms, {kern / bd['total']:.0%} of the pack; everything else "
                      f"(Python, scipy, numpy, the kernels' dispatch) {bd['total'] - kern:.2f} ms."]
        lines += ["", f"Fixed cost per call (CPU, the same packer on a 2.2 r̄ cube that holds only "
                  f"{fixed['n']} spheres, after {fixed.get('attempts', '?')} placement attempts): "
                  f"{fixed['cpu'] * 1e3:.1f} ms, median of 7 warm "
                  f"calls. In a fresh process the first call took {fixed['first_call'] * 1e3:.0f} ms "
                  f"(loading the compiled kernels from numba's disk cache: first-call dispatch) and "
                  f"the second {fixed['second_call'] * 1e3:.1f} ms.", ""]
    # the peer table is its own page section (docs/benchmarks/3drsp_peer.md), so that
    # `--only peer` leaves the other tables as they are
    peer_lines, lines = lines[start:], lines[:start]
    if "study" in res:
        lines += ["## Accuracy and its cost: ε (contact) and δ (parent)", "",
                  "One 30 r̄ cube (Weibull), seed 0; the other knob at its default (ε 0.1, δ 0.5). "
                  "Coordination: mean contacts per sphere at the packing's own tolerance ε·r̄.", "",
                  "| knob | value | method | N | fill | coordination | KS | time (s) |", "|---|---|---|---|---|---|---|---|"]
        for r in res["study"]:
            lines.append(f"| {r['knob']} | {r['value']} | {r['method']} | {r['n_unit']} | {r['fill']:.3f} | "
                         f"{r['coord']:.2f} | {r['ks']:.3f} | {r['time']:.2f} |")
        lines += ["", "Here ε is only the contact tolerance (placements are exact tangencies): it "
                  "changes the contact graph (coordination), and through \"spheres in contact with a "
                  "face\" where the face goals stop, but hardly the spheres: count, fill and time barely "
                  "move with ε, unlike the paper's Tables 1-3 where it also steered its search. δ, the "
                  "parent range, changes which pockets are tried: larger δ, more candidates per attempt, "
                  "a denser Method 2 jam and a longer run.", ""]
    if "fidelity" in res:
        rows, _ = res["fidelity"]
        lines += ["## Radius fidelity: the paper's rule against `correct_bias=True`", "",
                  "The paper discards a radius that fits nowhere and draws another, which favours small "
                  "radii. `correct_bias=True` defers it and retries it first; a stage ends once "
                  "`max_deferred` (20) radii wait.", "",
                  "| example | correct_bias | N | fill | KS | radii drawn | discarded | left deferred | time (s) |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            lines.append(f"| {r['label']} | {r['correct_bias']} | {r['n_unit']} | {r['fill']:.3f} | {r['ks']:.3f} | "
                         f"{r['drawn']} | {r['discarded']} | {r['deferred']} | {r['time']:.2f} |")
        lines += ["", "![radius histograms against the law](3drsp_radii.png)", ""]
    if peer_lines:
        head = [line.replace("# 3DRSP benchmarks", "# 3DRSP against spherical-cow") for line in header]
        _write(OUT / "3drsp_peer.md", "\n".join(head + peer_lines) + "\n")
    if any(k != "peer" for k in res):
        _write(OUT / "3drsp.md", "\n".join(lines) + "\n")


def _write(path, text):
    """Write ``text`` to ``path`` atomically (a temporary file renamed over it)."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (a smoke run)")
    ap.add_argument("--only", default="examples,scaling,peer,study,fidelity")
    args = ap.parse_args(argv)
    quick = args.quick or os.environ.get("POROSIM_QUICK") == "1"
    wanted = args.only.split(",")
    OUT.mkdir(parents=True, exist_ok=True)
    # warm the JIT so the first example's time is not compile time
    porosim.packer("3drsp-method1").pack(porosim.domain("box", lengths=(6 * WEIBULL.mean,) * 3), WEIBULL, seed=0)
    porosim.packer("3drsp-method2").pack(porosim.domain("box", lengths=(6 * WEIBULL.mean,) * 3), WEIBULL, seed=0)
    res = {}
    if "examples" in wanted:
        res["examples"] = section_examples(quick)
    if "scaling" in wanted:
        res["scaling"] = section_scaling(quick)
    if "peer" in wanted:
        res["peer"] = section_peer(quick)
    if "study" in wanted:
        res["study"] = section_study(quick)
    if "fidelity" in wanted:
        res["fidelity"] = section_fidelity(quick)
        plot_hist(res["fidelity"][1], OUT / "3drsp_radii.png")
    if "examples" in wanted:
        plot_bricks(OUT / "3drsp_example1b.png", quick)
    if "scaling" in res:
        plot_scaling(res["scaling"], res.get("peer", ({"rows": []}, False))[0]["rows"],
                     OUT / "3drsp_scaling.png")
    cmd = "python benchmarks/3drsp_examples.py" + (" --quick" if quick else "") + \
        ("" if args.only == ap.get_default("only") else f" --only {args.only}")
    write_page(res, quick, cmd)
    dump = {k: (v[0] if isinstance(v, tuple) else v) for k, v in res.items()}
    if "peer" in dump:
        _write(OUT / "3drsp_peer.json", json.dumps(dump.pop("peer"), indent=1, default=str))
    if dump:
        _write(OUT / "3drsp.json", json.dumps(dump, indent=1, default=str))
    print("wrote", ", ".join(str(OUT / f) for f in (["3drsp.md"] if any(k != "peer" for k in res) else [])
                             + (["3drsp_peer.md"] if "peer" in res else [])))


if __name__ == "__main__":
    sys.exit(main())

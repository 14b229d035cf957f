"""Generate the fused stream-collide D3Q19 kernel for one grid size.

Why generate: with the array strides known only at run time LLVM sees 38 possibly
aliasing pointer streams and keeps the loop scalar (about a third of the memory-bandwidth
roof, measured on a 2-core machine; ``benchmarks/lbm_speed.py`` times the kernel against
that roof).  When the strides are literals and both lattices
live in one flat array at fixed literal offsets, LLVM proves the loads and stores cannot
overlap and the inner loop vectorises.  So a kernel is generated per padded grid shape,
written to a small module in a cache directory and compiled with ``cache=True``: the second
run of the same shape loads machine code from disk.

Layouts (flat, every lattice padded by one ghost layer on every face; the fluid mask that
switches the force off in solids is one more slot-array after the populations):

* two lattices ``f[lattice, q, z, y, x]`` (0 and 1): pull post-collision populations from
  the source lattice, collide, store in the destination (``step_ab``, ``step_ba``);
* AA in place ``f[q, z, y, x]``: ``aa_even`` reads the cell's own slots and stores them
  reversed (slot opp(q)); ``aa_odd`` reads the neighbours' reversed slots and stores into
  the neighbours (Bailey, Myre, Walsh, Lilja & Saar 2009, ICPP).

Populations are stored as deviations ``g = f - w`` (better float32 accuracy; Stokes flow
perturbs ``f`` by ~1e-5 of ``w``).  Each kernel has a ``_serial`` twin without prange and
an ``_f32`` twin whose constants are float32 (so float32 data is computed in float32).

Collision (per cell, in deviation form):
    rho = 1 + sum g,   j = sum c g + F/2          (Guo forcing, F = force * fluid mask)
    g_eq = w (drho + 3 c.j + nl (4.5 (c.j)^2 - 1.5 j^2) / rho)
    TRT: symmetric/antisymmetric parts relaxed with omega_plus / omega_minus, forcing
    S = w (3 c.F + nl (9 (c.u)(c.F) - 3 u.F)), its parts weighted by (1 - omega/2).
``nl = 0`` gives the linear (Stokes) equilibrium, ``nl = 1`` the usual quadratic one.
BGK is TRT with omega_plus == omega_minus.

Which cells: rows ``r = z * ny + y`` (interior coordinates) hold runs ``[x0[k], x1[k])`` of
padded x indices, ``k`` in ``row_ptr[r]:row_ptr[r + 1]``.  The dense kernel has one run
per row covering it all (an MPI slab splits them into edge and inner planes).  The
pore-only kernels, on a list of the fluid cells, are :mod:`porosim_lbm._pore_codegen`.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
from pathlib import Path

from .lattice import C, OPPOSITE, PAIRS, W

_VERSION = "6"  # bump when the generated source changes
_loaded: dict[tuple, object] = {}


def cache_dir() -> Path:
    """Directory holding generated kernel modules (``$POROSIM_LBM_CACHE`` overrides)."""
    env = os.environ.get("POROSIM_LBM_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "porosim_lbm"


def _u(offset: int) -> str:
    """A non-negative literal offset typed uint64 (no negative-index wrap check)."""
    assert offset >= 0
    return f"np.uint64({offset})"


#: Named constants of the cell code, emitted as typed module globals per precision: a bare
#: Python float literal is float64 in numba and would promote float32 arithmetic to float64.
_CONSTANTS = {"H": 0.5, "ONE": 1.0, "K15": 1.5, "K3": 3.0, "K45": 4.5, "K9": 9.0,
              "WR": float(W[0]), "WA": float(W[1]), "WE": float(W[7])}
_PRECISIONS = {"": "float64", "_f32": "float32"}


def _wname(q: int) -> str:
    return "WR" if q == 0 else ("WA" if abs(C[q]).sum() == 1 else "WE")


def _at(where, array: str = "f") -> str:
    """``f[...]`` of an int offset from ``i`` (a literal) or of an index expression (str)."""
    return f"{array}[{where}]" if isinstance(where, str) else f"{array}[i + {_u(where)}]"


def _cell_body(indent: str, load, store, p: str = "", array: str = "f") -> list[str]:
    """Straight-line code for one cell of ``array``; ``load(q)`` and ``store(q)`` say where
    population q is read and written: an int is a literal offset from the flat index
    ``i``, a str an index expression; ``p`` the suffix of the constants' precision."""
    L = []

    def a(line):
        for name in sorted(_CONSTANTS, key=len, reverse=True):
            line = line.replace("{" + name + "}", name + p)
        L.append(line)

    for q in range(19):
        a(f"g{q} = {_at(load(q), array)}")
    a("drho = " + " + ".join(f"g{q}" for q in range(19)))
    for d, name in enumerate("xyz"):
        plus = [f"g{q}" for q in range(19) if C[q, d] == 1]
        minus = [f"g{q}" for q in range(19) if C[q, d] == -1]
        a(f"F{name} = f{name} * m")
        a(f"j{name} = ({' + '.join(plus)}) - ({' + '.join(minus)}) + {{H}} * F{name}")
    a("rho = {ONE} + drho")
    a("ir = nl / rho")
    a("jj = {K15} * ir * (jx*jx + jy*jy + jz*jz)")
    a("uF = {K3} * ir * (jx*Fx + jy*Fy + jz*Fz)")
    a("cp = {ONE} - {H} * wp")
    a("cm = {ONE} - {H} * wm")
    # rest population
    a(f"{_at(store(0), array)} = g0 - wp * (g0 - {{WR}} * (drho - jj)) - cp * {{WR}} * uF")
    for q, qb in PAIRS:
        cx, cy, cz = C[q]
        w = "{" + _wname(q) + "}"

        def dot(vx, vy, vz):
            t = []
            for comp, v in zip((cx, cy, cz), (vx, vy, vz)):
                if comp == 1:
                    t.append(v)
                elif comp == -1:
                    t.append(f"-{v}")
            return "(" + " + ".join(t) + ")"

        a(f"cj = {dot('jx', 'jy', 'jz')}")
        a(f"cF = {dot('Fx', 'Fy', 'Fz')}")
        a(f"ep = {w} * (drho + {{K45}} * ir * cj * cj - jj)")
        a(f"em = {w} * {{K3}} * cj")
        a(f"sp = cp * {w} * ({{K9}} * ir * cj * cF - uF)")
        a(f"sm = cm * {w} * {{K3}} * cF")
        a(f"gp = {{H}} * (g{q} + g{qb})")
        a(f"gm = {{H}} * (g{q} - g{qb})")
        a("rp = wp * (gp - ep) - sp")
        a("rm = wm * (gm - em) - sm")
        a(f"{_at(store(q), array)} = g{q} - rp - rm")
        a(f"{_at(store(qb), array)} = g{qb} - rp + rm")
    return [indent + line for line in L]


def source(nx: int, ny: int, nz: int) -> str:
    """Python source of the kernel module for an interior grid (nx, ny, nz)."""
    SY = nx + 2
    SZ = (ny + 2) * SY
    NP = (nz + 2) * SZ
    lines = [
        f"# generated by porosim_lbm._codegen v{_VERSION} for interior grid {nx}x{ny}x{nz}",
        "import numba",
        "import numpy as np",
        "from numba import prange",
        f"NX = {nx}",
        f"NY = {ny}",
        f"NZ = {nz}",
        f"SY = {SY}",
        f"SZ = {SZ}",
        f"NP = {NP}",
    ]
    for p, dt in _PRECISIONS.items():
        lines += [f"{name}{p} = np.{dt}({value!r})" for name, value in _CONSTANTS.items()]
    lines.append("")
    def shift(q):
        return int(C[q, 0] + C[q, 1] * SY + C[q, 2] * SZ)

    variants = [
        # two lattices: pull from the source lattice, store in the destination
        ("step_ab", 38 * NP, lambda q: q * NP - shift(q), lambda q: 19 * NP + q * NP),
        ("step_ba", 38 * NP, lambda q: 19 * NP + q * NP - shift(q), lambda q: q * NP),
        # AA pattern, one lattice in place: the even step reads the cell's own slots and
        # writes them back reversed; the odd step reads the neighbours' reversed slots and
        # writes to the neighbours (Bailey et al. 2009)
        ("aa_even", 19 * NP, lambda q: q * NP, lambda q: int(OPPOSITE[q]) * NP),
        ("aa_odd", 19 * NP, lambda q: int(OPPOSITE[q]) * NP - shift(q),
         lambda q: q * NP + shift(q)),
    ]
    for (name, mask, load, store), p in ((v, p) for v in variants for p in _PRECISIONS):
        for parallel in (True, False):
            fname = name + p + ("" if parallel else "_serial")
            rng = "prange" if parallel else "range"
            lines += [
                f"@numba.njit(cache=True, parallel={parallel}, error_model='numpy', "
                "boundscheck=False, nogil=True)",
                f"def {fname}(f, row_ptr, x0, x1, fx, fy, fz, wp, wm, nl):",
                f"    for z in {rng}(NZ):",
                "        for y in range(NY):",
                "            r = z * NY + y",
                "            base = (z + 1) * SZ + (y + 1) * SY",
                "            for k in range(row_ptr[r], row_ptr[r + 1]):",
                "                for x in range(x0[k], x1[k]):",
                "                    i = np.uint64(base + x)",
                f"                    m = f[i + {_u(mask)}]",
            ]
            lines += _cell_body(" " * 20, load, store, p)
            lines.append("")
    return "\n".join(lines) + "\n"


def _import(name: str, text: str):
    """Write ``text`` as module ``name`` in the cache directory (atomically) and import it."""
    d = cache_dir()
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"{name}.py"
    if not path.exists() or path.read_text() != text:
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(text)
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(f"porosim_lbm_generated.{name}", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def kernel_module(nx: int, ny: int, nz: int):
    """Import (generating it first if needed) the kernel module for an interior grid."""
    key = (nx, ny, nz)
    if key not in _loaded:
        text = source(nx, ny, nz)
        digest = hashlib.sha1(text.encode()).hexdigest()[:10]
        _loaded[key] = _import(f"d3q19_{nx}x{ny}x{nz}_{digest}", text)
    return _loaded[key]

"""Generate the pore-only D3Q19 kernels (fluid-cell list; :mod:`porosim_lbm._pores`).

Layout: blocks of L consecutive fluid cells (L = ``LANES``), population q of the cells of
block b in one run, ``f[19 P b + q P + lane]`` with the run stride P = L + ``PAD`` (a
cache line more than L: with power-of-two strides a cell's 38 streams fall on one cache
set and alias at 4 KB, which measured twice as slow).  The strides are literals, so the
cell code (the dense kernel's straight-line code, :func:`porosim_lbm._codegen._cell_body`)
vectorises.  The neighbour table is blocked the same way, entry (q, c) at
``18 N b + (q - 1) N + lane`` (N = L + ``NBR_PAD``).  Work goes in chunks of ``CHUNK``
cells (one prange item).

AA pattern on the list (Bailey, Myre, Walsh, Lilja & Saar 2009, ICPP, in place; indirect
addressing as in Wittmann, Zeiser, Hager & Wellein 2013, Comput. Math. Appl. 65, 924):

* ``pore_even``: reads each cell's own slots q and stores them reversed (slot opp(q)),
  chunk by chunk in place;
* ``pore_odd``: per chunk, gathers population q of each cell from its table entry q into
  a chunk buffer, collides there (vectorised) and scatters population q back to the entry
  of opp(q).  The entry is slot opp(q) of the neighbour c - c_q when that is fluid, else
  slot q of c itself - half-way bounce-back is in the table, and a cell reads and writes
  the same 18 places, which no other cell touches (chunks run in parallel without races).

Interpolated bounce-back (Bouzidi, CLI) is done inside the kernels, on the chunk that is
in cache.  The dense kernel's incoming population of link (x, q), q pulled from the solid
x - c_q, i = opp(q) (:func:`porosim_lbm._kernels._apply_links`),
    f*_i(x) + b (f*_i(x + c_q) - f*_i(x)) + c (f*_q(x) - f*_i(x)),
is split in two: the step that computes x's post-collision values stores (``_store_fix``)
P = f*_i(x) + c (f*_q(x) - f*_i(x)) - b f*_i(x) where half-way bounce-back puts f*_i(x),
and the next step, which loads P as population q, adds b times its loaded population i,
which is f*_i(x + c_q) (``_load_fix``).  The set-up gives only three kinds of weights:
CLI (b = -c = alpha; kind 0: P = f*_i - alpha f*_q), Bouzidi below q = 1/2 (c = 0; kind 1)
and above (b = 0; kind 2).  Link k is ``lh[k]`` = q P + lane (the chunk-relative offset of
population q of its cell, in the lattice and in the odd step's buffer alike),
``lo[k]`` = opp(q) P + lane and its weight ``lw[k]``; a chunk's links come as segments
``ptr[ch, 0:5]``, one per kind, so each loop is branch-free.  In a one-cell gap a cell has
two kind-2 links (x, q) and (x, opp q) that read each other's slot: they form the last
segment, in adjacent pairs computed from the values before either is stored.
"""

from __future__ import annotations

import hashlib

from ._codegen import _CONSTANTS, _PRECISIONS, _VERSION, _cell_body, _import, _loaded
from .lattice import C, OPPOSITE

#: Cells per block of the layout, per precision: each population's run in a block is
#: 32 KB, long enough for the hardware prefetcher (1 KB runs were 1.3x slower).
LANES = {"float64": 4096, "float32": 8192}
#: Cells per chunk of work (one prange item; the odd step's buffer holds 19 x CHUNK).
CHUNK = 128
assert CHUNK & (CHUNK - 1) == 0 and LANES["float64"] % CHUNK == 0  # shifts, whole chunks
#: Run strides padded by one cache line (cells; see the module docstring).
PAD = {"float64": 8, "float32": 16}
NBR_PAD = 16


def stride(dtype: str) -> int:
    """Distance between population q and q + 1 of a cell (cells)."""
    return LANES[dtype] + PAD[dtype]


def nbr_stride(dtype: str) -> int:
    """Distance between the neighbour entries q and q + 1 of a cell."""
    return LANES[dtype] + NBR_PAD


def _load_fix(indent: str, X: str) -> list[str]:
    """Load-side link fix (kinds 0 and 1): population q += b * population i, both as
    loaded; ``X`` is the array expression taking a chunk-relative offset."""
    return [indent + x for x in (
        "for k in range(seg[0], seg[2]):",
        f"    {X.format('lh[k]')} += lw[k] * {X.format('lo[k]')}",
    )]


def _store_fix(indent: str, X: str, post_i: str, post_q: str) -> list[str]:
    """Store-side link fix: P from f*_i (at offset ``post_i``, where P goes) and f*_q (at
    ``post_q``), one loop per kind; a pair (kinds 3, 4) from the values before either is
    stored."""
    A, B = X.format(post_i), X.format(post_q)
    A1, B1 = A.replace("[k]", "[k + 1]"), B.replace("[k]", "[k + 1]")
    return [indent + x for x in (
        "for k in range(seg[0], seg[1]):",
        f"    {A} = {A} - lw[k] * {B}",
        "for k in range(seg[1], seg[2]):",
        f"    {A} = {A} - lw[k] * {A}",
        "for k in range(seg[2], seg[3]):",
        f"    v1 = {A}",
        f"    {A} = v1 + lw[k] * ({B} - v1)",
        "for k in range(seg[3], seg[4], 2):",
        f"    v1 = {A}",
        f"    v3 = {B}",
        f"    {A} = v1 + lw[k] * (v3 - v1)",
        f"    {A1} = v3 + lw[k + 1] * (v1 - v3)",
    )]


def _gather(dt: str) -> list[str]:
    """The odd step's gather of a chunk's populations into its buffer: the rest population
    from the cell's own slot, population q from its neighbour-table entry q."""
    L, LP, NP = LANES[dt], stride(dt), nbr_stride(dt)
    lines = [f"        buf = np.empty({18 * LP + CHUNK}, dtype=np.{dt})",
             f"        nb = (c0 // {L}) * {18 * NP} + c0 % {L}",
             "        for lane in range(cnt):",
             "            buf[lane] = f[base + lane]"]
    for q in range(1, 19):
        lines += ["        for lane in range(cnt):",
                  f"            buf[{q * LP} + lane] = f[nbr[nb + {(q - 1) * NP} + lane]]"]
    return lines


def _store_fix_ahead(indent: str) -> list[str]:
    """The even step's store-side fix applied to the odd step's gathered buffer instead of
    the lattice: the state between two ``steps`` calls is left without it, so reading ahead
    (``pore_ahead``) must see what the odd step would.  A wall link's population q was
    gathered from the cell's own slot q; its partner f*_q is the own slot ``lo[k]`` in the
    lattice (in the buffer that place holds the population gathered from the neighbour),
    except in a pair, where both are own slots already in the buffer."""
    A, B_own = "buf[lh[k]]", "f[ubase + lo[k]]"
    A1 = "buf[lh[k + 1]]"
    return [indent + x for x in (
        "for k in range(seg[0], seg[1]):",
        f"    {A} = {A} - lw[k] * {B_own}",
        "for k in range(seg[1], seg[2]):",
        f"    {A} = {A} - lw[k] * {A}",
        "for k in range(seg[2], seg[3]):",
        f"    v1 = {A}",
        f"    {A} = v1 + lw[k] * ({B_own} - v1)",
        "for k in range(seg[3], seg[4], 2):",
        f"    v1 = {A}",
        f"    v3 = {A1}",
        f"    {A} = v1 + lw[k] * (v3 - v1)",
        f"    {A1} = v3 + lw[k + 1] * (v1 - v3)",
    )]


def source() -> str:
    """Python source of the pore-only kernel module (grid independent)."""
    lines = [f"# generated by porosim_lbm._pore_codegen v{_VERSION}", "import numba",
             "import numpy as np", "from numba import prange"]
    for p, dt in _PRECISIONS.items():
        lines += [f"{name}{p} = np.{dt}({value!r})" for name, value in _CONSTANTS.items()]
    lines.append(f"OPP = np.array({[int(o) for o in OPPOSITE]}, dtype=np.int64)")
    lines.append("")
    for p, dt in _PRECISIONS.items():
        L, LP, NP = LANES[dt], stride(dt), nbr_stride(dt)
        S = CHUNK
        B = 19 * LP
        for parallel in (True, False):
            rng = "prange" if parallel else "range"
            suffix = p + ("" if parallel else "_serial")
            head = [f"@numba.njit(cache=True, parallel={parallel}, error_model='numpy', "
                    "boundscheck=False, nogil=True)"]
            start = ["    fx, fy, fz = rates.fx, rates.fy, rates.fz",
                     "    wp, wm, nl = rates.omega_plus, rates.omega_minus, rates.nonlinear",
                     "    ptr, lh, lo, lw = links.ptr, links.here, links.opposite, links.weight",
                     f"    m = ONE{p}",
                     f"    for ch in {rng}((n + {S - 1}) // {S}):",
                     f"        c0 = ch * {S}",
                     f"        cnt = min({S}, n - c0)",
                     f"        base = (c0 // {L}) * {B} + c0 % {L}",
                     "        seg = ptr[ch]",
                     "        ubase = np.uint64(base)"]
            # even: in place on the block's own slots
            lines += head + [f"def pore_even{suffix}(f, n, links, rates, fix):"] + start
            own = "f[ubase + {}]"  # unsigned: no negative-index wrap check
            buf = "buf[{}]"
            lines += _load_fix(" " * 8, own)
            lines += [f"        if cnt == {S}:", f"            for lane in range({S}):",
                      "                i = np.uint64(base + lane)"]
            body = _cell_body(" " * 16, lambda q: q * LP, lambda q: int(OPPOSITE[q]) * LP, p)
            lines += body
            lines += ["        else:", "            for lane in range(cnt):",
                      "                i = np.uint64(base + lane)"]
            lines += body
            lines += ["        if fix:"] + _store_fix(" " * 12, own, "lh[k]", "lo[k]") + [""]
            # the even step's store-side fix alone (on a state left without it)
            lines += head + [f"def pore_fix{suffix}(f, n, links):",
                             "    ptr, lh, lo, lw = links.ptr, links.here, links.opposite, "
                             "links.weight"] + start[4:]
            lines += _store_fix(" " * 8, own, "lh[k]", "lo[k]") + [""]
            # odd: gather into the block buffer, collide there, scatter
            lines += head + [f"def pore_odd{suffix}(f, nbr, n, links, rates):"] + start
            lines += _gather(dt)
            lines += _load_fix(" " * 8, buf)
            # a literal trip count for whole chunks: LLVM then proves that the slots of
            # one lane do not overlap another's, and vectorises
            body = _cell_body(" " * 16, lambda q: q * LP, lambda q: q * LP, p, array="buf")
            lines += [f"        if cnt == {S}:", f"            for lane in range({S}):",
                      "                i = np.uint64(lane)", *body,
                      "        else:", "            for lane in range(cnt):",
                      "                i = np.uint64(lane)", *body]
            lines += _store_fix(" " * 8, buf, "lo[k]", "lh[k]")
            lines += ["        for lane in range(cnt):",
                      "            f[base + lane] = buf[lane]"]
            for q in range(1, 19):
                lines += ["        for lane in range(cnt):",
                          f"            f[nbr[nb + {(int(OPPOSITE[q]) - 1) * NP} + lane]] = "
                          f"buf[{q * LP} + lane]"]
            if parallel:
                # (parallel only: it runs once per convergence check)
                # ahead: the moments of the populations the next odd step gathers, per chunk
                # sums (sum j_z, sum |u_z|, sum drho) and, when out has n columns, per cell
                lines += head + [f"def pore_ahead{suffix}(f, nbr, n, links, rates, sums, out):"]
                lines += start
                lines += _gather(dt)
                lines += _store_fix_ahead(" " * 8)
                lines += _load_fix(" " * 8, buf)
                lines += ["        s0 = 0.0", "        s1 = 0.0", "        s2 = 0.0",
                          "        for lane in range(cnt):",
                          "            drho = 0.0", "            jx = 0.5 * np.float64(fx)",
                          "            jy = 0.5 * np.float64(fy)", "            jz = 0.5 * np.float64(fz)"]
                for q in range(19):
                    lines.append(f"            g = np.float64(buf[{q * LP} + lane])")
                    lines.append("            drho += g")
                    for a, name in enumerate(("jx", "jy", "jz")):
                        cq = int(C[q, a])
                        if cq:
                            lines.append(f"            {name} {'+' if cq > 0 else '-'}= g")
                lines += ["            s0 += jz", "            s1 += abs(jz / (1.0 + drho))",
                          "            s2 += drho",
                          "            if out.shape[1] == n:",
                          "                out[0, c0 + lane] = drho",
                          "                out[1, c0 + lane] = jx",
                          "                out[2, c0 + lane] = jy",
                          "                out[3, c0 + lane] = jz",
                          "        sums[ch, 0] = s0", "        sums[ch, 1] = s1", "        sums[ch, 2] = s2"]
            lines.append("")
    return "\n".join(lines) + "\n"


def module():
    """Import (generating it first if needed) the pore-only kernel module."""
    if "pores" not in _loaded:
        text = source()
        digest = hashlib.sha1(text.encode()).hexdigest()[:10]
        _loaded["pores"] = _import(f"d3q19_pores_{digest}", text)
    return _loaded["pores"]

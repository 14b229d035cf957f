"""Issue 15 item 14: every numba kernel is cached on disk, every plugin with kernels has a
warm-up hook that ``porosim warm`` (run by ``make install``) calls, and compile time stays
out of the kernel timings (``info["kernel_time"]``, rates, MLUPS)."""

import ast
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numba
import numpy as np
import pytest
import tomllib

from porosim.cli import main
from porosim.jit import KernelClock, warm

ROOT = Path(__file__).resolve().parents[2]
SOURCES = [ROOT / "porosim", *sorted((ROOT / "plugins").glob("*/src"))]
JIT_NAMES = {"njit", "jit", "vectorize", "guvectorize", "stencil", "cfunc"}


def _jit_calls(tree):
    """(call node, name) of every numba compile decorator or call in a module."""
    for node in ast.walk(tree):
        targets = []
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            targets = node.decorator_list
        elif isinstance(node, ast.Call):
            targets = [node]
        for t in targets:
            f = t.func if isinstance(t, ast.Call) else t
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
            if name in JIT_NAMES:
                yield t, name


def _caches(call, module_dicts) -> bool:
    if not isinstance(call, ast.Call):
        return False  # a bare @njit: no cache
    for kw in call.keywords:
        if kw.arg == "cache":
            return isinstance(kw.value, ast.Constant) and kw.value.value is True
        if kw.arg is None and isinstance(kw.value, ast.Name):
            return module_dicts.get(kw.value.id, False)
    return False


def _module_dicts(tree) -> dict[str, bool]:
    """Module-level NAME = dict(cache=True, ...) records (passed as **NAME)."""
    out = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Call) and \
                getattr(node.value.func, "id", None) == "dict":
            ok = any(k.arg == "cache" and getattr(k.value, "value", None) is True
                     for k in node.value.keywords)
            for t in node.targets:
                if isinstance(t, ast.Name):
                    out[t.id] = ok
    return out


def test_every_numba_kernel_is_cached_on_disk():
    seen, uncached = 0, []
    for base in SOURCES:
        for path in base.rglob("*.py"):
            text = path.read_text()
            if "numba" not in text:
                continue
            tree = ast.parse(text)
            dicts = _module_dicts(tree)
            for call, name in _jit_calls(tree):
                if name in ("njit", "jit"):
                    seen += 1
                    if not _caches(call, dicts):
                        uncached.append(f"{path.relative_to(ROOT)}:{call.lineno}")
    assert seen > 20 and not uncached, uncached
    # generated LBM kernels: the template compiles with cache=True too
    codegen = (ROOT / "plugins/lbm/src/porosim_lbm/_codegen.py").read_text()
    assert re.search(r"@numba\.njit\(cache=True", codegen)


def test_every_plugin_with_kernels_declares_a_warmup_hook():
    for pyproject in sorted((ROOT / "plugins").glob("*/pyproject.toml")):
        src = pyproject.parent / "src"
        if not any("numba" in p.read_text() for p in src.rglob("*.py")):
            continue
        eps = tomllib.loads(pyproject.read_text())["project"]["entry-points"]
        assert "porosim.warmup" in eps, f"{pyproject.parent.name} has numba kernels but no warm-up hook"


def test_kernel_clock_takes_compile_time_out():
    @numba.njit  # deliberately not cached: it must compile here
    def total(x):
        s = 0.0
        for v in x:
            s += v * v
        return s

    clock = KernelClock().start()
    total(np.ones(10))
    clock.stop()
    assert clock.compile_time > 0.01 and clock.seconds < clock.wall_time - clock.compile_time + 1e-9
    with KernelClock() as again:
        total(np.ones(10))
    assert again.compile_time == 0.0 and again.seconds == again.wall_time


COLD = textwrap.dedent("""
    import json, porosim
    box = porosim.domain("box", lengths=(100e-6,) * 3)
    law = porosim.distribution("uniform", low=8e-6, high=12e-6)
    p = porosim.packer("rsa", volume_fraction=0.1).pack(box, law, seed=0)
    i = p.info
    print(json.dumps({k: i[k] for k in ("kernel_time", "rsa_time", "compile_time", "wall_time", "rate")}
                     | {"n": len(p)}))
""")


def test_rsa_kernel_time_and_rate_leave_a_cold_compile_out(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cold"))
    out = subprocess.run([sys.executable, "-c", COLD], capture_output=True, text=True, env=env,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    import json
    info = json.loads(out.stdout.strip().splitlines()[-1])
    assert info["compile_time"] > 1.0                       # it compiled, cold
    assert info["kernel_time"] < 0.2 * info["compile_time"]  # ... and that is not kernel time
    assert info["rsa_time"] < info["wall_time"] - 0.9 * info["compile_time"]
    assert info["rate"] == pytest.approx(info["n"] / info["rsa_time"])


def test_warm_runs_hooks_and_reports_unknown_names(capsys):
    lines = []
    times = warm(["porosim", "rsa", "nosuch"], out=lines.append)
    assert set(times) == {"porosim", "rsa"} and all(t >= 0 for t in times.values())
    assert any("no warm-up hook named 'nosuch'" in line and "rsa" in line for line in lines)
    assert main(["warm", "rsa"]) == 0
    assert re.search(r"porosim warm: rsa +\d+\.\d s", capsys.readouterr().out)


def test_first_compilation_in_a_pack_is_announced_once(capsys):
    """A packer whose kernel compiles on this call says so on stderr, once per process;
    kernels already compiled (or cached) say nothing, nor does ``porosim warm``."""
    import numba
    import numpy as np

    import porosim
    from porosim import jit

    @numba.njit(cache=False)
    def centre(n):                     # a new function: compiles on its first call
        return np.full((n, 3), 0.5)

    class Dot(porosim.Packer):
        name = "test-dot-compiles"

        def _pack(self, domain, radii, rng, progress):
            return porosim.Packing(centre(1), [0.1], domain)

    box = porosim.domain("box", lengths=(1, 1, 1))
    jit.CompileNotice.said.discard(Dot.name)
    Dot().pack(box, porosim.FixedRadius(0.1))
    err = capsys.readouterr().err
    assert err.count("test-dot-compiles is compiling its numba kernels") == 1
    Dot().pack(box, porosim.FixedRadius(0.1))
    assert "compiling" not in capsys.readouterr().err

    @numba.njit(cache=False)
    def other(n):
        return np.full((n, 3), 0.25)

    class Quiet(Dot):
        name = "test-quiet-compiles"

        def _pack(self, domain, radii, rng, progress):
            return porosim.Packing(other(1), [0.1], domain)

    jit.CompileNotice.quiet = True     # as inside porosim warm
    try:
        Quiet().pack(box, porosim.FixedRadius(0.1))
    finally:
        jit.CompileNotice.quiet = False
    assert "compiling" not in capsys.readouterr().err
    assert other.signatures            # it did compile

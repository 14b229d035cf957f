"""No numba kernel of a plugin takes more than a dozen positional arguments (issue 10, item 7):
state travels in named records, counted by ``benchmarks/kernel_arguments.py``."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

CEILING = 12
SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "kernel_arguments.py"


@pytest.fixture(scope="module")
def found():
    spec = importlib.util.spec_from_file_location("kernel_arguments", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.kernels()


def test_the_count_sees_the_kernels_of_every_compiling_plugin(found):
    names = {name for _, name in found}
    for kernel in ("porosim_rsa._kernels._rsa_run", "porosim_thermal._kernels._explicit_steps",
                   "porosim_3drsp._kernels._place", "porosim_grid_compact._kernels._compact_bed",
                   "porosim_lbm._kernels._fields"):
        assert kernel in names
    counts = dict((name, n) for n, name in found)
    assert counts["porosim_rsa._kernels._rsa_run"] == 7     # (state, sph, grid, box, bm, draws, lim)


def test_no_kernel_takes_more_than_a_dozen_positional_arguments(found):
    over = [(n, name) for n, name in found if n > CEILING]
    assert not over, f"kernels above {CEILING} positional arguments: {over}"

"""Every fenced ``python`` block in docs/ runs (issue 15 item 14).

The blocks of one page run in order in one namespace, in a fresh folder, after the
context the page's prose assumes (``CONTEXT``: the ``bed`` of the user guide, the
``packing`` of the thermal page, ...). Where a block is sized for a real study, ``SHRINK``
replaces its sizes by small ones; each replaced text must still be in the block, so a doc
that changes is noticed here. A block that needs an optional package missing here is
skipped, naming the package.
"""

from __future__ import annotations

import importlib.util
import re
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
FENCE = re.compile(r"^```python\n(.*?)^```", re.S | re.M)

BASE = """
import numpy as np, porosim
from porosim import units
box = porosim.domain("box", lengths=(0.4 * units.mm,) * 3)
cell = porosim.domain("box", lengths=(0.4 * units.mm,) * 3, periodic=True)
radii = porosim.distribution("uniform", low=20 * units.um, high=40 * units.um)
bed = porosim.packer("rsa", volume_fraction=0.2).pack(box, radii, seed=1)
bed.write("bed.nc")
"""
CONTEXT = {
    "plotting.md": BASE.replace("0.4 * units.mm", "1 * units.mm") + 'ds = porosim.Scene(bed, effects=["flow"], lbm={"resolution": 12}).run()\n',
    "plugins/thermal.md": BASE + "from porosim_thermal.beds import section52_bed\n"
                                 "packing = section52_bed(scale=0.1)\n",
    "plugins/grid-compact.md": 'import porosim\ncell = porosim.domain("box", lengths=(1.5e-3,) * 3, periodic=True)\n',
}
SHRINK = {   # page -> [(text in the doc, text run here)]
    "plugins/lbm.md": [('resolution=1024, fields_folder="/scratch/me/bed"', 'resolution=12'),
                       ('"/scratch/me/bed.pvti"', '"bed.pvti"')],
    "index.md": [('lengths=(1 * units.mm,) * 3)', 'lengths=(0.4 * units.mm,) * 3)'),
                 ('{"resolution": 64, "axis": "z"}', '{"resolution": 12, "axis": "z"}'),
                 ('[32, 48, 64, 96]}, reference={"resolution": 96}', '[8, 12]}, reference={"resolution": 12}')],
    "accuracy.md": [('[32, 48, 64, 96]', '[8, 12]'), ('{"resolution": 96}', '{"resolution": 12}')],
    "analysis.md": [("resolution=128", "resolution=32")],
    "image.md": [("resolution=128", "resolution=32")],
    "plugins/3drsp.md": [("L = 30 * weibull.mean", "L = 6 * weibull.mean")],
    "plugins/hemisphere.md": [("L = 30 * 14.14e-6", "L = 12 * 14.14e-6")],
    "plugins/grid-compact.md": [("(4.5 * units.mm,) * 3", "(1.5 * units.mm,) * 3"),
                                ("mean=2.25 * units.mm, std=0.5", "mean=0.75 * units.mm, std=0.2"),
                                ("low=0.05 * units.mm, high=0.15 * units.mm",
                                 "low=0.1 * units.mm, high=0.15 * units.mm")],
    "plugins/dense.md": [("(1 * units.mm,) * 3)", "(0.8 * units.mm,) * 3)"),
                         ("(1 * units.mm,) * 3, periodic", "(0.8 * units.mm,) * 3, periodic")],
    "plugins/rsa.md": [("(1 * units.mm,) * 3)", "(0.4 * units.mm,) * 3)")],
    "plugins/thermal.md": [("raster((1.27 * units.mm, 1.27 * units.mm), 0.5 * units.mm",
                            "raster((0.127 * units.mm, 0.127 * units.mm), 0.1 * units.mm"),
                           ("[2e-5, 1e-5, 5e-6, 2.5e-6]}", "[2e-5, 1e-5]}"),
                           ('reference={"dt": 2.5e-6}', 'reference={"dt": 1e-5}')],
}
AFTER = {   # page -> code run after its first block (what the prose tells the reader to do)
    "plugins.md": 'porosim.register("packers", "lattice", LatticePacker)\n',
}
NEEDS = {"pyvista": ("pv.", "render_", "pyvista"), "porespy": ("pore_size_distribution",
                                                              "tortuosity", "extract_network")}


def pages():
    for path in sorted(DOCS.rglob("*.md")):
        if FENCE.search(path.read_text()):
            yield path.relative_to(DOCS).as_posix()


def shrunk(page: str, blocks: list[str]) -> list[str]:
    out = []
    for block in blocks:
        for old, new in SHRINK.get(page, []):
            block = block.replace(old, new)
        out.append(block)
    joined = "".join(blocks)
    missing = [old for old, _ in SHRINK.get(page, []) if old not in joined]
    assert not missing, f"docs/{page} changed: SHRINK texts {missing} are no longer in it"
    return out


@pytest.mark.parametrize("page", list(pages()))
def test_page_snippets_run(page, tmp_path, monkeypatch):
    blocks = shrunk(page, FENCE.findall((DOCS / page).read_text()))
    for package, marks in NEEDS.items():
        if importlib.util.find_spec(package) is None and any(m in b for b in blocks for m in marks):
            pytest.skip(f"docs/{page} needs {package}, not installed here")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": f"docs_{page}"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exec(compile(CONTEXT.get(page, BASE if "bed" in "".join(blocks) else ""),
                     f"<context of docs/{page}>", "exec"), namespace)
        for k, block in enumerate(blocks):
            source = tmp_path / f"block{k}.py"   # a real file: numba's cache=True needs one
            source.write_text(block)
            exec(compile(block, str(source), "exec"), namespace)
            if k == 0 and page in AFTER:
                exec(AFTER[page], namespace)
    if page == "plugins.md":
        import porosim
        porosim.registry.unregister("packers", "lattice")

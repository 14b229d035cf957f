"""Plugin authors need nothing private: no file under plugins/, docs/ or tutorials/
imports or uses a private core name (``porosim._x``, ``porosim.<module>._x``, ``from
porosim.<module> import _x``), and plugins import only the modules of the plugin API."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
WALKED = ("plugins", "docs", "tutorials")
# what a plugin may import from the core (docs/plugins.md, "The public API")
PLUGIN_API = {"porosim", "porosim.validate", "porosim.errors", "porosim.units", "porosim.testing",
              "porosim.image", "porosim.analysis", "porosim.jit", "porosim.io"}

_DOTTED = re.compile(r"(?<![\w.])porosim((?:\.[A-Za-z_]\w*)+)")
_FENCE = re.compile(r"```(?:python|py)\n(.*?)```", re.S)


def _private(part: str) -> bool:
    return part.startswith("_") and not (part.startswith("__") and part.endswith("__"))


def violations(text: str, *, python: bool, plugin: bool = False) -> list[str]:
    """Private core names used in ``text`` (Python source, or Markdown whose python code
    blocks are parsed); with ``plugin``, also imports of core modules outside the API."""
    found = []
    for m in _DOTTED.finditer(text):       # attribute chains and dotted module paths
        parts = m.group(1).split(".")[1:]
        if any(_private(p) for p in parts):
            found.append("porosim" + m.group(1))
    sources = [text] if python else _FENCE.findall(text)
    for src in sources:
        try:
            tree = ast.parse(src)
        except SyntaxError:
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and (
                    node.module == "porosim" or node.module.startswith("porosim.")):
                found += [f"from {node.module} import {a.name}" for a in node.names
                          if _private(a.name)]
                if plugin and node.module not in PLUGIN_API:
                    found.append(f"from {node.module} import ... (not in the plugin API)")
            elif isinstance(node, ast.Import) and plugin:
                found += [f"import {a.name} (not in the plugin API)" for a in node.names
                          if a.name.startswith("porosim.") and a.name not in PLUGIN_API]
    return found


def walked_files() -> list[Path]:
    return sorted(p for d in WALKED for p in (REPO / d).rglob("*")
                  if p.suffix in (".py", ".md") and p.is_file())


def test_the_checker_finds_private_names():
    bad = ("import porosim._json\nfrom porosim._validate import check_bool\n"
           "from porosim.domains import _same\nx = porosim.io._load('f')\n"
           "from porosim.registry import load\n")
    got = violations(bad, python=True, plugin=True)
    assert "porosim._json" in got and "porosim._validate" in got and "porosim.io._load" in got
    assert "from porosim.domains import _same" in got
    assert any("porosim.registry" in g and "plugin API" in g for g in got)
    md = "text porosim.__version__ fine\n```python\nfrom porosim.config import _named\n```\n"
    assert violations(md, python=False) == ["from porosim.config import _named"]
    ok = "import porosim\nfrom porosim.validate import check_bool\nporosim.__version__\n"
    assert violations(ok, python=True, plugin=True) == []


def test_there_are_files_to_check():
    names = {p.name for p in walked_files()}
    assert {"plugins.md", "write_a_plugin.py", "custom_domain.py"} <= names


@pytest.mark.parametrize("path", walked_files(), ids=lambda p: str(p.relative_to(REPO)))
def test_no_private_core_name(path):
    plugin = path.suffix == ".py" and path.relative_to(REPO).parts[0] == "plugins"
    found = violations(path.read_text(), python=path.suffix == ".py", plugin=plugin)
    assert not found, f"{path.relative_to(REPO)} uses private core names: {found}"

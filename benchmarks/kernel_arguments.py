"""Count the positional arguments of every numba kernel of the plugins under ``plugins/``.

Imports each module of each plugin package (importing compiles nothing: numba compiles
on the first call), finds the numba dispatchers defined there and reports them, largest
first. ``tests/test_kernel_arguments.py`` holds the ceiling.

    python benchmarks/kernel_arguments.py [--top 10]
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import pkgutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def plugin_packages(root: Path = ROOT) -> list[str]:
    """Names of the top-level packages under ``plugins/<name>/src/``."""
    names = []
    for init in sorted(root.glob("plugins/*/src/*/__init__.py")):
        names.append(init.parent.name)
    return names


def kernels(packages: list[str] | None = None) -> list[tuple[int, str]]:
    """(positional argument count, ``module.function``) of every numba dispatcher."""
    from numba.core.dispatcher import Dispatcher

    found = []
    for pkg_name in plugin_packages() if packages is None else packages:
        pkg = importlib.import_module(pkg_name)
        modules = [pkg] + [importlib.import_module(m.name) for m in
                           pkgutil.walk_packages(pkg.__path__, pkg_name + ".")]
        for mod in modules:
            for name, obj in vars(mod).items():
                if not isinstance(obj, Dispatcher) or obj.py_func.__module__ != mod.__name__:
                    continue
                params = inspect.signature(obj.py_func).parameters.values()
                n = sum(p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) for p in params)
                found.append((n, f"{mod.__name__}.{name}"))
    return sorted(found, key=lambda t: (-t[0], t[1]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--top", type=int, default=10, help="how many kernels to list")
    args = ap.parse_args()
    found = kernels()
    print(f"{len(found)} numba kernels under plugins/; largest positional argument counts:")
    for n, name in found[:args.top]:
        print(f"{n:4d}  {name}")


if __name__ == "__main__":
    main()

"""Shared test set-up: hypothesis profiles, and the tutorials' annulus domain.

``ci`` (the default) has no deadline, for JIT warm-up, and is derandomized so that the suite
is reproducible run to run; ``thorough`` (``HYPOTHESIS_PROFILE=thorough``) draws ten times
as many random examples, for exploring.
"""

import ast
import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile("ci", deadline=None, max_examples=40, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("thorough", deadline=None, max_examples=400,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(scope="session")
def annulus_class():
    """The Annulus class of tutorials/custom_domain.py (its imports and class only, so the
    tutorial's script does not run)."""
    path = Path(__file__).resolve().parents[1] / "tutorials" / "custom_domain.py"
    tree = ast.parse(path.read_text())
    keep = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))
            or (isinstance(n, ast.ClassDef) and n.name == "Annulus")]
    ns: dict = {}
    exec(compile(ast.Module(keep, type_ignores=[]), str(path), "exec"), ns)
    return ns["Annulus"]

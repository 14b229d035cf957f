"""The porosim version (one place: the package, files and provenance read it here)."""

__version__ = "0.1.0"

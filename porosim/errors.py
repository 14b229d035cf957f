"""Exception classes of porosim.

Set-up errors (bad input, raised before anything runs) subclass :class:`ValueError`;
failures of a run subclass :class:`PorosimError`.
"""

from __future__ import annotations


class PorosimError(Exception):
    """Base class of every failure porosim raises while running."""


class ParameterError(ValueError):
    """Raised at construction when a parameter has a value outside its accepted range.

    The message names the parameter, the value given and what is allowed.
    """


class PluginError(PorosimError, LookupError):
    """Raised when a plugin name is unknown or a plugin fails to import."""


class UnknownNameError(ParameterError, PluginError, KeyError):
    """Raised for a plugin name that no installed distribution provides (bad input, so also
    a ValueError); the message lists the known names."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class PackingError(PorosimError):
    """Raised when a packer cannot reach what was asked (it says what it reached)."""


class ConvergenceError(PorosimError):
    """Raised when a solver diverges, produces NaN, or fails to converge when asked to."""


class OutputMissingError(PorosimError):
    """Raised by ``Solver.run`` when the Dataset a solver returns lacks an output that its
    ``effects`` table promises for a requested effect (as ASE's ``PropertyNotPresent``);
    the message names the solver and the missing outputs."""


class FileFormatError(PorosimError, ValueError):
    """Raised when a file is not a porosim file, is corrupted, or has an unknown format version."""


class WriteError(PorosimError, OSError):
    """Raised when a file cannot be written (disk full, file-size limit, permissions); the
    message names the path, and the file that was there is left unchanged."""


class SceneError(PorosimError, ValueError):
    """Raised when a scene asks for an effect no installed solver provides, or is malformed."""


class EffectWarning(UserWarning):
    """Issued when a requested effect cannot act on the packing (e.g. no contacts for
    ``conduction`` or ``bonding``, a beam that never reaches a sphere, a zero coefficient):
    the run is valid but that effect contributes nothing."""

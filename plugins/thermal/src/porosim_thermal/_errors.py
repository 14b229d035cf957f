"""porosim's error classes (with stand-ins so the kernels work on plain arrays without the core)."""

try:  # pragma: no cover - the core is normally installed
    from porosim.errors import ConvergenceError, ParameterError, PorosimError
except ImportError:  # pragma: no cover
    class PorosimError(Exception):
        """Base class of run failures."""

    class ParameterError(ValueError):
        """Bad input: names the parameter, its value and the accepted range."""

    class ConvergenceError(PorosimError):
        """A run diverged, produced NaN or did not converge."""



class EffectWarning(UserWarning):
    """Issued when a requested effect cannot act on the packing (no contacts for
    ``conduction`` or ``bonding``, a beam that never reaches a sphere, a zero coefficient):
    the run is valid but that effect contributes nothing."""


__all__ = ["ParameterError", "ConvergenceError", "PorosimError", "EffectWarning"]

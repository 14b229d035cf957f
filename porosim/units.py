"""Unit constants in the style of ``ase.units``: porosim works in SI base units.

Multiply to enter a value, divide to read one::

    >>> from porosim import units
    >>> r = 14.14 * units.um     # metres
    >>> r / units.um
    14.14
"""

# length (metre)
m = 1.0
cm = 1e-2
mm = 1e-3
um = 1e-6
micron = um
nm = 1e-9
# time (second)
s = 1.0
ms = 1e-3
us = 1e-6
ns = 1e-9
minute = 60.0
# mass (kilogram)
kg = 1.0
g = 1e-3
mg = 1e-6
# temperature (kelvin), power, energy, pressure, viscosity
K = 1.0
W = 1.0
J = 1.0
Pa = 1.0
kPa = 1e3
bar = 1e5
Pa_s = 1.0
mPa_s = 1e-3
# permeability
darcy = 9.869233e-13  # m2
millidarcy = darcy * 1e-3

DIMENSIONS = {
    "length": ("m", "cm", "mm", "um", "micron", "nm"),
    "time": ("s", "ms", "us", "ns", "minute"),
    "mass": ("kg", "g", "mg"),
    "temperature": ("K",),
    "power": ("W",),
    "energy": ("J",),
    "pressure": ("Pa", "kPa", "bar"),
    "viscosity": ("Pa_s", "mPa_s"),
    "permeability": ("darcy", "millidarcy"),
}
"""The unit names of each dimension, as written in scene files (``"20 um"``; the micro
sign ``µ`` or the Greek ``μ`` may stand for ``u``: ``"20 µm"``)."""


def dimension_of(unit: str) -> str | None:
    """The dimension (a key of :data:`DIMENSIONS`) of a unit name, or None if unknown."""
    for dim, names in DIMENSIONS.items():
        if unit in names:
            return dim
    return None


__all__ = [name for name in dir() if not name.startswith("_")]

"""Reference curves of hard-sphere fluids to check packings against.

:func:`percus_yevick_g` is the pair correlation g(r) of equal hard spheres in the
Percus–Yevick closure, from its analytic direct correlation function (Wertheim 1963,
Phys. Rev. Lett. 10, 321; Thiele 1963, J. Chem. Phys. 39, 474):

    c(x) = -l1 - 6 phi l2 x - (phi / 2) l1 x^3   (x = r / d < 1),  c = 0 beyond,
    l1 = (1 + 2 phi)^2 / (1 - phi)^4,  l2 = -(1 + phi / 2)^2 / (1 - phi)^4,

and the Ornstein–Zernike relation, inverted numerically for the continuous indirect part
gamma = h - c (its transform ``rho c^2 / (1 - rho c)`` decays as k^-4). The contact value
is then ``(1 + phi / 2) / (1 - phi)^2`` (checked in the tests).
"""

from __future__ import annotations

import math

import numpy as np

from .validate import check_fraction, check_positive


def _c_hat(k: np.ndarray, phi: float) -> np.ndarray:
    """Fourier transform of c(x) (units d^3) at wave numbers k (units 1/d), by quadrature."""
    l1 = (1 + 2 * phi) ** 2 / (1 - phi) ** 4
    l2 = -((1 + phi / 2) ** 2) / (1 - phi) ** 4
    x, w = np.polynomial.legendre.leggauss(96)
    x = 0.5 * (x + 1)
    w = 0.5 * w
    c = -l1 - 6 * phi * l2 * x - 0.5 * phi * l1 * x**3
    out = np.empty_like(k)
    for start in range(0, len(k), 4096):
        kk = k[start:start + 4096, None]
        out[start:start + 4096] = 4 * math.pi * np.sum(w * c * x**2 * np.sinc(kk * x / math.pi), axis=1)
    return out


def percus_yevick_g(r, diameter: float, volume_fraction: float) -> np.ndarray:
    """g(r) of equal hard spheres of ``diameter`` (m) at ``volume_fraction`` (0 to 0.5),
    at centre distances ``r`` (m): 0 inside contact, the PY curve beyond."""
    d = check_positive("diameter", diameter)
    phi = check_fraction("volume_fraction", volume_fraction, low=0.0, high=0.5)
    x = np.atleast_1d(np.asarray(r, dtype=float)) / d
    rho = 6 * phi / math.pi  # number density, units d^-3
    dk = 0.02
    k = np.arange(1, 250_000) * dk  # up to k d = 5000
    ch = _c_hat(k, phi)
    gamma_hat = rho * ch**2 / (1 - rho * ch)
    out = np.zeros_like(x)
    for m, xm in enumerate(x):
        if xm < 1:
            continue
        gamma = np.sum(gamma_hat * k * np.sin(k * xm)) * dk / (2 * math.pi**2 * xm)
        out[m] = 1.0 + gamma
    return out.reshape(np.shape(r)) if np.ndim(r) else out[0]

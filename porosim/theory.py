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


def _moments(k: np.ndarray, n_max: int) -> list[np.ndarray]:
    """``I_n(k) = int_0^1 x^n sin(k x) dx`` for n = 0..n_max by the exact recurrence
    (integration by parts; stable for k >= 1)."""
    s, c = np.sin(k), np.cos(k)
    sin_m = [(1 - c) / k]
    cos_m = [s / k]
    for n in range(1, n_max + 1):
        sin_m.append(-c / k + n / k * cos_m[n - 1])
        cos_m.append(s / k - n / k * sin_m[n - 1])
    return sin_m


def _c_hat(k: np.ndarray, phi: float) -> np.ndarray:
    """Fourier transform ``4 pi int c(x) x^2 sin(kx)/(kx) dx`` of c (units d^3) at wave
    numbers k (units 1/d): exact moments for k >= 1, Gauss-Legendre below."""
    l1 = (1 + 2 * phi) ** 2 / (1 - phi) ** 4
    l2 = -((1 + phi / 2) ** 2) / (1 - phi) ** 4
    a, b, d = -l1, -6 * phi * l2, -0.5 * phi * l1
    out = np.empty_like(k)
    big = k >= 1
    kb = k[big]
    m = _moments(kb, 4)
    out[big] = 4 * np.pi / kb * (a * m[1] + b * m[2] + d * m[4])
    x, w = np.polynomial.legendre.leggauss(64)
    x, w = 0.5 * (x + 1), 0.5 * w
    c = a + b * x + d * x**3
    ks = k[~big, None]
    out[~big] = 4 * np.pi * np.sum(w * c * x**2 * np.sinc(ks * x / np.pi), axis=1)
    return out


def percus_yevick_g(r, diameter: float, volume_fraction: float) -> np.ndarray:
    """g(r) of equal hard spheres of ``diameter`` (m) at ``volume_fraction`` (0 to 0.5),
    at centre distances ``r`` (m): 0 inside contact, the PY curve beyond."""
    d = check_positive("diameter", diameter)
    phi = check_fraction("volume_fraction", volume_fraction, low=0.0, high=0.5)
    x = np.asarray(r, dtype=float).ravel() / d
    rho = 6 * phi / math.pi  # number density, units d^-3
    dk = 0.05  # aliasing period 2 pi / dk = 125 d, far beyond any r asked for
    k = np.arange(1, 100_000) * dk  # up to k d = 5000: the tail of k gamma_hat falls as k^-3
    ch = _c_hat(k, phi)
    gamma_hat = rho * ch**2 / (1 - rho * ch)
    out = np.zeros_like(x)
    kg = gamma_hat * k * dk / (2 * math.pi**2)
    for m, xm in enumerate(x):
        if xm >= 1:
            out[m] = 1.0 + float(kg @ np.sin(k * xm)) / xm
    return out.reshape(np.shape(r)) if np.ndim(r) else float(out[0])

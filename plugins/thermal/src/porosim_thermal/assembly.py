"""Assembly of the lumped thermal network on scipy.sparse, and its explicit step limits.

The network: sphere i has heat capacity C_i = m_i c_p, exchanges k_b,i (T_R - T_i) with the
gas and k_ij (T_j - T_i) with each sphere j it touches. In matrix form
C dT/dt = -A T + b + s(t) with A = L + diag(k_b), L the weighted graph Laplacian.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from porosim.errors import ParameterError


__all__ = ["Network", "laplacian", "explicit_limits"]


def _sym_csr(n, i, j, w):
    """Symmetric CSR (both directions) of weights ``w`` on pairs (i, j), sorted indices."""
    i = np.asarray(i, np.int64)
    j = np.asarray(j, np.int64)
    w = np.asarray(w, float)
    rows = np.concatenate([i, j])
    cols = np.concatenate([j, i])
    vals = np.concatenate([w, w])
    pid = np.concatenate([np.arange(len(i)), np.arange(len(i))])
    order = np.lexsort((cols, rows))
    rows, cols, vals, pid = rows[order], cols[order], vals[order], pid[order]
    indptr = np.zeros(n + 1, np.int64)
    np.add.at(indptr, rows + 1, 1)
    indptr = np.cumsum(indptr)
    return indptr, cols.astype(np.int64), vals, pid.astype(np.int64)


def laplacian(n: int, i, j, k) -> sp.csr_matrix:
    """Weighted graph Laplacian L (n x n): L_ii = sum_j k_ij, L_ij = -k_ij."""
    i = np.asarray(i, np.int64)
    j = np.asarray(j, np.int64)
    k = np.asarray(k, float)
    W = sp.coo_matrix((np.concatenate([k, k]), (np.concatenate([i, j]), np.concatenate([j, i]))),
                      shape=(n, n)).tocsr()
    deg = np.asarray(W.sum(axis=1)).ravel()
    return (sp.diags(deg) - W).tocsr()


@dataclass
class Network:
    """The assembled linear network on plain arrays.

    Parameters
    ----------
    C : (N,) heat capacities (J/K); kb : (N,) gas conductances (W/K);
    i, j, k : contact pairs and their conductances (W/K), each pair once;
    free : (N,) bool, spheres whose temperature evolves; T_R : ambient (K).
    """

    C: np.ndarray
    kb: np.ndarray
    i: np.ndarray
    j: np.ndarray
    k: np.ndarray
    free: np.ndarray
    T_R: float
    indptr: np.ndarray = field(init=False)
    indices: np.ndarray = field(init=False)
    kdata: np.ndarray = field(init=False)
    entry_pair: np.ndarray = field(init=False)

    def __post_init__(self):
        self.C = np.ascontiguousarray(self.C, float)
        n = len(self.C)
        self.kb = np.ascontiguousarray(np.broadcast_to(np.asarray(self.kb, float), (n,)))
        self.i = np.asarray(self.i, np.int64).reshape(-1)
        self.j = np.asarray(self.j, np.int64).reshape(-1)
        self.k = np.ascontiguousarray(np.broadcast_to(np.asarray(self.k, float), self.i.shape))
        self.free = np.ascontiguousarray(np.broadcast_to(np.asarray(self.free, bool), (n,)))
        if not (np.all(np.isfinite(self.C)) and np.all(self.C > 0)):
            raise ParameterError("heat capacities are invalid: must be finite and > 0")
        if np.any(self.kb < 0) or np.any(self.k < 0) or not np.all(np.isfinite(self.k)):
            raise ParameterError("conductances are invalid: must be finite and >= 0")
        if len(self.i) and (self.i.min() < 0 or self.j.min() < 0 or max(self.i.max(), self.j.max()) >= n):
            raise ParameterError("contact pairs are invalid: indices out of range")
        if np.any(self.i == self.j):
            raise ParameterError("contact pairs are invalid: a sphere cannot touch itself")
        self.indptr, self.indices, self.kdata, self.entry_pair = _sym_csr(n, self.i, self.j, self.k)

    @property
    def n(self) -> int:
        return len(self.C)

    def matrix(self) -> sp.csr_matrix:
        """A = L + diag(k_b) on all spheres."""
        return (laplacian(self.n, self.i, self.j, self.k) + sp.diags(self.kb)).tocsr()

    def reduced(self, T):
        """Free-sphere system: A_FF, the constant load b_F, and the fixed-coupling g, c0.

        b_F = k_b T_R + sum_{j fixed} k_ij T_j; the energy rate into the fixed spheres is
        g . T_F - c0 with g_i = sum_{j fixed} k_ij, c0 = sum k_ij T_j over free-fixed pairs.
        """
        A = self.matrix()
        F = np.flatnonzero(self.free)
        D = np.flatnonzero(~self.free)
        A_FF = A[F][:, F].tocsr()
        b = self.kb[F] * self.T_R
        g = np.zeros(self.n)
        c0 = 0.0
        if len(D):
            A_FD = A[F][:, D]
            TD = np.asarray(T, float)[D]
            b = b - A_FD @ TD
            g[F] = -np.asarray(A_FD.sum(axis=1)).ravel()
            c0 = float(-(A_FD @ TD).sum())
        return A_FF, b, g, c0, F

    def explicit_limits(self):
        """(stability limit 2/lambda_max, monotone limit min C_i/A_ii) in seconds; see :func:`explicit_limits`."""
        if getattr(self, "_limits", None) is None:
            A_FF, _, _, _, F = self.reduced(np.full(self.n, self.T_R))
            self._limits = explicit_limits(A_FF, self.C[F])
        return self._limits


def explicit_limits(A: sp.spmatrix, C: np.ndarray):
    """Largest forward-Euler steps for C dT/dt = -A T + ...

    Returns ``(stability, monotone, argmin)``: ``stability = 2 / lambda_max(C^-1 A)`` (the
    step above which errors grow), ``monotone = min_i C_i / A_ii`` (the step up to which every
    update is a convex combination, so the maximum principle holds; always <= stability, since
    by Gershgorin lambda_max <= 2 max A_ii / C_i), and the sphere that sets the monotone limit.
    Infinite when A = 0.
    """
    C = np.asarray(C, float)
    d = np.asarray(A.diagonal(), float)
    if len(C) == 0 or not np.any(d > 0):
        return np.inf, np.inf, -1
    rate = d / C
    arg = int(np.argmax(rate))
    monotone = 1.0 / rate[arg]
    s = 1.0 / np.sqrt(C)
    S = sp.diags(s) @ A @ sp.diags(s)
    lam = None
    n = S.shape[0]
    if n <= 400:
        lam = float(np.linalg.eigvalsh(S.toarray())[-1])
    else:
        try:
            from scipy.sparse.linalg import eigsh
            v0 = np.ones(n)
            lam = float(eigsh(S.tocsr(), k=1, which="LA", tol=1e-6, v0=v0,
                              maxiter=5000, return_eigenvectors=False)[0])
            lam *= 1.0 + 1e-5  # Lanczos approaches lambda_max from below
        except Exception:  # pragma: no cover - fall back to the Gershgorin bound
            lam = None
    if lam is None or not np.isfinite(lam) or lam <= 0:
        lam = 2.0 * rate[arg]
    stability = max(2.0 / lam, monotone)
    return stability, monotone, arg

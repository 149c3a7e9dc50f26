"""Whitened FISTA of `core.qp` compiled with numba, one instance at a time, for `core.qp.resists`.

The numpy phase of `core.qp` steps every open instance of a batch together and stops the whole
phase once a chunk of iterations settles too few of them; here each instance runs on its own until
its verdict is certified (`core.qp.resists`'s test: upper + MARGIN < ε or lower − MARGIN ≥ ε) or
`max_iter` iterations are spent, and leaves its best point and bounds for the active-set phase.
Same method otherwise (module docstring of `core.qp`, steps 2 and 3): normalised instances,
P = chol(AAᵀ + δI)⁻¹, projected gradient with momentum and adaptive restart on ‖P(Aμ − y)‖,
certificates from the hyperplanes with normals r and PᵀP r every `chunk` iterations. A verdict is
certified either way, so it does not depend on which phase or path reached it.

Without numba `available()` is false and `core.qp` runs its numpy phase.
"""

from __future__ import annotations

import numpy as np

from core import compiled


def available() -> bool:
    """Whether the compiled phase can run (numba importable)."""
    return compiled.available()


_jit = compiled.jit


@_jit
def _project(v, G, K, out):
    """Euclidean projection of each group of K entries onto {μ ≥ 0, Σ μ ≤ 1} (as core.qp's)."""
    for g in range(G):
        s0 = g * K
        total = 0.0
        for j in range(K):
            out[s0 + j] = max(v[s0 + j], 0.0)
            total += out[s0 + j]
        if total <= 1.0:
            continue
        u = np.sort(v[s0:s0 + K])[::-1]
        css = 0.0
        rho, tau_sum = 0, 0.0
        for j in range(K):
            css += u[j]
            if u[j] * (j + 1) > css - 1.0:
                rho, tau_sum = j + 1, css - 1.0
        tau = tau_sum / rho
        total = 0.0
        for j in range(K):
            out[s0 + j] = max(v[s0 + j] - tau, 0.0)
            total += out[s0 + j]
        # Round-off: shrink until the sum is ≤ 1 in exact arithmetic and in any summation order
        # (this sum is sequential, numpy's pairwise; each is within K·1.1e-16 of the exact one).
        ceiling = 1.0 - 4.5e-16 * K
        if total > ceiling:
            shrink = ceiling / total
            for j in range(K):
                out[s0 + j] *= shrink


@_jit
def _lower(A, y, u, G, K):
    """Separating-hyperplane lower bound of the optimal residual from direction u (core.qp._lower)."""
    d = A.shape[0]
    norm = np.sqrt(np.sum(u * u))
    if norm <= 0.0:
        return 0.0
    support = 0.0
    for g in range(G):
        low = np.inf
        for j in range(g * K, g * K + K):
            a = 0.0
            for i in range(d):
                a += A[i, j] * u[i]
            low = min(low, a)
        support += max(0.0, -low)
    numerator = -np.sum(u * y) - support
    return max(numerator, 0.0) / norm


@_jit
def _inverse_cholesky(M):
    """P = L⁻¹ for M = LLᵀ (small SPD), entry by entry as core.qp._inverse_cholesky."""
    d = M.shape[0]
    L = np.zeros((d, d))
    for j in range(d):
        diag = M[j, j]
        for k in range(j):
            diag -= L[j, k] * L[j, k]
        L[j, j] = np.sqrt(max(diag, 1e-300))
        for i in range(j + 1, d):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    P = np.zeros((d, d))
    for i in range(d):
        P[i, i] = 1.0 / L[i, i]
        for j in range(i):
            s = 0.0
            for k in range(j, i):
                s += L[i, k] * P[k, j]
            P[i, j] = -s * P[i, i]
    return P


@_jit
def fista(A, y, mu, upper, lower, resolved, eps_n, G, K, chunk, max_iter, margin, ridge):
    """Compiled whitened FISTA on every unresolved instance (arrays updated in place).

    Parameters
    ----------
    A : (B, d, G*K) float
        Normalised, group-padded generators (core.qp._Batch.A).
    y : (B, d) float
        Normalised targets.
    mu, upper, lower, resolved : (B, G*K), (B,), (B,), (B,)
        Best point, bounds and resolved flags (core.qp._State), updated.
    eps_n : (B,) float
        ε in normalised units.
    """
    B, d, p = A.shape
    xn = np.empty(p)
    step = np.empty(p)
    r = np.empty(d)
    res = np.empty(d)
    w = np.empty(d)
    u = np.empty(d)
    for b in range(B):
        if resolved[b]:
            continue
        Ab, yb = A[b], y[b]
        M = np.zeros((d, d))
        for i in range(d):
            for k in range(d):
                for j in range(p):
                    M[i, k] += Ab[i, j] * Ab[k, j]
        trace = 0.0
        for i in range(d):
            trace += M[i, i]
        for i in range(d):
            M[i, i] += ridge * trace + 1e-300
        P = _inverse_cholesky(M)
        Aw = np.zeros((d, p))
        yw = np.zeros(d)
        for i in range(d):
            for k in range(d):
                yw[i] += P[i, k] * yb[k]
                for j in range(p):
                    Aw[i, j] += P[i, k] * Ab[k, j]
        x = mu[b].copy()
        v = x.copy()
        t = 1.0
        for _ in range(0, max_iter, chunk):
            for _ in range(chunk):
                for i in range(d):
                    s = -yw[i]
                    for j in range(p):
                        s += Aw[i, j] * v[j]
                    r[i] = s
                for j in range(p):
                    s = 0.0
                    for i in range(d):
                        s += Aw[i, j] * r[i]
                    step[j] = v[j] - s
                _project(step, G, K, xn)
                t_next = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
                restart = 0.0
                for j in range(p):
                    restart += (v[j] - xn[j]) * (xn[j] - x[j])
                beta = 0.0 if restart > 0 else (t - 1.0) / t_next
                t = 1.0 if restart > 0 else t_next
                for j in range(p):
                    v[j] = xn[j] + beta * (xn[j] - x[j])
                    x[j] = xn[j]
            for i in range(d):
                s = -yb[i]
                for j in range(p):
                    s += Ab[i, j] * x[j]
                res[i] = s
            up = np.sqrt(np.sum(res * res))
            lo = min(_lower(Ab, yb, res, G, K), up)
            for i in range(d):  # w = P res, then u = Pᵀ w
                s = 0.0
                for k in range(d):
                    s += P[i, k] * res[k]
                w[i] = s
            for k in range(d):
                s = 0.0
                for i in range(d):
                    s += P[i, k] * w[i]
                u[k] = s
            lo = max(lo, min(_lower(Ab, yb, u, G, K), up))
            if up < upper[b]:
                mu[b] = x
            upper[b] = min(upper[b], up)
            lower[b] = min(max(lower[b], lo), upper[b])
            if upper[b] + margin < eps_n[b] or lower[b] - margin >= eps_n[b]:
                resolved[b] = True
                break


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernel now."""
    if available():
        A = np.zeros((1, 6, 4))
        A[0, :4, :] = np.eye(4)
        fista(A, np.full((1, 6), 0.1), np.zeros((1, 4)), np.ones(1), np.zeros(1), np.zeros(1, np.bool_),
              np.full(1, 1e-3), 2, 2, 6, 12, 1e-12, 1e-10)

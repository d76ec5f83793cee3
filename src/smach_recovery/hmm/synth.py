"""Synthetic switching-VAR(1) data for tests and benchmarks (seeded)."""

import numpy as np

__all__ = ["random_var_params", "sample_switching_var"]


def random_var_params(K, D, rng, radius=0.9, noise=(0.05, 0.2)):
    """K stable VAR(1) matrices (spectral radius ``radius``) and diagonal noise covariances.

    Returns
    -------
    A : ndarray (K, D, D)
    Sigma : ndarray (K, D, D)
    """
    A = np.empty((K, D, D))
    S = np.empty((K, D, D))
    for k in range(K):
        Q, _ = np.linalg.qr(rng.standard_normal((D, D)))
        ev = rng.uniform(-radius, radius, size=D)
        A[k] = Q @ np.diag(ev) @ Q.T
        S[k] = np.diag(rng.uniform(noise[0], noise[1], size=D) ** 2)
    return A, S


def sample_switching_var(A, Sigma, T, rng, p_stay=0.98, startprob=None, x0=None):
    """One sequence of a switching VAR(1): x_t = A_{z_t} x_{t-1} + e_t.

    Returns
    -------
    X : ndarray (T, D)
    z : ndarray of int (T,)
    """
    K, D, _ = A.shape
    P = np.full((K, K), (1.0 - p_stay) / max(K - 1, 1))
    np.fill_diagonal(P, p_stay if K > 1 else 1.0)
    pi0 = np.full(K, 1.0 / K) if startprob is None else np.asarray(startprob)
    L = np.linalg.cholesky(Sigma)
    z = np.empty(T, dtype=int)
    X = np.empty((T, D))
    z[0] = rng.choice(K, p=pi0)
    X[0] = (np.zeros(D) if x0 is None else x0) + L[z[0]] @ rng.standard_normal(D) * 3.0
    for t in range(1, T):
        z[t] = rng.choice(K, p=P[z[t - 1]])
        X[t] = A[z[t]] @ X[t - 1] + L[z[t]] @ rng.standard_normal(D)
    return X, z

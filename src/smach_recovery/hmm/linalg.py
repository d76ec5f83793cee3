"""Small numerical helpers of the Gaussian maths (observation models and scoring kernels)."""

import numpy as np

__all__ = ["LOG2PI", "LOGPI", "chol", "tri_inv", "whitened_sq"]

LOG2PI = np.log(2.0 * np.pi)
LOGPI = np.log(np.pi)


def chol(S, what):
    """Cholesky with a growing diagonal jitter for numerically semi-definite input."""
    S = 0.5 * (S + np.swapaxes(S, -1, -2))
    try:
        return np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        pass
    scale = np.mean(np.abs(np.diagonal(S, axis1=-2, axis2=-1))) + 1e-300
    for jit in (1e-12, 1e-10, 1e-8, 1e-6, 1e-4):
        try:
            return np.linalg.cholesky(S + jit * scale * np.eye(S.shape[-1]))
        except np.linalg.LinAlgError:
            continue
    raise np.linalg.LinAlgError(f"{what} is not positive definite")


def tri_inv(L):
    """Inverse of lower-triangular factors, shape (..., n, n)."""
    eye = np.broadcast_to(np.eye(L.shape[-1]), L.shape)
    return np.linalg.solve(L, eye)


def whitened_sq(Y, G, K, D):
    """Row-wise squared norms of the K whitened residuals: Y (T, E), G (K*D, E) -> (T, K)."""
    W = Y @ G.T
    W *= W
    return W.reshape(Y.shape[0], K, D).sum(axis=2)

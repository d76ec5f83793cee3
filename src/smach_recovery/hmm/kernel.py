"""Scoring with point parameters: per-state log densities of raw-unit observations."""

import numpy as np

from .linalg import LOG2PI, LOGPI, chol, tri_inv, whitened_sq
from .stuck import stuck_mask

__all__ = ["PointKernel"]


class PointKernel:
    r"""Per-state log densities with point parameters, for raw-unit observations.

    Plain form (``robust=False``): ``log b_k(x_t) = log N(s(x_t) | W_k u_t, Sigma_k) -
    sum_d log scale_d`` where ``s(x) = (x - shift) / scale`` is the model's internal
    standardisation; for VAR(1) (``ar=True``) ``u_t = s(x_{t-1})`` and the first step is
    scored by the state-independent ``N(0, init_cov)``; for the Gaussian ``u_t = 1``.

    Robust form (``robust=True``, the estimator's default; see docs/hmm.md, "Dead
    sensors"), with the causal :func:`stuck_mask` ``m_t`` of the observed sequence:

    * stuck values (``x_{t,d} == x_{t-1,d}``) are *missing*: the Gaussian is marginalised
      over them (rows/columns dropped), and in the VAR regressor a value that is stuck at
      t-1 or t is replaced by the training mean (0 in standardised units);
    * a live value of a feature that had no live training value (``known[d]`` False) is
      scored by a standard Cauchy in standardised units (the model knows nothing about
      the live sensor: heavy-tailed, log-penalty in the deviation, not quadratic);
    * with ``outlier_rate = eps > 0`` every step is a contaminated density
      ``(1 - eps) N_S(...) prod_U Cauchy + eps prod_live Cauchy``: a single corrupted step
      (e.g. the jump of a sensor death, before it is detectably stuck) costs at most
      ``log(1/eps)`` plus Cauchy tails, not ``deviation^2 / sigma^2``; the default ``eps = 0``
      keeps the full penalty (an anomaly's depth is what the detector and the classes read);
    * ``var_floor`` (in standardised units, where a feature spans [-1, 1]) is added to
      every covariance's diagonal.

    The set of live features depends on the observed data only, so models fitted on
    different data score the same features and their log-likelihoods stay comparable.
    Per-pattern constants (inverse Cholesky factors of the marginal covariances,
    log-determinants) are computed once and cached; the batch pass and the online
    :meth:`step_log_b` use the same kernels, so they agree to rounding.
    """

    def __init__(self, W, Sigma, init_cov, shift, scale, ar, robust=False, known=None,
                 outlier_rate=0.0, var_floor=1e-6, min_run=2):
        W = np.asarray(W, float)
        K, D, P = W.shape
        self.K, self.D, self.P, self.ar = K, D, P, bool(ar)
        self.shift = np.asarray(shift, float)
        scale = np.asarray(scale, float)
        self.inv_scale = 1.0 / scale
        self.log_scale = np.log(scale)
        self.robust = bool(robust)
        self.known = np.ones(D, dtype=bool) if known is None else np.asarray(known, dtype=bool).copy()
        self.min_run = np.broadcast_to(np.asarray(min_run, dtype=np.int64), (D,)).copy()
        Sigma = np.asarray(Sigma, float)
        C0 = np.asarray(init_cov, float)
        if self.robust and var_floor > 0:
            Sigma = Sigma + var_floor * np.eye(D)
            C0 = C0 + var_floor * np.eye(D)
        self.W, self.Sigma, self.C0 = W, Sigma, C0
        eps = float(outlier_rate) if self.robust else 0.0
        self.log_eps = np.log(eps) if eps > 0 else None
        self.log_1meps = np.log1p(-eps) if eps > 0 else 0.0
        self._cache = {}
        self._all = np.ones(D, dtype=bool)
        self._sub(self.known)                     # fail early if a covariance is not PD
        self.reset()

    # --- marginal kernels -----------------------------------------------------------
    def _sub(self, S):
        """(idx, G, const, Linv0, const0) of the Gaussians marginalised onto features S."""
        key = S.tobytes()
        c = self._cache.get(key)
        if c is not None:
            return c
        idx = np.flatnonzero(S)
        n = idx.size
        if n == 0:
            c = (idx, None, np.zeros(self.K), None, 0.0)
        else:
            L = chol(self.Sigma[:, idx][:, :, idx], "point covariance")
            Linv = tri_inv(L)
            logdet = 2.0 * np.sum(np.log(np.diagonal(L, axis1=1, axis2=2)), axis=1)
            const = -0.5 * n * LOG2PI - 0.5 * logdet
            G = np.ascontiguousarray(
                np.concatenate([Linv, -Linv @ self.W[:, idx, :]], axis=2).reshape(self.K * n, n + self.P))
            L0 = chol(self.C0[idx][:, idx][None], "initial covariance")[0]
            Linv0 = tri_inv(L0[None])[0]
            const0 = -0.5 * n * LOG2PI - float(np.sum(np.log(np.diag(L0))))
            c = (idx, G, const, Linv0, const0)
        self._cache[key] = c
        return c

    def standardize(self, X):
        return (np.asarray(X, float) - self.shift) * self.inv_scale

    def _combine(self, g, Z, live):
        """Mixture with the outlier density and the Cauchy terms of unknown live features,
        plus the log-Jacobian of the live features.  g (T, K), Z/live (T, D).  The Cauchy
        terms are computed only when a feature needs them and the clean-up of absurd values
        only when one occurs (the online filter calls this once per row)."""
        logjac = -(live @ self.log_scale)
        if self.robust:
            unk = live & ~self.known
            has_unk = bool(unk.any())
            if has_unk or self.log_eps is not None:
                lc = -LOGPI - np.log1p(Z * Z)
                if has_unk:
                    g = g + np.where(unk, lc, 0.0).sum(axis=1)[:, None]
                if self.log_eps is not None:
                    out_c = self.log_eps + np.where(live, lc, 0.0).sum(axis=1)
                    g = np.logaddexp(self.log_1meps + g, out_c[:, None])
        out = g + logjac[:, None]
        if not np.isfinite(out).all():
            out = np.nan_to_num(out, nan=-1e300, neginf=-1e300, posinf=1e300)
        if out.min() < -1e300:
            np.maximum(out, -1e300, out=out)    # absurd inputs: very unlikely, never -inf/NaN
        return out

    def log_b(self, X):
        """Log densities of one raw sequence X (T, D) -> (T, K)."""
        X = np.asarray(X, float)
        Z = self.standardize(X)
        T = Z.shape[0]
        live = ~stuck_mask(X, causal=True, min_run=self.min_run) if self.robust else np.ones(Z.shape, dtype=bool)
        S = live & self.known
        g = np.empty((T, self.K))
        first = 1 if self.ar else 0
        if self.ar:
            idx, _, _, Linv0, const0 = self._sub(S[0])
            if idx.size:
                w0 = Z[0, idx] @ Linv0.T
                g[0] = const0 - 0.5 * np.dot(w0, w0)
            else:
                g[0] = 0.0
            U = np.zeros_like(Z)
            U[1:] = Z[:-1] * (live[:-1] & live[1:] & self.known)
        else:
            U = np.ones((T, 1))
        if T > first:
            pats, inv = np.unique(S[first:], axis=0, return_inverse=True)
            inv = np.asarray(inv).reshape(-1)
            for p in range(pats.shape[0]):
                rows = first + np.flatnonzero(inv == p)
                idx, G, const, _, _ = self._sub(pats[p])
                if idx.size == 0:
                    g[rows] = 0.0
                    continue
                Y = np.concatenate([Z[rows][:, idx], U[rows]], axis=1)
                g[rows] = const[None, :] - 0.5 * whitened_sq(Y, G, self.K, idx.size)
        return self._combine(g, Z, live)

    # --- online use -------------------------------------------------------------
    def reset(self):
        self._first = True
        self._prev_x = None
        self._prev_z = None
        self._prev_live = None
        self._run = np.ones(self.D, dtype=np.int64)

    def step_log_b(self, x, out):
        """Write the K log densities of the next raw observation ``x`` (D,) into ``out``."""
        x = np.array(x, dtype=float)
        if not np.isfinite(x).all():
            raise ValueError(f"observation is not finite: {x!r}")
        z = (x - self.shift) * self.inv_scale
        if self.robust and not self._first:
            run = self._run
            same = x == self._prev_x
            run[same] += 1
            run[~same] = 1
            live = run < self.min_run
        else:
            live = self._all
        S = live & self.known
        idx, G, const, Linv0, const0 = self._sub(S)
        if self.ar and self._first:
            if idx.size:
                w0 = Linv0 @ z[idx]
                g = np.full(self.K, const0 - 0.5 * np.dot(w0, w0))
            else:
                g = np.zeros(self.K)
        elif idx.size == 0:
            g = np.zeros(self.K)
        else:
            if self.ar:
                u = self._prev_z * (self._prev_live & live & self.known)
                y = np.concatenate((z[idx], u))
            else:
                y = np.append(z[idx], 1.0)
            w = G @ y
            w *= w
            g = const - 0.5 * w.reshape(self.K, idx.size).sum(axis=1)
        out[:] = self._combine(g[None, :], z[None, :], live[None, :])[0]
        self._first = False
        self._prev_x, self._prev_z, self._prev_live = x, z, live
        return out


class IncrementKernel:
    """A kernel of the increments: row ``t >= 1`` of a raw sequence is scored by ``inner``'s
    density of ``x_t - x_{t-1}`` (the inner kernel sees the increment sequence, its own
    standardisation and dead-sensor masks included); row 0 has no increment and carries no
    density (0 for every state).  Batch (:meth:`log_b`) and online (:meth:`step_log_b`) agree
    as the inner kernel's do (``IntrospectionHMM(increments=True)``)."""

    def __init__(self, inner):
        self.inner = inner
        self.K, self.D = inner.K, inner.D
        self.reset()

    def log_b(self, X):
        X = np.asarray(X, float)
        out = np.zeros((X.shape[0], self.K))
        if X.shape[0] > 1:
            out[1:] = self.inner.log_b(np.diff(X, axis=0))
        return out

    def reset(self):
        self.inner.reset()
        self._prev_x = None

    def step_log_b(self, x, out):
        x = np.array(x, dtype=float)
        if not np.isfinite(x).all():
            raise ValueError(f"observation is not finite: {x!r}")
        if self._prev_x is None:
            out[:] = 0.0
        else:
            self.inner.step_log_b(x - self._prev_x, out)
        self._prev_x = x
        return out

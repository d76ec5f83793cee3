r"""The conjugate family of both observation models: linear-Gaussian regression, MNIW prior.

:class:`~smach_recovery.hmm.gauss_obs.GaussObs` and
:class:`~smach_recovery.hmm.ar1_obs.AR1Obs` are the same conjugate family, a linear-Gaussian regression with a
matrix-normal inverse-Wishart (MNIW) prior; they differ only in the regressor
:math:`u_t`:

.. math::

    x_t \mid z_t = k \sim \mathcal N(W_k u_t, \Sigma_k), \qquad
    \Sigma_k \sim \mathcal{IW}(\nu_0, B_0), \qquad
    W_k \mid \Sigma_k \sim \mathcal{MN}(M_0, \Sigma_k, V_0^{-1}),

* :class:`GaussObs`: :math:`u_t = 1` (P = 1), i.e. the Normal-inverse-Wishart
  prior with :math:`W_k = \mu_k`, :math:`V_0 = \kappa_0`;
* :class:`AR1Obs`: :math:`u_t = x_{t-1}` (P = D), :math:`W_k = A_k`, the paper's
  VAR(1) :math:`x_t = A_k x_{t-1} + e_t`, with :math:`M_0 = 0` and column
  covariance :math:`K = V_0^{-1} = I`.  The first observation of a sequence has
  no predecessor; it is scored by a state-independent Gaussian
  :math:`\mathcal N(0, C)` (C = the floored pooled covariance), so it does not
  change the state posterior but keeps totals comparable between models.

Prior (the paper's): :math:`\nu_0 = D + 2` and :math:`E[\Sigma] = B_0/(\nu_0-D-1) = s_F C`
with C the pooled empirical covariance of the training data (bnpy's
``ECovMat='covdata'``), floored: :math:`C = \hat C + (\epsilon_{rel}\,\overline{\mathrm{diag}\,\hat C}
+ \epsilon_{abs}) I`, so constant dimensions never make a covariance singular.

Posterior, from the sufficient statistics
:math:`N_k=\sum_t r_{tk}`, :math:`S^{xx}_k=\sum_t r_{tk}x_tx_t^\top`,
:math:`S^{xu}_k=\sum_t r_{tk}x_tu_t^\top`, :math:`S^{uu}_k=\sum_t r_{tk}u_tu_t^\top`:

.. math::

    V_k = V_0 + S^{uu}_k,\quad M_k = (M_0V_0 + S^{xu}_k)V_k^{-1},\quad
    \nu_k = \nu_0 + N_k,\quad
    B_k = B_0 + S^{xx}_k + M_0V_0M_0^\top - M_kV_kM_k^\top.

Expected log-likelihood used by the VB local step:

.. math::

    E[\log\mathcal N(x_t\mid W_ku_t,\Sigma_k)] = -\tfrac D2\log 2\pi - \tfrac12 E[\log|\Sigma_k|]
      - \tfrac12\bigl[\nu_k (x_t - M_ku_t)^\top B_k^{-1}(x_t - M_ku_t) + D\,u_t^\top V_k^{-1}u_t\bigr],

    E[\log|\Sigma_k|] = \log|B_k| - D\log 2 - \textstyle\sum_{d=1}^D\psi\bigl(\tfrac{\nu_k+1-d}{2}\bigr).

ELBO contribution (q(W, Σ) optimal for the statistics):
:math:`\sum_k -\tfrac{N_kD}{2}\log 2\pi + \log Z(\nu_k,B_k,V_k) - \log Z(\nu_0,B_0,V_0)` with
:math:`\log Z = \tfrac{\nu D}{2}\log 2 + \log\Gamma_D(\tfrac\nu2) - \tfrac\nu2\log|B| + \tfrac{DP}{2}\log 2\pi - \tfrac D2\log|V|`.

Scoring uses point parameters: :math:`W_k = M_k`, :math:`\Sigma_k = B_k/(\nu_k-D-1)`.
"""

import numpy as np
from scipy.special import digamma, gammaln

from .kernel import PointKernel
from .linalg import LOG2PI, chol, tri_inv, whitened_sq

__all__ = ["MNIW", "LinearGaussObs"]


class MNIW:
    """MNIW parameters for K states (or one prior, K = 1).

    Attributes
    ----------
    nu : ndarray (K,)
    B : ndarray (K, D, D)
    M : ndarray (K, D, P)
    V : ndarray (K, P, P)
    """

    def __init__(self, nu, B, M, V):
        self.nu = np.atleast_1d(np.asarray(nu, float))
        self.B = np.asarray(B, float)
        self.M = np.asarray(M, float)
        self.V = np.asarray(V, float)
        self.K, self.D, self.P = self.M.shape
        self.cholB = chol(self.B, "posterior scale matrix B")
        self.logdetB = 2.0 * np.sum(np.log(np.diagonal(self.cholB, axis1=1, axis2=2)), axis=1)
        cholV = chol(self.V, "column precision V")
        self.logdetV = 2.0 * np.sum(np.log(np.diagonal(cholV, axis1=1, axis2=2)), axis=1)
        self.Vinv = np.linalg.inv(self.V)

    def log_normalizer(self):
        """``log Z(nu, B, V)`` per state, shape (K,)."""
        D, P = self.D, self.P
        j = np.arange(D)
        mg = 0.25 * D * (D - 1) * np.log(np.pi) + np.sum(gammaln(0.5 * self.nu[:, None] - 0.5 * j), axis=1)
        return (0.5 * self.nu * D * np.log(2.0) + mg - 0.5 * self.nu * self.logdetB
                + 0.5 * D * P * LOG2PI - 0.5 * D * self.logdetV)

    def expected_logdet_sigma(self):
        d = np.arange(1, self.D + 1)
        return (self.logdetB - self.D * np.log(2.0)
                - np.sum(digamma(0.5 * (self.nu[:, None] + 1.0 - d[None, :])), axis=1))

    def mean_sigma(self):
        return self.B / (self.nu - self.D - 1.0)[:, None, None]

    def take(self, idx):
        idx = np.asarray(idx, dtype=int)
        return MNIW(self.nu[idx], self.B[idx], self.M[idx], self.V[idx])


class LinearGaussObs:
    """Shared maths of the MNIW regression family (see module docstring); a subclass defines
    the regressors, the standardisation and the prior's M0, V0.

    Parameters
    ----------
    sF : float, default 1.0
        ``E[Sigma] = sF * pooled covariance``.
    nu : float or None
        Prior degrees of freedom; ``None`` -> ``D + 2`` (the paper).
    cov_floor : float, default 1e-3
        Relative floor: ``cov_floor * mean variance`` is added to the pooled covariance's diagonal.
    abs_floor : float, default 1e-6
        Absolute floor added as well.
    """

    name = None
    first_step_modelled = True

    #: the prior scatter's default (``prior_cov``): "covdata" or "firstdiff"
    default_prior_cov = "covdata"

    def __init__(self, sF=1.0, nu=None, cov_floor=1e-3, abs_floor=1e-6, prior_cov=None):
        self.sF = sF
        self.nu = nu
        self.cov_floor = cov_floor
        self.abs_floor = abs_floor
        self.prior_cov = self.default_prior_cov if prior_cov is None else prior_cov

    def get_params(self):
        return {"sF": self.sF, "nu": self.nu, "cov_floor": self.cov_floor, "abs_floor": self.abs_floor,
                "prior_cov": self.prior_cov}

    # --- hooks defined by the subclasses --------------------------------------
    def standardizer(self, X, live=None):
        """(shift, scale) of the internal standardisation from raw training data X (T, D),
        using only the values where ``live`` (T, D) is True (all if None)."""
        raise NotImplementedError

    def n_regressors(self, D):
        raise NotImplementedError

    def regressors(self, X):
        """(U, modelled): regressor rows (T, P) and which rows the states explain."""
        raise NotImplementedError

    def prior_M_V(self, D):
        raise NotImplementedError

    # --- prior ------------------------------------------------------------------
    def _floored(self, C):
        C = 0.5 * (C + C.T)
        eps = self.cov_floor * float(np.mean(np.diag(C))) + self.abs_floor
        return C + eps * np.eye(C.shape[0])

    def pooled_cov(self, X):
        """Floored pooled covariance of the (already standardised) training data, (D, D)."""
        if X.shape[0] == 0:
            X = np.zeros((1, X.shape[1]))
        Xc = X - X.mean(axis=0)
        return self._floored((Xc.T @ Xc) / max(X.shape[0], 1))

    def firstdiff_cov(self, dX):
        """Floored second moment of first differences ``x_t - x_{t-1}`` (rows of dX), (D, D):
        the scale of one step's change, the innovation scale a VAR(1) state explains."""
        return self._floored((dX.T @ dX) / max(dX.shape[0], 1))

    def make_prior(self, X, dX=None):
        """Prior MNIW (K = 1) from the concatenated standardised data X (T, D) and, for
        ``prior_cov = "firstdiff"``, the first differences dX (rows within sequences)."""
        D = X.shape[1]
        nu0 = float(D + 2 if self.nu is None else self.nu)
        if nu0 <= D + 1:
            raise ValueError(f"prior degrees of freedom nu must exceed D + 1 = {D + 1}, got {nu0}")
        C = self.pooled_cov(X)
        if self.prior_cov == "firstdiff" and dX is not None and dX.shape[0] >= 2:
            B0 = self.sF * self.firstdiff_cov(dX) * (nu0 - D - 1.0)
        else:
            B0 = self.sF * C * (nu0 - D - 1.0)
        M0, V0 = self.prior_M_V(D)
        return MNIW([nu0], B0[None], M0[None], V0[None]), C

    # --- statistics --------------------------------------------------------------
    def suff_stats(self, Y, R, D):
        """Per-state (N, Sxx, Sxu, Suu) from joint rows Y = [x, u] (T, D+P), resp R (T, K)."""
        N = R.sum(axis=0)
        T, E = Y.shape
        K = R.shape[1]
        S = np.zeros((K, E, E))
        for k in range(K):
            # responsibilities below 1e-12 add nothing measurable; skipping them makes the
            # scatter cost ~T E^2 in total instead of K T E^2 once states are well separated
            rows = np.flatnonzero(R[:, k] > 1e-12)
            if rows.size:
                Yk = Y[rows]
                S[k] = (Yk * R[rows, k, None]).T @ Yk
        S = 0.5 * (S + np.swapaxes(S, 1, 2))
        return N, S[:, :D, :D], S[:, :D, D:], S[:, D:, D:]

    def posterior(self, prior, N, Sxx, Sxu, Suu):
        nu0, B0, M0, V0 = prior.nu[0], prior.B[0], prior.M[0], prior.V[0]
        V = V0[None] + Suu
        MV0 = M0 @ V0
        M = np.linalg.solve(V, np.swapaxes(MV0[None] + Sxu, 1, 2))  # V symmetric
        M = np.swapaxes(M, 1, 2)
        B = B0[None] + Sxx + (MV0 @ M0.T)[None] - M @ V @ np.swapaxes(M, 1, 2)
        B = 0.5 * (B + np.swapaxes(B, 1, 2))
        return MNIW(nu0 + N, B, M, V)

    def elbo(self, prior, post, N):
        return float(np.sum(-0.5 * N * post.D * LOG2PI + post.log_normalizer()
                            - prior.log_normalizer()[0]))

    # --- local step ----------------------------------------------------------------
    def expected_loglik(self, post, Y):
        """E_q[log N(x_t | W_k u_t, Sigma_k)] for joint rows Y (T, D+P) -> (T, K)."""
        K, D, P = post.K, post.D, post.P
        Linv = tri_inv(post.cholB)                                  # (K, D, D)
        G = np.concatenate([Linv, -Linv @ post.M], axis=2).reshape(K * D, D + P)
        maha = whitened_sq(Y, G, K, D) * post.nu[None, :]
        Q = chol(post.Vinv, "V^-1")                                  # Vinv = Q Q^T
        ut = whitened_sq(Y[:, D:], np.swapaxes(Q, 1, 2).reshape(K * P, P), K, P)
        const = -0.5 * D * LOG2PI - 0.5 * post.expected_logdet_sigma()
        return const[None, :] - 0.5 * (maha + D * ut)

    # --- scoring ---------------------------------------------------------------------
    def point_kernel(self, post, init_cov, shift, scale, **robust):
        """Point-parameter emission kernel (raw-unit input) for scoring and filtering."""
        return PointKernel(post.M, post.mean_sigma(), init_cov, shift, scale,
                           ar=not self.first_step_modelled, **robust)

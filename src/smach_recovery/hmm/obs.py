r"""Observation models: full-covariance Gaussian and first-order VAR Gaussian.

Both are the same conjugate family, a linear-Gaussian regression with a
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

__all__ = ["MNIW", "GaussObs", "AR1Obs", "PointKernel", "stuck_mask", "stuck_min_run", "run_lengths",
           "robust_standardizer"]

_LOG2PI = np.log(2.0 * np.pi)
_LOGPI = np.log(np.pi)


def run_lengths(X):
    """Per feature, the lengths of the runs of bitwise-equal consecutive values of X (T, D)."""
    X = np.asarray(X)
    out = []
    for d in range(X.shape[1]):
        change = np.flatnonzero(X[1:, d] != X[:-1, d]) + 1
        edges = np.concatenate([[0], change, [X.shape[0]]])
        out.append(np.diff(edges))
    return out


def stuck_min_run(seqs, factor=3, floor=3):
    """How long a value must repeat before it counts as stuck, per feature (D,) ints.

    A resampled stream repeats values by construction (a 100 Hz sensor held onto a
    200 Hz time base repeats every value once), so "stuck" means: repeated for at least
    ``factor`` times the feature's typical run length in the training data (the median
    over its runs in the sequences where it varies: a dead sensor adds one long run,
    which does not move the median), and never fewer than ``floor`` samples.  A feature
    constant in every training sequence gets ``floor``.
    """
    seqs = [np.asarray(s) for s in seqs]
    D = seqs[0].shape[1]
    runs = [[] for _ in range(D)]
    for s in seqs:
        for d, r in enumerate(run_lengths(s)):
            if len(r) > 1:                        # the feature varies in this sequence
                runs[d].append(r)
    med = np.array([np.median(np.concatenate(r)) if r else 1.0 for r in runs])
    return np.maximum(floor, np.ceil(factor * med)).astype(np.int64)


def stuck_mask(X, causal=True, min_run=2):
    """Which values of one raw sequence X (T, D) are *stuck* (dead-sensor readings).

    A value is stuck when it belongs to a run of at least ``min_run`` (scalar or (D,))
    bitwise-equal consecutive values of its feature.  ``causal=True`` (scoring and the
    online filter: no look-ahead) marks a value once the run has reached ``min_run``
    at or before it; ``causal=False`` (training data) marks the whole run, so that the
    first values of a constant run -- the step of a sensor death -- are stuck too.
    Live floating-point sensor readings carry noise and practically never repeat for
    long; a dead or frozen sensor repeats its last value (often 0).  ``min_run=2`` is
    the strictest rule (any exact repeat).
    """
    X = np.asarray(X)
    T, D = X.shape
    if T < 2:
        return np.zeros(X.shape, dtype=bool)
    need = np.broadcast_to(np.asarray(min_run, dtype=np.int64), (D,))
    new = np.ones(X.shape, dtype=bool)
    new[1:] = X[1:] != X[:-1]
    idx = np.arange(T)[:, None]
    start = np.maximum.accumulate(np.where(new, idx, 0), axis=0)
    run = idx - start + 1                         # length of the run so far, at each value
    if causal:
        return run >= need[None, :]
    st = np.empty(X.shape, dtype=bool)
    for d in range(D):
        gid = np.cumsum(new[:, d]) - 1
        total = np.bincount(gid)                  # full length of each run
        st[:, d] = total[gid] >= need[d]
    return st


def robust_standardizer(obs, seqs, stuck):
    """(shift, scale, known) of ``obs.standardizer`` computed on the live values only.

    ``known[d]`` is False for a feature without a single live training value (constant in
    the whole training set: a dead sensor, or one the skill never moves); such a feature
    keeps shift = its mean, scale = 1, and is never scored by the learnt Gaussians.
    """
    X = np.concatenate(seqs, axis=0)
    S = np.concatenate(stuck, axis=0)
    known = ~np.all(S, axis=0)
    shift, scale = obs.standardizer(X, live=~S)
    scale = np.where(known, scale, 1.0)
    return shift, scale, known


def _chol(S, what):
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


def _safe_scale(spread, level):
    """Per-dimension scale; a dimension without spread (constant, e.g. a dead sensor) keeps 1."""
    thresh = 1e-9 * (level + np.max(spread) + 1e-300)
    return np.where(spread > thresh, spread, 1.0)


def _tri_inv(L):
    """Inverse of lower-triangular factors, shape (..., n, n)."""
    eye = np.broadcast_to(np.eye(L.shape[-1]), L.shape)
    return np.linalg.solve(L, eye)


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
        self.cholB = _chol(self.B, "posterior scale matrix B")
        self.logdetB = 2.0 * np.sum(np.log(np.diagonal(self.cholB, axis1=1, axis2=2)), axis=1)
        cholV = _chol(self.V, "column precision V")
        self.logdetV = 2.0 * np.sum(np.log(np.diagonal(cholV, axis1=1, axis2=2)), axis=1)
        self.Vinv = np.linalg.inv(self.V)

    def log_normalizer(self):
        """``log Z(nu, B, V)`` per state, shape (K,)."""
        D, P = self.D, self.P
        j = np.arange(D)
        mg = 0.25 * D * (D - 1) * np.log(np.pi) + np.sum(gammaln(0.5 * self.nu[:, None] - 0.5 * j), axis=1)
        return (0.5 * self.nu * D * np.log(2.0) + mg - 0.5 * self.nu * self.logdetB
                + 0.5 * D * P * _LOG2PI - 0.5 * D * self.logdetV)

    def expected_logdet_sigma(self):
        d = np.arange(1, self.D + 1)
        return (self.logdetB - self.D * np.log(2.0)
                - np.sum(digamma(0.5 * (self.nu[:, None] + 1.0 - d[None, :])), axis=1))

    def mean_sigma(self):
        return self.B / (self.nu - self.D - 1.0)[:, None, None]

    def take(self, idx):
        idx = np.asarray(idx, dtype=int)
        return MNIW(self.nu[idx], self.B[idx], self.M[idx], self.V[idx])


def _whitened_sq(Y, G, K, D):
    """Row-wise squared norms of the K whitened residuals: Y (T, E), G (K*D, E) -> (T, K)."""
    W = Y @ G.T
    W *= W
    return W.reshape(Y.shape[0], K, D).sum(axis=2)


class _LinearGaussObs:
    """Shared maths of the MNIW regression family (see module docstring).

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

    def __init__(self, sF=1.0, nu=None, cov_floor=1e-3, abs_floor=1e-6):
        self.sF = sF
        self.nu = nu
        self.cov_floor = cov_floor
        self.abs_floor = abs_floor

    def get_params(self):
        return {"sF": self.sF, "nu": self.nu, "cov_floor": self.cov_floor, "abs_floor": self.abs_floor}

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
    def pooled_cov(self, X):
        """Floored pooled covariance of the (already standardised) training data, (D, D)."""
        if X.shape[0] == 0:
            X = np.zeros((1, X.shape[1]))
        Xc = X - X.mean(axis=0)
        C = (Xc.T @ Xc) / max(X.shape[0], 1)
        C = 0.5 * (C + C.T)
        eps = self.cov_floor * float(np.mean(np.diag(C))) + self.abs_floor
        return C + eps * np.eye(C.shape[0])

    def make_prior(self, X):
        """Prior MNIW (K = 1) from the concatenated standardised data X (T, D)."""
        D = X.shape[1]
        nu0 = float(D + 2 if self.nu is None else self.nu)
        if nu0 <= D + 1:
            raise ValueError(f"prior degrees of freedom nu must exceed D + 1 = {D + 1}, got {nu0}")
        C = self.pooled_cov(X)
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
        return float(np.sum(-0.5 * N * post.D * _LOG2PI + post.log_normalizer()
                            - prior.log_normalizer()[0]))

    # --- local step ----------------------------------------------------------------
    def expected_loglik(self, post, Y):
        """E_q[log N(x_t | W_k u_t, Sigma_k)] for joint rows Y (T, D+P) -> (T, K)."""
        K, D, P = post.K, post.D, post.P
        Linv = _tri_inv(post.cholB)                                  # (K, D, D)
        G = np.concatenate([Linv, -Linv @ post.M], axis=2).reshape(K * D, D + P)
        maha = _whitened_sq(Y, G, K, D) * post.nu[None, :]
        Q = _chol(post.Vinv, "V^-1")                                  # Vinv = Q Q^T
        ut = _whitened_sq(Y[:, D:], np.swapaxes(Q, 1, 2).reshape(K * P, P), K, P)
        const = -0.5 * D * _LOG2PI - 0.5 * post.expected_logdet_sigma()
        return const[None, :] - 0.5 * (maha + D * ut)

    # --- scoring ---------------------------------------------------------------------
    def point_kernel(self, post, init_cov, shift, scale, **robust):
        """Point-parameter emission kernel (raw-unit input) for scoring and filtering."""
        return PointKernel(post.M, post.mean_sigma(), init_cov, shift, scale,
                           ar=not self.first_step_modelled, **robust)


class GaussObs(_LinearGaussObs):
    """Full-covariance Gaussian emissions, Normal-inverse-Wishart prior.

    Parameters
    ----------
    kappa0 : float, default 1e-4
        Prior precision scale of the mean, ``mu | Sigma ~ N(0, Sigma / kappa0)``
        (data standardised, so the prior mean is the pooled mean).
    **kw
        See :class:`_LinearGaussObs`.
    """

    name = "gauss"
    first_step_modelled = True

    def __init__(self, kappa0=1e-4, **kw):
        super().__init__(**kw)
        self.kappa0 = kappa0

    def get_params(self):
        return dict(super().get_params(), kappa0=self.kappa0)

    def n_regressors(self, D):
        return 1

    def standardizer(self, X, live=None):
        """Centre on the pooled mean, divide by the pooled standard deviation."""
        if live is None:
            mu = X.mean(axis=0)
            return mu, _safe_scale(X.std(axis=0), np.abs(mu))
        w = live.astype(float)
        n = w.sum(axis=0)
        mu = np.where(n > 0, (w * X).sum(axis=0) / np.maximum(n, 1), X.mean(axis=0))
        sd = np.sqrt((w * (X - mu) ** 2).sum(axis=0) / np.maximum(n, 1))
        return mu, _safe_scale(sd, np.abs(mu))

    def regressors(self, X):
        return np.ones((X.shape[0], 1)), np.ones(X.shape[0], dtype=bool)

    def prior_M_V(self, D):
        return np.zeros((D, 1)), np.array([[float(self.kappa0)]])


class AR1Obs(_LinearGaussObs):
    """First-order vector-autoregressive Gaussian emissions, MNIW prior (M0 = 0, K = I).

    Parameters
    ----------
    center : bool, default True
        Centre on the pooled training mean before scaling (see :meth:`standardizer`);
        ``False``: divide by the training maximum of ``|x_d|`` only.
    **kw
        See :class:`_LinearGaussObs`.
    """

    name = "ar1"
    first_step_modelled = False

    def __init__(self, center=True, **kw):
        super().__init__(**kw)
        self.center = center

    def get_params(self):
        return dict(super().get_params(), center=self.center)

    def n_regressors(self, D):
        return D

    def standardizer(self, X, live=None):
        r"""Centre on the pooled training mean, then the paper's scaling: divide by the
        training maximum of ``|x_d - mean_d|`` so every dimension lies in [-1, 1].

        The model is exactly :math:`\tilde x_t = A \tilde x_{t-1} + e_t` in these
        coordinates; in raw units :math:`x_t - \mu = A_{raw}(x_{t-1} - \mu) + e_t` with
        :math:`A_{raw} = S A S^{-1}`, i.e. each state's VAR(1) carries the intercept
        :math:`(I - A_{raw})\mu` of the class's mean level.  Raw robot signals sit at
        offsets (gravity on the wrench, positions, taxel baselines); without centring a
        VAR(1) must spend its A on reproducing levels (on a robot-like simulation the
        max-likelihood classification accuracy dropped from 0.95 to 0.90, see docs/hmm.md).
        """
        if live is None:
            mu = X.mean(axis=0) if self.center else np.zeros(X.shape[1])
            return mu, _safe_scale(np.max(np.abs(X - mu), axis=0), np.abs(mu))
        w = live.astype(float)
        n = w.sum(axis=0)
        if self.center:
            mu = np.where(n > 0, (w * X).sum(axis=0) / np.maximum(n, 1), X.mean(axis=0))
        else:
            mu = np.zeros(X.shape[1])
        spread = np.max(np.where(live, np.abs(X - mu), 0.0), axis=0)
        return mu, _safe_scale(spread, np.abs(mu))

    def regressors(self, X):
        U = np.zeros_like(X)
        U[1:] = X[:-1]
        modelled = np.ones(X.shape[0], dtype=bool)
        modelled[0] = False
        return U, modelled

    def prior_M_V(self, D):
        return np.zeros((D, D)), np.eye(D)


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
    * every step is a contaminated density
      ``(1 - eps) N_S(...) prod_U Cauchy + eps prod_live Cauchy`` (``eps = outlier_rate``):
      a single corrupted step (e.g. the jump of a sensor death, before it is detectably
      stuck) costs at most ``log(1/eps)`` plus Cauchy tails, not ``deviation^2 / sigma^2``;
    * ``var_floor`` (in standardised units, where a feature spans [-1, 1]) is added to
      every covariance's diagonal.

    The set of live features depends on the observed data only, so models fitted on
    different data score the same features and their log-likelihoods stay comparable.
    Per-pattern constants (inverse Cholesky factors of the marginal covariances,
    log-determinants) are computed once and cached; the batch pass and the online
    :meth:`step_log_b` use the same kernels, so they agree to rounding.
    """

    def __init__(self, W, Sigma, init_cov, shift, scale, ar, robust=False, known=None,
                 outlier_rate=1e-4, var_floor=1e-6, min_run=2):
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
            L = _chol(self.Sigma[:, idx][:, :, idx], "point covariance")
            Linv = _tri_inv(L)
            logdet = 2.0 * np.sum(np.log(np.diagonal(L, axis1=1, axis2=2)), axis=1)
            const = -0.5 * n * _LOG2PI - 0.5 * logdet
            G = np.ascontiguousarray(
                np.concatenate([Linv, -Linv @ self.W[:, idx, :]], axis=2).reshape(self.K * n, n + self.P))
            L0 = _chol(self.C0[idx][:, idx][None], "initial covariance")[0]
            Linv0 = _tri_inv(L0[None])[0]
            const0 = -0.5 * n * _LOG2PI - float(np.sum(np.log(np.diag(L0))))
            c = (idx, G, const, Linv0, const0)
        self._cache[key] = c
        return c

    def standardize(self, X):
        return (np.asarray(X, float) - self.shift) * self.inv_scale

    def _combine(self, g, Z, live):
        """Mixture with the outlier density and the Cauchy terms of unknown live features,
        plus the log-Jacobian of the live features.  g (T, K), Z/live (T, D)."""
        logjac = -(live * self.log_scale).sum(axis=1)
        if self.robust:
            lc = -_LOGPI - np.log1p(Z * Z)
            unk = live & ~self.known
            if np.any(unk):
                g = g + np.where(unk, lc, 0.0).sum(axis=1)[:, None]
            if self.log_eps is not None:
                out_c = self.log_eps + np.where(live, lc, 0.0).sum(axis=1)
                g = np.logaddexp(self.log_1meps + g, out_c[:, None])
        out = g + logjac[:, None]
        out = np.nan_to_num(out, nan=-1e300, neginf=-1e300, posinf=1e300)
        np.maximum(out, -1e300, out=out)        # absurd inputs: very unlikely, never -inf/NaN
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
                g[rows] = const[None, :] - 0.5 * _whitened_sq(Y, G, self.K, idx.size)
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
        if not np.all(np.isfinite(x)):
            raise ValueError(f"observation is not finite: {x!r}")
        z = (x - self.shift) * self.inv_scale
        if self.robust and not self._first:
            same = x == self._prev_x
            self._run = np.where(same, self._run + 1, 1)
            live = self._run < self.min_run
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
            u = self._prev_z * (self._prev_live & live & self.known) if self.ar else np.ones(1)
            w = G @ np.concatenate([z[idx], u])
            g = const - 0.5 * (w * w).reshape(self.K, idx.size).sum(axis=1)
        out[:] = self._combine(g[None, :], z[None, :], live[None, :])[0]
        self._first = False
        self._prev_x, self._prev_z, self._prev_live = x, z, live
        return out

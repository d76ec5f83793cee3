r"""Allocation models: finite HMM and sticky HDP-HMM (direct-assignment truncation).

Both put Dirichlet priors on the rows of the transition matrix and on the
initial distribution; they differ in the prior's base measure.

* :class:`FiniteHMM`: :math:`\pi_j \sim \mathrm{Dir}(\alpha\mathbf 1 + \kappa e_j)`,
  :math:`\pi_0 \sim \mathrm{Dir}(\alpha_0\mathbf 1)` over a fixed K states.
* :class:`StickyHDPHMM`: global stick weights
  :math:`\beta = (\beta_1..\beta_K, \beta_{K+1})` with :math:`\beta_k = u_k\prod_{l<k}(1-u_l)`,
  :math:`u_k \sim \mathrm{Beta}(1,\gamma)`, the last entry the mass of all unused states;
  :math:`\pi_j \sim \mathrm{Dir}(\alpha\beta + \kappa e_j)` over K + 1 entries,
  :math:`\pi_0 \sim \mathrm{Dir}(\alpha_0\beta)`.

Variational factors :math:`q(\pi_j) = \mathrm{Dir}(\theta_j)`, with
:math:`\theta_j = a_j + n_j` (prior plus expected transition counts, zero
for the rest column).  The local step uses
:math:`E[\log\pi_{jk}] = \psi(\theta_{jk}) - \psi(\sum_{k'}\theta_{jk'})`.
The allocation part of the ELBO (with q(pi) optimal for the counts) is

.. math::

    \mathcal L_{alloc} = \sum_{j=0}^{K}\bigl[\log B(\theta_j) - \log B(a_j)\bigr]
        \;(+ \textstyle\sum_k (\gamma-1)\log(1-u_k)\ \text{for the HDP}),
    \qquad \log B(a) = \sum_k\log\Gamma(a_k) - \log\Gamma(\sum_k a_k).

The HDP's :math:`\beta` is a point estimate (MAP): each global step maximises
:math:`\mathcal L_{alloc}` over :math:`\mathrm{logit}(u)` with L-BFGS-B from the
previous value, keeping the result only if the objective rose, so a VB
iteration never lowers the ELBO.  :math:`\alpha, \gamma, \kappa` are fixed
hyperparameters (prior means of the paper's hyperpriors, see docs/hmm.md).

Point parameters for scoring: posterior means :math:`E[\pi_{jk}]`, renormalised
over the K active states.
"""

import numpy as np
from scipy.optimize import minimize
from scipy.special import digamma, gammaln

__all__ = ["AllocGlobal", "FiniteHMM", "StickyHDPHMM"]


def _log_beta_fn(a):
    return np.sum(gammaln(a), axis=-1) - gammaln(np.sum(a, axis=-1))


class AllocGlobal:
    """Global allocation parameters: Dirichlet posteriors (and beta for the HDP)."""

    def __init__(self, prior_rows, prior_start, theta_rows, theta_start, beta=None):
        self.prior_rows = prior_rows
        self.prior_start = prior_start
        self.theta_rows = theta_rows
        self.theta_start = theta_start
        self.beta = beta

    @property
    def K(self):
        return self.theta_rows.shape[0]


class _DirichletAllocation:
    supports_moves = False
    name = None

    def get_params(self):
        raise NotImplementedError

    # ---- hooks
    def _priors(self, K, beta):
        raise NotImplementedError

    def init_beta(self, K):
        return None

    # ---- shared maths
    def _posterior(self, K, beta, trans, start):
        pr, ps = self._priors(K, beta)
        Kp = pr.shape[1]
        tr = np.zeros((K, Kp))
        tr[:, :K] = trans
        st = np.zeros(Kp)
        st[:K] = start
        return AllocGlobal(pr, ps, pr + tr, ps + st, beta)

    def global_step(self, K, trans, start, beta=None):
        return self._posterior(K, beta, trans, start)

    def expected_log(self, g):
        """(E[log pi_0] (K,), E[log pi] (K, K)) for the local step."""
        K = g.K
        lP = digamma(g.theta_rows[:, :K]) - digamma(g.theta_rows.sum(axis=1))[:, None]
        lpi = digamma(g.theta_start[:K]) - digamma(g.theta_start.sum())
        return lpi, lP

    def point(self, g):
        """(startprob (K,), transmat (K, K)): posterior means renormalised over active states."""
        K = g.K
        T = g.theta_rows[:, :K]
        s = g.theta_start[:K]
        return s / s.sum(), T / T.sum(axis=1, keepdims=True)

    def elbo(self, g):
        return float(np.sum(_log_beta_fn(g.theta_rows) - _log_beta_fn(g.prior_rows))
                     + _log_beta_fn(g.theta_start) - _log_beta_fn(g.prior_start))

    # ---- moves: beta bookkeeping (no-ops for the finite HMM)
    def beta_merge(self, beta, k, l):
        return beta

    def beta_delete(self, beta, idx):
        return beta

    def beta_birth(self, beta, J):
        return beta


class FiniteHMM(_DirichletAllocation):
    """Finite HMM with Dirichlet priors (fixed number of states; no moves).

    Parameters
    ----------
    alpha : float, default 1.0
        Dirichlet concentration of every transition entry.
    kappa : float, default 0.0
        Extra self-transition mass.
    start_alpha : float, default 1.0
        Dirichlet concentration of every initial-state entry.
    """

    name = "hmm"
    supports_moves = False

    def __init__(self, alpha=1.0, kappa=0.0, start_alpha=1.0):
        self.alpha = alpha
        self.kappa = kappa
        self.start_alpha = start_alpha

    def get_params(self):
        return {"alpha": self.alpha, "kappa": self.kappa, "start_alpha": self.start_alpha}

    def _priors(self, K, beta):
        return (np.full((K, K), float(self.alpha)) + self.kappa * np.eye(K),
                np.full(K, float(self.start_alpha)))


class StickyHDPHMM(_DirichletAllocation):
    """Sticky HDP-HMM, direct-assignment truncation with MAP stick weights.

    Parameters
    ----------
    alpha : float, default 0.1
        Transition concentration.  The paper's hyperprior is Gamma(a=0.5, b=5);
        with Fox et al.'s shape-rate convention its mean is 0.1 (see docs/hmm.md).
    gamma : float, default 10.0
        Top-level GEM concentration (the paper gives no value).
    kappa : float, default 50.0
        Sticky self-transition bias (the paper's value).
    start_alpha : float, default 1.0
        Concentration of the initial-state prior ``Dir(start_alpha * beta)``.
    """

    name = "shdp"
    supports_moves = True

    def __init__(self, alpha=0.1, gamma=10.0, kappa=50.0, start_alpha=1.0):
        self.alpha = alpha
        self.gamma = gamma
        self.kappa = kappa
        self.start_alpha = start_alpha

    def get_params(self):
        return {"alpha": self.alpha, "gamma": self.gamma, "kappa": self.kappa,
                "start_alpha": self.start_alpha}

    def init_beta(self, K):
        return np.full(K + 1, 1.0 / (K + 1))

    def _priors(self, K, beta):
        pr = self.alpha * np.tile(beta, (K, 1))
        pr[np.arange(K), np.arange(K)] += self.kappa
        return pr, self.start_alpha * beta

    # -- beta <-> u
    @staticmethod
    def _u_from_beta(beta):
        K = beta.shape[0] - 1
        rem = 1.0 - np.concatenate([[0.0], np.cumsum(beta[:K])[:-1]])
        return np.clip(beta[:K] / np.maximum(rem, 1e-300), 1e-11, 1.0 - 1e-11)

    @staticmethod
    def _beta_from_u(u):
        c = np.concatenate([[1.0], np.cumprod(1.0 - u)])
        return np.concatenate([u * c[:-1], c[-1:]])

    def _objective(self, eta, K, trans, start):
        """-(L_alloc) and its gradient w.r.t. eta = logit(u)."""
        u = 1.0 / (1.0 + np.exp(-eta))
        beta = self._beta_from_u(u)
        pr, ps = self._priors(K, beta)
        n = np.zeros_like(pr)
        n[:, :K] = trans
        n0 = np.zeros_like(ps)
        n0[:K] = start
        f = (np.sum(gammaln(pr + n) - gammaln(pr)) + np.sum(gammaln(ps + n0) - gammaln(ps))
             + np.sum((self.gamma - 1.0) * np.log1p(-u)))
        g_beta = (self.alpha * np.sum(digamma(pr + n) - digamma(pr), axis=0)
                  + self.start_alpha * (digamma(ps + n0) - digamma(ps)))
        # d beta_k / d u_m: beta_k = u_k c_k ; for k > m (incl. rest): -beta_k / (1 - u_m)
        c = np.concatenate([[1.0], np.cumprod(1.0 - u)])[:-1]
        tail = np.cumsum((g_beta * beta)[::-1])[::-1]            # sum_{k >= m} g_k beta_k
        g_u = g_beta[:K] * c - tail[1:] / (1.0 - u) - (self.gamma - 1.0) / (1.0 - u)
        return -f, -(g_u * u * (1.0 - u))

    def log_prior_u(self, beta):
        """Stick term ``sum_k (gamma - 1) log(1 - u_k)``: the Beta(1, gamma) log-density
        without its ``log gamma`` constant, so an empty stick (u = 0) costs nothing and
        bounds with different K are comparable."""
        u = self._u_from_beta(beta)
        return float(np.sum((self.gamma - 1.0) * np.log1p(-u)))

    def global_step(self, K, trans, start, beta=None, maxiter=15):
        if beta is None or beta.shape[0] != K + 1:
            beta = self.init_beta(K)
        u0 = self._u_from_beta(beta)
        eta0 = np.clip(np.log(u0) - np.log1p(-u0), -25.0, 25.0)
        f0, _ = self._objective(eta0, K, trans, start)
        res = minimize(self._objective, eta0, args=(K, trans, start), jac=True,
                       method="L-BFGS-B", bounds=[(-25.0, 25.0)] * K,
                       options={"maxiter": maxiter})
        if np.isfinite(res.fun) and res.fun < f0:
            beta = self._beta_from_u(1.0 / (1.0 + np.exp(-res.x)))
        return self._posterior(K, beta, trans, start)

    def elbo(self, g):
        return super().elbo(g) + self.log_prior_u(g.beta)

    # -- moves
    def beta_merge(self, beta, k, l):
        b = beta.copy()
        b[k] += b[l]
        return np.delete(b, l)

    def beta_delete(self, beta, idx):
        idx = np.atleast_1d(idx)
        rest = beta[-1] + np.sum(beta[idx])
        b = np.delete(beta[:-1], idx)
        return np.concatenate([b, [rest]])

    def beta_birth(self, beta, J):
        share = beta[-1] / (J + 1)
        return np.concatenate([beta[:-1], np.full(J, share), [share]])

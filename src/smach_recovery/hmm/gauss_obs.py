"""Full-covariance Gaussian emissions (u_t = 1 in :mod:`.mniw`'s regression family)."""

import numpy as np

from .mniw import LinearGaussObs
from .stuck import live_mean, safe_scale

__all__ = ["GaussObs"]


class GaussObs(LinearGaussObs):
    """Full-covariance Gaussian emissions, Normal-inverse-Wishart prior.

    Parameters
    ----------
    kappa0 : float, default 1e-4
        Prior precision scale of the mean, ``mu | Sigma ~ N(0, Sigma / kappa0)``
        (data standardised, so the prior mean is the pooled mean).
    **kw
        See :class:`LinearGaussObs`.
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
            return mu, safe_scale(X.std(axis=0), np.abs(mu))
        mu, w, n = live_mean(X, live)
        sd = np.sqrt((w * (X - mu) ** 2).sum(axis=0) / np.maximum(n, 1))
        return mu, safe_scale(sd, np.abs(mu))

    def regressors(self, X):
        return np.ones((X.shape[0], 1)), np.ones(X.shape[0], dtype=bool)

    def prior_M_V(self, D):
        return np.zeros((D, 1)), np.array([[float(self.kappa0)]])

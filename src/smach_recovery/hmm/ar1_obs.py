r"""First-order vector-autoregressive emissions (u_t = x_{t-1} in :mod:`.mniw`'s regression family).

The paper's VAR(1) :math:`x_t = A_k x_{t-1} + e_t`; the first step of a sequence has no
predecessor and is scored by the state-independent :math:`\mathcal N(0, C)`.
"""

import numpy as np

from .mniw import LinearGaussObs
from .stuck import live_mean, safe_scale

__all__ = ["AR1Obs"]


class AR1Obs(LinearGaussObs):
    """First-order vector-autoregressive Gaussian emissions, MNIW prior (M0 = 0, K = I).

    Parameters
    ----------
    center : bool, default True
        Centre on the pooled training mean before scaling (see :meth:`standardizer`);
        ``False``: divide by the training maximum of ``|x_d|`` only.
    **kw
        See :class:`LinearGaussObs`.
    """

    name = "ar1"
    first_step_modelled = False
    #: E[Sigma_k] a priori = the covariance of one step's change, not of the levels (bnpy's
    #: ``covfirstdiff``): a state's Sigma is a VAR innovation; see docs/realdata.md
    default_prior_cov = "firstdiff"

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
            return mu, safe_scale(np.max(np.abs(X - mu), axis=0), np.abs(mu))
        mu = live_mean(X, live)[0] if self.center else np.zeros(X.shape[1])
        spread = np.max(np.where(live, np.abs(X - mu), 0.0), axis=0)
        return mu, safe_scale(spread, np.abs(mu))

    def regressors(self, X):
        U = np.zeros_like(X)
        U[1:] = X[:-1]
        modelled = np.ones(X.shape[0], dtype=bool)
        modelled[0] = False
        return U, modelled

    def prior_M_V(self, D):
        return np.zeros((D, D)), np.eye(D)

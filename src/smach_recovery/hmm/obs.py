"""Observation models: full-covariance Gaussian and first-order VAR Gaussian (re-exported here).

* :mod:`.mniw` — the conjugate family both belong to (the maths: prior, statistics,
  posterior, expected log-likelihood, ELBO) and the :class:`MNIW` parameters;
* :mod:`.gauss_obs` — :class:`GaussObs` (u_t = 1); :mod:`.ar1_obs` — :class:`AR1Obs`
  (u_t = x_{t-1});
* :mod:`.kernel` — :class:`PointKernel`, scoring with point parameters (robust form);
* :mod:`.stuck` — dead sensors: :func:`stuck_mask`, :func:`stuck_min_run`,
  :func:`robust_standardizer`;
* :mod:`.linalg` — Cholesky with jitter and the other small numerical helpers.
"""

from .ar1_obs import AR1Obs
from .gauss_obs import GaussObs
from .kernel import PointKernel
from .mniw import MNIW, LinearGaussObs
from .stuck import robust_standardizer, run_lengths, stuck_mask, stuck_min_run

__all__ = ["MNIW", "LinearGaussObs", "GaussObs", "AR1Obs", "PointKernel", "stuck_mask", "stuck_min_run",
           "run_lengths", "robust_standardizer"]

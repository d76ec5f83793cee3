r"""The allocation × observation composition and plain coordinate-ascent VB.

A learning algorithm only talks to :class:`Composite`:

* :meth:`Composite.local_step` — forward-backward under the expected log
  potentials -> :class:`~smach_recovery.hmm.suffstats.SuffStats` of one batch;
* :meth:`Composite.global_step` — conjugate posteriors (and the HDP's beta)
  from summed statistics;
* :meth:`Composite.elbo` — the evidence lower bound

.. math::

    \mathcal L = \mathcal L_{obs} + \mathcal L_{alloc} + H[q(z)] + c,

  where c is the model-independent part (log-density of each AR first step under
  the pooled Gaussian and the log-Jacobian of the internal standardisation), so
  that :math:`\mathcal L \le \log p(x)` in raw units.

Each VB iteration is local step (maximises over q(z)) then global step
(maximises over q(theta), q(pi), beta), so the ELBO never decreases;
:class:`ELBOMonitor` raises on NaN and warns on a drop.
"""

import warnings

import numpy as np

from .forward import forward_backward
from .suffstats import SuffStats

__all__ = ["SeqBatch", "Globals", "Composite", "ELBOMonitor", "run_vb", "ConvergenceWarning"]


class ConvergenceWarning(UserWarning):
    """The ELBO decreased (should not happen) or the fit did not converge."""


class SeqBatch:
    """Standardised sequences of one batch, with everything the local step reuses.

    Parameters
    ----------
    seqs : list of ndarray (T_n, D)
        Standardised sequences.
    obs : observation model
    logjac : float
        ``-sum(log scale)`` of the standardisation (added per time step).
    init_cov : ndarray (D, D) or None
        Covariance of the state-independent first-step Gaussian (AR only).
    live : list of bool arrays (T_n,) or None
        Rows without missing (stuck) values; the others are not explained by the states
        (like an AR first step, they enter the bound through the constant only).
    """

    def __init__(self, seqs, obs, logjac, init_cov, live=None):
        self.lengths = np.array([s.shape[0] for s in seqs], dtype=int)
        self.X = np.concatenate(seqs, axis=0)
        Us, mods = zip(*(obs.regressors(s) for s in seqs))
        self.Y = np.concatenate([self.X, np.concatenate(Us, axis=0)], axis=1)
        self.modelled = np.concatenate(mods)
        self.live = np.ones(self.X.shape[0], dtype=bool) if live is None else np.concatenate(live)
        self.modelled = self.modelled & self.live
        self.D = self.X.shape[1]
        N, Tmax = len(seqs), int(self.lengths.max())
        starts = np.concatenate([[0], np.cumsum(self.lengths)[:-1]])
        self.starts = starts
        self.valid = np.arange(Tmax)[None, :] < self.lengths[:, None]
        self.Ym = self.Y[self.modelled]
        const = logjac * self.X.shape[0]
        if not np.all(self.modelled):
            C = np.asarray(init_cov)
            Lc = np.linalg.cholesky(C)
            Z = np.linalg.solve(Lc, self.X[~self.modelled].T)
            const += float(np.sum(-0.5 * self.D * np.log(2 * np.pi) - np.sum(np.log(np.diag(Lc)))
                                  - 0.5 * np.sum(Z * Z, axis=0)))
        self.const = const
        self.n_steps = int(self.X.shape[0])

    def pad(self, A):
        out = np.zeros(self.valid.shape + A.shape[1:])
        out[self.valid] = A
        return out

    def unpad(self, A):
        return A[self.valid]


class Globals:
    """Global variational parameters: allocation part and observation posterior."""

    def __init__(self, alloc, obs):
        self.alloc = alloc
        self.obs = obs

    @property
    def K(self):
        return self.alloc.K


class Composite:
    """An allocation model × an observation model with a data-dependent prior.

    Parameters
    ----------
    allocation : FiniteHMM or StickyHDPHMM
    observation : GaussObs or AR1Obs
    obs_prior : MNIW
        Prior (K = 1) built by ``observation.make_prior``.
    """

    def __init__(self, allocation, observation, obs_prior):
        self.allocation = allocation
        self.observation = observation
        self.obs_prior = obs_prior

    # ----------------------------------------------------------------- steps
    def stats_from_resp(self, batch, R, trans, start, entropy):
        D = batch.D
        Rm = R[batch.modelled]
        N, Sxx, Sxu, Suu = self.observation.suff_stats(batch.Ym, Rm, D)
        K = R.shape[1]
        return SuffStats(K, {
            "N": (N, 1), "Sxx": (Sxx, 1), "Sxu": (Sxu, 1), "Suu": (Suu, 1),
            "trans": (trans, 2), "start": (start, 1),
            "entropy": (entropy, 0), "const": (batch.const, 0), "n_steps": (batch.n_steps, 0),
        })

    def local_step(self, batch, glob, return_resp=False):
        """Forward-backward on one batch; returns its SuffStats (and flat resp)."""
        E = self.observation.expected_loglik(glob.obs, batch.Y)
        E[~batch.modelled] = 0.0
        lpi, lP = self.allocation.expected_log(glob.alloc)
        resp, trans, _, H = forward_backward(lpi, lP, batch.pad(E), batch.lengths)
        R = batch.unpad(resp)
        start = resp[:, 0].sum(axis=0)
        ss = self.stats_from_resp(batch, R, trans, start, H)
        if return_resp:
            return ss, R
        return ss

    def hard_stats(self, batch, labels, K):
        """Statistics of hard assignments (initialisation, proposals); entropy 0."""
        R = np.zeros((labels.shape[0], K))
        R[np.arange(labels.shape[0]), labels] = 1.0
        trans = np.zeros((K, K))
        start = np.zeros(K)
        for s, T in zip(batch.starts, batch.lengths):
            z = labels[s:s + T]
            start[z[0]] += 1.0
            np.add.at(trans, (z[:-1], z[1:]), 1.0)
        return self.stats_from_resp(batch, R, trans, start, 0.0)

    def global_step(self, ss, beta=None):
        K = ss.K
        post = self.observation.posterior(self.obs_prior, ss["N"], ss["Sxx"], ss["Sxu"], ss["Suu"])
        if beta is None:
            beta = self.allocation.init_beta(K)
        ag = self.allocation.global_step(K, ss["trans"], ss["start"], beta)
        return Globals(ag, post)

    def elbo(self, ss, glob):
        return (self.observation.elbo(self.obs_prior, glob.obs, ss["N"])
                + self.allocation.elbo(glob.alloc) + float(ss["entropy"]) + float(ss["const"]))

    # ----------------------------------------------------------- utilities
    def lap(self, batches, glob):
        """One local step over every batch with fixed globals -> list of SuffStats."""
        return [self.local_step(b, glob) for b in batches]


def total(stats_list):
    out = stats_list[0]
    for s in stats_list[1:]:
        out = out + s
    return out


class ELBOMonitor:
    """Records the ELBO; raises on NaN, warns on a drop, decides convergence.

    Parameters
    ----------
    tol : float
        Converged when the gain per time step falls below ``tol``.
    n_steps : int
        Total number of time steps (for the per-step gain).
    """

    def __init__(self, tol, n_steps):
        self.tol = tol
        self.n_steps = max(int(n_steps), 1)
        self.history = []

    def report(self, value, allow_drop=False):
        if not np.isfinite(value):
            raise FloatingPointError(f"ELBO is not finite ({value}) after {len(self.history)} iterations")
        if self.history and not allow_drop:
            prev = self.history[-1]
            if value < prev - 1e-8 * max(abs(prev), 1.0):
                warnings.warn(f"ELBO decreased from {prev:.6f} to {value:.6f}", ConvergenceWarning)
        self.history.append(float(value))

    @property
    def converged(self):
        if len(self.history) < 2:
            return False
        return (self.history[-1] - self.history[-2]) / self.n_steps < self.tol


def run_vb(comp, batches, glob, max_iter=100, tol=1e-5, callback=None):
    """Plain coordinate-ascent VB over all data (every batch, then one global step).

    Returns
    -------
    glob : Globals
    monitor : ELBOMonitor
    stats : list of SuffStats (per batch, from the last local step)
    """
    mon = ELBOMonitor(tol, sum(b.n_steps for b in batches))
    beta = glob.alloc.beta
    stats = None
    for _ in range(max_iter):
        stats = comp.lap(batches, glob)
        ss = total(stats)
        glob = comp.global_step(ss, beta)
        beta = glob.alloc.beta
        mon.report(comp.elbo(ss, glob))
        if callback is not None:
            callback(glob, mon)
        if mon.converged:
            break
    return glob, mon, stats

r"""The estimator: sticky HDP-HMM / finite HMM with VAR(1) or Gaussian emissions.

hmmlearn / scikit-learn contract: ``__init__`` stores hyperparameters only,
learned attributes end in ``_``, ``fit(X, lengths)`` returns ``self``.  Many
sequences are either one concatenated ``(sum T_n, D)`` array plus ``lengths``
or a list of ``(T_n, D)`` arrays.

Scale handling lives inside the model: every dimension is transformed with
constants from the training data, ``(x - shift) / scale`` (VAR(1): the pooled
mean and the maximum of ``|x - mean|``, the paper's [-1, 1] scaling after
centring, see :meth:`AR1Obs.standardizer`; Gaussian: mean and standard
deviation); a dimension without spread (a dead sensor) keeps scale 1.  All
log-likelihoods include the log-Jacobian, so they are densities of the raw
input and comparable between models fitted on different data.

Scoring (``score``, ``loglik_curve``, ``predict``, the online filter) uses
point parameters: the posterior means of W (A or mu), Sigma and of the
transition rows / initial distribution.
"""

import os
import time

import numpy as np

from ..errors import ConfigError, DataError, ModelFileError
from ._blas import single_threaded_blas
from .alloc import AllocGlobal, FiniteHMM, StickyHDPHMM
from .ar1_obs import AR1Obs
from .files import JSON_NAME, read_model_files, save_model
from .kernel import IncrementKernel
from .forward import ChunkScorer, forward_curve, LOG_FLOOR, OnlineFilter, log_forward, loglik_after, viterbi
from .gauss_obs import GaussObs
from .memovb import MemoVB
from .mniw import MNIW
from .params import check_params
from .state import check_state_arrays, jsonable, parse_state_header
from .stuck import dead_sensor_rule, robust_standardizer
from .vb import Composite, Globals, SeqBatch, run_vb, total

__all__ = ["IntrospectionHMM", "check_sequences", "ALLOCATIONS", "OBSERVATIONS", "ALGORITHMS"]

ALLOCATIONS = {"shdp": StickyHDPHMM, "hmm": FiniteHMM}
OBSERVATIONS = {"ar1": AR1Obs, "gauss": GaussObs}
ALGORITHMS = ("memovb", "vb")


def check_sequences(X, lengths=None, n_features=None, what="X"):
    """Validate input and return a list of float (T_n, D) arrays.

    Raises
    ------
    DataError
        Wrong dimensionality, empty sequences, NaN/inf, lengths that do not add
        up, or a feature count different from ``n_features``.
    """
    if isinstance(X, (list, tuple)):
        if lengths is not None:
            raise DataError(f"{what}: give either a list of sequences or an array plus lengths, not both")
        seqs = [np.asarray(s, dtype=float) for s in X]
    else:
        X = np.asarray(X, dtype=float)
        if X.ndim != 2:
            raise DataError(f"{what}: expected a 2-D array (T, D), got shape {X.shape}")
        if lengths is None:
            seqs = [X]
        else:
            lengths = np.asarray(lengths, dtype=int)
            if lengths.ndim != 1 or np.any(lengths < 1) or lengths.sum() != X.shape[0]:
                raise DataError(f"{what}: lengths must be positive and sum to {X.shape[0]} rows, got {lengths.tolist()}")
            seqs = np.split(X, np.cumsum(lengths)[:-1])
    if not seqs:
        raise DataError(f"{what}: no sequences")
    for i, s in enumerate(seqs):
        if s.ndim != 2 or s.shape[0] < 1 or s.shape[1] < 1:
            raise DataError(f"{what}: sequence {i} must be a non-empty 2-D array (T, D), got shape {s.shape}")
        if not np.all(np.isfinite(s)):
            bad = np.argwhere(~np.isfinite(s))[0]
            raise DataError(f"{what}: sequence {i} has a non-finite value at row {bad[0]}, column {bad[1]}")
    D = seqs[0].shape[1]
    for i, s in enumerate(seqs):
        if s.shape[1] != D:
            raise DataError(f"{what}: sequence {i} has {s.shape[1]} features, sequence 0 has {D}")
    if n_features is not None and D != n_features:
        raise DataError(f"{what}: model expects {n_features} features per step, got {D}")
    return seqs


def increments_of(seqs, what="X"):
    """The one-step increments ``x[1:] - x[:-1]`` of each sequence (``increments=True``); a
    sequence needs two rows."""
    short = [i for i, s in enumerate(seqs) if s.shape[0] < 2]
    if short:
        raise DataError(f"{what}: a model of increments needs sequences of >= 2 rows; sequence {short[0]} has 1")
    return [np.diff(s, axis=0) for s in seqs]


class IntrospectionHMM:
    """Sticky HDP-HMM (or finite HMM) with VAR(1) or Gaussian emissions.

    Parameters
    ----------
    alloc : {"shdp", "hmm"} or allocation object, default "shdp"
    obs : {"ar1", "gauss"} or observation object, default "ar1"
    algo : {"memovb", "vb"}, default "memovb"
    n_states : int, default 10
        Initial number of states (the truncation level K).
    max_states : int or None
        Births never exceed this; ``None`` -> ``max(n_states, 10)``.
    alpha, gamma, kappa, start_alpha : float or None
        Allocation hyperparameters; ``None`` -> the allocation model's default
        (sHDP: alpha 0.1, gamma 10, kappa 50).
    sF : float, default 1.0
    nu : float or None (-> D + 2)
    cov_floor : float, default 1e-3
    prior_cov : {"covdata", "firstdiff"} or None
        The prior's scatter, ``E[Sigma] = sF C``: C of the levels ("covdata", bnpy's) or of one
        step's change ("firstdiff", the innovation scale of a VAR state); None -> the
        observation model's default (VAR(1): "firstdiff", Gaussian: "covdata"; docs/realdata.md).
    n_batches : int, default 2
        Batches of memoized VB.
    max_iter : int, default 100
        Laps (memoVB) or iterations (VB).
    tol : float, default 1e-5
        Convergence: ELBO gain per time step.
    moves : tuple of str, default ("birth", "merge", "delete")
    standardize : bool, default True
    robust : bool, default True
        Dead-sensor handling (docs/hmm.md, "Dead sensors"): a feature without a live training
        value is dead (missing in training, scored by a Cauchy); a live feature's values are all
        training data, and at scoring a value is missing once it has been flat for longer than
        the feature ever was in training; the standardisation uses live values only; each step's
        emission is contaminated by an outlier density, and covariances are floored.
        ``False``: the plain Gaussian model on all values.
    outlier_rate : float, default 0.0
        ``eps`` of the contaminated emission (robust scoring only).  0 (the default since
        issue 12): no contamination -- the outlier density caps every step near ``log(eps)``
        and hides how far an anomaly is from the model (docs/realdata.md, "The outlier
        floor"); a class model that must not be swung by one bad reading can set e.g. 1e-4
        (the mock-world bundle's class models do, ``config/introspection.yaml``).
    var_floor : float, default 1e-6
        Added to the diagonal of every scoring covariance, in standardised units
        (robust scoring only).
    increments : bool, default False
        Model the one-step increments ``dx_t = x_t - x_{t-1}`` instead of the levels: every
        state's emission is then a density of ``dx_t`` (with VAR(1), ``dx_t = A_k dx_{t-1} +
        e_t``: a unit root, so a sequence at another level than the training ones is not
        penalised for it, and a ramp is predicted to go on), the first row of a sequence carries
        no density (log b = 0), and the standardisation, dead-sensor rule and learned
        parameters (``means_``, ``covars_``) are those of the increments.  Measured on the real
        recordings (docs/realdata.md, "Where the false alarms come from"): better
        identification, worse classification (a class told by its level).
    random_state : int, Generator or None
    verbose : bool

    Attributes
    ----------
    n_states_ : int
        Active states (expected occupancy >= 1 step).
    startprob_ : ndarray (K,)
    transmat_ : ndarray (K, K)
    elbo_ : float
    elbo_history_ : list of float
    n_iter_ : int
    fit_time_ : float
    n_features_in_ : int
    """

    def __init__(self, alloc="shdp", obs="ar1", algo="memovb", n_states=10, max_states=None,
                 alpha=None, gamma=None, kappa=None, start_alpha=None, sF=1.0, nu=None,
                 cov_floor=1e-3, prior_cov=None, n_batches=2, max_iter=100, tol=1e-5,
                 moves=("birth", "merge", "delete"), standardize=True, robust=True,
                 outlier_rate=0.0, var_floor=1e-6, increments=False, random_state=None, verbose=False):
        self.alloc = alloc
        self.obs = obs
        self.algo = algo
        self.n_states = n_states
        self.max_states = max_states
        self.alpha = alpha
        self.gamma = gamma
        self.kappa = kappa
        self.start_alpha = start_alpha
        self.sF = sF
        self.nu = nu
        self.cov_floor = cov_floor
        self.prior_cov = prior_cov
        self.n_batches = n_batches
        self.max_iter = max_iter
        self.tol = tol
        self.moves = moves
        self.standardize = standardize
        self.robust = robust
        self.outlier_rate = outlier_rate
        self.var_floor = var_floor
        self.increments = increments
        self.random_state = random_state
        self.verbose = verbose

    def get_params(self):
        return {k: getattr(self, k) for k in (
            "alloc", "obs", "algo", "n_states", "max_states", "alpha", "gamma", "kappa",
            "start_alpha", "sF", "nu", "cov_floor", "prior_cov", "n_batches", "max_iter", "tol", "moves",
            "standardize", "robust", "outlier_rate", "var_floor", "increments", "random_state", "verbose")}

    # ------------------------------------------------------------ building
    def _make_allocation(self):
        if not isinstance(self.alloc, str):
            return self.alloc
        if self.alloc not in ALLOCATIONS:
            raise ConfigError(f"alloc must be one of {sorted(ALLOCATIONS)}, got {self.alloc!r}")
        kw = {k: getattr(self, k) for k in ("alpha", "gamma", "kappa", "start_alpha")
              if getattr(self, k) is not None}
        if self.alloc == "hmm":
            kw.pop("gamma", None)
        return ALLOCATIONS[self.alloc](**kw)

    def _make_observation(self):
        if not isinstance(self.obs, str):
            return self.obs
        if self.obs not in OBSERVATIONS:
            raise ConfigError(f"obs must be one of {sorted(OBSERVATIONS)}, got {self.obs!r}")
        return OBSERVATIONS[self.obs](sF=self.sF, nu=self.nu, cov_floor=self.cov_floor, prior_cov=self.prior_cov)

    def _check_hyper(self):
        check_params(self.get_params())

    # ------------------------------------------------------------ fitting
    def fit(self, X, lengths=None):
        """Fit by memoized VB (with moves) or plain VB from a random block initialisation.

        Returns
        -------
        self
        """
        with single_threaded_blas():
            return self._fit(X, lengths)

    def _fit(self, X, lengths):
        """The fixed training loop: initialise, run the VB algorithm, tidy up, store."""
        self._check_hyper()
        t0 = time.perf_counter()
        seqs = check_sequences(X, lengths)
        n_features = int(seqs[0].shape[1])
        if self.increments:
            seqs = increments_of(seqs)
        rng = np.random.default_rng(self.random_state)
        allocation, observation = self._make_allocation(), self._make_observation()
        stuck_run, stuck = self._init_missing(seqs)
        shift, scale, known = self._init_standardizer(observation, seqs, stuck)
        std, live = self._standardize(seqs, stuck, shift, scale, known)
        prior, C = self._init_prior(observation, std, live)
        comp = Composite(allocation, observation, prior)
        batches = self._init_batches(observation, std, live, -float(np.sum(np.log(scale))), C)
        glob, stats = self._init_globals(comp, batches, rng)
        glob, mon, stats = self._run_algorithm(comp, batches, glob, stats)
        ss, glob = self._drop_empty_states(comp, total(stats), glob, mon)
        self.allocation_, self.observation_ = allocation, observation
        self.obs_prior_, self.init_cov_ = prior, C
        self.shift_, self.scale_, self.known_, self.stuck_run_ = shift, scale, known, stuck_run
        self.globals_ = glob
        self.state_counts_ = ss["N"].copy() if observation.first_step_modelled else ss["N"] + ss["start"]
        self.elbo_, self.elbo_history_ = float(mon.history[-1]), list(mon.history)
        self.n_features_in_ = n_features
        self.fit_time_ = time.perf_counter() - t0
        self._set_point()
        return self

    def _init_missing(self, seqs):
        """``(stuck_run (D,), [missing mask (T_n, D)])``.

        Robust fits treat stuck values (exact repeats, incl. the first value of a run)
        as missing data (docs/hmm.md, "Dead sensors"); otherwise nothing is missing."""
        if self.robust:
            return dead_sensor_rule(seqs)
        D = seqs[0].shape[1]
        return np.full(D, 2, dtype=np.int64), [np.zeros(s.shape, dtype=bool) for s in seqs]

    def _init_standardizer(self, observation, seqs, stuck):
        """``(shift, scale, known)``, each (D,); ``known``: the dimension has a live training value."""
        if self.standardize:
            return robust_standardizer(observation, seqs, stuck)
        D = seqs[0].shape[1]
        return np.zeros(D), np.ones(D), ~np.all(np.concatenate(stuck, axis=0), axis=0)

    @staticmethod
    def _standardize(seqs, stuck, shift, scale, known):
        """Standardised training sequences and their live rows (no missing known value).

        Missing values become 0, the training mean (used as regressors and by the
        initialisation; the rows are not explained by the states)."""
        std, live = [], []
        for s, st in zip(seqs, stuck):
            z = (s - shift) / scale
            z[st] = 0.0
            std.append(z)
            live.append(~np.any(st[:, known], axis=1))
        return std, live

    @staticmethod
    def _init_prior(observation, std, live):
        """The data-dependent observation prior and first-step covariance, from the live rows
        (and the first differences between consecutive live rows of a sequence)."""
        rows = np.concatenate(live)
        Z = np.concatenate(std, axis=0)
        dX = None
        if observation.prior_cov == "firstdiff":
            dX = np.concatenate([(z[1:] - z[:-1])[l[1:] & l[:-1]] for z, l in zip(std, live)], axis=0)
        return observation.make_prior(Z[rows] if rows.sum() >= 2 else Z, dX)

    def _init_batches(self, observation, std, live, logjac, init_cov):
        """Deal the sequences, longest first, round-robin into ``n_batches`` similar
        :class:`SeqBatch` es (one for plain VB)."""
        n_b = 1 if self.algo == "vb" else max(1, min(int(self.n_batches), len(std)))
        order = np.argsort([-s.shape[0] for s in std], kind="stable")
        return [SeqBatch([std[j] for j in order[i::n_b]], observation, logjac, init_cov,
                         live=[live[j] for j in order[i::n_b]])
                for i in range(n_b)]

    def _init_globals(self, comp, batches, rng):
        """Globals (and per-batch statistics) of a random block labelling with ``n_states`` states."""
        K = int(self.n_states)
        stats = [comp.hard_stats(b, np.concatenate(self._init_labels(b.lengths, K, rng)), K)
                 for b in batches]
        return comp.global_step(total(stats), comp.allocation.init_beta(K)), stats

    @staticmethod
    def _init_labels(lengths, K, rng):
        """Random contiguous blocks, each given a random state; one label array per sequence."""
        out = []
        for T in lengths:
            T = int(T)
            mean_len = max(10.0, T / max(K, 1))
            z = np.empty(T, dtype=int)
            t = 0
            while t < T:
                n = int(rng.geometric(1.0 / mean_len))
                z[t:t + n] = rng.integers(K)
                t += n
            out.append(z)
        return out

    def _run_algorithm(self, comp, batches, glob, stats):
        """Memoized VB with moves or plain VB (each: local step -> global step -> ELBO ->
        monitor, until converged) -> ``(globals, ELBOMonitor, per-batch statistics)``."""
        if self.algo == "memovb":
            max_states = int(self.max_states) if self.max_states is not None else max(int(self.n_states), 10)
            driver = MemoVB(comp, batches, moves=self.moves, max_laps=int(self.max_iter), tol=self.tol,
                            max_states=max_states, log=print if self.verbose else None)
            glob, mon, stats = driver.run(glob, stats)
            self.n_iter_ = driver.n_laps
            self.moves_accepted_, self.moves_proposed_ = dict(driver.accepted), dict(driver.proposed)
        else:
            glob, mon, stats = run_vb(comp, batches, glob, max_iter=int(self.max_iter), tol=self.tol)
            self.n_iter_ = len(mon.history)
            self.moves_accepted_, self.moves_proposed_ = {}, {}
        return glob, mon, stats

    @staticmethod
    def _drop_empty_states(comp, ss, glob, mon):
        """Remove the states with no mass left (changes the bound by ~0) -> ``(ss, glob)``."""
        empty = np.flatnonzero(ss["N"] + ss["start"] < 1e-6)
        if comp.allocation.supports_moves and 0 < empty.size < ss.K:
            beta = comp.allocation.beta_delete(glob.alloc.beta, empty)
            ss = ss.remove_states(empty)
            glob = comp.global_step(ss, beta)
            mon.report(comp.elbo(ss, glob), allow_drop=True)
        return ss, glob

    def _set_point(self):
        g = self.globals_
        self.startprob_, self.transmat_ = self.allocation_.point(g.alloc)
        self.n_states_ = int(np.sum(self.state_counts_ >= 1.0))
        self._kernel = self._make_kernel()

    def _make_kernel(self):
        kernel = self.observation_.point_kernel(
            self.globals_.obs, self.init_cov_, self.shift_, self.scale_, robust=bool(self.robust),
            known=self.known_, outlier_rate=float(self.outlier_rate), var_floor=float(self.var_floor),
            min_run=self.stuck_run_)
        return IncrementKernel(kernel) if self.increments else kernel

    def _check_fitted(self):
        if not hasattr(self, "globals_"):
            raise ConfigError("this IntrospectionHMM is not fitted yet; call fit() or load() first")

    # ------------------------------------------------------------ learned parameters
    @property
    def means_(self):
        """Regression matrices W_k in raw units: A_k (K, D, D) for VAR(1), mu_k (K, D) for Gauss."""
        self._check_fitted()
        M = self.globals_.obs.M
        s = self.scale_
        if self.observation_.first_step_modelled:
            return self.shift_[None, :] + M[:, :, 0] * s[None, :]
        return M * s[None, :, None] / s[None, None, :]

    @property
    def covars_(self):
        """Posterior-mean noise covariances in raw units (K, D, D)."""
        self._check_fitted()
        S = self.globals_.obs.mean_sigma()
        return S * self.scale_[None, :, None] * self.scale_[None, None, :]

    # ------------------------------------------------------------ scoring
    def _log_b(self, seq):
        return self._kernel.log_b(seq)

    def _log_params(self):
        """``(log startprob (K,), log transmat (K, K))`` of the point parameters."""
        self._check_fitted()
        return np.log(self.startprob_), np.log(self.transmat_)

    def _prepare(self, X, lengths):
        self._check_fitted()
        return check_sequences(X, lengths, n_features=self.n_features_in_)

    def loglik_curve(self, X, lengths=None):
        """Per-step curves ``L_t = log p(x_{1:t})``, one array (T_n,) per sequence."""
        lpi, lP = self._log_params()
        seqs = self._prepare(X, lengths)
        with single_threaded_blas():
            return [forward_curve(lpi, lP, self._log_b(s)) for s in seqs]

    def forward_gradient(self, X, lengths=None):
        """``grad L_t = L_t - L_{t-1}`` (with ``L_0 = 0``), one array per sequence."""
        return [np.diff(L, prepend=0.0) for L in self.loglik_curve(X, lengths)]

    def score_sequences(self, X, lengths=None):
        """Log-likelihood of each sequence, shape (N,)."""
        return np.array([L[-1] for L in self.loglik_curve(X, lengths)])

    def score(self, X, lengths=None):
        """Total log-likelihood ``sum_n log p(x^(n))``."""
        return float(np.sum(self.score_sequences(X, lengths)))

    def score_after(self, X, start, lengths=None):
        """Conditional log-likelihood ``log p(x_{start:T} | x_{0:start})`` summed over the
        sequences: the forward filter runs over every row, the first ``start`` rows are its
        context and are not scored (``start = 0``: :meth:`score`)."""
        start = int(start)
        if start < 0:
            raise DataError(f"score_after: start must be >= 0, got {start}")
        total = 0.0
        for L in self.loglik_curve(X, lengths):
            if start >= len(L):
                raise DataError(f"score_after: start {start} leaves no row of a {len(L)}-row sequence to score")
            total += loglik_after(L, start)
        return total

    def score_samples(self, X, lengths=None):
        """hmmlearn-style: (total log-likelihood, posteriors (sum T, K))."""
        lpi, lP = self._log_params()
        total_ll, post = 0.0, []
        for s in self._prepare(X, lengths):
            lb = self._log_b(s)
            la, L = log_forward(lpi, lP, lb)
            # backward pass in log space
            T, K = lb.shape
            lbeta = np.zeros((T, K))
            for t in range(T - 2, -1, -1):
                a = np.maximum(lP, LOG_FLOOR) + (lb[t + 1] + lbeta[t + 1])[None, :]
                m = a.max(axis=1, keepdims=True)
                lbeta[t] = (m + np.log(np.exp(a - m).sum(axis=1, keepdims=True)))[:, 0]
            g = la + lbeta - L[-1]
            post.append(np.exp(g))
            total_ll += L[-1]
        return float(total_ll), np.concatenate(post, axis=0)

    def decode(self, X, lengths=None):
        """Viterbi: (log-probability of the best paths, concatenated state path)."""
        lpi, lP = self._log_params()
        lp, paths = 0.0, []
        for s in self._prepare(X, lengths):
            v, p = viterbi(lpi, lP, self._log_b(s))
            lp += v
            paths.append(p)
        return lp, np.concatenate(paths)

    def predict(self, X, lengths=None):
        """Viterbi state path, concatenated over sequences."""
        return self.decode(X, lengths)[1]

    def chunk_scorer(self):
        """A fresh :class:`~smach_recovery.hmm.forward.ChunkScorer` (incremental ``score``)."""
        self._check_fitted()
        run = np.max(self.stuck_run_)
        # the causal stuck rule and the VAR lag; one row more for the increments' difference
        return ChunkScorer(*self._log_params(), self._kernel, int(run) + 2 + int(bool(self.increments)))

    def online_filter(self):
        """A fresh :class:`~smach_recovery.hmm.forward.OnlineFilter` on this model."""
        self._check_fitted()
        kernel = self._make_kernel()
        return OnlineFilter(np.log(self.startprob_), self.transmat_, kernel)

    # ------------------------------------------------------------ files
    def save(self, directory, atomic=True):
        """Write ``model.npz`` + ``model.json`` (schema-versioned, no pickle); ``atomic``: replace
        ``directory`` as one unit (see :func:`~smach_recovery.hmm.files.save_model`)."""
        save_model(self, directory, atomic=atomic)

    @classmethod
    def load(cls, directory):
        """Read a model written by :meth:`save` (:class:`ModelFileError` naming the file otherwise)."""
        header, arrays = read_model_files(directory)
        return cls.from_state(header, arrays, source=os.path.join(os.fspath(directory), JSON_NAME))

    def to_state(self):
        """``(header, arrays)``: the JSON-able description and the float arrays of a fitted model."""
        self._check_fitted()
        g = self.globals_
        D = self.n_features_in_
        arrays = {
            "obs_nu": g.obs.nu, "obs_B": g.obs.B, "obs_M": g.obs.M, "obs_V": g.obs.V,
            "prior_nu": self.obs_prior_.nu, "prior_B": self.obs_prior_.B,
            "prior_M": self.obs_prior_.M, "prior_V": self.obs_prior_.V,
            "alloc_prior_rows": g.alloc.prior_rows, "alloc_prior_start": g.alloc.prior_start,
            "alloc_theta_rows": g.alloc.theta_rows, "alloc_theta_start": g.alloc.theta_start,
            "init_cov": self.init_cov_, "shift": self.shift_, "scale": self.scale_,
            "state_counts": self.state_counts_,
            "known_dims": np.asarray(self.known_, float),
            "stuck_run": np.asarray(self.stuck_run_, float),
        }
        if g.alloc.beta is not None:
            arrays["alloc_beta"] = g.alloc.beta
        header = {
            "alloc": self.allocation_.name,
            "alloc_params": jsonable(self.allocation_.get_params()),
            "obs": self.observation_.name,
            "obs_params": jsonable(self.observation_.get_params()),
            "params": {k: jsonable(v) for k, v in self.get_params().items()
                       if k not in ("alloc", "obs", "random_state")},
            "n_features": int(D),
            "n_states": int(g.K),
            "n_active_states": int(self.n_states_),
            "elbo": float(self.elbo_),
            "n_iter": int(self.n_iter_),
        }
        return header, arrays

    @classmethod
    def from_state(cls, header, arrays, source="model state"):
        """The model described by :meth:`to_state`'s ``(header, arrays)``; every hyperparameter is
        range-checked and every array's shape checked.  :class:`ModelFileError` naming ``source``."""
        alloc, obs, params, D, K = parse_state_header(header, source, ALLOCATIONS, OBSERVATIONS)
        try:
            allocation = ALLOCATIONS[alloc](**check_params(header["alloc_params"], source, allow_default=False))
            observation = OBSERVATIONS[obs](**check_params(header["obs_params"], source, allow_default=False))
            model = cls(alloc=alloc, obs=obs, **check_params(params, source))
        except (ConfigError, TypeError) as exc:
            raise ModelFileError(f"{source}: invalid model parameters ({exc})") from None
        a = check_state_arrays(arrays, observation.n_regressors(D), D, K, source)
        try:
            model.obs_prior_ = MNIW(a["prior_nu"], a["prior_B"], a["prior_M"], a["prior_V"])
            obs_post = MNIW(a["obs_nu"], a["obs_B"], a["obs_M"], a["obs_V"])
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise ModelFileError(f"{source}: model parameters are invalid ({exc})") from None
        ag = AllocGlobal(a["alloc_prior_rows"], a["alloc_prior_start"], a["alloc_theta_rows"],
                         a["alloc_theta_start"], a.get("alloc_beta"))
        if np.any(a["scale"] <= 0):
            raise ModelFileError(f"{source}: scale must be positive, got {a['scale'].tolist()}")
        model.allocation_, model.observation_ = allocation, observation
        model.init_cov_, model.shift_, model.scale_ = a["init_cov"], a["shift"], a["scale"]
        model.state_counts_ = a["state_counts"]
        model.known_ = a["known_dims"] > 0.5 if "known_dims" in a else np.ones(D, dtype=bool)
        model.stuck_run_ = (np.rint(a["stuck_run"]).astype(np.int64) if "stuck_run" in a
                            else np.full(D, 2, dtype=np.int64))
        model.globals_ = Globals(ag, obs_post)
        model.elbo_ = float(header.get("elbo", float("nan")))
        model.elbo_history_ = []
        model.n_iter_ = int(header.get("n_iter", 0))
        model.n_features_in_ = D
        model.fit_time_ = float("nan")
        try:
            model._set_point()
        except np.linalg.LinAlgError as exc:
            raise ModelFileError(f"{source}: model parameters are invalid ({exc})") from None
        return model


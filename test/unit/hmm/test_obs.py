"""MNIW maths: marginal likelihood identity, expected log-det, suff-stat arithmetic."""

import numpy as np
from scipy.stats import invwishart, multivariate_normal, matrix_normal

from smach_recovery.hmm.obs import AR1Obs, GaussObs, MNIW
from smach_recovery.hmm.suffstats import SuffStats


def _mniw_logpdf(W, Sigma, p, k=0):
    """log MNIW(W, Sigma | p[k]) with W | Sigma ~ MN(M, Sigma, V^-1)."""
    lp = invwishart(df=p.nu[k], scale=p.B[k]).logpdf(Sigma)
    lp += matrix_normal(mean=p.M[k], rowcov=Sigma, colcov=np.linalg.inv(p.V[k])).logpdf(W)
    return lp


def test_ar1_marginal_likelihood_identity():
    """log p(X) = log p(X|θ) + log p(θ) - log p(θ|X) at an arbitrary θ (conjugacy check)."""
    rng = np.random.default_rng(0)
    D, T = 2, 15
    X = rng.normal(size=(T, D))
    obs = AR1Obs()
    prior, _ = obs.make_prior(X)
    U, mod = obs.regressors(X)
    Y = np.concatenate([X, U], axis=1)[mod]
    R = np.ones((Y.shape[0], 1))
    N, Sxx, Sxu, Suu = obs.suff_stats(Y, R, D)
    post = obs.posterior(prior, N, Sxx, Sxu, Suu)
    logml = obs.elbo(prior, post, N)
    W = rng.normal(size=(D, D)) * 0.3
    Sig = np.array([[0.5, 0.1], [0.1, 0.3]])
    ll = sum(multivariate_normal(W @ u, Sig).logpdf(x) for x, u in zip(Y[:, :D], Y[:, D:]))
    assert np.isclose(logml, ll + _mniw_logpdf(W, Sig, prior) - _mniw_logpdf(W, Sig, post), atol=1e-8)


def test_gauss_marginal_likelihood_identity():
    rng = np.random.default_rng(1)
    D, T = 3, 10
    X = rng.normal(size=(T, D)) + 2.0
    obs = GaussObs(kappa0=0.5)
    prior, _ = obs.make_prior(X)
    U, _ = obs.regressors(X)
    Y = np.concatenate([X, U], axis=1)
    N, Sxx, Sxu, Suu = obs.suff_stats(Y, np.ones((T, 1)), D)
    post = obs.posterior(prior, N, Sxx, Sxu, Suu)
    mu = rng.normal(size=(D, 1))
    Sig = np.eye(D) * 0.7
    ll = multivariate_normal(mu[:, 0], Sig).logpdf(X).sum()
    assert np.isclose(obs.elbo(prior, post, N),
                      ll + _mniw_logpdf(mu, Sig, prior) - _mniw_logpdf(mu, Sig, post), atol=1e-8)


def test_expected_loglik_monte_carlo():
    rng = np.random.default_rng(2)
    D = 2
    B = np.array([[2.0, 0.3], [0.3, 1.0]])
    p = MNIW([9.0], B[None], (0.3 * np.eye(D))[None], (np.eye(D) * 4.0)[None])
    y = np.array([[0.5, -0.2, 1.0, 0.4]])
    e = AR1Obs().expected_loglik(p, y)[0, 0]
    Sig = invwishart(df=9.0, scale=B).rvs(size=4000, random_state=3)
    vals = []
    for S in Sig:
        W = matrix_normal(mean=p.M[0], rowcov=S, colcov=np.linalg.inv(p.V[0])).rvs(random_state=rng)
        vals.append(multivariate_normal(W @ y[0, D:], S).logpdf(y[0, :D]))
    assert abs(np.mean(vals) - e) < 4 * np.std(vals) / np.sqrt(len(vals))


def test_suffstats_arithmetic_and_merge():
    rng = np.random.default_rng(3)
    K = 3

    def mk():
        return SuffStats(K, {"N": (rng.random(K), 1), "trans": (rng.random((K, K)), 2),
                             "S": (rng.random((K, 2, 2)), 1), "H": (rng.random(), 0)})
    a, b = mk(), mk()
    c = a + b - b
    for n in a.names:
        assert np.allclose(c[n], a[n])
    m = a.merge_states(0, 2)
    assert m.K == 2
    assert np.isclose(m["N"][0], a["N"][0] + a["N"][2])
    assert np.isclose(m["trans"].sum(), a["trans"].sum())
    assert np.isclose(m["trans"][0, 0], a["trans"][[0, 2]][:, [0, 2]].sum())
    r = a.remove_states([1])
    assert r.K == 2 and np.allclose(r["N"], a["N"][[0, 2]])
    g = a.append_states(2)
    assert g.K == 5 and np.allclose(g["trans"][:3, :3], a["trans"]) and g["trans"][3:].sum() == 0
    assert np.isclose(g["H"], a["H"])


def test_prior_scatter_of_levels_or_of_one_step():
    """VAR(1) default: E[Sigma] a priori = the floored second moment of first differences (the
    innovation scale); Gaussian default and ``prior_cov="covdata"``: the pooled covariance."""
    import pytest

    from smach_recovery.errors import ConfigError
    from smach_recovery.hmm import IntrospectionHMM

    rng = np.random.default_rng(3)
    X = np.cumsum(rng.normal(0, 0.05, (400, 2)), axis=0)           # slow, smooth: levels >> steps
    dX = np.diff(X, axis=0)
    assert AR1Obs().prior_cov == "firstdiff" and GaussObs().prior_cov == "covdata"
    for obs, want in ((AR1Obs(), (dX.T @ dX) / len(dX)), (AR1Obs(prior_cov="covdata"), np.cov(X.T, bias=True)),
                      (GaussObs(), np.cov(X.T, bias=True))):
        prior, C = obs.make_prior(X, dX)
        D = X.shape[1]
        E_sigma = prior.B[0] / (prior.nu[0] - D - 1)
        floor = 1.1e-3 * np.mean(np.diag(want)) + 1e-6                  # cov_floor, abs_floor
        np.testing.assert_allclose(E_sigma, want, rtol=1e-9, atol=floor)
        levels = np.cov(X.T, bias=True)
        np.testing.assert_allclose(C, levels, rtol=1e-9, atol=1.1e-3 * np.mean(np.diag(levels)) + 1e-6)
    assert np.trace((dX.T @ dX) / len(dX)) < 0.01 * np.trace(np.cov(X.T))
    m = IntrospectionHMM(n_states=2, max_iter=3, random_state=0).fit([X[:200], X[200:]])
    assert m.observation_.prior_cov == "firstdiff"
    with pytest.raises(ConfigError, match="prior_cov"):
        IntrospectionHMM(prior_cov="levels").fit([X])

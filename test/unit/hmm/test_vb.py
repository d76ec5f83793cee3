"""A VB iteration never lowers the ELBO (plain VB and memoized VB, all model kinds)."""

import numpy as np
import pytest

from smach_recovery.hmm import IntrospectionHMM


@pytest.mark.parametrize("alloc", ["shdp", "hmm"])
@pytest.mark.parametrize("obs", ["ar1", "gauss"])
def test_vb_elbo_never_decreases(switching_var, alloc, obs):
    m = IntrospectionHMM(alloc=alloc, obs=obs, algo="vb", n_states=5, max_iter=40, tol=0,
                         random_state=3).fit(switching_var["train"][:3])
    h = np.array(m.elbo_history_)
    assert len(h) >= 10
    assert np.all(np.diff(h) >= -1e-9 * np.abs(h[1:])), np.diff(h).min()


def test_memovb_trace_never_decreases(switching_var):
    m = IntrospectionHMM(algo="memovb", n_states=6, n_batches=3, random_state=4).fit(
        switching_var["train"][:4])
    h = np.array(m.elbo_history_)
    assert np.all(np.diff(h) >= -1e-9 * np.abs(h[1:]))
    assert np.isfinite(m.elbo_)


def test_fit_is_seeded(switching_var):
    a = IntrospectionHMM(n_states=4, random_state=7, max_iter=10).fit(switching_var["train"][:2])
    b = IntrospectionHMM(n_states=4, random_state=7, max_iter=10).fit(switching_var["train"][:2])
    assert a.elbo_ == b.elbo_
    assert np.array_equal(a.transmat_, b.transmat_)


def test_elbo_below_loglik_of_point_model(fitted, switching_var):
    """Sanity: the bound is finite and of the order of the data log-likelihood."""
    ll = fitted.score(switching_var["train"])
    assert np.isfinite(ll)
    assert fitted.elbo_ < ll + 1e-6 * abs(ll) + 50.0

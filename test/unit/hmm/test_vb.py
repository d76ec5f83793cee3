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


def test_algorithm1_kfold_restarts(switching_var):
    from smach_recovery.hmm import fit_algorithm1
    model, report = fit_algorithm1(switching_var["train"][:4], {"n_states": 4, "max_iter": 15},
                                   k_splits=2, n_restarts=2, seed=5)
    assert report["k_splits"] == 2 and len(report["folds"]) == 2
    for f in report["folds"]:
        assert len(f["restart_elbos"]) == 2
        assert f["n_train"] + f["n_test"] == 4
        assert f["chosen_restart"] == int(np.argmax(f["restart_elbos"]))
    best = max(f["heldout_loglik_per_step"] for f in report["folds"])
    assert report["best_heldout_loglik_per_step"] == best
    again, report2 = fit_algorithm1(switching_var["train"][:4], {"n_states": 4, "max_iter": 15},
                                    k_splits=2, n_restarts=2, seed=5)
    assert report2["best_heldout_loglik_per_step"] == best and again.elbo_ == model.elbo_


def test_finite_hmm_memovb_has_no_moves(switching_var):
    m = IntrospectionHMM(alloc="hmm", obs="gauss", n_states=3, random_state=0, max_iter=20).fit(
        switching_var["train"][:2])
    assert m.moves_proposed_ == {"birth": 0, "merge": 0, "delete": 0}
    assert m.transmat_.shape == (3, 3)


def test_memovb_rejects_unknown_moves():
    from smach_recovery.errors import ConfigError
    from smach_recovery.hmm.memovb import MemoVB
    with pytest.raises(ConfigError, match=r"subset of \['birth', 'delete', 'merge'\], got unknown \['split'\]"):
        MemoVB(None, [], moves=("birth", "split"))

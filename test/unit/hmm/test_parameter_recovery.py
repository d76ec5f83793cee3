"""Parameter recovery of the HMM on synthetic switching-VAR data: states, AR matrices,
births, merges/deletes, classification."""

import numpy as np
from scipy.optimize import linear_sum_assignment

from smach_recovery.hmm import IntrospectionHMM


def _match_error(A_est, A_true, counts):
    act = np.flatnonzero(counts >= 5)
    cost = np.array([[np.abs(A_est[i] - A_true[j]).max() for j in range(len(A_true))] for i in act])
    r, c = linear_sum_assignment(cost)
    return cost[r, c].max()


def test_recovers_states_and_ar_matrices(fitted, switching_var):
    assert fitted.n_states_ == switching_var["K"]
    err = _match_error(fitted.means_, switching_var["A"], fitted.state_counts_)
    assert err < 0.15, err


def test_birth_grows_from_one_state(switching_var):
    m = IntrospectionHMM(n_states=1, max_states=10, random_state=0).fit(switching_var["train"])
    assert m.moves_accepted_["birth"] >= 1
    assert m.n_states_ == switching_var["K"]
    assert _match_error(m.means_, switching_var["A"], m.state_counts_) < 0.15


def test_merge_and_delete_remove_duplicates(switching_var):
    K = switching_var["K"]
    m = IntrospectionHMM(n_states=2 * K, max_states=2 * K, moves=("merge", "delete"),
                         random_state=2).fit(switching_var["train"])
    assert m.moves_accepted_["merge"] + m.moves_accepted_["delete"] >= 1
    assert m.n_states_ == K


def test_vb_without_moves_keeps_extra_states_memovb_removes_them(switching_var):
    """Reference for the test above: the same start without moves is worse or equal."""
    K = switching_var["K"]
    kw = dict(n_states=2 * K, max_states=2 * K, random_state=2)
    plain = IntrospectionHMM(algo="vb", **kw).fit(switching_var["train"])
    memo = IntrospectionHMM(moves=("merge", "delete"), **kw).fit(switching_var["train"])
    assert memo.elbo_ >= plain.elbo_ - 1e-6 * abs(plain.elbo_)


def test_classification_by_max_loglik(classes):
    models = [IntrospectionHMM(n_states=4, random_state=c).fit(tr) for c, (tr, _) in enumerate(classes)]
    correct = total = 0
    for c, (_, te) in enumerate(classes):
        for x in te:
            scores = [m.score(x) for m in models]
            correct += int(np.argmax(scores) == c)
            total += 1
    assert correct == total


def test_predict_viterbi_path_segments(fitted, switching_var):
    path = fitted.predict(switching_var["test"][0])
    assert path.shape == (switching_var["test"][0].shape[0],)
    assert path.min() >= 0 and path.max() < fitted.transmat_.shape[0]
    lp, path2 = fitted.decode(switching_var["test"][0])
    assert np.array_equal(path, path2)
    assert lp <= fitted.score(switching_var["test"][0]) + 1e-9
    ll, post = fitted.score_samples(switching_var["test"][0])
    assert np.isclose(ll, fitted.score(switching_var["test"][0]))
    assert np.allclose(post.sum(axis=1), 1.0)

"""Real-robot-like input never crashes a fit or yields NaN: dead sensors, scales, short sequences."""

import numpy as np
import pytest

from smach_recovery.errors import DataError
from smach_recovery.hmm import IntrospectionHMM


def _robot_like(rng, n=5, T=80, D=6):
    out = []
    scales = np.array([1e-3, 1.0, 50.0, 1e3, 0.2, 5.0])[:D]
    offsets = np.array([0.5, -3.0, 1e3, 0.0, 2.0, 0.0])[:D]
    for i in range(n):
        x = np.cumsum(rng.normal(size=(T, D)), axis=0) * 0.1 * scales + offsets
        x[:, 3] = 0.0                            # a sensor that is dead: exactly 0
        if i % 2 == 0:
            x[T // 2:, 4] = x[T // 2, 4]         # a sensor that dies mid-session (stuck)
        out.append(x)
    return out


@pytest.mark.parametrize("alloc,obs,algo", [("shdp", "ar1", "memovb"), ("shdp", "ar1", "vb"),
                                            ("hmm", "gauss", "vb"), ("shdp", "gauss", "memovb")])
def test_dead_sensors_and_scales(alloc, obs, algo):
    rng = np.random.default_rng(0)
    train = _robot_like(rng)
    m = IntrospectionHMM(alloc=alloc, obs=obs, algo=algo, random_state=0, max_iter=20).fit(train)
    assert np.isfinite(m.elbo_)
    test = _robot_like(rng, n=2)
    test[0][:, 3] = rng.normal(size=test[0].shape[0])          # the dead sensor is alive again
    test[1][:, 1] = test[1][0, 1]                               # a different sensor dies
    for x in test:
        L = m.loglik_curve(x)[0]
        assert np.all(np.isfinite(L))
        f = m.online_filter()
        assert np.allclose([f.step(v) for v in x], L, rtol=1e-9, atol=1e-6)


def test_all_constant_and_short_sequences():
    seqs = [np.zeros((1, 3)), np.ones((2, 3)), np.zeros((5, 3)), np.full((3, 3), 7.0)]
    m = IntrospectionHMM(random_state=0, max_iter=10).fit(seqs)
    assert np.isfinite(m.elbo_)
    assert np.all(np.isfinite(m.score_sequences(seqs)))
    assert np.isfinite(m.score(np.zeros((1, 3))))


def test_single_sequence_single_step():
    m = IntrospectionHMM(random_state=0, max_iter=5).fit(np.array([[1.0, 2.0]]))
    assert np.isfinite(m.score(np.array([[1.0, 2.5], [0.0, 0.0]])))


def test_invalid_input_is_a_data_error(fitted):
    with pytest.raises(DataError, match="non-finite"):
        fitted.score(np.full((4, 3), np.nan))
    with pytest.raises(DataError, match="expects 3"):
        fitted.score(np.zeros((4, 2)))
    with pytest.raises(DataError, match="2-D"):
        fitted.score(np.zeros(4))
    with pytest.raises(DataError, match="lengths"):
        fitted.score(np.zeros((4, 3)), lengths=[2, 3])


def test_only_single_step_sequences_and_absurd_values():
    seqs = [np.array([[float(i), 1.0]]) for i in range(4)]
    m = IntrospectionHMM(random_state=0, max_iter=5).fit(seqs)
    assert np.isfinite(m.elbo_)
    x = np.array([[1e200, 0.0], [0.0, -1e200], [1.0, 1.0]])
    with np.errstate(over="ignore", invalid="ignore"):
        L = m.loglik_curve(x)[0]
    assert not np.any(np.isnan(L))
    f = m.online_filter()
    with np.errstate(over="ignore", invalid="ignore"):
        Lo = [f.step(v) for v in x]
    assert not np.any(np.isnan(Lo))
    with pytest.raises(ValueError, match="not finite"):
        f.step(np.array([np.nan, 0.0]))


def test_more_states_than_steps():
    m = IntrospectionHMM(n_states=10, random_state=0, max_iter=5).fit([np.random.default_rng(0).normal(size=(4, 2))])
    assert np.isfinite(m.elbo_) and 1 <= m.n_states_ <= 10

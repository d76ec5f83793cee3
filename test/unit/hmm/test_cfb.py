"""The C forward-backward recursion (hmm/cfb.py) against the numpy loop it replaces."""

import numpy as np
import pytest

from smach_recovery.hmm import cfb, forward
from smach_recovery.hmm.forward import forward_backward


def _both(lpi, lP, lb, lengths):
    old = forward._USE_C
    try:
        forward._USE_C = True
        fast = forward_backward(lpi, lP, lb, lengths)
        forward._USE_C = False
        slow = forward_backward(lpi, lP, lb, lengths)
    finally:
        forward._USE_C = old
    return fast, slow


def _random_case(rng, K, N, Tmax):
    lpi = np.log(rng.dirichlet(np.ones(K)))
    lP = np.log(rng.dirichlet(np.ones(K) * 0.5, size=K))
    lb = rng.normal(scale=rng.uniform(0.5, 20.0), size=(N, Tmax, K))
    lengths = rng.integers(1, Tmax + 1, size=N)
    lengths[rng.integers(N)] = Tmax
    return lpi, lP, lb, lengths


def test_the_compiled_recursion_builds_here():
    if cfb.functions() is None:
        pytest.fail(f"the C forward-backward should build on this machine: {cfb.status()}")
    assert "C recursion" in cfb.status()


@pytest.mark.parametrize("K", [1, 2, 3, 10])
def test_the_c_recursion_gives_the_numpy_loops_numbers(K):
    rng = np.random.default_rng(100 + K)
    for _ in range(5):
        N = int(rng.integers(1, 6))
        case = _random_case(rng, K, N, int(rng.integers(1, 120)))
        (r1, t1, z1, h1), (r2, t2, z2, h2) = _both(*case)
        np.testing.assert_allclose(r1, r2, rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(t1, t2, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(z1, z2, rtol=1e-12, atol=1e-9)
        assert np.isclose(h1, h2, rtol=1e-10, atol=1e-8)
        lengths = case[3]
        for n, T in enumerate(lengths):                   # padding stays zero
            assert not r1[n, T:].any()


def test_an_overflowing_sequence_still_takes_the_log_space_path(monkeypatch):
    """Sparse transitions and emissions 1e3 nats apart (test_forward.py's cases): the scaled
    backward pass overflows in C exactly as in numpy, and both hand the sequence to the
    log-space pass (finite marginals, the same log Z)."""
    from .test_forward import _overflow_case
    calls = []
    orig = forward._log_space_posteriors
    monkeypatch.setattr(forward, "_log_space_posteriors", lambda *a: (calls.append(1), orig(*a))[1])
    for seed in (270, 369, 379):
        lpi, lP, lb = _overflow_case(seed)
        T, K = lb.shape
        normal = np.random.default_rng(seed).normal(size=(T, K))
        calls.clear()
        (r1, t1, z1, h1), (r2, t2, z2, h2) = _both(lpi, lP, np.stack([lb, normal]), np.array([T, T]))
        assert len(calls) == 2                          # once per path, for the overflowing sequence
        assert np.all(np.isfinite(r1)) and np.all(np.isfinite(t1)) and np.isfinite(h1)
        np.testing.assert_allclose(r1, r2, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(z1, z2, rtol=1e-12)
        np.testing.assert_allclose(t1, t2, rtol=1e-9, atol=1e-9)


def test_a_fit_is_the_same_with_and_without_c(switching_var):
    from smach_recovery.hmm import IntrospectionHMM
    old = forward._USE_C
    try:
        fits = []
        for use in (True, False):
            forward._USE_C = use
            m = IntrospectionHMM(n_states=6, max_iter=20, random_state=3).fit(switching_var["train"][:4])
            fits.append((m.elbo_, m.n_states_, m.score(switching_var["test"][0])))
    finally:
        forward._USE_C = old
    (e1, k1, s1), (e2, k2, s2) = fits
    assert k1 == k2
    assert np.isclose(e1, e2, rtol=1e-8) and np.isclose(s1, s2, rtol=1e-8)


def test_no_c_forces_the_numpy_loops(monkeypatch, switching_var):
    saved = dict(cfb._STATE)
    try:
        monkeypatch.setenv("SMACH_RECOVERY_NO_C", "1")
        cfb._STATE.update(tried=False, fns=None)
        assert cfb.functions() is None and "SMACH_RECOVERY_NO_C" in cfb.status()
        from smach_recovery.hmm import IntrospectionHMM
        m = IntrospectionHMM(n_states=4, max_iter=5, random_state=0).fit(switching_var["train"][:2])
        assert np.isfinite(m.elbo_)
    finally:
        cfb._STATE.clear()
        cfb._STATE.update(saved)


def test_a_failed_build_falls_back_with_the_reason(monkeypatch, tmp_path):
    saved = dict(cfb._STATE)
    try:
        monkeypatch.delenv("SMACH_RECOVERY_NO_C", raising=False)
        monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
        monkeypatch.setattr(cfb, "C_SOURCE", cfb.C_SOURCE + "\nthis is not C;\n")
        cfb._STATE.update(tried=False, fns=None)
        assert cfb.functions() is None
        assert "compiling the forward-backward recursion failed" in cfb.status()
        assert not list(tmp_path.rglob("*.so"))              # nothing half-written is left
        rng = np.random.default_rng(5)
        r, t, z, h = forward_backward(*_random_case(rng, 3, 2, 30))   # the numpy loop runs
        assert np.all(np.isfinite(r)) and np.isfinite(h)
    finally:
        cfb._STATE.clear()
        cfb._STATE.update(saved)

"""Dead sensors (docs/hmm.md "Dead sensors"): train-dead/test-alive, train-alive/test-dead,
death in the middle of a window.  Scores stay finite and sane, the online filter equals the
batch pass, and a clear-cut two-class example is classified correctly in every case."""

import numpy as np
import pytest

from smach_recovery.hmm import IntrospectionHMM
from smach_recovery.hmm.obs import stuck_mask

D = 5
UNITS = np.array([10.0, 0.05, 1000.0, 1.0, 0.2])
OFFSETS = np.array([0.0, 0.6, 3000.0, -20.0, 0.0])


def _window(rng, cls, T=80):
    """Class 0: slow 0.3 Hz oscillation; class 1: fast 1.5 Hz, smaller, shifted; raw robot units."""
    f, a, b = (0.3, 1.0, 0.0) if cls == 0 else (1.5, 0.6, 0.5)
    t = np.arange(T) / 20.0 + rng.uniform(0, 3)
    ph = np.arange(D) * 0.7
    x = a * np.sin(2 * np.pi * f * t[:, None] + ph) + b + 0.05 * rng.normal(size=(T, D))
    return x * UNITS + OFFSETS


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(7)
    train = [[_window(rng, c) for _ in range(8)] for c in range(2)]
    for i in (1, 4, 6):                           # random deaths in training windows (alive in others)
        train[0][i][30:, 2] = 0.0
        train[1][i][50:, 0] = 0.0
    train_dead = [[w.copy() for w in tr] for tr in train]
    for tr in train_dead:                         # feature 3 dead in ALL training windows of both
        for w in tr:
            w[:, 3] = 0.0
    test = [(c, _window(rng, c)) for c in range(2) for _ in range(4)]
    return train, train_dead, test


#: the contaminated scoring these tests are about (the estimator's default is no contamination)
EPS = 1e-4


def _fit(train, **kw):
    kw.setdefault("outlier_rate", EPS)
    return [IntrospectionHMM(random_state=0, max_iter=30, **kw).fit(tr) for tr in train]


@pytest.fixture(scope="module")
def models(data):
    return {"ar1": _fit(data[0]), "gauss": _fit(data[0], obs="gauss"),
            "ar1_dead": _fit(data[1]), "gauss_dead": _fit(data[1], obs="gauss")}


def _check(models, test, per_step_bound=None):
    S = np.empty((len(test), len(models)))
    for j, m in enumerate(models):
        for i, (_, x) in enumerate(test):
            L = m.loglik_curve(x)[0]
            assert np.all(np.isfinite(L))
            f = m.online_filter()
            np.testing.assert_allclose([f.step(v) for v in x], L, rtol=1e-9, atol=1e-6)
            # chunked batch scoring (the classification service's path) gives the same total
            c = m.chunk_scorer()
            for part in np.array_split(x, [3, 4, 17, 18, 40]):
                c.feed(part)
            assert c.rows == len(x)
            np.testing.assert_allclose(c.L, L[-1], rtol=1e-9, atol=1e-6)
            S[i, j] = L[-1]
    if per_step_bound is not None:
        T = np.array([x.shape[0] for _, x in test])
        # sane: the winning model's score per step is within a bounded distance of a normal window
        assert np.all(S.max(axis=1) / T > per_step_bound)
    y = np.array([c for c, _ in test])
    assert np.all(np.argmax(S, axis=1) == y), S
    return S


def test_stuck_mask_rules():
    x = np.array([[1.0], [2.0], [0.0], [0.0], [0.0], [3.0]])
    assert stuck_mask(x, causal=True)[:, 0].tolist() == [False, False, False, True, True, False]
    assert stuck_mask(x, causal=False)[:, 0].tolist() == [False, False, True, True, True, False]


@pytest.mark.parametrize("kind", ["ar1", "gauss"])
def test_clean_baseline(models, data, kind):
    S = _check(models[kind], data[2])
    # reference for the sanity bound of the other cases
    assert np.all(np.isfinite(S))


@pytest.mark.parametrize("kind", ["ar1_dead", "gauss_dead"])
def test_train_dead_test_alive(models, data, kind):
    """Feature 3 was exactly 0 in every training window; in the test windows it is alive."""
    ms = models[kind]
    assert not ms[0].known_[3] and ms[0].known_.sum() == D - 1
    clean = _check(ms, data[2])
    T = 80
    # a live sensor unknown to the model costs a Cauchy term (log-scale penalty), not 1e8 nats
    plain = [IntrospectionHMM(random_state=0, max_iter=30, obs=ms[0].obs, robust=False).fit(tr)
             for tr in data[1]]
    Sp = np.array([[m.score(x) for m in plain] for _, x in data[2]])
    assert np.all(clean.max(axis=1) - Sp.max(axis=1) > 1e3)   # the plain model is wildly lower
    assert np.all(clean.max(axis=1) / T > -60)


@pytest.mark.parametrize("kind", ["ar1", "gauss"])
def test_train_alive_test_dead(models, data, kind):
    """Feature 2 (offset 3000) is exactly 0 for the whole test window; feature 4 frozen."""
    test = []
    for c, x in data[2]:
        x = x.copy()
        x[:, 2] = 0.0
        x[:, 4] = x[0, 4]
        test.append((c, x))
    S = _check(models[kind], test)
    clean = np.array([[m.score(x) for m in models[kind]] for _, x in data[2]])
    # dropping two features lowers the score by about their clean share, it does not explode
    assert np.all(np.abs(S.max(axis=1) - clean.max(axis=1)) < 80 * 40)


@pytest.mark.parametrize("kind", ["ar1", "gauss"])
@pytest.mark.parametrize("value", ["zero", "frozen"])
def test_death_mid_window(models, data, kind, value):
    """Step change to 0 (or freeze) in the middle of the window, then constant."""
    test = []
    for i, (c, x) in enumerate(data[2]):
        x = x.copy()
        t0 = 25 + 7 * i
        for d in (0, 2):
            x[t0:, d] = 0.0 if value == "zero" else x[t0 - 1, d]
        test.append((c, x))
    S = _check(models[kind], test)
    # the death step is an outlier: bounded cost, ~log(1/eps) + Cauchy tails per death
    for j, m in enumerate(models[kind]):
        for i, (_, x) in enumerate(test):
            g = m.forward_gradient(x)[0]
            assert np.all(np.isfinite(g)) and g.min() > -200
    assert np.all(np.isfinite(S))


def test_default_keeps_an_anomaly_s_depth(data):
    """The estimator's default scores without contamination (docs/realdata.md, "The outlier
    floor"): a step far off the model costs its full Gaussian penalty, where the contaminated
    density caps it near log(eps) -- the cap that hid how deep real anomalies go."""
    m0 = IntrospectionHMM(random_state=0, max_iter=30).fit(data[0][0])
    assert m0.outlier_rate == 0.0
    m1 = IntrospectionHMM(random_state=0, max_iter=30, outlier_rate=EPS).fit(data[0][0])
    x = data[2][0][1].copy()
    t0 = 40
    x[t0:t0 + 3, 1] += 40 * (x[:, 1].max() - x[:, 1].min())      # a three-step push on one channel
    g0, g1 = m0.forward_gradient(x)[0], m1.forward_gradient(x)[0]
    clean = m0.forward_gradient(data[2][0][1])[0]
    np.testing.assert_allclose(g0[:t0], clean[:t0], rtol=1e-9, atol=1e-9)   # same model before the push
    floor = np.log(EPS) - 3 * x.shape[1]                # log eps plus the Cauchy terms, roughly
    assert g1[t0] > floor - 60                          # contaminated: bounded
    assert g0[t0] < g1[t0] - 500                        # default: the push's full depth


def test_sensor_revives_and_all_dead_window(models, data):
    m = models["ar1"][0]
    x = data[2][0][1].copy()
    x[20:40, 1] = 0.0                           # dies, then comes back
    x2 = np.zeros_like(x)                       # every sensor dead: nothing observed after t=0
    for s in (x, x2):
        L = m.loglik_curve(s)[0]
        assert np.all(np.isfinite(L))
        f = m.online_filter()
        np.testing.assert_allclose([f.step(v) for v in s], L, rtol=1e-9, atol=1e-6)
    g = m.forward_gradient(x2)[0]
    first = int(m.stuck_run_.max())       # a value is stuck once it has repeated stuck_run_ times
    np.testing.assert_allclose(g[first:], 0.0, atol=1e-12)   # stuck values carry no density


def test_save_load_keeps_known(models, tmp_path):
    m = models["ar1_dead"][0]
    m.save(tmp_path / "m")
    m2 = IntrospectionHMM.load(tmp_path / "m")
    assert m2.known_.tolist() == m.known_.tolist() and m2.robust
    x = np.ones((10, D)) * np.arange(10)[:, None]
    np.testing.assert_allclose(m2.score(x), m.score(x), rtol=1e-12)


def test_plain_mode_is_unchanged(data):
    """robust=False keeps the earlier model exactly: all values are data, no contamination."""
    m = IntrospectionHMM(random_state=0, max_iter=10, robust=False).fit(data[0][0])
    assert m.known_.all()
    k = m._kernel
    x = data[2][0][1]
    Z = k.standardize(x)
    S = m.globals_.obs.mean_sigma()
    W = m.globals_.obs.M
    r = Z[1:, None, :] - np.einsum("kij,tj->tki", W, Z[:-1])
    ref = np.empty((x.shape[0] - 1, S.shape[0]))
    for j in range(S.shape[0]):
        Si = np.linalg.inv(S[j])
        ref[:, j] = (-0.5 * np.einsum("ti,ij,tj->t", r[:, j], Si, r[:, j])
                     - 0.5 * np.linalg.slogdet(2 * np.pi * S[j])[1] - np.sum(np.log(m.scale_)))
    np.testing.assert_allclose(k.log_b(x)[1:], ref, rtol=1e-9, atol=1e-8)


def test_resampled_repeats_are_not_dead_sensors():
    """A 100 Hz sensor held onto a 200 Hz time base repeats every value once: live data."""
    rng = np.random.default_rng(5)
    seqs = [np.repeat(np.cumsum(rng.normal(size=(60, 3)), axis=0), 2, axis=0) for _ in range(6)]
    m = IntrospectionHMM(random_state=0, max_iter=20).fit(np.concatenate(seqs), [len(s) for s in seqs])
    assert m.known_.all()
    assert np.all(m.stuck_run_ == 6)
    x = seqs[0].copy()
    x[60:, 1] = 0.0                                        # then the sensor dies for good
    from smach_recovery.hmm.obs import stuck_mask
    st = stuck_mask(x, causal=True, min_run=m.stuck_run_)
    assert not st[:60].any() and st[65:, 1].all() and not st[:, [0, 2]].any()
    L = m.loglik_curve(x)[0]
    f = m.online_filter()
    np.testing.assert_allclose([f.step(v) for v in x], L, rtol=1e-9, atol=1e-6)

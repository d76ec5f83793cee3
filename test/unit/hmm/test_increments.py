"""IntrospectionHMM(increments=True): a model of the one-step increments (docs/realdata.md,
"Where the false alarms come from")."""

import json

import numpy as np
import pytest

from smach_recovery.cli import main
from smach_recovery.errors import DataError
from smach_recovery.hmm import IntrospectionHMM


@pytest.fixture(scope="module")
def walks(switching_var):
    """Integrated switching-VAR sequences: the increments follow the VAR regimes, the levels wander."""
    return [np.cumsum(x, axis=0) + 3.0 for x in switching_var["train"][:4]], \
           [np.cumsum(x, axis=0) + 3.0 for x in switching_var["test"][:2]]


@pytest.fixture(scope="module")
def inc_model(walks):
    return IntrospectionHMM(n_states=6, increments=True, random_state=0).fit(walks[0])


def test_it_is_the_level_model_of_the_differences(walks, inc_model):
    train, test = walks
    lvl = IntrospectionHMM(n_states=6, random_state=0).fit([np.diff(x, axis=0) for x in train])
    assert inc_model.elbo_ == pytest.approx(lvl.elbo_, rel=1e-12)
    assert np.allclose(inc_model.means_, lvl.means_) and np.allclose(inc_model.covars_, lvl.covars_)
    for x in test:
        lb = inc_model._log_b(x)
        assert lb.shape == (len(x), inc_model.globals_.K)
        assert np.all(lb[0] == 0.0)                       # the first row has no increment
        assert np.allclose(lb[1:], lvl._log_b(np.diff(x, axis=0)))
    assert inc_model.n_features_in_ == train[0].shape[1]


def test_a_sequence_at_another_level_scores_the_same(walks, inc_model):
    lvl = IntrospectionHMM(n_states=6, random_state=0).fit(walks[0])
    x = walks[1][0]
    shifted = x + np.array([5.0, -2.0, 0.7])
    assert inc_model.score(shifted) == pytest.approx(inc_model.score(x), abs=1e-9)
    assert abs(lvl.score(shifted) - lvl.score(x)) > 1.0           # the level model is not invariant


def test_batch_online_chunks_and_files_agree(walks, inc_model, tmp_path):
    x = walks[1][1]
    curve = inc_model.loglik_curve(x)[0]
    assert len(curve) == len(x) and curve[-1] == pytest.approx(inc_model.score(x))
    f = inc_model.online_filter()
    online = [f.step(r) for r in x]
    assert np.allclose(online, curve)
    cs = inc_model.chunk_scorer()
    cs.feed(x[:37])
    assert cs.feed(x[37:]) == pytest.approx(curve[-1], abs=1e-8)
    inc_model.save(tmp_path / "m")
    back = IntrospectionHMM.load(tmp_path / "m")
    assert back.increments is True and back.score(x) == pytest.approx(curve[-1], abs=1e-9)
    with pytest.raises(ValueError, match="not finite"):
        f.step(np.array([np.nan, 0.0, 0.0]))


def test_a_one_row_sequence_is_refused(walks):
    with pytest.raises(DataError, match="increments needs sequences of >= 2 rows; sequence 1"):
        IntrospectionHMM(n_states=2, increments=True).fit([walks[0][0], walks[0][1][:1]])


def test_cli_fit_keeps_increments(walks, tmp_path, capsys):
    tr = tmp_path / "train.npz"
    np.savez(tr, **{f"s{i}": x for i, x in enumerate(walks[0])})
    out = tmp_path / "model"
    assert main(["hmm", "fit", "--data", str(tr), "--out", str(out), "--K", "4", "--increments"]) == 0
    assert json.loads((out / "fit.json").read_text())["increments"] is True
    assert IntrospectionHMM.load(out).increments is True
    capsys.readouterr()

"""Save/load round trip; tampered, truncated and incompatible files give ModelFileError."""

import json
import os

import numpy as np
import pytest

from smach_recovery.errors import ModelFileError
from smach_recovery.hmm import IntrospectionHMM


def test_roundtrip_same_scores(fitted, switching_var, tmp_path):
    fitted.save(tmp_path / "m")
    m = IntrospectionHMM.load(tmp_path / "m")
    X = switching_var["test"][1]
    assert np.allclose(m.loglik_curve(X)[0], fitted.loglik_curve(X)[0], rtol=0, atol=1e-10)
    assert np.array_equal(m.predict(X), fitted.predict(X))
    assert m.n_states_ == fitted.n_states_
    header = json.loads((tmp_path / "m" / "model.json").read_text())
    assert header["schema_version"] == 1 and header["alloc"] == "shdp" and header["obs"] == "ar1"


def test_roundtrip_finite_gauss(switching_var, tmp_path):
    m0 = IntrospectionHMM(alloc="hmm", obs="gauss", algo="vb", n_states=3, random_state=0,
                          max_iter=15).fit(switching_var["train"][:2])
    m0.save(tmp_path / "g")
    m1 = IntrospectionHMM.load(tmp_path / "g")
    X = switching_var["test"][0]
    assert np.isclose(m0.score(X), m1.score(X))


def _saved(fitted, tmp_path):
    d = tmp_path / "m"
    fitted.save(d)
    return d


def test_tampered_npz(fitted, tmp_path):
    d = _saved(fitted, tmp_path)
    data = bytearray((d / "model.npz").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (d / "model.npz").write_bytes(bytes(data))
    with pytest.raises(ModelFileError, match="checksum"):
        IntrospectionHMM.load(d)


def test_truncated_npz(fitted, tmp_path):
    d = _saved(fitted, tmp_path)
    data = (d / "model.npz").read_bytes()
    (d / "model.npz").write_bytes(data[: len(data) // 3])
    with pytest.raises(ModelFileError):
        IntrospectionHMM.load(d)


def test_truncated_json(fitted, tmp_path):
    d = _saved(fitted, tmp_path)
    text = (d / "model.json").read_text()
    (d / "model.json").write_text(text[: len(text) // 2])
    with pytest.raises(ModelFileError, match="not valid JSON"):
        IntrospectionHMM.load(d)


def test_incompatible_schema_and_kind(fitted, tmp_path):
    d = _saved(fitted, tmp_path)
    h = json.loads((d / "model.json").read_text())
    h["schema_version"] = 99
    (d / "model.json").write_text(json.dumps(h))
    with pytest.raises(ModelFileError, match="schema_version"):
        IntrospectionHMM.load(d)
    h["schema_version"] = 1
    h["obs"] = "nonsense"
    (d / "model.json").write_text(json.dumps(h))
    with pytest.raises(ModelFileError):
        IntrospectionHMM.load(d)


def test_shape_mismatch_is_caught(fitted, tmp_path):
    """A consistent checksum but wrong shapes (e.g. D edited in the header)."""
    d = _saved(fitted, tmp_path)
    h = json.loads((d / "model.json").read_text())
    h["n_features"] = h["n_features"] + 1
    (d / "model.json").write_text(json.dumps(h))
    with pytest.raises(ModelFileError, match="shape"):
        IntrospectionHMM.load(d)


def test_missing_dir(tmp_path):
    with pytest.raises(ModelFileError, match="not found"):
        IntrospectionHMM.load(tmp_path / "nope")


def test_npz_is_not_pickled(fitted, tmp_path):
    d = _saved(fitted, tmp_path)
    with np.load(d / "model.npz", allow_pickle=False) as z:
        assert all(z[k].dtype.kind == "f" for k in z.files)
    assert os.path.exists(d / "model.json")

"""Max-abs scaling into [-1, 1]: values, constant-zero dims, JSON round trip, bad files."""

import json

import numpy as np
import pytest

from smach_recovery.errors import DataError, ModelFileError
from smach_recovery.introspection import FeatureScaler


def test_scales_training_data_into_unit_range_and_handles_zero_dims(rng):
    X = rng.normal(size=(200, 4)) * [1.0, 50.0, 1e-3, 0.0]
    X[:, 2] -= 0.01                    # all negative
    s = FeatureScaler(["a", "b", "c", "z"]).fit([X[:120], X[120:]])
    Y = s.transform(X)
    assert np.isfinite(Y).all()
    np.testing.assert_allclose(np.abs(Y).max(axis=0), [1.0, 1.0, 1.0, 0.0])
    np.testing.assert_array_equal(s.scale_[3], 1.0)
    np.testing.assert_allclose(s.inverse_transform(Y), X, rtol=1e-15)
    out = s.transform(np.array([[3 * s.max_abs_[0], 0, 0, 5.0]]))
    assert out[0, 0] == pytest.approx(3.0) and out[0, 3] == 5.0
    clipped = FeatureScaler(clip=True).fit(X).transform(np.array([[3 * s.max_abs_[0], 0, 0, 5.0]]))
    assert clipped.max() == 1.0


def test_save_load_round_trip_and_checks(tmp_path, rng):
    X = rng.normal(size=(50, 3))
    s = FeatureScaler(["f0", "f1", "f2"]).fit(X)
    path = tmp_path / "scaler.json"
    s.save(path)
    d = json.loads(path.read_text())
    assert d["schema_version"] == 1 and d["feature_names"] == ["f0", "f1", "f2"]
    t = FeatureScaler.load(path, feature_names=["f0", "f1", "f2"])
    np.testing.assert_array_equal(t.transform(X), s.transform(X))
    with pytest.raises(ModelFileError, match="fitted on features"):
        FeatureScaler.load(path, feature_names=["f0", "f1", "g"])
    d["scale"][1] = 0.0
    path.write_text(json.dumps(d))
    with pytest.raises(ModelFileError, match="inconsistent"):
        FeatureScaler.load(path)
    d["schema_version"] = 99
    path.write_text(json.dumps(d))
    with pytest.raises(ModelFileError, match="schema_version"):
        FeatureScaler.load(path)
    path.write_text("{not json")
    with pytest.raises(ModelFileError, match="corrupt"):
        FeatureScaler.load(path)


def test_bad_input_names_what_it_got():
    with pytest.raises(DataError, match="not fitted"):
        FeatureScaler().transform(np.zeros((1, 2)))
    with pytest.raises(DataError, match="NaN"):
        FeatureScaler().fit(np.array([[np.nan, 1.0]]))
    s = FeatureScaler().fit(np.ones((3, 2)))
    with pytest.raises(DataError, match=r"expected \(T, 2\)"):
        s.transform(np.ones((3, 3)))

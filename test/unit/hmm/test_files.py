"""Save/load round trip; tampered, truncated and incompatible files give ModelFileError."""

import glob
import json
import os

import numpy as np
import pytest

from smach_recovery.errors import ModelFileError
from smach_recovery.hmm import IntrospectionHMM
from smach_recovery.hmm.files import header_digest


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
    """Consistent checksums but wrong shapes (e.g. D edited in the header and the header re-signed)."""
    d = _saved(fitted, tmp_path)
    h = json.loads((d / "model.json").read_text())
    h["n_features"] = h["n_features"] + 1
    h["json_sha256"] = header_digest(h)
    (d / "model.json").write_text(json.dumps(h))
    with pytest.raises(ModelFileError, match=r"array 'obs_B' has shape \[\d+, 3, 3\], expected \[\d+, 4, 4\]"):
        IntrospectionHMM.load(d)


def test_missing_dir(tmp_path):
    with pytest.raises(ModelFileError, match="not found"):
        IntrospectionHMM.load(tmp_path / "nope")


def test_npz_is_not_pickled(fitted, tmp_path):
    d = _saved(fitted, tmp_path)
    with np.load(d / "model.npz", allow_pickle=False) as z:
        assert all(z[k].dtype.kind == "f" for k in z.files)
    assert os.path.exists(d / "model.json")


# ----------------------------------------------------------------------------- hardened headers
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
FIXTURE_MODELS = sorted(glob.glob(os.path.join(ROOT, "test", "data", "introspection_bundle", "*", "*", "model.json")))


def _edit(d, path, value, resign=False, drop_digest=False):
    h = json.loads((d / "model.json").read_text())
    node = h
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    if drop_digest:
        h.pop("json_sha256")
    elif resign:
        h["json_sha256"] = header_digest(h)
    (d / "model.json").write_text(json.dumps(h))


def test_new_files_carry_a_header_digest(fitted, tmp_path):
    d = _saved(fitted, tmp_path)
    h = json.loads((d / "model.json").read_text())
    assert h["json_sha256"] == header_digest(h)


@pytest.mark.parametrize("path,value", [(("params", "outlier_rate"), 5), (("params", "var_floor"), 1e9),
                                        (("elbo",), 0.0)])
def test_hand_edit_fails_the_header_checksum(fitted, tmp_path, path, value):
    d = _saved(fitted, tmp_path)
    _edit(d, path, value)
    with pytest.raises(ModelFileError, match="model.json does not match its checksum"):
        IntrospectionHMM.load(d)


@pytest.mark.parametrize("path,value,expected", [
    (("params", "outlier_rate"), 5, r"outlier_rate = 5 is out of range \(expected a finite number in \[0, 1\)\)"),
    (("params", "outlier_rate"), -1, r"outlier_rate = -1 is out of range"),
    (("params", "var_floor"), 1e9, r"var_floor = 1000000000.0 is out of range \(expected a finite number in \[0, 1\]\)"),
    (("params", "n_states"), 0, r"n_states = 0 is out of range \(expected an integer in \[1, 1000\]\)"),
    (("params", "moves"), ["teleport"], r"moves = \('teleport',\) is out of range"),
    (("params", "robust"), "yes", r"robust = 'yes' is out of range \(expected true or false\)"),
    (("alloc_params", "kappa"), -3.0, r"kappa = -3.0 is out of range"),
    (("alloc_params", "alpha"), None, r"alpha = None is out of range"),
    (("obs_params", "cov_floor"), 2.0, r"cov_floor = 2.0 is out of range"),
    (("obs_params", "sF"), 0.0, r"sF = 0.0 is out of range"),
])
def test_header_without_digest_is_range_checked(fitted, tmp_path, path, value, expected):
    """Old files (no json_sha256) still load, but out-of-range numbers name the parameter."""
    d = _saved(fitted, tmp_path)
    _edit(d, path, value, drop_digest=True)
    with pytest.raises(ModelFileError, match=r"model\.json: invalid model parameters .*" + expected):
        IntrospectionHMM.load(d)


def test_header_without_digest_loads(fitted, switching_var, tmp_path):
    d = _saved(fitted, tmp_path)
    _edit(d, ("params", "verbose"), False, drop_digest=True)
    X = switching_var["test"][0]
    assert np.isclose(IntrospectionHMM.load(d).score(X), fitted.score(X))


@pytest.mark.parametrize("path", FIXTURE_MODELS, ids=lambda p: os.path.relpath(os.path.dirname(p), ROOT))
def test_committed_fixture_models_still_load(path):
    m = IntrospectionHMM.load(os.path.dirname(path))
    assert m.n_features_in_ >= 1


def test_fixture_models_carry_the_header_digest():
    # every committed model is written with the header digest (verified on load); the legacy
    # path of a header without one is covered by test_header_without_digest_loads
    for p in FIXTURE_MODELS:
        with open(p) as handle:
            assert "json_sha256" in json.load(handle), p


def test_fixture_models_exist():
    assert len(FIXTURE_MODELS) == 11          # 5 node detectors, 6 classes (HC TC OS NO WC and FP)


@pytest.mark.parametrize("kw,expected", [
    ({"var_floor": 1e9}, r"var_floor = 1000000000.0 is out of range"),
    ({"outlier_rate": -1}, r"outlier_rate = -1 is out of range"),
    ({"n_states": 100000}, r"n_states = 100000 is out of range \(expected an integer in \[1, 1000\]\)"),
    ({"alpha": 0.0}, r"alpha = 0.0 is out of range"),
    ({"max_iter": 0}, r"max_iter = 0 is out of range"),
])
def test_fit_checks_the_same_ranges(kw, expected):
    from smach_recovery.errors import ConfigError
    X = np.random.default_rng(0).normal(size=(300, 2))
    with pytest.raises(ConfigError, match=expected):
        IntrospectionHMM(**kw).fit(X)


def test_files_does_not_import_the_model():
    import ast
    import smach_recovery.hmm.files as files
    with open(files.__file__) as handle:
        tree = ast.parse(handle.read())
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert not any(m and m.split(".")[-1] == "model" for m in imported), imported


# ----------------------------------------------------------------------------- crash safety
def test_save_onto_a_regular_file_is_refused(fitted, tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ModelFileError, match="exists and is not a directory"):
        fitted.save(f)


@pytest.mark.parametrize("k", [0, 1, 2])
def test_failure_after_kth_file_keeps_the_old_model(fitted, switching_var, tmp_path, monkeypatch, fail_after_files, k):
    import smach_recovery.io as srio
    d = _saved(fitted, tmp_path)
    other = IntrospectionHMM(alloc="hmm", obs="gauss", algo="vb", n_states=2, random_state=0,
                             max_iter=5).fit(switching_var["train"][:2])
    calls = fail_after_files(k)
    if k < 2:
        with pytest.raises(OSError, match="simulated crash"):
            other.save(d)
    else:
        other.save(d)
    monkeypatch.undo()
    X = switching_var["test"][0]
    expected = fitted if k < 2 else other
    assert np.isclose(IntrospectionHMM.load(d).score(X), expected.score(X))
    assert sorted(os.listdir(tmp_path)) == ["m"]


_SAVE_LOOP = """
import sys
sys.path.insert(0, {src!r})
from smach_recovery.hmm import IntrospectionHMM
models = [IntrospectionHMM.load(p) for p in sys.argv[2:]]
print("ready", flush=True)
i = 0
while True:
    models[i % len(models)].save(sys.argv[1])
    i += 1
"""


def test_sigkill_during_save_leaves_a_loadable_model(fitted, switching_var, tmp_path):
    """A child saves two models alternately in a loop and is SIGKILLed at a seeded random moment,
    ten times: the target always loads, as one of the two models."""
    import random
    from test.unit.test_io import sigkill_writer
    other = IntrospectionHMM(alloc="hmm", obs="gauss", algo="vb", n_states=2, random_state=0,
                             max_iter=5).fit(switching_var["train"][:2])
    sources = [tmp_path / "a", tmp_path / "b"]
    fitted.save(sources[0])
    other.save(sources[1])
    target = tmp_path / "target"
    X = switching_var["test"][0]
    scores = {round(fitted.score(X), 6), round(other.score(X), 6)}
    rng = random.Random(1234)
    script = _SAVE_LOOP.format(src=os.path.join(ROOT, "src"))
    for _ in range(10):
        sigkill_writer(script, [str(target)] + [str(s) for s in sources], rng, ready=1, max_delay=0.2)
        if not target.exists():          # killed before the first save completed
            continue
        assert round(IntrospectionHMM.load(target).score(X), 6) in scores
    fitted.save(target)
    assert sorted(os.listdir(tmp_path)) == ["a", "b", "target"]      # leftovers cleaned

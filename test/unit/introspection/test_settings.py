"""config/introspection.yaml is the one home of the introspection settings: validated on load,
and every consumer (train, the evaluation, dataset extract, the batch trials, the nodes, the
launch file) takes its defaults from it."""

import os
import re

import pytest
import yaml

from smach_recovery.config import default_config_path, repo_root
from smach_recovery.errors import ConfigError
from smach_recovery.introspection import settings as settings_mod
from smach_recovery.introspection.settings import IntrospectionSettings, load_settings


def _read(path):
    with open(path, encoding="utf-8") as handle:
        return handle.read()


def _default_data():
    return yaml.safe_load(_read(default_config_path("introspection.yaml")))


def test_default_file_loads_and_round_trips():
    s = IntrospectionSettings.load_default()
    assert s.features.rate > 0 and s.window.pre >= 0 and s.model.hmm["alloc"] in ("shdp", "hmm")
    assert IntrospectionSettings.from_dict(s.to_dict()) == s
    assert load_settings(None) == load_settings("") == s


@pytest.mark.parametrize("data, message", [
    ({"features": {"rate": 0}}, r"features\.rate: expected a number in \(0\.0, 10000\.0\], got 0\.0"),
    ({"window": {"pre": "2"}}, r"window\.pre: expected a number, got str '2'"),
    ({"detector": {"rule": "median"}}, r"detector\.rule: expected one of \['paper', 'quantile'\], got 'median'"),
    ({"model": {"hmm": {"n_states": 0}}}, r"model\.hmm\.n_states = 0 is out of range \(expected an integer"),
    ({"model": {"class_overrides": {"K": 3}}}, r"model\.class_overrides: unknown HMM parameter\(s\) \['K'\]"),
    ({"buffer": {"rate": 1}}, r"buffer: unknown key\(s\) \['rate'\]; expected some of \["),
    ({"buffer": {"retention": 3.0}}, r"buffer\.retention: expected at least window\.pre \+ window\.post"),
    ({"classification": {"min_coverage": 2}}, r"classification\.min_coverage: expected a number in \[0\.0, 1\.0\]"),
])
def test_bad_values_name_the_key_what_was_got_and_expected(data, message):
    with pytest.raises(ConfigError, match=message):
        IntrospectionSettings.from_dict(data)


def test_a_file_holds_only_what_it_changes(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump({"window": {"post": 1.0}}))
    s = IntrospectionSettings.from_yaml(path)
    d = IntrospectionSettings.load_default()
    assert s.window.post == 1.0 and s.window.pre == d.window.pre and s.model == d.model
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"window": {"post": -1}}))
    with pytest.raises(ConfigError, match=re.escape(str(bad)) + r"\.window\.post"):
        IntrospectionSettings.from_yaml(bad)


def test_the_default_file_must_be_complete(tmp_path, monkeypatch):
    data = _default_data()
    del data["detector"]["warmup"]
    path = tmp_path / "introspection.yaml"
    path.write_text(yaml.safe_dump(data))
    monkeypatch.setattr(settings_mod, "default_settings_path", lambda: str(path))
    with pytest.raises(ConfigError, match=r"detector: missing required key\(s\) \['warmup'\]"):
        IntrospectionSettings.load_default()


@pytest.fixture
def changed_default(tmp_path, monkeypatch):
    """The package's settings file with rate 100 Hz and ±1.5 s windows, installed as the default."""
    data = _default_data()
    data["features"]["rate"] = 100.0
    data["window"] = {"pre": 1.5, "post": 1.5}
    data["detector"]["warmup"] = 9
    data["classification"]["max_wait"] = 2.5
    path = tmp_path / "introspection.yaml"
    path.write_text(yaml.safe_dump(data))
    monkeypatch.setattr(settings_mod, "default_settings_path", lambda: str(path))
    return path


def test_one_file_changes_rate_and_window_everywhere(changed_default):
    from smach_recovery.cli import _build_parser
    from smach_recovery.cli.dataset import extract_defaults
    from smach_recovery.cli.train import train_kwargs
    from smach_recovery.experiments.introspection_eval import evaluation_config, plan_trials
    from smach_recovery.introspection import default_spec
    from smach_recovery.introspection.bundle import IntrospectionBundle

    parser = _build_parser("train")
    kw = train_kwargs(parser.parse_args(["train", "--dataset", "d", "--out", "o"]))
    assert kw["window"] == (1.5, 1.5) and kw["warmup"] == 9 and kw["settings"].features.rate == 100.0
    kw = train_kwargs(parser.parse_args(["train", "--dataset", "d", "--out", "o", "--pre", "0.5", "--warmup", "2"]))
    assert kw["window"] == (0.5, 1.5) and kw["warmup"] == 2                   # flags override
    cfg = evaluation_config()
    assert cfg["rate"] == 100.0 and cfg["window"] == [1.5, 1.5] and cfg["warmup"] == 9
    assert {s["feature_rate"] for s in plan_trials(0, 3, 2)} == {100.0}
    parser = _build_parser("dataset")
    args = extract_defaults(parser.parse_args(["dataset", "extract", "t", "--out", "o"]))
    assert (args.rate, args.pre, args.post) == (100.0, 1.5, 1.5)
    args = extract_defaults(parser.parse_args(["dataset", "extract", "t", "--out", "o", "--rate", "50"]))
    assert args.rate == 50.0
    assert default_spec().rate == 100.0
    assert IntrospectionBundle({}, None, {}).window == (1.5, 1.5)          # a manifest without a window


def test_the_nodes_read_the_same_file(changed_default):
    pytest.importorskip("smach_recovery.msg")
    from smach_recovery.ros.classification_node import service_options
    from smach_recovery.ros.feature_buffer_node import node_options

    s = load_settings()
    o = node_options(s)
    assert o["rate"] == 100.0 and o["redis_key"] == s.buffer.redis_key and o["retention"] == s.buffer.retention
    assert node_options(s, {"rate": 50, "retention": 30})["rate"] == 50.0                # a ~param overrides
    with pytest.raises(ConfigError, match=r"~max_age: expected a number in \(0\.0, inf\], got -1"):
        node_options(s, {"max_age": -1})
    o = service_options(s, (1.5, 1.5))
    assert o["rate"] == 100.0 and o["max_wait"] == 2.5 and (o["pre"], o["post"]) == (1.5, 1.5)
    assert service_options(s, (1.5, 1.5), {"pre": 1.0, "redis_port": 6391})["pre"] == 1.0
    assert o["false_alarm_min_confidence"] is None                                     # the bundle's
    assert service_options(s, (1.5, 1.5), {"false_alarm_min_confidence": 0.5})["false_alarm_min_confidence"] == 0.5
    with pytest.raises(ConfigError, match="~false_alarm_min_confidence"):
        service_options(s, (1.5, 1.5), {"false_alarm_min_confidence": 1.5})


def test_launch_file_passes_the_settings_file_and_leaves_values_to_it():
    roslaunch = pytest.importorskip("roslaunch.xmlloader")
    import roslaunch.config

    path = os.path.join(repo_root(), "launch", "introspection.launch")
    s = IntrospectionSettings.load_default()
    # every <arg> default is empty ("from the settings file"), a path, or the file's own value
    for arg, default in re.findall(r'<arg name="(\w+)" default="([^"]*)"', _read(path)):
        assert default in ("", str(s.buffer.redis_port)) or arg in ("settings",), (arg, default)
    cfg = roslaunch.config.ROSLaunchConfig()
    roslaunch.xmlloader.XmlLoader().load(path, cfg, argv=["x", "models_dir:=/b", "rate:=100", "settings:=/s.yaml"],
                                         verbose=False)
    params = {k: v.value for k, v in cfg.params.items()}
    assert params["/feature_buffer/settings"] == params["/anomaly_classification/settings"] == "/s.yaml"
    assert params["/feature_buffer/rate"] == params["/anomaly_classification/rate"] == 100.0
    assert "/feature_buffer/retention" not in params              # empty arg: the file's value


# a literal feature rate outside the settings file is a second home: allowed only where it means
# something else (simulator limits, HMM birth windows, trial counts) or is named as legacy
_RATE_LITERAL = re.compile(r"200\.0|\b200\)|rate\W{0,6}200\b")
_ALLOWED = {
    "src/smach_recovery/sim/config.py": ("max_torque", "grip_force", "tangential_damping"),
    "src/smach_recovery/sim/anomalies.py": ("range(200)",),
    "src/smach_recovery/hmm/memovb.py": ("max(10 * D, 200)",),
    "src/smach_recovery/cli/evaluate.py": ("number of anomaly trials (default 200)",),
    "src/smach_recovery/experiments/runner.py": ("LEGACY_TRIAL_RATE = 200.0",),
}


def test_no_literal_feature_rate_outside_the_settings_file():
    root = repo_root()
    found = []
    for top in ("src", "scripts", "launch", "bench", "tools"):
        for dirpath, _dirs, files in os.walk(os.path.join(root, top)):
            for name in files:
                path = os.path.join(dirpath, name)
                rel = os.path.relpath(path, root)
                if not (name.endswith((".py", ".launch", ".sh")) or top == "scripts"):
                    continue
                with open(path, encoding="utf-8", errors="replace") as handle:
                    for i, line in enumerate(handle, 1):
                        if _RATE_LITERAL.search(line) and not any(a in line for a in _ALLOWED.get(rel, ())):
                            found.append(f"{rel}:{i}: {line.strip()}")
    assert found == [], "feature rate written outside config/introspection.yaml:\n" + "\n".join(found)

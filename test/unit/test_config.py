"""smach_recovery.config: YAML loading, merging, typed access whose errors name the key."""
import os

import pytest

from smach_recovery import config
from smach_recovery.config import ConfigReader, deep_update, default_config_path, load_yaml
from smach_recovery.errors import ConfigError

DATA = {
    "arm": {"max_speed": 0.5, "home": [0.6, -0.2, 0.3], "frame": "base", "enabled": True, "joints": 7},
    "rate": 200,
}


@pytest.fixture
def reader():
    return ConfigReader(DATA, "world")


# ---------------------------------------------------------------------------- load_yaml
def test_load_yaml_reads_a_mapping(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("arm:\n  max_speed: 0.5\nrate: 200\n")
    assert load_yaml(str(path)) == {"arm": {"max_speed": 0.5}, "rate": 200}


def test_load_yaml_of_an_empty_file_is_an_empty_mapping(tmp_path):
    path = tmp_path / "empty.yaml"
    path.write_text("# nothing\n")
    assert load_yaml(str(path)) == {}


@pytest.mark.parametrize("text, message", [
    ("- 1\n- 2\n", "must hold a mapping at top level, got list"),
    ("arm: [1, 2\n", "is not valid YAML"),
])
def test_load_yaml_errors_name_the_file(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as err:
        load_yaml(str(path))
    assert str(path) in str(err.value)


def test_load_yaml_of_a_missing_file(tmp_path):
    path = str(tmp_path / "absent.yaml")
    with pytest.raises(ConfigError, match=f"configuration file not found: {path}"):
        load_yaml(path)


# ---------------------------------------------------------------------------- deep_update
def test_deep_update_merges_nested_mappings_without_sharing():
    inner = {"b": 1, "c": 2}
    base = {"a": inner, "keep": 0}
    overlay = {"a": {"c": 3}, "d": {"e": 4}}
    out = deep_update(base, overlay)
    assert out is base
    assert out == {"a": {"b": 1, "c": 3}, "keep": 0, "d": {"e": 4}}
    assert inner == {"b": 1, "c": 2}            # the nested dict of base was copied, not changed
    overlay["d"]["e"] = 5
    assert out["d"] == {"e": 4}                 # nor is the overlay's shared


def test_deep_update_replaces_a_non_mapping_by_a_mapping():
    assert deep_update({"a": 1}, {"a": {"b": 2}}) == {"a": {"b": 2}}
    assert deep_update({"a": {"b": 2}}, {"a": 1}) == {"a": 1}


# ---------------------------------------------------------------------------- ConfigReader
def test_reader_returns_typed_values(reader):
    assert reader.float("arm.max_speed") == 0.5
    assert reader.float("rate") == 200.0 and isinstance(reader.float("rate"), float)
    assert reader.int("arm.joints") == 7
    assert reader.bool("arm.enabled") is True
    assert reader.str("arm.frame", choices=("base", "world")) == "base"
    assert reader.vector("arm.home", 3) == [0.6, -0.2, 0.3]
    assert reader.get("arm.absent") is None


def test_reader_defaults_apply_to_missing_keys_only(reader):
    assert reader.float("arm.min_speed", 0.1) == 0.1
    assert reader.float("arm.max_speed", 0.1) == 0.5
    assert reader.int("arm.other.deep", 3) == 3          # a missing path, not just a missing leaf
    assert reader.bool("arm.enabled", False) is True


def test_missing_required_key_names_the_full_path(reader):
    with pytest.raises(ConfigError, match=r"^world: arm\.min_speed: missing required key$"):
        reader.float("arm.min_speed")


def test_sub_reader_names_its_path_in_errors(reader):
    arm = reader.sub("arm")
    assert arm.source == "world.arm"
    with pytest.raises(ConfigError, match=r"^world\.arm: max_speed: expected a number in \[-inf, 0\.4\], got 0\.5$"):
        arm.float("max_speed", max=0.4)
    with pytest.raises(ConfigError, match=r"^world: rate: expected a mapping, got int 200$"):
        reader.sub("rate")
    assert reader.sub("absent").get("x", 1) == 1         # a missing section reads as empty


@pytest.mark.parametrize("call, message", [
    (lambda r: r.float("arm.frame"), r"arm\.frame: expected a number, got str 'base'"),
    (lambda r: r.float("arm.enabled"), r"arm\.enabled: expected a number, got bool True"),
    (lambda r: r.float("arm.max_speed", min=1), r"arm\.max_speed: expected a number in \[1, inf\], got 0\.5"),
    (lambda r: r.int("arm.max_speed"), r"arm\.max_speed: expected an integer, got 0\.5"),
    (lambda r: r.int("arm.enabled"), r"arm\.enabled: expected an integer, got bool True"),
    (lambda r: r.int("rate", max=100), r"rate: expected an integer in \[-inf, 100\], got 200"),
    (lambda r: r.int("rate", min=1000), r"rate: expected an integer in \[1000, inf\], got 200"),
    (lambda r: r.bool("arm.joints"), r"arm\.joints: expected true/false, got int 7"),
    (lambda r: r.str("rate"), r"rate: expected a string, got int 200"),
    (lambda r: r.str("arm.frame", choices=("tool", "world")),
     r"arm\.frame: expected one of \['tool', 'world'\], got 'base'"),
    (lambda r: r.vector("arm.home", 4), r"arm\.home: expected a list of 4 numbers, got \[0\.6, -0\.2, 0\.3\]"),
    (lambda r: r.vector("arm.frame", 3), r"arm\.frame: expected a list of 3 numbers, got 'base'"),
])
def test_type_and_range_errors_name_the_key_and_the_value(reader, call, message):
    with pytest.raises(ConfigError, match=r"^world: " + message + "$"):
        call(reader)


def test_vector_rejects_booleans_inside():
    with pytest.raises(ConfigError, match=r"v\[1\]: expected a number, got bool True"):
        ConfigReader({"v": [1, True]}).vector("v", 2)


def test_reader_needs_a_mapping():
    with pytest.raises(ConfigError, match=r"^launch params: expected a mapping, got list \[1, 2\]$"):
        ConfigReader([1, 2], "launch params")


# ---------------------------------------------------------------------------- default_config_path
def test_default_config_path_in_the_source_tree():
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    path = default_config_path("task.yaml")   # through the catkin workspace's symlinks, maybe
    assert os.path.realpath(path) == os.path.realpath(os.path.join(root, "config", "task.yaml"))
    assert os.path.isfile(default_config_path("mock_baxter.yaml"))


def test_default_config_path_in_an_install_space(tmp_path, monkeypatch):
    prefix = tmp_path / "install"
    module = prefix / "lib" / "python3" / "dist-packages" / "smach_recovery" / "config.py"
    shared = prefix / "share" / "smach_recovery" / "config" / "task.yaml"
    shared.parent.mkdir(parents=True)
    shared.write_text("{}\n")
    monkeypatch.setattr(config, "__file__", str(module))
    assert default_config_path("task.yaml") == str(shared)
    # in neither place: the source-tree path, which load_yaml's error then names
    assert default_config_path("absent.yaml") == str(prefix / "lib" / "python3" / "config" / "absent.yaml")

"""Loading and checking configuration dictionaries (from YAML or rosparam).

Every getter names the full key path and what it expected, so a wrong launch
argument or YAML value fails before anything moves.
"""

import os

import yaml

from .errors import ConfigError

__all__ = ["load_yaml", "deep_update", "ConfigReader", "repo_root", "default_config_path"]


def repo_root():
    """The repository / package root (two levels above this file's package dir)."""
    return os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _config_dirs():
    """Where ``config/`` can be: the source tree, then an install space's share dir."""
    yield os.path.join(repo_root(), "config")
    # install space: <prefix>/lib/python3/dist-packages/smach_recovery/config.py
    #             -> <prefix>/share/smach_recovery/config (CMakeLists' install(DIRECTORY config))
    prefix = os.path.dirname(os.path.abspath(__file__))
    for _ in range(4):
        prefix = os.path.dirname(prefix)
    yield os.path.join(prefix, "share", "smach_recovery", "config")


def default_config_path(name):
    """Path of ``config/<name>`` in the package (source tree or install space).

    The source tree's path is returned when the file is in neither place, so the
    error of :func:`load_yaml` names where it was looked for first.
    """
    dirs = list(_config_dirs())
    for d in dirs:
        path = os.path.join(d, name)
        if os.path.isfile(path):
            return path
    return os.path.join(dirs[0], name)


def load_yaml(path):
    try:
        with open(path, "r", encoding="utf-8") as handle:
            data = yaml.safe_load(handle)
    except FileNotFoundError:
        raise ConfigError(f"configuration file not found: {path}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"configuration file {path} is not valid YAML: {exc}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"configuration file {path} must hold a mapping at top level, got {type(data).__name__}")
    return data


def deep_update(base, overlay):
    """Merge ``overlay`` into ``base`` (returned); nested mappings are copied, never shared."""
    for key, value in overlay.items():
        if isinstance(value, dict):
            below = base.get(key)   # a non-mapping below is replaced
            base[key] = deep_update(dict(below) if isinstance(below, dict) else {}, value)
        else:
            base[key] = value
    return base


class ConfigReader:
    """Typed access to a nested dict: ``r.float('arm.max_speed', 0.5, min=0)``."""

    def __init__(self, data, source="config"):
        if not isinstance(data, dict):
            raise ConfigError(f"{source} must be a mapping, got {type(data).__name__}")
        self._data = data
        self.source = source

    def _lookup(self, key, default):
        node = self._data
        for part in key.split("."):
            if isinstance(node, dict) and part in node:
                node = node[part]
            elif default is not _REQUIRED:
                return default
            else:
                raise ConfigError(f"{self.source}: missing required key '{key}'")
        return node

    def sub(self, key):
        value = self._lookup(key, {})
        if not isinstance(value, dict):
            raise ConfigError(f"{self.source}: '{key}' must be a mapping, got {value!r}")
        return ConfigReader(value, f"{self.source}.{key}")

    def get(self, key, default=None):
        return self._lookup(key, default)

    def float(self, key, default=None, min=None, max=None):
        value = self._lookup(key, _REQUIRED if default is None else default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{self.source}: '{key}' must be a number, got {value!r} ({type(value).__name__})")
        value = float(value)
        if min is not None and value < min:
            raise ConfigError(f"{self.source}: '{key}' must be >= {min}, got {value}")
        if max is not None and value > max:
            raise ConfigError(f"{self.source}: '{key}' must be <= {max}, got {value}")
        return value

    def bool(self, key, default=None):
        value = self._lookup(key, _REQUIRED if default is None else default)
        if not isinstance(value, bool):
            raise ConfigError(f"{self.source}: '{key}' must be true or false, got {value!r}")
        return value

    def int(self, key, default=None, min=None, max=None):
        value = self._lookup(key, _REQUIRED if default is None else default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{self.source}: '{key}' must be an integer, got {value!r} ({type(value).__name__})")
        if min is not None and value < min:
            raise ConfigError(f"{self.source}: '{key}' must be >= {min}, got {value}")
        if max is not None and value > max:
            raise ConfigError(f"{self.source}: '{key}' must be <= {max}, got {value}")
        return value

    def str(self, key, default=None, choices=None):
        value = self._lookup(key, _REQUIRED if default is None else default)
        if not isinstance(value, str):
            raise ConfigError(f"{self.source}: '{key}' must be a string, got {value!r}")
        if choices is not None and value not in choices:
            raise ConfigError(f"{self.source}: '{key}' must be one of {sorted(choices)}, got {value!r}")
        return value

    def vector(self, key, length, default=None):
        value = self._lookup(key, _REQUIRED if default is None else default)
        if (not isinstance(value, (list, tuple)) or len(value) != length
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)):
            raise ConfigError(f"{self.source}: '{key}' must be a list of {length} numbers, got {value!r}")
        return [float(v) for v in value]


_REQUIRED = object()

"""Loading and checking configuration dictionaries (from YAML or rosparam).

Two ways in, one set of checks:

* :class:`Section` -- a frozen dataclass whose ``from_dict`` checks every field with a
  per-field checker table (``_CHECKS``), rejects unknown keys and has ``to_dict``: the
  validated settings trees (:class:`~smach_recovery.sim.SimConfig`,
  :class:`~smach_recovery.introspection.settings.IntrospectionSettings`) are built from it.
* :class:`ConfigReader` -- typed look-ups in a nested dict
  (``r.float('arm.max_speed', 0.5, min=0)``) for the task configuration.

Both raise :class:`~smach_recovery.errors.ConfigError` through the same checkers
(:func:`check_number`, :func:`check_vector`, ...), so every message reads
``<full.key.path>: expected <what>, got <value>`` and a wrong launch argument or YAML
value fails before anything moves.
"""

import math
import os
from dataclasses import MISSING, fields

import yaml

from .errors import ConfigError

__all__ = ["load_yaml", "deep_update", "ConfigReader", "repo_root", "default_config_path",
           "Section", "check_number", "check_vector", "check_interval", "check_choice", "check_boolean",
           "check_string", "check_identifier", "check_mapping", "number", "positive", "nonneg", "vector",
           "interval", "choice", "boolean", "string", "optional", "section", "checked_overrides"]

_INF = float("inf")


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


# ----------------------------------------------------------------------------- checkers
# ``check_*(value, key, ...)`` return the checked value (normalised: floats, tuples) or raise
# ConfigError "<key>: expected <what>, got <value>".
def _got(value):
    return f"{type(value).__name__} {value!r}"


def check_number(value, key, lo=-_INF, hi=_INF, integer=False, lo_open=False):
    """A finite number in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``); ``integer``: a whole number."""
    kind = "an integer" if integer else "a number"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{key}: expected {kind}, got {_got(value)}")
    if not math.isfinite(value) or (integer and float(value) != int(value)):
        raise ConfigError(f"{key}: expected {kind}, got {value!r}")
    value = int(value) if integer else float(value)
    if value < lo or value > hi or (lo_open and value == lo):
        left = "(" if lo_open else "["
        raise ConfigError(f"{key}: expected {kind} in {left}{lo}, {hi}], got {value!r}")
    return value


def check_vector(value, key, length, lo=-_INF, hi=_INF):
    if not isinstance(value, (list, tuple)) or len(value) != length:
        raise ConfigError(f"{key}: expected a list of {length} numbers, got {value!r}")
    return tuple(check_number(v, f"{key}[{i}]", lo, hi) for i, v in enumerate(value))


def check_interval(value, key, lo=-_INF, hi=_INF):
    out = check_vector(value, key, 2, lo, hi)
    if out[0] > out[1]:
        raise ConfigError(f"{key}: expected [low, high] with low <= high, got {list(value)!r}")
    return out


def checked_overrides(opts, overrides, checks, prefix="~"):
    """``opts`` updated with ``overrides`` (``{name: value}``), each value passed through its checker in
    ``checks``; an unknown name or a bad value raises :class:`ConfigError` naming ``prefix + name``."""
    for name, value in (overrides or {}).items():
        if name not in checks:
            raise ConfigError(f"{prefix}{name}: unknown option; expected one of {sorted(checks)}")
        opts[name] = checks[name](value, prefix + name)
    return opts


def check_choice(value, key, choices):
    if isinstance(value, bool) or value not in choices:
        raise ConfigError(f"{key}: expected one of {sorted(choices)}, got {value!r}")
    return value


def check_boolean(value, key):
    if not isinstance(value, bool):
        raise ConfigError(f"{key}: expected true/false, got {_got(value)}")
    return value


def check_string(value, key, nonempty=False):
    if not isinstance(value, str) or (nonempty and not value):
        raise ConfigError(f"{key}: expected a{' non-empty' if nonempty else ''} string, got {_got(value)}")
    return value


def check_identifier(value, key):
    if not isinstance(value, str) or not value.isidentifier():
        raise ConfigError(f"{key}: expected an identifier-like string (letters, digits, _), got {value!r}")
    return value


def check_mapping(value, key):
    if not isinstance(value, dict):
        raise ConfigError(f"{key}: expected a mapping, got {_got(value)}")
    return value


# checker factories for ``_CHECKS`` tables: each returns ``f(value, key)``
def number(lo=-_INF, hi=_INF, integer=False, lo_open=False):
    return lambda v, k: check_number(v, k, lo, hi, integer=integer, lo_open=lo_open)


def positive(hi=_INF):
    """A number in (0, hi]."""
    return number(0.0, hi, lo_open=True)


def nonneg(hi=_INF):
    """A number in [0, hi]."""
    return number(0.0, hi)


def vector(length, lo=-_INF, hi=_INF):
    return lambda v, k: check_vector(v, k, length, lo, hi)


def interval(lo=-_INF, hi=_INF):
    return lambda v, k: check_interval(v, k, lo, hi)


def choice(*choices):
    return lambda v, k: check_choice(v, k, set(choices))


def boolean(v, k):
    return check_boolean(v, k)


def string(nonempty=False):
    return lambda v, k: check_string(v, k, nonempty)


def optional(check):
    """``None`` (YAML ``null``) or what ``check`` accepts."""
    return lambda v, k: None if v is None else check(v, k)


def section(cls):
    """A nested :class:`Section` (its keys are checked under ``key``)."""
    return lambda v, k: cls.from_dict(v, k)


class Section:
    """Mixin of a frozen dataclass: built from a dict with a per-field checker table ``_CHECKS``
    (``{field name: f(value, full key path)}``); missing keys take the field defaults (a field
    without a default is required), unknown keys are errors (usually typos) naming the path and
    the keys it has."""

    _CHECKS = {}

    @classmethod
    def from_dict(cls, data, path):
        data = check_mapping({} if data is None else data, path)
        names = [f.name for f in fields(cls)]
        unknown = sorted(set(data) - set(names), key=str)
        if unknown:
            raise ConfigError(f"{path}: unknown key(s) {unknown}; expected some of {sorted(names)}")
        required = [f.name for f in fields(cls)
                    if f.default is MISSING and f.default_factory is MISSING and f.name not in data]
        if required:
            raise ConfigError(f"{path}: missing required key(s) {required}")
        kwargs = {name: cls._CHECKS[name](data[name], f"{path}.{name}") for name in names if name in data}
        obj = cls(**kwargs)
        obj._check(path)
        return obj

    def _check(self, path):
        """Cross-field checks (override)."""

    def to_dict(self):
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, Section):
                v = v.to_dict()
            elif isinstance(v, tuple) and v and isinstance(v[0], Section):
                v = [x.to_dict() for x in v]
            elif isinstance(v, tuple):
                v = [list(x) if isinstance(x, tuple) else x for x in v]
            elif isinstance(v, dict):
                v = dict(v)
            out[f.name] = v
        return out


# ----------------------------------------------------------------------------- ConfigReader
class ConfigReader:
    """Typed access to a nested dict: ``r.float('arm.max_speed', 0.5, min=0)``.

    Errors name ``<source>: <dotted key>`` and come from the same checkers as :class:`Section`."""

    def __init__(self, data, source="config"):
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: expected a mapping, got {_got(data)}")
        self._data = data
        self.source = source

    def _key(self, key):
        return f"{self.source}: {key}"

    def _lookup(self, key, default):
        node = self._data
        for part in key.split("."):
            if isinstance(node, dict) and part in node:
                node = node[part]
            elif default is not _REQUIRED:
                return default
            else:
                raise ConfigError(f"{self._key(key)}: missing required key")
        return node

    def sub(self, key):
        value = self._lookup(key, {})
        check_mapping(value, self._key(key))
        return ConfigReader(value, f"{self.source}.{key}")

    def get(self, key, default=None):
        return self._lookup(key, default)

    def float(self, key, default=None, min=None, max=None):
        value = self._lookup(key, _REQUIRED if default is None else default)
        return check_number(value, self._key(key), -_INF if min is None else min, _INF if max is None else max)

    def bool(self, key, default=None):
        return check_boolean(self._lookup(key, _REQUIRED if default is None else default), self._key(key))

    def int(self, key, default=None, min=None, max=None):
        value = self._lookup(key, _REQUIRED if default is None else default)
        return check_number(value, self._key(key), -_INF if min is None else min, _INF if max is None else max,
                            integer=True)

    def str(self, key, default=None, choices=None):
        value = check_string(self._lookup(key, _REQUIRED if default is None else default), self._key(key))
        if choices is not None:
            check_choice(value, self._key(key), set(choices))
        return value

    def vector(self, key, length, default=None):
        value = self._lookup(key, _REQUIRED if default is None else default)
        return list(check_vector(value, self._key(key), length))


_REQUIRED = object()

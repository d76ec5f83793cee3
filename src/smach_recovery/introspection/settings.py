"""The settings of the introspection stack, read from one file: ``config/introspection.yaml``.

:class:`IntrospectionSettings` is a tree of frozen dataclasses (the shared
:class:`~smach_recovery.config.Section` machinery): feature rate, anomaly window,
detector rule / warm-up / gradient window, the HMM configuration of the detector and
class models and their training, the Redis buffer and the classification service.
The values -- and the comments saying *why* each default is what it is -- live in
the YAML file only; the dataclasses hold no numeric defaults, so a consumer that
does not read the file fails loudly instead of silently using a second copy.

* :meth:`IntrospectionSettings.load_default` -- the package file (every key required).
* :meth:`IntrospectionSettings.from_yaml` / :meth:`~IntrospectionSettings.from_dict` -- a
  file or mapping overlaid on the package file, so it may hold only what it changes.
* :func:`load_settings` -- ``None``/``""`` -> the default, else :meth:`from_yaml`.

Consumers: ``train`` (CLI defaults; flags override), ``evaluate introspection``,
``dataset extract``, :func:`~smach_recovery.introspection.bundle.train_bundle`,
the batch trials, and the ``feature_buffer`` / ``anomaly_classification`` nodes
(``~settings`` path parameter, individual ``~params`` still override).
"""

import os
from dataclasses import dataclass
from typing import Optional

from ..config import (Section, boolean, check_mapping, choice, deep_update, default_config_path, load_yaml, nonneg, number,
                      optional, positive, section, string)
from ..errors import ConfigError

__all__ = ["IntrospectionSettings", "FeatureSettings", "WindowSettings", "DetectorSettings", "ModelSettings",
           "BufferSettings", "ClassificationSettings", "SETTINGS_FILE", "default_settings_path", "load_settings"]

#: the file name under ``config/``
SETTINGS_FILE = "introspection.yaml"


def default_settings_path():
    """``config/introspection.yaml`` of the package (the one home of the settings)."""
    return default_config_path(SETTINGS_FILE)


def _hmm_params(value, key):
    """A mapping of IntrospectionHMM hyperparameters (names and ranges: ``hmm/params.py``)."""
    from ..hmm.params import RANGES, check_params

    value = check_mapping({} if value is None else value, key)
    unknown = sorted(set(value) - set(RANGES), key=str)
    if unknown:
        raise ConfigError(f"{key}: unknown HMM parameter(s) {unknown}; expected some of {sorted(RANGES)}")
    try:
        check_params(value, source=key)
    except ConfigError as exc:      # "key: name = v is out of range (expected ...)" -> "key.name: ..."
        raise ConfigError(str(exc).replace(f"{key}: ", f"{key}.", 1)) from None
    return dict(value)


def _count(lo=1, hi=1000):
    return number(lo, hi, integer=True)


@dataclass(frozen=True)
class FeatureSettings(Section):
    """``rate`` (Hz): the feature rows are ``t_k = k / rate``."""
    rate: float
    _CHECKS = {"rate": positive(10000.0)}


@dataclass(frozen=True)
class WindowSettings(Section):
    """The anomaly window ``[t - pre, t + post]`` (s) of the class models; ``score_lead`` (s or
    None): the class models score the window from ``t - score_lead`` on, given the rows before
    (None: the whole window)."""
    pre: float
    post: float
    score_lead: Optional[float] = None
    _CHECKS = {"pre": nonneg(60.0), "post": nonneg(60.0), "score_lead": optional(nonneg(60.0))}


@dataclass(frozen=True)
class DetectorSettings(Section):
    """Forward-gradient detectors: threshold ``rule``, ``warmup`` steps, ``gradient_window`` (s),
    ``relax_on_false_alarm`` (a resumed false alarm re-applies the rule with its execution as nominal)."""
    rule: str
    warmup: int
    gradient_window: float
    relax_on_false_alarm: bool
    _CHECKS = {"rule": choice("paper", "quantile"), "warmup": _count(0, 100000), "gradient_window": nonneg(2.0),
               "relax_on_false_alarm": boolean}


@dataclass(frozen=True)
class ModelSettings(Section):
    """HMMs and their training: ``hmm`` (both model kinds), ``detector_overrides`` and
    ``class_overrides`` on top of it, Algorithm 1's ``folds`` / ``restarts`` / splits, and the
    paper's ``min_nominal_runs``."""
    hmm: dict
    detector_overrides: dict
    class_overrides: dict
    folds: int
    restarts: int
    class_fit_splits: int
    detector_fit_splits: Optional[int]
    min_nominal_runs: int
    _CHECKS = {"hmm": _hmm_params, "detector_overrides": _hmm_params, "class_overrides": _hmm_params,
               "folds": _count(1), "restarts": _count(1), "class_fit_splits": _count(1),
               "detector_fit_splits": optional(_count(1)), "min_nominal_runs": _count(1)}

    def detector_params(self, hmm=None):
        """Detector HMM parameters: ``hmm`` (default :attr:`hmm`) with the detector overrides."""
        return dict(self.hmm if hmm is None else hmm, **self.detector_overrides)

    def class_params(self, hmm=None, overrides=None):
        """Class HMM parameters: ``hmm`` with ``overrides`` (default the class overrides)."""
        return dict(self.hmm if hmm is None else hmm, **(self.class_overrides if overrides is None else overrides))


@dataclass(frozen=True)
class BufferSettings(Section):
    """The Redis rolling buffer and the feature_buffer node (see ``ros/feature_buffer_node.py``)."""
    redis_host: str
    redis_port: int
    redis_key: str
    retention: float
    max_latency: float
    loop_rate: float
    max_future: float
    max_age: float
    _CHECKS = {"redis_host": string(nonempty=True), "redis_port": _count(1, 65535), "redis_key": string(True),
               "retention": positive(3600.0), "max_latency": positive(60.0), "loop_rate": positive(10000.0),
               "max_future": positive(3600.0), "max_age": positive(86400.0)}


@dataclass(frozen=True)
class ClassificationSettings(Section):
    """The anomaly_classification service (see ``ros/classification_node.py``)."""
    max_wait: float
    min_coverage: float
    _CHECKS = {"max_wait": positive(600.0), "min_coverage": number(0.0, 1.0)}


@dataclass(frozen=True)
class IntrospectionSettings(Section):
    """Root of ``config/introspection.yaml`` (see the module docstring)."""
    features: FeatureSettings
    window: WindowSettings
    detector: DetectorSettings
    model: ModelSettings
    buffer: BufferSettings
    classification: ClassificationSettings
    _CHECKS = {"features": section(FeatureSettings), "window": section(WindowSettings),
               "detector": section(DetectorSettings), "model": section(ModelSettings),
               "buffer": section(BufferSettings), "classification": section(ClassificationSettings)}

    @classmethod
    def load_default(cls):
        """The package's settings file, every key required."""
        path = default_settings_path()
        return Section.from_dict.__func__(cls, load_yaml(path), path)

    @classmethod
    def from_dict(cls, data, path="introspection settings"):
        """``data`` overlaid on the default file (so it may hold only what it changes), validated."""
        data = check_mapping({} if data is None else data, path)
        merged = deep_update(load_yaml(default_settings_path()), data)
        return Section.from_dict.__func__(cls, merged, path)

    @classmethod
    def from_yaml(cls, path):
        """A settings file (overlaid on the default file), validated; errors name the file."""
        path = os.path.expanduser(str(path))
        return cls.from_dict(load_yaml(path), path)

    def _check(self, path):
        need = self.window.pre + self.window.post
        if self.buffer.retention < need:
            raise ConfigError(f"{path}.buffer.retention: expected at least window.pre + window.post = {need} s "
                              f"(the buffer must hold a whole window), got {self.buffer.retention}")


def load_settings(path=None):
    """``path`` ``None`` or ``""``: :meth:`IntrospectionSettings.load_default`; else :meth:`~.from_yaml`."""
    if path is None or path == "":
        return IntrospectionSettings.load_default()
    return IntrospectionSettings.from_yaml(path)

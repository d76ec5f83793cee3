"""smach_recovery.config: the shared dataclass-section machinery (Section, checkers) of every config."""

from dataclasses import dataclass, field
from typing import Optional, Tuple

import pytest

from smach_recovery.config import (ConfigReader, Section, boolean, check_number, choice, interval, optional,
                                   positive, section)
from smach_recovery.errors import ConfigError


@dataclass(frozen=True)
class _Inner(Section):
    rate: float = 1.0
    span: Tuple[float, float] = (0.0, 1.0)
    _CHECKS = {"rate": positive(10.0), "span": interval(0.0)}


@dataclass(frozen=True)
class _Outer(Section):
    on: bool = True
    mode: str = "a"
    limit: Optional[int] = None
    inner: _Inner = field(default_factory=_Inner)
    _CHECKS = {"on": boolean, "mode": choice("a", "b"), "limit": optional(lambda v, k: check_number(v, k, 0, 9, True)),
               "inner": section(_Inner)}


def test_section_defaults_round_trip():
    assert _Outer.from_dict({}, "top") == _Outer()
    cfg = _Outer.from_dict({"inner": {"rate": 2, "span": [0.5, 0.6]}, "limit": 3}, "top")
    assert cfg.inner.rate == 2.0 and cfg.inner.span == (0.5, 0.6) and cfg.limit == 3
    assert _Outer.from_dict(cfg.to_dict(), "top") == cfg


@pytest.mark.parametrize("data, message", [
    ({"inner": {"rate": 0}}, r"top\.inner\.rate: expected a number in \(0\.0, 10\.0\], got 0\.0"),
    ({"inner": {"rate": "fast"}}, r"top\.inner\.rate: expected a number, got str 'fast'"),
    ({"inner": {"span": [1, 0]}}, r"top\.inner\.span: expected \[low, high\] with low <= high, got \[1, 0\]"),
    ({"inner": {"speed": 1}}, r"top\.inner: unknown key\(s\) \['speed'\]; expected some of \['rate', 'span'\]"),
    ({"mode": "c"}, r"top\.mode: expected one of \['a', 'b'\], got 'c'"),
    ({"on": "yes"}, r"top\.on: expected true/false, got str 'yes'"),
    ({"limit": 2.5}, r"top\.limit: expected an integer, got 2\.5"),
    ({"limit": float("inf")}, r"top\.limit: expected an integer, got inf"),
    ({"inner": []}, r"top\.inner: expected a mapping, got list \[\]"),
])
def test_section_errors_name_path_got_and_expected(data, message):
    with pytest.raises(ConfigError, match=message):
        _Outer.from_dict(data, "top")


def test_config_reader_uses_the_same_checkers():
    r = ConfigReader({"arm": {"speed": -1, "name": 3}}, "task")
    with pytest.raises(ConfigError, match=r"task: arm\.speed: expected a number in \[0, inf\], got -1\.0"):
        r.float("arm.speed", 1.0, min=0)
    with pytest.raises(ConfigError, match=r"task: arm\.name: expected a string, got int 3"):
        r.str("arm.name", "x")
    with pytest.raises(ConfigError, match=r"task: arm\.missing: missing required key"):
        r.float("arm.missing")
    assert r.sub("arm").int("speed", 0) == -1


def test_the_bin_must_lie_on_the_table():
    from smach_recovery.errors import ConfigError
    from smach_recovery.sim.config import SimConfig
    with pytest.raises(ConfigError, match="must lie on the table"):
        SimConfig.from_dict({"world": {"table_max": [0.80, 0.75]}})

"""Allowed values of every hyperparameter: one check used by ``fit`` and by ``load``.

A model file's numbers may be edited by hand; :func:`check_params` makes such an
edit fail with the parameter, its value and the allowed range instead of being
scored.  The upper bounds of the floors are in standardised units (a feature
spans about [-1, 1]): a floor of 1 already swamps the data.
"""

import math
import numbers

import numpy as np

from ..errors import ConfigError

__all__ = ["MAX_STATES", "Range", "Choice", "RANGES", "check_params", "check_n_states_for_data"]

#: hard cap of ``n_states`` / ``max_states``: the forward pass stores (T, K) and K x K arrays
MAX_STATES = 1000


class Range:
    """A number in ``[low, high]`` (or open ends); ``integer``: whole numbers only; ``none``: None allowed."""

    def __init__(self, low, high, low_open=False, high_open=False, integer=False, none=False):
        self.low, self.high = low, high
        self.low_open, self.high_open = low_open, high_open
        self.integer, self.none = integer, none

    def describe(self):
        kind = "an integer" if self.integer else "a finite number"
        span = f"{'(' if self.low_open else '['}{self.low}, {self.high}{')' if self.high_open else ']'}"
        return f"{kind} in {span}" + (" or null" if self.none else "")

    def ok(self, v):
        if v is None:
            return self.none
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            return False
        if self.integer and not float(v).is_integer():
            return False
        v = float(v)
        if not math.isfinite(v):
            return False
        above = v > self.low if self.low_open else v >= self.low
        below = v < self.high if self.high_open else v <= self.high
        return above and below


class Choice:
    """One of ``values`` (``subset``: a list/tuple of distinct values from them)."""

    def __init__(self, *values, subset=False):
        self.values, self.subset = values, subset

    def describe(self):
        names = ", ".join(repr(v) for v in self.values)
        return f"a list of distinct values from {names}" if self.subset else f"one of {names}"

    def ok(self, v):
        if self.subset:
            return isinstance(v, (list, tuple)) and len(set(v)) == len(v) and all(
                isinstance(x, str) and x in self.values for x in v)
        return any(v is x or (type(v) is type(x) and v == x) for x in self.values)


class _Bool:
    def describe(self):
        return "true or false"

    def ok(self, v):
        return isinstance(v, (bool, np.bool_))


_POS = Range(0, math.inf, low_open=True, high_open=True)
_NONNEG = Range(0, math.inf, high_open=True)
_FLOOR = Range(0, 1)
_BOOL = _Bool()

#: every hyperparameter of IntrospectionHMM, its allocation models and observation models
RANGES = {
    # IntrospectionHMM
    "alloc": Choice("shdp", "hmm"),
    "obs": Choice("ar1", "gauss"),
    "algo": Choice("memovb", "vb"),
    "n_states": Range(1, MAX_STATES, integer=True),
    "max_states": Range(1, MAX_STATES, integer=True, none=True),
    "n_batches": Range(1, 10_000, integer=True),
    "max_iter": Range(1, 1_000_000, integer=True),
    "tol": _NONNEG,
    "moves": Choice("birth", "merge", "delete", subset=True),
    "standardize": _BOOL,
    "robust": _BOOL,
    "verbose": _BOOL,
    "outlier_rate": Range(0, 1, high_open=True),
    "var_floor": _FLOOR,
    "increments": _BOOL,
    # allocation models (None in IntrospectionHMM: the model's default)
    "alpha": _POS,
    "gamma": _POS,
    "kappa": _NONNEG,
    "start_alpha": _POS,
    # observation models
    "sF": _POS,
    "nu": Range(0, math.inf, low_open=True, high_open=True, none=True),
    "cov_floor": _FLOOR,
    "abs_floor": _FLOOR,
    "kappa0": _POS,
    "center": _BOOL,
    "prior_cov": Choice("covdata", "firstdiff"),
}
# IntrospectionHMM passes None for "use the allocation model's default"
_NONE_MEANS_DEFAULT = ("alpha", "gamma", "kappa", "start_alpha", "prior_cov")


def check_params(params, source="IntrospectionHMM", allow_default=True):
    """Raise :class:`ConfigError` naming the first parameter of ``params`` (a dict) outside
    its allowed range; names without a range (objects, ``random_state``) are not checked.

    ``allow_default``: None is accepted for the allocation hyperparameters (IntrospectionHMM's
    "use the allocation model's default"); False for the allocation model's own parameters.
    """
    for name, value in params.items():
        rule = RANGES.get(name)
        if rule is None or (allow_default and value is None and name in _NONE_MEANS_DEFAULT):
            continue
        if name in ("alloc", "obs") and not isinstance(value, str):
            continue                                 # an allocation / observation object
        if not rule.ok(value):
            raise ConfigError(f"{source}: {name} = {value!r} is out of range (expected {rule.describe()})")
    return params


def check_n_states_for_data(n_states, n_rows, source="IntrospectionHMM"):
    """``n_states`` must not exceed the number of training rows (a state per row at most)."""
    if int(n_states) > int(n_rows):
        raise ConfigError(f"{source}: n_states = {n_states} is more than the {n_rows} training rows "
                          f"(expected at most one state per row, and at most {MAX_STATES})")

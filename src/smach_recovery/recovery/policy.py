"""Re-enactment policies (paper, "Re-Enacting Policies" and its table of human choices).

For every (behaviour, anomaly) pair a multinomial over target behaviours models which skill a
human would re-enact: ``θ_j = N_j / Σ N`` from the counts ``N_j`` of times behaviour ``j`` was
chosen.  Behaviours are the paper's milestones (kitting: 1 move-to-pick, 2 pick, 3 move-to-box,
4 place; ``NodeSpec.behavior``), so an adaptive node, which keeps its parent's behaviour,
inherits the parent's policies without retraining (paper, "Inheriting Re-Enactment Policies").

A pair without counts has no policy: the critic asks the operator, re-enacts the current
behaviour or halts (:class:`~.critic.RecoveryCritic`'s ``no_policy``), and an operator's answer
is one more count (:meth:`ReenactmentPolicy.record`).

Outcomes (optional, off by default so the paper's behaviour is reproducible): every finished
re-enactment of a target can be recorded (:meth:`ReenactmentPolicy.record_outcome`), and with
``use_outcomes`` a target's weight is its count times its posterior success rate,
``θ_j ∝ N_j (s_j + 1) / (s_j + f_j + 2)`` (a Beta(1, 1) prior per target) -- a target that keeps
failing loses weight, one that never ran keeps its human count.  Policies are plain data: JSON
with a schema version, written atomically.
"""

from typing import Dict, Mapping, Optional, Tuple

import numpy as np

from ..errors import ConfigError, ModelFileError
from ..io import check_schema_version, read_json, write_json
from ..labels import ANOMALY_LABELS

__all__ = ["ReenactmentPolicy", "PAPER_COUNTS", "POLICY_SCHEMA_VERSION", "ANOMALY_LABELS"]

POLICY_SCHEMA_VERSION = 1

#: the paper's table of human re-enactment choices: (source behaviour, anomaly) -> {target: count}
PAPER_COUNTS: Dict[Tuple[int, str], Dict[int, int]] = {
    (1, "HC"): {1: 25},
    (2, "HC"): {2: 30},
    (3, "HC"): {3: 25},
    (4, "HC"): {4: 25},
    (2, "TC"): {1: 25},
    (3, "TC"): {3: 5},
    (2, "OS"): {2: 20, 1: 5},
    (3, "OS"): {2: 25},
    (2, "NO"): {2: 24, 1: 1},
}


def _behaviour(value, what):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ConfigError(f"{what} must be a behaviour number >= 1, got {value!r}")
    return int(value)


def _label(value, what):
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{what} must be a non-empty anomaly label, got {value!r}")
    return value


class ReenactmentPolicy:
    """Multinomial re-enactment targets per (behaviour, anomaly).

    Parameters
    ----------
    counts : mapping (behaviour, label) -> {target behaviour: count}
        Non-negative integer counts, at least one positive per pair.  ``None``: the paper's
        table (:data:`PAPER_COUNTS`).
    """

    def __init__(self, counts: Optional[Mapping] = None):
        self._counts: Dict[Tuple[int, str], Dict[int, int]] = {}
        self._outcomes: Dict[Tuple[int, str], Dict[int, list]] = {}   # pair -> {target: [successes, failures]}
        for key, targets in (PAPER_COUNTS if counts is None else counts).items():
            if not (isinstance(key, tuple) and len(key) == 2):
                raise ConfigError(f"policy key must be (behaviour, anomaly label), got {key!r}")
            b, label = _behaviour(key[0], "policy source"), _label(key[1], "policy anomaly")
            if not isinstance(targets, Mapping) or not targets:
                raise ConfigError(f"policy ({b}, {label}): targets must be a non-empty mapping "
                                  f"target behaviour -> count, got {targets!r}")
            clean = {}
            for t, n in targets.items():
                t = _behaviour(t, f"policy ({b}, {label}) target")
                if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
                    raise ConfigError(f"policy ({b}, {label}) -> {t}: count must be an integer >= 0, got {n!r}")
                clean[t] = int(n)
            if sum(clean.values()) == 0:
                raise ConfigError(f"policy ({b}, {label}): all counts are 0")
            self._counts[(b, label)] = clean

    # queries -----------------------------------------------------------------
    def pairs(self):
        """The (behaviour, label) pairs that have counts, sorted."""
        return sorted(self._counts)

    def has(self, behaviour, label):
        return (int(behaviour), label) in self._counts

    def counts(self, behaviour, label):
        """{target: count} of a pair (a copy; empty if the pair has none)."""
        return dict(self._counts.get((int(behaviour), label), {}))

    def outcomes(self, behaviour, label):
        """{target: (successes, failures)} recorded for a pair (empty without any)."""
        return {t: tuple(v) for t, v in sorted(self._outcomes.get((int(behaviour), label), {}).items())}

    def probabilities(self, behaviour, label, use_outcomes=False):
        """θ: {target behaviour: probability}; ``{behaviour: 1.0}`` for a pair without counts.
        ``use_outcomes``: weigh each count by the target's posterior success rate (module docs)."""
        b = _behaviour(behaviour, "behaviour")
        label = _label(label, "anomaly label")
        c = self._counts.get((b, label))
        if not c:
            return {b: 1.0}
        weights = {t: float(n) for t, n in c.items() if n > 0}
        if use_outcomes:
            seen = self._outcomes.get((b, label), {})
            for t in weights:
                s, f = seen.get(t, (0, 0))
                weights[t] *= (s + 1.0) / (s + f + 2.0)
        total = sum(weights.values())
        return {t: w / total for t, w in sorted(weights.items())}

    def choose(self, behaviour, label, rng=None, use_outcomes=False):
        """Target behaviour to re-enact: a draw from θ with ``rng`` (a numpy Generator), else
        the most chosen target (ties: the one closest to ``behaviour``, then the lower)."""
        theta = self.probabilities(behaviour, label, use_outcomes)
        targets = list(theta)
        if rng is not None:
            return int(targets[int(rng.choice(len(targets), p=np.array([theta[t] for t in targets])))])
        b = int(behaviour)
        return int(max(targets, key=lambda t: (theta[t], -abs(t - b), -t)))

    # learning ------------------------------------------------------------------
    def record(self, behaviour, label, target, count=1):
        """Add a human choice of ``target`` for (behaviour, label) (the multinomial's counts)."""
        b, t = _behaviour(behaviour, "behaviour"), _behaviour(target, "target")
        label = _label(label, "anomaly label")
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
            raise ConfigError(f"count must be an integer >= 1, got {count!r}")
        self._counts.setdefault((b, label), {})
        self._counts[(b, label)][t] = self._counts[(b, label)].get(t, 0) + int(count)

    def record_outcome(self, behaviour, label, target, success):
        """A re-enactment of ``target`` for (behaviour, label) resolved the anomaly or not."""
        b, t = _behaviour(behaviour, "behaviour"), _behaviour(target, "target")
        label = _label(label, "anomaly label")
        if not isinstance(success, bool):
            raise ConfigError(f"success must be true/false, got {success!r}")
        row = self._outcomes.setdefault((b, label), {}).setdefault(t, [0, 0])
        row[0 if success else 1] += 1

    def update(self, other):
        """Take ``other``'s pairs and outcomes over this policy's (a learned policy file over the
        configured table)."""
        for pair in other.pairs():
            self._counts[pair] = other.counts(*pair)
        for pair, targets in other._outcomes.items():
            self._outcomes[pair] = {t: list(v) for t, v in targets.items()}

    # persistence ----------------------------------------------------------------
    def to_dict(self):
        out = {"schema_version": POLICY_SCHEMA_VERSION,
               "policies": [{"behavior": b, "anomaly": label,
                             "targets": {str(t): n for t, n in sorted(self._counts[(b, label)].items())}}
                            for b, label in self.pairs()]}
        if self._outcomes:
            out["outcomes"] = [{"behavior": b, "anomaly": label,
                                "targets": {str(t): list(v) for t, v in sorted(targets.items())}}
                               for (b, label), targets in sorted(self._outcomes.items())]
        return out

    @classmethod
    def from_dict(cls, data, source="re-enactment policy"):
        check_schema_version(data, POLICY_SCHEMA_VERSION, source, "policy")
        try:
            counts = {}
            for i, p in enumerate(data["policies"]):
                key = (p["behavior"], p["anomaly"])
                if key in counts:
                    raise ConfigError(f"entry {i} repeats the pair {key}")
                counts[key] = {int(t): n for t, n in p["targets"].items()}
            policy = cls(counts)
            for i, p in enumerate(data.get("outcomes") or []):
                for t, pair in p["targets"].items():
                    s, f = pair
                    for n in (s, f):
                        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
                            raise ConfigError(f"outcomes entry {i}: counts must be integers >= 0, got {pair!r}")
                    key = (_behaviour(p["behavior"], "outcome source"), _label(p["anomaly"], "outcome anomaly"))
                    policy._outcomes.setdefault(key, {})[_behaviour(int(t), "outcome target")] = [s, f]
            return policy
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            if isinstance(exc, ConfigError):
                raise ModelFileError(f"{source}: {exc}") from None
            raise ModelFileError(f"{source}: malformed policy file ({type(exc).__name__}: {exc})") from None

    def save(self, path):
        write_json(path, self.to_dict())

    @classmethod
    def load(cls, path):
        return cls.from_dict(read_json(path, "re-enactment policy"), source=str(path))

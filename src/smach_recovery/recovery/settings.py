"""The recovery critic's settings (``config/recovery.yaml``), checked by :class:`~smach_recovery.config.Section`.

``policy_mode`` ``sample`` draws re-enactment targets from the multinomials with a numpy
Generator seeded by ``seed`` (the paper's stochastic policy, reproducible); ``mode`` always takes
the most chosen target.  ``policies`` is the re-enactment table (default: the paper's,
:data:`~.policy.PAPER_COUNTS`; ``test/unit/recovery`` checks the file holds exactly it).
"""

from dataclasses import dataclass
from typing import Dict, Tuple

import numpy as np

from ..config import Section, boolean, check_choice, check_mapping, check_number, choice, default_config_path, load_yaml, number, section
from ..errors import ConfigError
from ..labels import ANOMALY_LABELS
from .critic import CRITIC_LABELS, DEFAULT_REENACT_FROM_ENTRY, NO_POLICY_CHOICES, PERSISTENCE_CHOICES, RecoveryCritic
from .policy import PAPER_COUNTS, ReenactmentPolicy

__all__ = ["RecoverySettings", "PolicyEntry", "load_recovery_settings", "POLICY_MODES", "DEFAULT_FILE"]

POLICY_MODES = ("sample", "mode")
DEFAULT_FILE = "recovery.yaml"


def _targets(value, key):
    check_mapping(value, key)
    if not value:
        raise ConfigError(f"{key}: expected a non-empty mapping target behaviour -> count, got {{}}")
    out = {}
    for t, n in value.items():
        t = check_number(t, f"{key} (target {t!r})", 1, integer=True)
        out[t] = check_number(n, f"{key}.{t}", 0, integer=True)
    if not sum(out.values()):
        raise ConfigError(f"{key}: all counts are 0")
    return out


def _labels(value, key):
    if not isinstance(value, list):
        raise ConfigError(f"{key}: expected a list of labels (some of {list(CRITIC_LABELS)}), got {value!r}")
    for i, v in enumerate(value):
        check_choice(v, f"{key}[{i}]", set(CRITIC_LABELS))
    return tuple(value)


def _entries(value, key):
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{key}: expected a non-empty list of {{behavior, anomaly, targets}}, got {value!r}")
    entries = tuple(PolicyEntry.from_dict(v, f"{key}[{i}]") for i, v in enumerate(value))
    seen = {}
    for i, e in enumerate(entries):
        pair = (e.behavior, e.anomaly)
        if pair in seen:
            raise ConfigError(f"{key}[{i}]: repeats the pair ({e.behavior}, {e.anomaly}) of {key}[{seen[pair]}]")
        seen[pair] = i
    return entries


@dataclass(frozen=True)
class PolicyEntry(Section):
    """One row of the re-enactment table: human choices of target behaviour for (behavior, anomaly)."""

    behavior: int
    anomaly: str
    targets: Dict[int, int]

    _CHECKS = {"behavior": number(1, integer=True), "anomaly": choice(*ANOMALY_LABELS), "targets": _targets}


@dataclass(frozen=True)
class RecoverySettings(Section):
    policy_mode: str = "sample"
    seed: int = 0
    persist_after: int = 2
    max_rounds: int = 3
    policies: Tuple[PolicyEntry, ...] = ()      # empty: the paper's table
    extra_policies: Tuple[PolicyEntry, ...] = ()   # pairs the paper's table lacks (must not repeat its pairs)
    reenact_from_entry: Tuple[str, ...] = DEFAULT_REENACT_FROM_ENTRY
    no_policy: str = "ask"          # a pair without a policy: ask the operator, reenact its own behaviour, halt
    learn_outcomes: bool = False    # recovery outcomes weigh the targets (off: the paper's fixed table)
    persistence: str = "node"       # node: the node's re-enactments unresolved persist_after times, any labels; pair: one (node, anomaly) (the paper)

    _CHECKS = {"no_policy": choice(*NO_POLICY_CHOICES), "learn_outcomes": boolean,
               "persistence": choice(*PERSISTENCE_CHOICES), "policy_mode": choice(*POLICY_MODES),
               "seed": number(0, 2**32 - 1, integer=True),
               "persist_after": number(1, integer=True), "max_rounds": number(1, integer=True),
               "policies": _entries, "extra_policies": lambda v, k: _entries(v, k) if v else (),
               "reenact_from_entry": _labels}

    def _check(self, path):
        base = {(e.behavior, e.anomaly) for e in self.policies} or set(PAPER_COUNTS)
        for i, e in enumerate(self.extra_policies):
            if (e.behavior, e.anomaly) in base:
                raise ConfigError(f"{path}.extra_policies[{i}]: the pair ({e.behavior}, {e.anomaly}) is already in "
                                  f"policies; extra_policies only adds pairs the table lacks")
        if self.max_rounds <= self.persist_after:
            raise ConfigError(f"{path}.max_rounds: expected more than persist_after ({self.persist_after}) so a "
                              f"persistent anomaly can be taught before the critic halts, got {self.max_rounds}")

    def policy(self):
        """The :class:`~.policy.ReenactmentPolicy` of ``policies`` (the paper's table if empty)."""
        counts = dict(PAPER_COUNTS) if not self.policies else {
            (e.behavior, e.anomaly): dict(e.targets) for e in self.policies}
        counts.update({(e.behavior, e.anomaly): dict(e.targets) for e in self.extra_policies})
        return ReenactmentPolicy(counts)

    def critic(self, graph, seed=None, **kwargs):
        """A :class:`~.critic.RecoveryCritic` over ``graph`` with these settings; ``seed`` overrides
        ``self.seed``; ``kwargs`` (state_path, policy_path, on_corrupt_state, warn, no_policy)
        go to the critic."""
        rng = np.random.default_rng(self.seed if seed is None else seed) if self.policy_mode == "sample" else None
        return RecoveryCritic(graph, self.policy(), persist_after=self.persist_after, rng=rng,
                              max_rounds=self.max_rounds, reenact_from_entry=self.reenact_from_entry,
                              **dict(dict(no_policy=self.no_policy, learn_outcomes=self.learn_outcomes,
                                          persistence=self.persistence), **kwargs))


def load_recovery_settings(path=None):
    """Settings from ``path`` (default ``config/recovery.yaml``); ConfigError names the file and key."""
    path = path or default_config_path(DEFAULT_FILE)
    return RecoverySettings.from_dict(load_yaml(path), str(path))

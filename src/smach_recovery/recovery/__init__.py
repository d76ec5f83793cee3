"""Recovery: the re-enactment policies and the recovery critic (paper, "Recovery").

No ROS here; the task runner (or the ``recovery_critic`` node) asks the critic what to do after a
classified anomaly.
"""

from .critic import (ADAPT, ASK, CRITIC_LABELS, DECISIONS, FALSE_ALARM, HALT, REENACT, RESUME, TEACH, Decision,
                     RecoveryCritic, adaptive_key, check_label)
from .policy import ANOMALY_LABELS, PAPER_COUNTS, POLICY_SCHEMA_VERSION, ReenactmentPolicy
from .settings import POLICY_MODES, RecoverySettings, load_recovery_settings
from .state import STATE_SCHEMA_VERSION, PairCounts, load_state, move_aside, save_state

__all__ = ["ReenactmentPolicy", "PAPER_COUNTS", "POLICY_SCHEMA_VERSION", "ANOMALY_LABELS",
           "RecoveryCritic", "Decision", "adaptive_key", "check_label", "REENACT", "ADAPT", "RESUME", "TEACH",
           "ASK", "HALT", "DECISIONS", "FALSE_ALARM", "CRITIC_LABELS",
           "RecoverySettings", "load_recovery_settings", "POLICY_MODES",
           "PairCounts", "STATE_SCHEMA_VERSION", "save_state", "load_state", "move_aside"]

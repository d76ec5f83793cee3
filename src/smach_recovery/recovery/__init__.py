"""Recovery: the re-enactment policies and the recovery critic (paper, "Recovery").

No ROS here; the task runner asks the critic what to do after a classified anomaly.
"""

from .critic import ADAPT, REENACT, TEACH, Decision, RecoveryCritic, adaptive_key
from .policy import ANOMALY_LABELS, PAPER_COUNTS, POLICY_SCHEMA_VERSION, ReenactmentPolicy

__all__ = ["ReenactmentPolicy", "PAPER_COUNTS", "POLICY_SCHEMA_VERSION", "ANOMALY_LABELS",
           "RecoveryCritic", "Decision", "adaptive_key", "REENACT", "ADAPT", "TEACH"]

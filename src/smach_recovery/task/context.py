"""The mutable state of one task run, shared by the nodes through SMACH userdata."""

from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np

__all__ = ["TaskContext", "NodeRecord"]


@dataclass
class NodeRecord:
    node_id: int
    name: str
    outcome: str
    start: float
    end: float
    goal: Optional[list] = None
    message: str = ""


@dataclass
class TaskContext:
    objects_total: int
    objects_packed: int = 0
    current_object: Optional[str] = None
    grasp_pose: Optional[np.ndarray] = None      # pose at which the current object was grasped
    held_object_size: Optional[np.ndarray] = None
    goals: Dict[int, np.ndarray] = field(default_factory=dict)  # last goal per node id
    history: List[NodeRecord] = field(default_factory=list)
    packed_objects: List[str] = field(default_factory=list)
    error: Optional[str] = None

    def summary(self):
        return {
            "objects_total": self.objects_total,
            "objects_packed": self.objects_packed,
            "packed_objects": list(self.packed_objects),
            "nodes_executed": len(self.history),
            "error": self.error,
        }

"""The mutable state of one task run, shared by the nodes through SMACH userdata."""

from dataclasses import dataclass, field
from typing import Dict, List, Optional, Set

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
    grasp_turn: float = 0.0                      # rad about the vertical the grasp was turned from the
                                                 # goal rule's (an adaptive pick): carried to the box
    hover_grasp: Optional[np.ndarray] = None     # the grasp pose pre_pick hovered over (the object then)
    held_object_size: Optional[np.ndarray] = None
    goals: Dict[int, np.ndarray] = field(default_factory=dict)  # last goal per node id
    history: List[NodeRecord] = field(default_factory=list)
    packed_objects: List[str] = field(default_factory=list)
    error: Optional[str] = None
    # the recovery loop (task.recovery_state) ------------------------------------------------
    anomaly: Optional[dict] = None               # the flag being handled: flag, node, node_id, goal, time
    recoveries: List[dict] = field(default_factory=list)   # one entry per handled flag
    resume: Dict[str, np.ndarray] = field(default_factory=dict)   # node name -> goal to resume toward
    reenacting: Set[str] = field(default_factory=set)      # nodes entered as a re-enactment target
    adapting: Set[str] = field(default_factory=set)        # adaptive nodes the critic dispatched to (adapt)
    unresolved: Dict[str, str] = field(default_factory=dict)   # node name -> label being recovered
    rounds_this_object: int = 0                  # recovery rounds since the current object was chosen
    resumes_in_a_row: int = 0                    # false alarms resumed since a node last reached its milestone
    false_alarms_this_run: Dict[str, int] = field(default_factory=dict)   # node name -> false alarms resumed since its milestone
    released_by: Optional[str] = None            # the node that has released the object and not yet ended
    node_starts: Dict[str, tuple] = field(default_factory=dict)   # node name -> (goal, start pose) of its last run
    restart_at: Optional[str] = None             # after teaching grew the graph: the node to go on with
    graph_revisions: int = 0                     # times the machine was rebuilt from a grown graph

    def object_packed(self, name):
        """``name`` is in the box: counted, and the per-object state starts afresh for the next
        one (grasp, recovery rounds, the per-run false-alarm counts)."""
        self.objects_packed += 1
        self.packed_objects.append(name)
        self.current_object = self.grasp_pose = self.held_object_size = None
        self.grasp_turn = 0.0
        self.rounds_this_object = 0
        self.false_alarms_this_run.clear()

    def summary(self):
        return {
            "objects_total": self.objects_total,
            "objects_packed": self.objects_packed,
            "packed_objects": list(self.packed_objects),
            "nodes_executed": len(self.history),
            "error": self.error,
            "recoveries": [_jsonable_recovery(r) for r in self.recoveries],
        }


def _jsonable_recovery(r):
    out = {}
    for k, v in r.items():
        if hasattr(v, "to_dict"):
            v = v.to_dict()
        elif isinstance(v, np.ndarray):
            v = np.round(v, 6).tolist()
        elif isinstance(v, (np.floating, np.integer)):
            v = v.item()
        out[k] = v
    return out

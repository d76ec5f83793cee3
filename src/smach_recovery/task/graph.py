"""The task graph as data: nodes, their skills, goal rules and successors.

A graph is plain data (JSON on disk, schema-versioned, written atomically) so
it can grow at run time — adaptive nodes are added by the recovery critic —
and the SMACH machine is rebuilt from it (:func:`smach_recovery.task.machine.build_state_machine`).
It checks itself before the robot moves (:meth:`TaskGraph.validate`).
"""

import re
from dataclasses import asdict, dataclass, field
from typing import Dict, Iterable, List, Optional

from ..io import check_schema_version, read_json, write_json
from ..errors import ModelFileError
from .errors import GraphError, UnknownNodeError

__all__ = ["NodeSpec", "TaskGraph", "TASK_DONE", "TASK_FAILED", "GRAPH_SCHEMA_VERSION", "adaptive_key", "adaptive_key_parts"]

TASK_DONE = "task_done"
TASK_FAILED = "task_failed"
GRAPH_SCHEMA_VERSION = 1
_GRIPPER_ACTIONS = (None, "open", "close")
_SUCCESSOR_RULES = ("first", "until_all_packed")


def adaptive_key(node_id, label):
    """The compound key (and graph name) of the adaptive node for anomaly ``label`` at node
    ``node_id``: ``nominal_node_<id>_anomaly_type_<label>`` (paper, Appendix A).  The id is the
    node the anomaly happened in, so an anomaly during an adaptive node N_ij names N_ijk."""
    from ..errors import ConfigError

    if isinstance(node_id, bool) or not isinstance(node_id, int) or node_id <= 0:
        raise ConfigError(f"adaptive_key: node id must be a positive integer, got {node_id!r}")
    if not isinstance(label, str) or not label.isidentifier():
        raise ConfigError(f"adaptive_key: anomaly label must be an identifier such as 'TC', got {label!r}")
    return f"nominal_node_{node_id}_anomaly_type_{label}"


def adaptive_key_parts(key):
    """``(node_id, label)`` of a compound key made by :func:`adaptive_key`, or None for any other
    string."""
    m = re.fullmatch(r"nominal_node_([1-9][0-9]*)_anomaly_type_([A-Za-z_][A-Za-z0-9_]*)", str(key))
    return None if m is None else (int(m.group(1)), m.group(2))


@dataclass
class NodeSpec:
    """One node of the task graph.

    ``successors`` lists the node names (or ``task_done``) this node may hand
    over to; ``successor_rule`` picks one at run time: ``first`` always takes
    the first, ``until_all_packed`` takes the first until every object is
    packed, then the second.
    """

    node_id: int
    name: str
    skill: str
    goal_rule: str
    successors: List[str]
    behavior: int = 0                   # the paper's milestone number (1..4) for policy tables
    kind: str = "nominal"               # nominal | adaptive
    on_enter_gripper: Optional[str] = None
    on_exit_gripper: Optional[str] = None
    successor_rule: str = "first"
    parent: Optional[str] = None        # adaptive nodes: the node whose anomaly created them
    goal_transform: Optional[List[float]] = None  # adaptive nodes: pose of own goal in parent's goal frame
    introspection_model: Optional[str] = None
    retreat: float = 0.0                # m to withdraw straight up after the exit gripper action
    gripper_width: Optional[float] = None  # m the "open" action opens to (None: the task's open width;
                                           # adaptive nodes: the opening their demonstration held)

    def check(self):
        where = f"node '{self.name}' (id {self.node_id})"
        if not isinstance(self.node_id, int) or isinstance(self.node_id, bool) or self.node_id <= 0:
            raise GraphError(f"{where}: node_id must be a positive integer, got {self.node_id!r}")
        if self.on_enter_gripper not in _GRIPPER_ACTIONS or self.on_exit_gripper not in _GRIPPER_ACTIONS:
            raise GraphError(f"{where}: gripper actions must be one of {_GRIPPER_ACTIONS}")
        if self.successor_rule not in _SUCCESSOR_RULES:
            raise GraphError(f"{where}: successor_rule must be one of {_SUCCESSOR_RULES}, got {self.successor_rule!r}")
        need = 2 if self.successor_rule == "until_all_packed" else 1
        if len(self.successors) < need:
            raise GraphError(f"{where}: successor_rule '{self.successor_rule}' needs {need} successors, "
                             f"got {self.successors}")
        if not isinstance(self.retreat, (int, float)) or isinstance(self.retreat, bool) or not 0 <= self.retreat <= 0.5:
            raise GraphError(f"{where}: retreat must be a distance in [0, 0.5] m, got {self.retreat!r}")
        if self.gripper_width is not None and (isinstance(self.gripper_width, bool)
                                               or not isinstance(self.gripper_width, (int, float))
                                               or not 0.0 <= self.gripper_width <= 0.3):
            raise GraphError(f"{where}: gripper_width must be an opening in [0, 0.3] m or null, "
                             f"got {self.gripper_width!r}")
        if self.kind not in ("nominal", "adaptive"):
            raise GraphError(f"{where}: kind must be 'nominal' or 'adaptive', got {self.kind!r}")


@dataclass
class TaskGraph:
    name: str
    start: str
    nodes: Dict[str, NodeSpec] = field(default_factory=dict)

    @classmethod
    def from_nodes(cls, name, start, nodes: Iterable[NodeSpec]):
        graph = cls(name=name, start=start)
        for spec in nodes:
            graph.add(spec)
        return graph

    def add(self, spec: NodeSpec):
        spec.check()
        if spec.name in self.nodes:
            raise GraphError(f"graph '{self.name}': a node named '{spec.name}' already exists")
        if spec.name in (TASK_DONE, TASK_FAILED):
            raise GraphError(f"graph '{self.name}': '{spec.name}' is reserved for the task's outcomes")
        for other in self.nodes.values():
            if other.node_id == spec.node_id:
                raise GraphError(f"graph '{self.name}': node id {spec.node_id} of '{spec.name}' "
                                 f"is already used by '{other.name}'")
        self.nodes[spec.name] = spec

    def node(self, key):
        """A node by name or integer id."""
        if isinstance(key, int) and not isinstance(key, bool):
            for spec in self.nodes.values():
                if spec.node_id == key:
                    return spec
            raise UnknownNodeError(f"graph '{self.name}' has no node with id {key}; "
                                   f"ids: {sorted(s.node_id for s in self.nodes.values())}")
        try:
            return self.nodes[key]
        except KeyError:
            raise UnknownNodeError(f"graph '{self.name}' has no node named {key!r}; "
                                   f"nodes: {sorted(self.nodes)}") from None

    def next_node_id(self):
        return max((s.node_id for s in self.nodes.values()), default=0) + 1

    def add_adaptive(self, parent, label, skill, goal_transform, introspection_model=None, node_id=None,
                     gripper_width=None):
        """Insert the adaptive node for anomaly ``label`` during ``parent`` (name or id) and return
        its :class:`NodeSpec` (paper, Appendix A, "Graph Integration").

        The node is named by the compound key :func:`adaptive_key` of the parent's id, so the
        critic finds it on the pair's next anomaly; it is a new branch that ends where the parent
        ends (the parent's successors and successor rule: the next milestone), keeps the
        parent's behaviour (so it inherits the parent's re-enactment policies), goal rule and
        gripper actions, and carries ``goal_transform`` (its goal in the frame of the parent's
        goal, :class:`~smach_recovery.skills.adaptive.AdaptiveGoal`).  ``gripper_width``: a
        grasp approached with the fingers opened to a width of the operator's (Baxter's cuff
        buttons during the demonstration) -- the node opens them to it on entry.  An anomaly during an
        adaptive node that becomes persistent nests a further layer (its parent is then the
        adaptive node).  Raises GraphError when the key exists already or the input is bad."""
        spec = self.node(parent)
        key = adaptive_key(spec.node_id, label)
        if key in self.nodes:
            raise GraphError(f"graph '{self.name}' already has the adaptive node '{key}'")
        transform = [float(v) for v in goal_transform]
        if len(transform) != 7 or not all(v == v and abs(v) < 1e6 for v in transform):
            raise GraphError(f"adaptive node '{key}': goal_transform must be 7 finite numbers "
                             f"[x y z qw qx qy qz], got {goal_transform!r}")
        if gripper_width is None:
            gripper_width = spec.gripper_width          # the parent's own opening, if it has one
        new = NodeSpec(node_id=self.next_node_id() if node_id is None else node_id, name=key, skill=str(skill),
                       goal_rule=spec.goal_rule, successors=list(spec.successors), behavior=spec.behavior,
                       kind="adaptive",
                       on_enter_gripper="open" if gripper_width is not None else spec.on_enter_gripper,
                       on_exit_gripper=spec.on_exit_gripper, successor_rule=spec.successor_rule,
                       parent=spec.name, goal_transform=transform, introspection_model=introspection_model,
                       retreat=spec.retreat,
                       gripper_width=None if gripper_width is None else float(gripper_width))
        self.add(new)
        return new

    def lineage(self, key):
        """``[node, its parent, ..., the nominal node it descends from]`` (NodeSpecs)."""
        chain = [self.node(key)]
        while chain[-1].parent is not None:
            chain.append(self.nodes[chain[-1].parent])
        return chain

    def depth(self, key):
        """0 for a nominal node, 1 for an adaptive node of a nominal one, 2 for N_ijk, ..."""
        return len(self.lineage(key)) - 1

    def nominal_root(self, key):
        """The nominal node an adaptive node descends from (itself for a nominal node)."""
        return self.lineage(key)[-1]

    def validate(self, skills: Optional[Iterable[str]] = None, goal_rules: Optional[Iterable[str]] = None):
        """Raise GraphError listing every problem (unknown successors, skills, rules)."""
        problems = []
        if self.start not in self.nodes:
            problems.append(f"start node '{self.start}' does not exist")
        targets = set(self.nodes) | {TASK_DONE}
        skills = None if skills is None else set(skills)
        goal_rules = None if goal_rules is None else set(goal_rules)
        for spec in self.nodes.values():
            for succ in spec.successors:
                if succ not in targets:
                    problems.append(f"node '{spec.name}' names unknown successor '{succ}'")
            if skills is not None and spec.skill not in skills:
                problems.append(f"node '{spec.name}' needs skill '{spec.skill}', which the skill library lacks")
            if goal_rules is not None and spec.goal_rule not in goal_rules:
                problems.append(f"node '{spec.name}' uses unknown goal rule '{spec.goal_rule}'")
            if spec.parent is not None and spec.parent not in self.nodes:
                problems.append(f"adaptive node '{spec.name}' names unknown parent '{spec.parent}'")
            if spec.kind == "adaptive" and (spec.parent is None or spec.goal_transform is None):
                problems.append(f"adaptive node '{spec.name}' needs a parent and a goal_transform")
        if problems:
            raise GraphError(f"task graph '{self.name}' is invalid:\n  - " + "\n  - ".join(problems)
                             + f"\n  nodes: {sorted(self.nodes)}; skills: {sorted(skills) if skills else '?'}")

    # persistence -----------------------------------------------------------
    def to_dict(self):
        return {"schema_version": GRAPH_SCHEMA_VERSION, "name": self.name, "start": self.start,
                "nodes": [asdict(s) for s in sorted(self.nodes.values(), key=lambda s: s.node_id)]}

    @classmethod
    def from_dict(cls, data, source="graph"):
        check_schema_version(data, GRAPH_SCHEMA_VERSION, source, "graph")
        try:
            nodes = [NodeSpec(**n) for n in data["nodes"]]
            return cls.from_nodes(data["name"], data["start"], nodes)
        except (KeyError, TypeError) as exc:
            raise ModelFileError(f"{source}: malformed graph file ({type(exc).__name__}: {exc})") from None
        except GraphError as exc:
            raise ModelFileError(f"{source}: {exc}") from None

    def save(self, path):
        write_json(path, self.to_dict())

    @classmethod
    def load(cls, path):
        return cls.from_dict(read_json(path, "task graph"), source=str(path))

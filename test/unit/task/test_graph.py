import json

import pytest

from smach_recovery.errors import ModelFileError
from smach_recovery.task.errors import GraphError, UnknownNodeError
from smach_recovery.task.graph import NodeSpec, TaskGraph
from smach_recovery.task.kitting import KITTING_SKILLS, kitting_graph


def test_kitting_graph_has_four_behaviours_and_five_nodes():
    g = kitting_graph()
    assert sorted(s.node_id for s in g.nodes.values()) == [1, 2, 3, 4, 5]
    assert sorted({s.behavior for s in g.nodes.values()}) == [1, 2, 3, 4]
    g.validate(skills=KITTING_SKILLS, goal_rules=["pre_pick", "pick", "post_pick", "box", "place"])
    assert g.node(4).name == "move_to_box"


def test_unknown_node_id_names_what_exists():
    with pytest.raises(UnknownNodeError, match=r"no node with id 42.*\[1, 2, 3, 4, 5\]"):
        kitting_graph().node(42)


def test_validate_lists_every_problem():
    g = kitting_graph()
    g.nodes["move_to_box"].successors = ["nowhere"]
    with pytest.raises(GraphError) as err:
        g.validate(skills=["place"], goal_rules=["pick"])
    text = str(err.value)
    assert "unknown successor 'nowhere'" in text
    assert "needs skill 'move_to_pre_pick'" in text
    assert "unknown goal rule 'box'" in text


def test_duplicate_ids_rejected():
    g = kitting_graph()
    with pytest.raises(GraphError, match="id 3"):
        g.add(NodeSpec(3, "other", "x", "pick", ["place"]))


def test_round_trip_and_schema_check(tmp_path):
    g = kitting_graph()
    path = tmp_path / "graph.json"
    g.save(path)
    again = TaskGraph.load(path)
    assert again.to_dict() == g.to_dict()
    data = json.loads(path.read_text())
    data["schema_version"] = 99
    path.write_text(json.dumps(data))
    with pytest.raises(ModelFileError, match="schema_version 99"):
        TaskGraph.load(path)
    path.write_text("{ not json")
    with pytest.raises(ModelFileError, match="corrupt"):
        TaskGraph.load(path)
    with pytest.raises(ModelFileError, match="not found"):
        TaskGraph.load(tmp_path / "missing.json")


def test_adaptive_node_can_be_added_at_run_time():
    g = kitting_graph()
    spec = NodeSpec(g.next_node_id(), "rec_pre_pick_to_pick_tool_collision", "adaptive_6", "pick",
                    ["pick_to_pre_pick"], kind="adaptive", parent="pre_pick_to_pick",
                    goal_transform=[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    g.add(spec)
    assert g.node(6).parent == "pre_pick_to_pick"
    g.validate()
    g.node(6).goal_transform = None          # an adaptive node's goal is relative to its parent's
    with pytest.raises(GraphError, match="needs a parent and a goal_transform"):
        g.validate()

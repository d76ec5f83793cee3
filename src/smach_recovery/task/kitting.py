"""The kitting task as bootstrapped in the paper: 4 behaviours, 5 nodes (Appendix A)."""

from .graph import NodeSpec, TaskGraph, TASK_DONE

__all__ = ["kitting_graph", "KITTING_SKILLS"]

KITTING_SKILLS = ("move_to_pre_pick", "pre_pick_to_pick", "pick_to_pre_pick", "move_to_box", "place")


def kitting_graph():
    """The nominal kitting graph: pre-pick → pick (down, up) → move-to-box → place → next object.

    After releasing an object, place withdraws 0.15 m straight up (the fingers clear the
    tallest object before any sideways motion), the mirror of pick's pick-to-pre-pick.
    """
    nodes = [
        NodeSpec(1, "move_to_pre_pick", "move_to_pre_pick", "pre_pick", ["pre_pick_to_pick"],
                 behavior=1, on_enter_gripper="open"),
        NodeSpec(2, "pre_pick_to_pick", "pre_pick_to_pick", "pick", ["pick_to_pre_pick"],
                 behavior=2, on_exit_gripper="close"),
        NodeSpec(3, "pick_to_pre_pick", "pick_to_pre_pick", "post_pick", ["move_to_box"], behavior=2),
        NodeSpec(4, "move_to_box", "move_to_box", "box", ["place"], behavior=3),
        NodeSpec(5, "place", "place", "place", ["move_to_pre_pick", TASK_DONE], behavior=4,
                 on_exit_gripper="open", successor_rule="until_all_packed", retreat=0.15),
    ]
    return TaskGraph.from_nodes("kitting", "move_to_pre_pick", nodes)

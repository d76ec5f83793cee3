"""The scripted operator's demonstrations, chosen from the scene: the place slot taken."""

import numpy as np

from smach_recovery.geometry import DOWN_QUAT
from smach_recovery.sim.operator import plan_demonstration
from smach_recovery.skills import ScriptedTeacher
from smach_recovery.task.adaptation import TeachingCancelled, TeachRequest

import pytest

SLOTS = [[0.475, -0.625], [0.6, -0.625], [0.725, -0.625], [0.475, -0.475], [0.6, -0.475], [0.725, -0.475]]


def _request(goal):
    return TeachRequest("place", 5, "TC", "nominal_node_5_anomaly_type_TC", np.asarray(goal, float),
                        np.asarray(goal, float) + [0, 0, 0.03, 0, 0, 0, 0], "place", "place")


def _scene(objects):
    return {"box_wall_top": -0.086, "flaps": {}, "held_object": "tea_box", "held_hang": 0.08, "held_half": 0.0375,
            "box_slots": SLOTS, "box_yaw": 0.0, "box_objects": objects}


def test_a_taken_slot_is_shown_moving_across_the_box_to_a_clear_slot_of_the_other_row():
    goal = np.r_[0.475, -0.625, -0.08, DOWN_QUAT]
    standing = {"name": "soap_box", "xy": [0.476, -0.624], "top": -0.141, "half": 0.0475}
    times, poses = plan_demonstration(_request(goal), _scene([standing]), ScriptedTeacher(rng=1))
    assert np.all(np.diff(times) > 0)
    np.testing.assert_allclose(poses[-1][:2], SLOTS[3], atol=0.01)        # the other row, same column
    assert abs(poses[-1][2] - goal[2]) < 0.01                              # down to the placing height
    assert poses[:, 2].max() > standing["top"] + 0.08 + 0.04               # the held object cleared it
    # that slot taken as well: the next clear one of the other row; the whole other row taken:
    # the nearest clear one along the row
    other = dict(standing, name="cracker_box", xy=SLOTS[3])
    _, poses = plan_demonstration(_request(goal), _scene([standing, other]), ScriptedTeacher(rng=1))
    np.testing.assert_allclose(poses[-1][:2], SLOTS[4], atol=0.01)
    row = [dict(standing, name=f"o{i}", xy=SLOTS[i]) for i in (3, 4, 5)]
    _, poses = plan_demonstration(_request(goal), _scene([standing] + row), ScriptedTeacher(rng=1))
    np.testing.assert_allclose(poses[-1][:2], SLOTS[1], atol=0.01)


def test_nothing_standing_in_the_box_means_nothing_to_show_at_place():
    goal = np.r_[0.475, -0.625, -0.08, DOWN_QUAT]
    with pytest.raises(TeachingCancelled, match="nothing to demonstrate"):
        plan_demonstration(_request(goal), _scene([]), ScriptedTeacher(rng=1))


def test_the_operator_names_a_re_enactment_by_the_scene():
    from smach_recovery.sim.operator import choose_reenactment
    q = {"node": "move_to_box", "node_id": 4, "label": "HC", "behavior": 3, "object": "tea_box"}
    assert choose_reenactment(q, {"held_object": "tea_box"}) == {"target_behavior": 3}      # still held: go on
    assert choose_reenactment(q, {"held_object": None}) == {"target_behavior": 2}           # lost: pick it again
    assert choose_reenactment(dict(q, behavior=4, node="place", label="WC"), {"held_object": None}) == \
        {"target_behavior": 2}
    pick = dict(q, node="pre_pick_to_pick", node_id=2, behavior=2, label="WC")
    assert choose_reenactment(pick, {"held_object": None}) == {"target_behavior": 1}        # back to move-to-pick
    assert choose_reenactment(dict(q, node="move_to_pre_pick", node_id=1, behavior=1, label="TC"),
                              {"held_object": None}) == {"target_behavior": 1}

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
    (times, poses), width = plan_demonstration(_request(goal), _scene([standing]), ScriptedTeacher(rng=1))
    assert width is None
    assert np.all(np.diff(times) > 0)
    np.testing.assert_allclose(poses[-1][:2], SLOTS[3], atol=0.01)        # the other row, same column
    assert abs(poses[-1][2] - goal[2]) < 0.01                              # down to the placing height
    assert poses[:, 2].max() > standing["top"] + 0.08 + 0.04               # the held object cleared it
    # that slot taken as well: the next clear one of the other row; the whole other row taken:
    # the nearest clear one along the row
    other = dict(standing, name="cracker_box", xy=SLOTS[3])
    (_, poses), _ = plan_demonstration(_request(goal), _scene([standing, other]), ScriptedTeacher(rng=1))
    np.testing.assert_allclose(poses[-1][:2], SLOTS[4], atol=0.01)
    row = [dict(standing, name=f"o{i}", xy=SLOTS[i]) for i in (3, 4, 5)]
    (_, poses), _ = plan_demonstration(_request(goal), _scene([standing] + row), ScriptedTeacher(rng=1))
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


# ------------------------------------------------------------------ the pick descent blocked
def _pick_request(goal, label="TC"):
    start = np.asarray(goal, float) + [0, 0, 0.06, 0, 0, 0, 0]
    return TeachRequest("nominal_node_2_anomaly_type_TC", 6, label, "nominal_node_6_anomaly_type_TC",
                        np.asarray(goal, float), start, "nominal_node_2_anomaly_type_TC", "pick")


def _on_table(name, xy, half, top, shape="bottle", yaw=0.0):
    return {"name": name, "xy": list(xy), "yaw": yaw, "half": [half, half] if shape == "bottle" else list(half),
            "top": top, "shape": shape}


# a water bottle to grasp (0.21 m tall on a table at -0.2 m: grasp 6.5 cm below its top), the
# fingers closing along base y (DOWN: tool y = -base y)
GRASP = np.r_[0.65, 0.10, -0.055, DOWN_QUAT]
TARGET = _on_table("water_bottle", (0.65, 0.10), 0.0325, 0.01)
# what blocks the grasp turned by pi/2 (fingers along base x): a bottle on the +x side, where a
# finger opened fully lands on its top
BESIDE = _on_table("juice_bottle", (0.65 + 0.05 + 0.0395, 0.10), 0.0395, 0.004)
# and where this grasp's own fully open fingers land: a box on the +y side, lower than the palm
ACROSS = _on_table("cracker_box", (0.65, 0.10 + 0.056 + 0.03), (0.04, 0.03), -0.01, shape="box")


def test_turned_fingers_blocked_too_mean_a_sideways_slide_with_the_fingers_held_just_open_enough():
    (times, poses), width = plan_demonstration(_pick_request(GRASP), {"table_objects": [TARGET, BESIDE, ACROSS]},
                                               ScriptedTeacher(rng=1))
    assert width == pytest.approx(2 * (0.0325 + 0.004))
    assert np.all(np.diff(times) > 0)
    np.testing.assert_allclose(poses[-1][:3], GRASP[:3], atol=0.004)         # ends at the grasp ...
    assert abs(poses[-1][3:] @ GRASP[3:]) > 0.999                              # ... not turned
    low = poses[poses[:, 2] < GRASP[2] + 0.01]
    # the fingers come down beside the target on the free side (-x: the juice bottle is at +x)
    # and slide in along the table
    assert low[0][0] < GRASP[0] - 0.05 and np.all(low[:, 0] <= GRASP[0] + 0.004)
    assert np.ptp(low[:, 0]) > 0.05 and np.ptp(low[:, 2]) < 0.012
    assert np.all(np.abs(low[:, 1] - GRASP[1]) < 0.01)


def test_turned_fingers_free_mean_the_turn_and_a_slide_with_no_room_falls_back_to_it():
    (_, poses), width = plan_demonstration(_pick_request(GRASP), {"table_objects": [TARGET, ACROSS]},
                                           ScriptedTeacher(rng=1))
    assert width is None and abs(poses[-1][3:] @ GRASP[3:]) < 0.72           # turned by pi/2 about the approach
    # a second bottle on the -x side as well: no side to slide in from; the person turns the wrist
    other = dict(BESIDE, name="spray_bottle", xy=[0.65 - 0.05 - 0.0395, 0.10])
    (_, poses), width = plan_demonstration(_pick_request(GRASP), {"table_objects": [TARGET, BESIDE, other, ACROSS]},
                                           ScriptedTeacher(rng=1))
    assert width is None and abs(poses[-1][3:] @ GRASP[3:]) < 0.72
    # a box across standing 5 mm nearer: even the narrowed fingers would land on it
    near = dict(ACROSS, xy=[0.65, 0.10 + 0.051 + 0.03])
    (_, poses), width = plan_demonstration(_pick_request(GRASP), {"table_objects": [TARGET, BESIDE, near]},
                                           ScriptedTeacher(rng=1))
    assert width is None

import numpy as np
import pytest

from smach_recovery.errors import DataError
from smach_recovery.geometry import pose_compose, quat_from_axis_angle
from smach_recovery.skills import AdaptiveGoal


def _pose(xyz, axis, angle):
    return np.r_[xyz, quat_from_axis_angle(axis, angle)]


def test_round_trip_reproduces_demo_goal():
    parent = _pose([0.7, 0.1, 0.05], [0, 0, 1], 0.4)
    last = _pose([0.72, 0.08, 0.09], [0.3, 0.2, 1.0], 1.1)
    goal = AdaptiveGoal.from_demonstration(parent, last)
    np.testing.assert_allclose(goal.apply(parent)[:3], last[:3], atol=1e-12)
    q = goal.apply(parent)[3:]
    assert abs(abs(np.dot(q, last[3:])) - 1.0) < 1e-12


def test_transform_follows_the_parent_goal():
    parent = _pose([0.7, 0.1, 0.05], [0, 0, 1], 0.0)
    last = parent.copy()
    last[2] += 0.10                                   # taught: 10 cm above the parent goal
    goal = AdaptiveGoal.from_demonstration(parent, last)
    moved = _pose([0.5, -0.2, 0.10], [0, 0, 1], 1.0)  # object moved and turned
    np.testing.assert_allclose(goal.apply(moved)[:3], [0.5, -0.2, 0.20], atol=1e-12)
    # a lateral offset rotates with the parent's frame
    lateral = parent.copy()
    lateral[0] += 0.05
    g2 = AdaptiveGoal.from_demonstration(parent, lateral)
    turned = _pose([0, 0, 0], [0, 0, 1], np.pi / 2)
    np.testing.assert_allclose(g2.apply(turned)[:3], [0.0, 0.05, 0.0], atol=1e-12)
    np.testing.assert_allclose(g2.apply(turned), pose_compose(turned, g2.relative), atol=1e-12)


def test_serialisation_and_validation():
    goal = AdaptiveGoal.from_demonstration(_pose([0, 0, 0], [0, 0, 1], 0.2), _pose([0.1, 0, 0], [1, 0, 0], 0.3))
    assert AdaptiveGoal.from_list(goal.to_list()) == goal
    with pytest.raises(DataError, match="parent goal"):
        goal.apply(np.zeros(3))
    with pytest.raises(DataError):
        AdaptiveGoal.from_list(["a"] * 7)

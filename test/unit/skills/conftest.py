"""Shared fixtures for the skills tests (pure Python, no ROS)."""

import os
import sys

import numpy as np
import pytest

_SRC = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", "..", "src"))
if _SRC not in sys.path:
    sys.path.insert(0, _SRC)

from smach_recovery.skills import CartesianSkill, ScriptedTeacher, gripper_down_quat  # noqa: E402

SEED = 20240607


@pytest.fixture(scope="session")
def kitting_poses():
    """Typical end-effector poses of the kitting task (base frame)."""
    return {
        "home": np.r_[0.60, -0.40, 0.35, gripper_down_quat(0.3)],
        "pre_pick": np.r_[0.75, 0.00, 0.17, gripper_down_quat(0.5)],
        "pick": np.r_[0.75, 0.00, 0.04, gripper_down_quat(0.5)],
        "box": np.r_[0.55, 0.35, 0.30, gripper_down_quat(0.0)],
        "slot": np.r_[0.55, 0.35, 0.12, gripper_down_quat(0.0)],
    }


@pytest.fixture(scope="session")
def demo(kitting_poses):
    """A move_to_box demonstration (arc over a wall) from a seeded teacher."""
    print(f"teacher seed {SEED}")
    teacher = ScriptedTeacher(np.random.default_rng(SEED))
    return teacher.demonstrate("move_to_box", kitting_poses["pre_pick"], kitting_poses["box"],
                               {"wall_top_z": 0.20, "object_hang": 0.04})


@pytest.fixture(scope="session")
def skill(demo):
    times, poses = demo
    return CartesianSkill.learn("move_to_box", times, poses)

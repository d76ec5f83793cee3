"""Motor skills: Cartesian DMPs, the on-disk skill library, a scripted
kinesthetic teacher and helpers that turn recordings into demonstrations.

Pure Python (numpy + movement_primitives); no rospy.
"""

from .adaptive import AdaptiveGoal
from .demonstration import first_motion, resample, segment_by_tag, smooth, trim_standstill, validate_demonstration
from .dmp import CartesianSkill
from .library import SCHEMA_VERSION, SkillLibrary
from .teacher import KITTING_SKILLS, ScriptedTeacher, gripper_down_quat, object_yaw

__all__ = [
    "AdaptiveGoal",
    "CartesianSkill",
    "SkillLibrary",
    "SCHEMA_VERSION",
    "ScriptedTeacher",
    "KITTING_SKILLS",
    "gripper_down_quat",
    "object_yaw",
    "segment_by_tag",
    "first_motion",
    "first_motion",
    "trim_standstill",
    "resample",
    "smooth",
    "validate_demonstration",
]

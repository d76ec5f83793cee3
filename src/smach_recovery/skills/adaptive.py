"""Goals of adaptive nodes (paper, Appendix A "Graph Structure").

An adaptive skill is taught while the parent node's goal is ``G``; the
demonstration ends at ``P``.  We store the transform ``R = G^-1 P`` (the last
pose expressed in the parent goal's frame).  At run time the parent's goal
provider yields the current ``G'`` and the adaptive skill's goal is
``G' R``: the taught correction moves and turns with the parent's goal (e.g. a
wrist rotation about the approach axis taught at one object works at another
object that is placed and oriented differently).
"""

import numpy as np

from ..errors import DataError
from ..geometry import as_pose, pose_compose, pose_relative

__all__ = ["AdaptiveGoal"]


class AdaptiveGoal:
    """Goal of an adaptive node as a transform relative to its parent's goal.

    ``relative``: (7,) pose of the demonstration's last pose in the parent
    goal's frame.
    """

    __slots__ = ("_relative",)

    def __init__(self, relative):
        self._relative = as_pose(relative, "adaptive goal transform")

    @property
    def relative(self):
        return self._relative.copy()

    @classmethod
    def from_demonstration(cls, parent_goal, demo_last_pose):
        """Record ``parent_goal^-1 * demo_last_pose`` (both (7,) poses in the base frame)."""
        parent_goal = as_pose(parent_goal, "parent goal")
        demo_last_pose = as_pose(demo_last_pose, "last pose of the demonstration")
        return cls(pose_relative(parent_goal, demo_last_pose))

    def apply(self, parent_goal):
        """The adaptive skill's goal for the parent's current goal: ``parent_goal * relative``."""
        return pose_compose(as_pose(parent_goal, "parent goal"), self._relative)

    def __eq__(self, other):
        if not isinstance(other, AdaptiveGoal):
            return NotImplemented
        a, b = self._relative, other._relative
        same_q = np.allclose(a[3:], b[3:], atol=1e-12) or np.allclose(a[3:], -b[3:], atol=1e-12)
        return bool(np.allclose(a[:3], b[:3], atol=1e-12) and same_q)

    def __repr__(self):
        return f"AdaptiveGoal(relative={np.round(self._relative, 6).tolist()})"

    def to_list(self):
        """JSON-friendly form."""
        return self._relative.tolist()

    @classmethod
    def from_list(cls, values):
        try:
            return cls(np.asarray(values, dtype=float))
        except (TypeError, ValueError) as exc:
            raise DataError(f"adaptive goal transform must be 7 numbers, got {values!r} ({exc})") from None

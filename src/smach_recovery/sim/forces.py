"""Forces applied to the robot or the held object from outside (anomaly injection: a human's
push, a co-worker's bump).  The MuJoCo world applies them as ``xfrc_applied`` on the link they
name (``sim/mj_simulator.py``)."""

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["ExternalForce", "ARM", "TOOL", "HELD_OBJECT"]

ARM, TOOL, HELD_OBJECT = "arm", "tool", "held_object"

@dataclass
class ExternalForce:
    """A force applied to the robot or the held object for a while (e.g. a human bump).

    Parameters
    ----------
    start : float
        Sim time (s) it begins.
    duration : float
        How long it lasts (s).
    force : (3,) array
        Peak force (N, base frame).
    point : (3,) array
        Application point in the tool frame (m); its lever arm about the
        end-effector origin produces a torque.
    link : {'arm', 'tool', 'held_object'}
        ``arm``: on the arm links, proximal to the wrist FT sensor (moves the arm and
        shows in Baxter's joint-torque wrench estimate, not in the FT sensor);
        ``tool``: on the gripper (seen by the FT sensor); ``held_object``: on the
        held object (seen by the FT sensor and loads the grasp: may cause a slip).
    profile : {'half_sine', 'constant', 'ramp'}
    """
    start: float
    duration: float
    force: np.ndarray
    point: np.ndarray = field(default_factory=lambda: np.zeros(3))
    link: str = TOOL
    profile: str = "half_sine"

    def __post_init__(self):
        self.force = np.asarray(self.force, dtype=float).reshape(3)
        self.point = np.asarray(self.point, dtype=float).reshape(3)
        if self.link not in (ARM, TOOL, HELD_OBJECT):
            raise ValueError(f"ExternalForce.link must be 'arm', 'tool' or 'held_object', got {self.link!r}")
        if self.profile not in ("half_sine", "constant", "ramp"):
            raise ValueError(f"ExternalForce.profile must be half_sine|constant|ramp, got {self.profile!r}")
        if not self.duration > 0:
            raise ValueError(f"ExternalForce.duration must be > 0, got {self.duration!r}")

    @property
    def end(self):
        return self.start + self.duration

    def scale(self, t):
        """Profile value in [0, 1] at sim time ``t``."""
        s = (t - self.start) / self.duration
        if s < 0.0 or s > 1.0:
            return 0.0
        if self.profile == "half_sine":
            return math.sin(math.pi * s)
        if self.profile == "ramp":
            return s
        return 1.0


"""Objects over camera frames: a steadier pose while an object keeps still, and why it is not
served when it is not seen.

Per object (tf frame) the tracker keeps the poses of its last ``window`` sightings *since it
last moved*: a sighting more than ``move_m`` or ``move_deg`` from their average starts over (the
object was picked, pushed or knocked), so the average never mixes two places, and a still
object's pose is the mean of up to ``window`` frames (position mean, sign-aligned quaternion
mean) -- steadier than one frame.

After each frame every tracked object has a :class:`TrackState`:

* ``visible`` -- seen in this frame; served with the frame's stamp;
* ``hidden_by_arm`` -- not seen, and the robot's own arm (:class:`~.occlusion.ArmOccluder`) now
  covers where it was, and it was seen (or hidden) in the frame before: its last pose is still
  served for up to ``hold_hidden`` s after the last sighting (a pick goal is read while the hand
  hovers right above the object).  An object already ``not_seen`` stays so when the arm then
  covers its place;
* ``out_of_view`` -- not seen, and where it was is outside the image;
* ``not_seen`` -- not seen although nothing known hides it (occluded by something else, taken
  away, knocked over, or its tag unreadable for a frame).

Anything not served ages on the consumer's side: a goal interface reading tf with a maximum
age (``ros/tf_frames.py``) answers "no goal" with :meth:`ObjectTracker.reason`, the state and
the age of the last sighting.
"""

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..geometry import quat_from_matrix, quat_to_matrix, rotation_angle

__all__ = ["ObjectTracker", "TrackState", "Track"]


class TrackState:
    VISIBLE = "visible"
    HIDDEN = "hidden_by_arm"
    OUT_OF_VIEW = "out_of_view"
    NOT_SEEN = "not_seen"


_REASON = {TrackState.VISIBLE: "in view", TrackState.HIDDEN: "hidden by the robot's arm",
           TrackState.OUT_OF_VIEW: "outside the camera's view",
           TrackState.NOT_SEEN: "not seen where it was (occluded, moved or taken away)"}


@dataclass
class Track:
    frame: str
    samples: deque
    last_seen: float
    state: str = TrackState.VISIBLE
    tags: tuple = ()
    moves: int = 0
    pose: np.ndarray = field(default=None)


def _mean_pose(samples):
    """(7,) mean of (4, 4) poses: positions averaged, quaternions sign-aligned and averaged."""
    P = np.array([T[:3, 3] for T in samples])
    Q = np.array([quat_from_matrix(T[:3, :3]) for T in samples])
    Q[Q @ Q[-1] < 0] *= -1
    q = Q.mean(axis=0)
    q /= np.linalg.norm(q)
    return np.concatenate([P.mean(axis=0), q])


class ObjectTracker:
    def __init__(self, window=5, move_m=0.004, move_deg=2.0, hold_hidden=20.0, forget_after=600.0):
        if int(window) < 1:
            raise ValueError(f"ObjectTracker: window must be >= 1 frame, got {window!r}")
        self.window = int(window)
        self.move_m = float(move_m)
        self.move_rad = math.radians(float(move_deg))
        self.hold_hidden = float(hold_hidden)
        self.forget_after = float(forget_after)
        self.tracks = {}
        self.stamp = None

    def update(self, stamp, observations, camera=None, T_base_cam=None, gripper_pose=None, occluder=None):
        """One frame at ``stamp`` (s): ``observations`` {frame: ObjectObservation with T_base};
        the camera, its pose and the gripper pose classify the objects not seen.  A frame older
        than the last one is ignored (returns False)."""
        stamp = float(stamp)
        if self.stamp is not None and stamp < self.stamp:
            return False
        self.stamp = stamp
        for frame, obs in observations.items():
            T = obs.T_base
            tr = self.tracks.get(frame)
            if tr is None:
                tr = self.tracks[frame] = Track(frame, deque(maxlen=self.window), stamp)
            elif tr.pose is not None and self._moved(tr.pose, T):
                tr.samples.clear()
                tr.moves += 1
            tr.samples.append(T)
            tr.pose = _mean_pose(tr.samples)
            tr.last_seen, tr.state, tr.tags = stamp, TrackState.VISIBLE, tuple(obs.tag_ids)
        for frame, tr in list(self.tracks.items()):
            if frame in observations:
                continue
            if stamp - tr.last_seen > self.forget_after:
                del self.tracks[frame]
                continue
            tr.state = self._unseen_state(tr, camera, T_base_cam, gripper_pose, occluder)
        return True

    def _moved(self, pose, T):
        d = float(np.linalg.norm(T[:3, 3] - pose[:3]))
        return d > self.move_m or rotation_angle(quat_to_matrix(pose[3:]), T[:3, :3]) > self.move_rad

    @staticmethod
    def _unseen_state(tr, camera, T_base_cam, gripper_pose, occluder):
        if camera is None or T_base_cam is None:
            return TrackState.NOT_SEEN
        p = np.linalg.inv(T_base_cam) @ np.r_[tr.pose[:3], 1.0]
        if p[2] <= 0.02:
            return TrackState.OUT_OF_VIEW
        u = camera.K[0, 0] * p[0] / p[2] + camera.K[0, 2]
        v = camera.K[1, 1] * p[1] / p[2] + camera.K[1, 2]
        if not (0 <= u < camera.width and 0 <= v < camera.height):
            return TrackState.OUT_OF_VIEW
        # hidden only if it has been seen or hidden since: an object already missing while nothing
        # hid it (taken away, knocked off) is not brought back by the arm later covering its place
        if tr.state in (TrackState.VISIBLE, TrackState.HIDDEN) and occluder is not None and gripper_pose is not None \
                and occluder.hides(tr.pose[:3], gripper_pose, T_base_cam):
            return TrackState.HIDDEN
        return TrackState.NOT_SEEN

    def served(self):
        """{frame: (7,) pose} to publish with the current frame's stamp: the objects seen in it
        and those hidden by the arm since at most ``hold_hidden`` s."""
        out = {}
        for frame, tr in self.tracks.items():
            if tr.state == TrackState.VISIBLE and tr.last_seen == self.stamp:
                out[frame] = tr.pose.copy()
            elif tr.state == TrackState.HIDDEN and self.stamp - tr.last_seen <= self.hold_hidden:
                out[frame] = tr.pose.copy()
        return out

    def reason(self, frame, now=None):
        """Why ``frame`` is (not) served, with the age of its last sighting (for a "no goal")."""
        now = self.stamp if now is None else float(now)
        tr = self.tracks.get(frame)
        if tr is None:
            return f"{frame} has never been seen by the camera"
        age = max(0.0, now - tr.last_seen)
        text = f"{frame}: {_REASON[tr.state]}, last seen {age:.1f} s ago"
        if tr.state == TrackState.HIDDEN and now - tr.last_seen > self.hold_hidden:
            text += f" (longer than the {self.hold_hidden:.0f} s a hidden object's pose is kept)"
        return text

    def status(self, now=None):
        """{frame: {state, last_seen, age, tags, moves, pose, reason}} (JSON-ready)."""
        now = self.stamp if now is None else float(now)
        out = {}
        for frame, tr in sorted(self.tracks.items()):
            out[frame] = {"state": tr.state, "last_seen": round(tr.last_seen, 4),
                          "age": round(max(0.0, now - tr.last_seen), 4), "tags": list(tr.tags), "moves": tr.moves,
                          "pose": [round(float(v), 6) for v in tr.pose], "reason": self.reason(frame, now)}
        return out

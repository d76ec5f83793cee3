"""FrameSource over tf2, with a maximum age: a frame nobody refreshed is not served.

With the AprilTag goal node (``ros/apriltag_goal_node.py``) an object's frame is refreshed only
while the camera sees it (or the arm hides it); a frame older than ``max_age`` raises
LookupError with its age and, when the goal node's status topic (``/apriltag_goals/objects``)
has it, the reason (out of view, hidden, not seen).  The goal rules then answer "no goal" and
the task re-scans (``task/goals.py``) instead of moving to where the object was.
"""

import json
import threading

import rospy
import tf2_ros
import yaml
from std_msgs.msg import String

from . import names
from .convert import transform_to_pose

__all__ = ["TfFrameSource"]


class TfFrameSource:
    """Poses of tf2 frames in ``base_frame`` (implements task.interfaces.FrameSource).

    ``max_age`` (s, None: any age) -- the newest transform of a frame must be at most this old
    (ROS time); ``status_topic`` -- the goal node's per-object status (JSON), for the reason."""

    def __init__(self, base_frame="base", cache_time=10.0, max_age=None, status_topic=names.VISION_OBJECTS):
        self.base_frame = base_frame
        self.max_age = None if max_age is None or float(max_age) <= 0 else float(max_age)
        self.buffer = tf2_ros.Buffer(rospy.Duration(cache_time))
        self.listener = tf2_ros.TransformListener(self.buffer)
        self._status = {}
        self._lock = threading.Lock()
        self._sub = rospy.Subscriber(status_topic, String, self._on_status, queue_size=2) if status_topic else None

    def _on_status(self, msg):
        try:
            data = json.loads(msg.data)
        except ValueError:
            return
        if isinstance(data, dict) and isinstance(data.get("objects"), dict):
            with self._lock:
                self._status = data["objects"]

    def _status_of(self, frame):
        with self._lock:
            st = self._status.get(frame)
        return st if isinstance(st, dict) else {}

    def reason(self, frame):
        """The goal node's last word on ``frame`` ('' if it has none)."""
        return self._status_of(frame).get("reason", "")

    def lookup(self, frame, timeout=1.0):
        try:
            tf = self.buffer.lookup_transform(self.base_frame, frame, rospy.Time(0), rospy.Duration(timeout))
        except (tf2_ros.LookupException, tf2_ros.ConnectivityException, tf2_ros.ExtrapolationException) as exc:
            why = self.reason(frame)
            raise LookupError(f"tf2 has no transform {self.base_frame} -> {frame}: {exc}"
                              + (f" ({why})" if why else "")) from None
        if self.max_age is not None:
            age = (rospy.Time.now() - tf.header.stamp).to_sec()
            if age > self.max_age:
                why = self.reason(frame)
                raise LookupError(f"{frame} was last updated {age:.1f} s ago (goals use frames at most "
                                  f"{self.max_age:g} s old)" + (f": {why}" if why else ""))
        return transform_to_pose(tf.transform)

    def lookup_fresh(self, frame, timeout=1.0):
        """As :meth:`lookup`, but a frame the goal node serves only because the arm hides it
        (its last pose) is refused: a re-enacted pick needs the camera to have seen it again."""
        st = self._status_of(frame)
        if st.get("state") == "hidden_by_arm":
            raise LookupError(f"{frame} is served from its last sighting only ({st.get('reason', 'hidden')}); "
                              "a re-enactment needs it seen again")
        return self.lookup(frame, timeout)

    def frames(self, prefix=""):
        listing = yaml.safe_load(self.buffer.all_frames_as_yaml()) or {}
        if not isinstance(listing, dict):
            return []
        return sorted(name for name in listing if name.startswith(prefix))

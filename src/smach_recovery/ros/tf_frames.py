"""FrameSource over tf2."""

import rospy
import tf2_ros
import yaml

from .convert import transform_to_pose

__all__ = ["TfFrameSource"]


class TfFrameSource:
    """Poses of tf2 frames in ``base_frame`` (implements task.interfaces.FrameSource)."""

    def __init__(self, base_frame="base", cache_time=10.0):
        self.base_frame = base_frame
        self.buffer = tf2_ros.Buffer(rospy.Duration(cache_time))
        self.listener = tf2_ros.TransformListener(self.buffer)

    def lookup(self, frame, timeout=1.0):
        try:
            tf = self.buffer.lookup_transform(self.base_frame, frame, rospy.Time(0), rospy.Duration(timeout))
        except (tf2_ros.LookupException, tf2_ros.ConnectivityException, tf2_ros.ExtrapolationException) as exc:
            raise LookupError(f"tf2 has no transform {self.base_frame} -> {frame}: {exc}") from None
        return transform_to_pose(tf.transform)

    def frames(self, prefix=""):
        listing = yaml.safe_load(self.buffer.all_frames_as_yaml()) or {}
        if not isinstance(listing, dict):
            return []
        return sorted(name for name in listing if name.startswith(prefix))

"""The AprilTag goal node: object and box frames on tf2 from the hand camera.

Parameters
----------
~world_config : str, default ``config/mock_baxter.yaml``  the cell's catalogue (objects, tags, box
    markers) the tag table is made from (``vision.TagTable.from_sim_config``)
~world_overlay : str        a YAML deep-merged over it (as the mock Baxter's ``~overlay``)
~tag_table : str            a tag table YAML instead (``vision/tags.py``: a real cell's measured tags)
~supports : list            heights (base z, m) of surfaces objects stand on everywhere, for the support
    prior (default with the world config: the box floor over the box, then the table; with ~tag_table: none)
~base_frame : str, default ``base``
~gripper_frame : str, default ``right_gripper``   the arm's frame, for "hidden by the arm"
~max_image_age : float, default 10    s; an image older than this when its turn comes is skipped (a
    backlog guard: a late frame is still the newest news -- the goal side judges its age)
~hold_hidden : float, default 20      s an object hidden by the arm keeps its last pose
~window : int, default 5              still frames averaged per object
~min_margin : float, default 30       decision margin below which a decode is dropped

Subscribes: /cameras/left_hand_camera/image (sensor_msgs/Image), /cameras/left_hand_camera/camera_info
Publishes: tf base -> object_<name>, base -> packaging_box (stamped with the image);
/apriltag_goals/objects (std_msgs/String, JSON: each object's state, age of its last sighting, reason)
Provides: /apriltag_goals/stats (smach_recovery/GetJson): frames, rejects per reason, unknown ids, CPU

Run it with ``OPENBLAS_NUM_THREADS=1`` (the launch files do): OpenBLAS's idle worker thread spins
after every small matrix call, and with its default two threads the node took 70 % of a core on
this 2-core machine instead of about 20 %.

A malformed image, a wrong encoding, a CameraInfo with a zero focal length or a tag id not in
the table is logged once with the reason, counted, and skipped; the node stays up.
"""

import json
import os
import threading
import time
from collections import deque

import rospy
import tf2_ros
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import String

from smach_recovery.srv import GetJson, GetJsonResponse

from ..config import deep_update, default_config_path, load_yaml
from ..errors import SmachRecoveryError
from ..geometry import matrix_to_pose, pose_to_matrix
from ..vision import ObjectTracker, TagDetector, TagTable
from ..vision.tags import support_planes
from ..vision.pipeline import VisionPipeline
from . import names
from .convert import stamped_transforms, transform_to_pose

__all__ = ["AprilTagGoalNode", "main"]


class AprilTagGoalNode:
    def __init__(self, pipeline, base_frame="base", gripper_frame="right_gripper", max_image_age=10.0):
        self.pipeline = pipeline
        self.base_frame = base_frame
        self.gripper_frame = gripper_frame
        self.max_image_age = float(max_image_age)
        self.lock = threading.Lock()
        self.buffer = tf2_ros.Buffer(rospy.Duration(10.0))
        self.listener = tf2_ros.TransformListener(self.buffer)
        self.tf = tf2_ros.TransformBroadcaster()
        self.pub_status = rospy.Publisher(names.VISION_OBJECTS, String, queue_size=2, latch=True)
        self.cpu_seconds = 0.0
        self.wall0 = time.monotonic()
        self.internal_errors = 0
        self.stale_images = 0
        self.ages = deque(maxlen=500)        # s from an image's stamp to its processing (camera latency)
        self.srv = rospy.Service(names.VISION_STATS, GetJson, self._on_stats)
        self.sub_info = rospy.Subscriber(names.HAND_CAMERA_INFO, CameraInfo, self._on_info, queue_size=1)
        self.sub_image = rospy.Subscriber(names.HAND_CAMERA_IMAGE, Image, self._on_image, queue_size=1,
                                          buff_size=1 << 25)

    def _pose(self, frame, stamp):
        for t in (stamp, rospy.Time(0)):
            try:
                tf = self.buffer.lookup_transform(self.base_frame, frame, t, rospy.Duration(0.05))
                return pose_to_matrix(transform_to_pose(tf.transform))
            except (tf2_ros.LookupException, tf2_ros.ConnectivityException, tf2_ros.ExtrapolationException):
                continue
        return None

    def _on_info(self, msg):
        with self.lock:
            self.pipeline.set_camera_info(msg)

    def _on_image(self, msg):
        c0 = time.thread_time()
        try:
            self._image(msg)
        except Exception as exc:             # noqa: BLE001 -- one bad frame must not stop the node
            self.internal_errors += 1
            rospy.logerr_throttle(30.0, "apriltag_goals: frame skipped: %s: %s" % (type(exc).__name__, exc))
        finally:
            self.cpu_seconds += time.thread_time() - c0

    def _image(self, msg):
        stamp = msg.header.stamp
        age = (rospy.Time.now() - stamp).to_sec()
        self.ages.append(age)
        if stamp.to_sec() > 0 and age > self.max_image_age:
            self.stale_images += 1
            rospy.logwarn_throttle(30.0, "apriltag_goals: skipping images %.2f s old (max %.2f s): the node "
                                   "is behind the camera" % (age, self.max_image_age))
            return
        frame_id = msg.header.frame_id or names.HAND_CAMERA_FRAME
        T_base_cam = self._pose(frame_id, stamp)
        T_grip = self._pose(self.gripper_frame, stamp)
        gripper = None if T_grip is None else matrix_to_pose(T_grip)
        with self.lock:
            res = self.pipeline.process(stamp.to_sec(), msg.data, msg.encoding, msg.width, msg.height, msg.step,
                                        T_base_cam, gripper)
            status = self.pipeline.tracker.status(stamp.to_sec()) if res.skipped is None else None
        if res.skipped is None and res.served:
            self.tf.sendTransform(stamped_transforms(stamp, self.base_frame, res.served))
        if res.skipped is None:
            self.pub_status.publish(String(json.dumps({"stamp": stamp.to_sec(), "objects": status})))

    def stats(self):
        with self.lock:
            out = self.pipeline.stats()
            out["objects"] = self.pipeline.tracker.status()
        wall = time.monotonic() - self.wall0
        out.update({"cpu_seconds": round(self.cpu_seconds, 3), "wall_seconds": round(wall, 3),
                    "cpu_share": round(self.cpu_seconds / max(wall, 1e-9), 4), "stale_images": self.stale_images,
                    "internal_errors": self.internal_errors})
        ages = sorted(self.ages)
        if ages:
            out["image_age_s"] = {"median": round(ages[len(ages) // 2], 3),
                                  "p95": round(ages[min(len(ages) - 1, int(0.95 * len(ages)))], 3),
                                  "max": round(ages[-1], 3), "n": len(ages)}
        return out

    def _on_stats(self, _req):
        return GetJsonResponse(json.dumps(self.stats()))


def tag_table_from_params():
    """(TagTable, support heights) from ``~tag_table`` or the world config."""
    path = rospy.get_param("~tag_table", "")
    supports = rospy.get_param("~supports", None)
    if path:
        table, default = TagTable.from_dict(load_yaml(os.path.expanduser(path)), source=path), ()
    else:
        from ..sim import SimConfig
        data = load_yaml(os.path.expanduser(rospy.get_param("~world_config", default_config_path("mock_baxter.yaml"))))
        overlay = rospy.get_param("~world_overlay", "")
        if overlay:
            data = deep_update(data, load_yaml(os.path.expanduser(overlay)))
        cfg = SimConfig.from_dict(data)
        table = TagTable.from_sim_config(cfg)
        default = support_planes(cfg)
    if supports is None:
        return table, default
    if not isinstance(supports, (list, tuple)) or not all(isinstance(z, (int, float)) for z in supports):
        raise ValueError(f"~supports must be a list of heights (m), got {supports!r}")
    return table, tuple(float(z) for z in supports)


def main():
    rospy.init_node("apriltag_goals")
    try:
        table, supports = tag_table_from_params()
        tracker = ObjectTracker(window=int(rospy.get_param("~window", 5)),
                                hold_hidden=float(rospy.get_param("~hold_hidden", 20.0)))
        detector = TagDetector(min_margin=float(rospy.get_param("~min_margin", 30.0)))
        pipeline = VisionPipeline(table, detector, tracker, warn=lambda m: rospy.logwarn("apriltag_goals: " + m),
                                  supports=supports)
        node = AprilTagGoalNode(pipeline, base_frame=rospy.get_param("~base_frame", "base"),
                                gripper_frame=rospy.get_param("~gripper_frame", "right_gripper"),
                                max_image_age=float(rospy.get_param("~max_image_age", 10.0)))
    except (SmachRecoveryError, ValueError, TypeError, OSError) as exc:
        rospy.logfatal("apriltag_goals: bad configuration: %s", exc)
        raise SystemExit(2)
    rospy.loginfo("apriltag_goals: %d tags on %d frames", len(table), len(table.frames()))
    rospy.spin()
    del node

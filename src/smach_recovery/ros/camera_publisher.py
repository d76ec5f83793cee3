"""The mock Baxter's left hand camera on ROS: rendered frames as ``sensor_msgs/Image`` +
``sensor_msgs/CameraInfo`` and the camera's optical frame on tf2 (static).

Rendering (``sim/mj_camera.py``: :class:`HandCamera` in a :class:`CameraThread`) never holds up
the physics loop: the loop calls :meth:`CameraPublisher.offer` after each advance (a snapshot
copy under the simulator's lock when a frame is due on the ``camera.rate`` grid of sim time, else
nothing), the worker renders, and a publisher thread sends each finished frame stamped with the
sim time of its snapshot (on the robot's clock) -- so an image's stamp is when the scene looked
like that, not when the render finished.
"""

import threading
import time

import rospy
import tf2_ros
from geometry_msgs.msg import TransformStamped
from sensor_msgs.msg import CameraInfo, Image

from ..sim.mj_camera import CameraThread, HandCamera, camera_rng
from . import names
from .convert import pose_to_transform

__all__ = ["CameraPublisher"]


def camera_info_msg(info, frame_id):
    m = CameraInfo()
    m.header.frame_id = frame_id
    m.width, m.height = int(info.width), int(info.height)
    m.distortion_model = info.distortion_model
    m.D = list(info.D)
    m.K = list(info.K)
    m.R = list(info.R)
    m.P = list(info.P)
    return m


class CameraPublisher:
    def __init__(self, cfg, lock, base_frame="base", stamp=None, frame_id=names.HAND_CAMERA_FRAME):
        self.cfg = cfg
        self.frame_id = frame_id
        self.base_frame = base_frame
        self._stamp = stamp or rospy.Time.from_sec
        self.camera = HandCamera(cfg, camera_rng(cfg.seed))
        self.thread = CameraThread(self.camera, lock=lock)
        self.pub_image = rospy.Publisher(names.HAND_CAMERA_IMAGE, Image, queue_size=2)
        self.pub_info = rospy.Publisher(names.HAND_CAMERA_INFO, CameraInfo, queue_size=2)
        self._info = camera_info_msg(self.camera.camera_info(), frame_id)
        self._static = tf2_ros.StaticTransformBroadcaster()
        self._stop = threading.Event()
        self._worker = None
        self.published = 0
        self.publish_seconds = 0.0

    def start(self):
        tf = TransformStamped()
        tf.header.stamp = rospy.Time.now()
        tf.header.frame_id = self.base_frame
        tf.child_frame_id = self.frame_id
        pose_to_transform(self.cfg.camera.pose, tf.transform)
        self._static.sendTransform(tf)
        self.thread.start()
        self._worker = threading.Thread(target=self._run, name="camera_publisher", daemon=True)
        self._worker.start()

    def offer(self, sim):
        """From the physics loop after an advance (never waits for a render)."""
        try:
            self.thread.offer(sim)
        except RuntimeError as exc:                  # the renderer died: say so once, the physics goes on
            rospy.logerr_once("mock_baxter: the hand camera stopped: %s" % exc)

    def _run(self):
        last = -1
        while not self._stop.is_set() and not rospy.is_shutdown():
            try:
                frame = self.thread.wait_frame(after=last, timeout=0.5)
            except TimeoutError:
                continue
            except RuntimeError as exc:
                rospy.logerr("mock_baxter: the hand camera stopped: %s", exc)
                return
            last = frame.index
            t0 = time.perf_counter()
            img = Image()
            img.header.stamp = self._stamp(frame.stamp)
            img.header.frame_id = self.frame_id
            img.height, img.width = int(frame.image.shape[0]), int(frame.image.shape[1])
            img.encoding = "rgb8"
            img.is_bigendian = 0
            img.step = img.width * 3
            img.data = frame.image.tobytes()
            self._info.header.stamp = img.header.stamp
            try:
                self.pub_info.publish(self._info)
                self.pub_image.publish(img)
            except rospy.ROSException:           # the node is shutting down: its topics closed
                if rospy.is_shutdown():
                    return
                raise
            self.published += 1
            self.publish_seconds += time.perf_counter() - t0

    def stats(self):
        t = self.thread
        return {"frames_rendered": t.frames, "frames_published": self.published, "snapshots_replaced": t.dropped,
                "render_s_per_frame": round(t.render_seconds / max(t.frames, 1), 4),
                "post_s_per_frame": round(t.post_seconds / max(t.frames, 1), 4),
                "publish_s_per_frame": round(self.publish_seconds / max(self.published, 1), 4),
                "rate_hz": t.rate}

    def stop(self):
        self._stop.set()
        if self._worker is not None:
            self._worker.join(2.0)
        try:
            self.thread.stop()
        except RuntimeError:
            pass

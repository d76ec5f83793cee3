"""One camera frame in, object poses and their status out: the goal node's work without ROS.

:class:`VisionPipeline` chains :func:`~.camera_model.image_to_gray`, :class:`~.detector.TagDetector`,
:func:`~.pose.estimate_objects` and :class:`~.tracker.ObjectTracker`, and keeps the counters a
node reports (frames, detections, rejects per reason, unknown ids, time per frame).  Bad input
never raises out of :meth:`process`: the frame is skipped, counted under its reason, and the
reason is returned (once per reason it is also handed to ``warn``), so one malformed or
mis-stamped message cannot stop the node.
"""

import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Dict, Optional

import numpy as np

from .camera_model import CameraModel, VisionInputError, image_to_gray
from .detector import TagDetector
from .occlusion import ArmOccluder
from .pose import estimate_objects
from .tracker import ObjectTracker

__all__ = ["VisionPipeline", "FrameResult"]


@dataclass
class FrameResult:
    stamp: float
    served: Dict[str, np.ndarray] = field(default_factory=dict)      # frame -> (7,) base pose to publish
    seen: tuple = ()
    skipped: Optional[str] = None                                     # reason key if the frame was dropped
    seconds: float = 0.0


class VisionPipeline:
    def __init__(self, table, detector=None, tracker=None, warn=None, max_error_px=3.0, resting_sigma_deg=2.0,
                 supports=()):
        self.table = table
        self.supports = tuple(supports)          # heights or (height, polygon): vision.pose.support_under
        self.detector = detector or TagDetector()
        self.tracker = tracker or ObjectTracker()
        self.camera = None
        self.occluder = None
        self.max_error_px = float(max_error_px)
        self.resting_sigma_deg = resting_sigma_deg
        self._warn = warn or (lambda msg: None)
        self.frames = 0
        self.skipped = Counter()
        self.detections = 0
        self.unknown_ids = Counter()
        self.inconsistent = 0
        self.seconds = 0.0
        self._warned = set()

    def _once(self, key, message):
        if key not in self._warned:
            self._warned.add(key)
            self._warn(message)

    def set_camera_info(self, info):
        """A CameraInfo (message or dict); returns the error reason or None.  A bad one keeps the
        last good model (and frames are skipped until there is one)."""
        try:
            cam = CameraModel.from_camera_info(info)
        except VisionInputError as exc:
            self.skipped[exc.reason] += 1
            self._once("info:" + exc.reason, f"camera_info rejected: {exc}")
            return exc.reason
        if self.camera is None or not cam.same_as(self.camera):
            self.camera = cam
            self.occluder = ArmOccluder(cam)
        return None

    def process(self, stamp, data, encoding, width, height, step, T_base_cam, gripper_pose=None):
        """One image: returns a :class:`FrameResult` (``skipped`` names the reason if dropped)."""
        t0 = time.perf_counter()
        res = FrameResult(float(stamp))
        try:
            if self.camera is None:
                raise VisionInputError("no_camera_info", "no valid CameraInfo received yet: the image cannot be "
                                       "turned into poses")
            if T_base_cam is None:
                raise VisionInputError("no_camera_pose", "the camera's pose in the base frame is unknown (tf)")
            if not np.isfinite(res.stamp) or res.stamp <= 0:
                raise VisionInputError("bad_stamp", f"image stamp {stamp!r} is not a time")
            if self.tracker.stamp is not None and res.stamp < self.tracker.stamp:
                raise VisionInputError("out_of_order", f"image stamped {res.stamp:.3f} is older than the last "
                                       f"frame ({self.tracker.stamp:.3f})")
            gray = image_to_gray(data, encoding, width, height, step, self.camera)
            dets = self.detector.detect(gray)
        except VisionInputError as exc:
            self.skipped[exc.reason] += 1
            self._once("img:" + exc.reason, f"image skipped: {exc}")
            res.skipped = exc.reason
            return res
        obs, st = estimate_objects(dets, self.camera, self.table, T_base_cam, max_error_px=self.max_error_px,
                                   resting_sigma_deg=self.resting_sigma_deg, supports=self.supports)
        for tid in st.unknown_ids:
            self.unknown_ids[tid] += 1
            self._once(f"id:{tid}", f"tag id {tid} is not in the tag table: ignored")
        self.inconsistent += len(st.inconsistent)
        self.tracker.update(res.stamp, obs, self.camera, T_base_cam, gripper_pose, self.occluder)
        self.frames += 1
        self.detections += len(dets)
        res.served = self.tracker.served()
        res.seen = tuple(sorted(obs))
        res.seconds = time.perf_counter() - t0
        self.seconds += res.seconds
        return res

    def stats(self):
        return {"frames": self.frames, "detections": self.detections, "skipped": dict(self.skipped),
                "unknown_ids": {str(k): v for k, v in sorted(self.unknown_ids.items())},
                "inconsistent_objects": self.inconsistent, "weak_decodes": self.detector.rejected_weak,
                "seconds_per_frame": round(self.seconds / max(self.frames, 1), 4)}

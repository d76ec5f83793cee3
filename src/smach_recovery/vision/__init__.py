"""Goals from the camera: AprilTag 36h11 detection, object poses, tracking (no ROS here).

The chain, one small module each:

* :mod:`.camera_model` -- the camera's intrinsics from a ``sensor_msgs/CameraInfo`` and an
  image's pixels as grey levels, both checked (a bad one is a :class:`VisionInputError` naming
  the cause);
* :mod:`.tags` -- which tag is printed where: tag id -> the tf frame of the thing it is on and
  the tag's pose in that frame (:class:`TagTable`; from the mock world's catalogue or a YAML);
* :mod:`.detector` -- the AprilTag C library (Debian's ``python3-apriltag``) on a grey image;
* :mod:`.pose` -- every object's pose from all of its tags seen in one image (IPPE per tag, the
  planar ambiguity settled by the whole group and by objects resting on a face, then one
  Levenberg-Marquardt refinement on every corner);
* :mod:`.occlusion` -- whether the robot's own arm hides a place from the camera;
* :mod:`.tracker` -- objects over frames: averaging while an object keeps still, a reset when it
  moves, and why a frame is not served (out of view, hidden by the arm, not seen) with the age of
  its last sighting.

The ROS goal node (``ros/apriltag_goal_node.py``) wires these between the camera topics and tf2.
"""

from .camera_model import CameraModel, VisionInputError, image_to_gray
from .detector import Detection, TagDetector
from .occlusion import ArmOccluder
from .pose import ObjectObservation, estimate_objects
from .tags import TagSpec, TagTable
from .tracker import ObjectTracker, TrackState

__all__ = ["CameraModel", "VisionInputError", "image_to_gray", "Detection", "TagDetector", "ArmOccluder",
           "ObjectObservation", "estimate_objects", "TagSpec", "TagTable", "ObjectTracker", "TrackState"]

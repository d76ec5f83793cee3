"""The object tracker (vision/tracker.py): a still object's pose is the mean of its recent
sightings, a move starts over, an object outside the image is said to be so, and a frame older
than the last one changes nothing."""

import numpy as np

from smach_recovery.geometry import pose_to_matrix
from smach_recovery.vision import CameraModel, ObjectTracker, TrackState
from smach_recovery.vision.pose import ObjectObservation

CAM = CameraModel([[990, 0, 639.5], [0, 990, 399.5], [0, 0, 1]], [0] * 5, 1280, 800, "cam")
T_BASE_CAM = pose_to_matrix(np.array([0.66, -0.155, 0.80, 0.0, 0.7071067811865476, -0.7071067811865476, 0.0]))


def obs(frame, x, y, z=-0.16, yaw=0.0):
    T = pose_to_matrix(np.array([x, y, z, np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]))
    return {frame: ObjectObservation(frame, np.linalg.inv(T_BASE_CAM) @ T, (1,), 0.1, 40.0, False, T)}


def test_a_still_object_is_averaged_and_a_move_starts_over():
    tr = ObjectTracker(window=4, move_m=0.004)
    rng = np.random.default_rng(0)
    xs = 0.70 + 0.001 * rng.standard_normal(4)
    for k, x in enumerate(xs):
        tr.update(0.2 * k, obs("object_a", x, 0.1))
    assert abs(tr.served()["object_a"][0] - xs.mean()) < 1e-9
    tr.update(1.0, obs("object_a", 0.75, 0.1))                  # pushed 5 cm
    assert abs(tr.served()["object_a"][0] - 0.75) < 1e-9 and tr.tracks["object_a"].moves == 1
    tr.update(1.2, obs("object_a", 0.70, 0.1, yaw=0.2))         # turned 11 deg: a move too
    assert tr.tracks["object_a"].moves == 2


def test_out_of_view_and_stale_frames():
    tr = ObjectTracker()
    tr.update(1.0, obs("object_a", 0.70, 0.1))
    tr.tracks["object_a"].pose[:3] = [2.0, 3.0, -0.16]           # where it was is now outside the image
    assert tr.update(2.0, {}, CAM, T_BASE_CAM)
    assert tr.tracks["object_a"].state == TrackState.OUT_OF_VIEW and tr.served() == {}
    assert tr.reason("object_a", 4.5) == "object_a: outside the camera's view, last seen 3.5 s ago"
    assert not tr.update(1.5, obs("object_a", 0.70, 0.1))        # older than the last frame: ignored
    assert tr.tracks["object_a"].state == TrackState.OUT_OF_VIEW
    assert tr.reason("object_b") == "object_b has never been seen by the camera"
    st = tr.status(2.0)["object_a"]
    assert st["state"] == "out_of_view" and st["age"] == 1.0 and st["tags"] == [1]

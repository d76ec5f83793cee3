"""Tags found and objects located on rendered hand-camera images (sim/mj_camera.py): ids and
poses within the goal tolerances (5 mm, 2 deg), nothing reported that is not there, a partly
occluded or motion-blurred tag never giving a wrong pose, and the arm hiding an object told
apart from an object gone.  Needs EGL (MUJOCO_GL=egl) and python3-apriltag."""

import math
import os

if not os.environ.get("MUJOCO_GL") and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"
import mujoco
import numpy as np
import pytest

from smach_recovery.geometry import pose_to_matrix
from smach_recovery.sim import SimConfig
from smach_recovery.sim.mj_camera import HandCamera, camera_rng
from smach_recovery.sim.mj_engine import MjEngine
from smach_recovery.sim.mj_scene import object_body_name
from smach_recovery.vision.tags import support_planes
from smach_recovery.vision import (ArmOccluder, CameraModel, ObjectTracker, TagDetector, TagTable, TrackState,
                                   estimate_objects, image_to_gray)

POS_MM, ROT_DEG = 5.0, 2.0


def _quat(axis, angle):
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


@pytest.fixture(scope="module")
def world():
    cfg = SimConfig.from_dict({"engine": "mujoco", "camera": {"enabled": True}})
    cam = HandCamera(cfg, camera_rng(3))
    return {"cfg": cfg, "engine": MjEngine(cfg), "camera": cam,
            "model": CameraModel.from_camera_info(cam.camera_info().to_dict()),
            "table": TagTable.from_sim_config(cfg), "detector": TagDetector(),
            "T_base_cam": pose_to_matrix(np.array(cfg.camera.pose))}


def _place(w, items, settle=300):
    eng, cfg = w["engine"], w["cfg"]
    specs = {s.name: s for s in cfg.objects}
    for s in cfg.objects:
        eng.park(s.name)
    for name, x, y, yaw in items:
        s = specs[name]
        eng.place(name, [x, y, cfg.world.table_z + s.size[2] / 2 + 0.001, *_quat((0, 0, 1), yaw)])
    for _ in range(settle):
        mujoco.mj_step(eng.model, eng.data)


def _truth(w):
    """True poses of the objects on the table in front of the camera and of the box (parked
    objects stand on a shelf far out of view)."""
    eng, cfg = w["engine"], w["cfg"]
    out = {}
    for s in cfg.objects:
        b = eng.model.body(object_body_name(s.name)).id
        p = eng.data.xpos[b]
        if p[2] > cfg.world.table_z and 0.3 < p[0] < 1.0 and -0.8 < p[1] < 0.5:
            out["object_" + s.name] = pose_to_matrix(np.r_[p, eng.data.xquat[b]])
    bx, by = cfg.world.box.position
    out["packaging_box"] = pose_to_matrix(np.array([bx, by, cfg.world.table_z + cfg.world.box.floor_thickness,
                                                    1, 0, 0, 0]))
    return out


def _see(w, stamp=0.0):
    frame = w["camera"].render(w["camera"].snapshot(w["engine"], stamp=stamp))
    gray = image_to_gray(frame.image.tobytes(), "rgb8", frame.image.shape[1], frame.image.shape[0], camera=w["model"])
    obs, stats = estimate_objects(w["detector"].detect(gray), w["model"], w["table"], w["T_base_cam"],
                                  supports=support_planes(w["cfg"]))
    return frame, obs, stats


def _error(T, truth):
    dp = 1000 * float(np.linalg.norm(T[:3, 3] - truth[:3, 3]))
    c = (np.trace(truth[:3, :3].T @ T[:3, :3]) - 1) / 2
    return dp, math.degrees(math.acos(max(-1.0, min(1.0, c))))


SCENES = [
    [("tea_box", 0.58, -0.02, 0.3), ("cracker_box", 0.72, 0.10, -1.1), ("juice_bottle", 0.60, 0.25, 0.0),
     ("water_bottle", 0.78, 0.30, 2.0), ("soap_box", 0.80, -0.05, 0.8), ("spray_bottle", 0.55, 0.12, -2.5)],
    [("tea_box", 0.75, 0.33, -0.7), ("spray_bottle", 0.70, -0.05, 1.2), ("water_bottle", 0.58, 0.05, 0.4)],
]


@pytest.mark.parametrize("scene", range(len(SCENES)))
def test_every_object_and_the_box_is_found_where_it_is(world, scene):
    _place(world, SCENES[scene])
    frame, obs, stats = _see(world)
    truth = _truth(world)
    assert not stats.unknown_ids and not stats.inconsistent
    assert set(obs) == set(truth), f"seen {sorted(obs)}, in the scene {sorted(truth)}"
    for name, o in obs.items():
        dp, dr = _error(o.T_base, truth[name])
        assert dp <= POS_MM and dr <= ROT_DEG, f"{name}: {dp:.2f} mm, {dr:.2f} deg (tags {o.tag_ids})"
    assert len(obs["packaging_box"].tag_ids) >= 2


def test_the_resting_prior_settles_a_small_face_on_tag(world):
    """A bottle top (about 40 px across) seen face-on: without the prior its tilt is at the
    detector's mercy; with it the pose is within the tolerances."""
    _place(world, [("spray_bottle", 0.80, 0.32, 0.9), ("water_bottle", 0.55, -0.08, -0.4)])
    frame = world["camera"].render(world["camera"].snapshot(world["engine"]))
    gray = image_to_gray(frame.image, "rgb8", frame.image.shape[1], frame.image.shape[0])
    dets = world["detector"].detect(gray)
    truth = _truth(world)
    with_prior, _ = estimate_objects(dets, world["model"], world["table"], world["T_base_cam"])
    for name in ("object_spray_bottle", "object_water_bottle"):
        dp, dr = _error(with_prior[name].T_base, truth[name])
        assert dp <= POS_MM and dr <= ROT_DEG, (name, dp, dr)
    # the camera-frame estimate (no base frame, no prior) agrees with the tag geometry too
    cam_only, _ = estimate_objects(dets, world["model"], world["table"], None)
    for name, o in cam_only.items():
        assert np.linalg.norm((world["T_base_cam"] @ o.T_cam)[:3, 3] - truth[name][:3, 3]) < 0.02


def test_a_partly_covered_tag_gives_no_pose_or_the_right_one(world):
    """A soap box held just above the tea box covers part of its top tag: the tea box is either
    not reported or reported where it is -- never somewhere else."""
    cfg, eng = world["cfg"], world["engine"]
    _place(world, [("tea_box", 0.66, 0.10, 0.0), ("cracker_box", 0.75, 0.30, 0.5)])
    for dx in (0.045, 0.03, 0.0):
        eng.place("soap_box", [0.66 + dx, 0.10, cfg.world.table_z + 0.070 + 0.06, 1, 0, 0, 0])
        mujoco.mj_forward(eng.model, eng.data)
        frame, obs, stats = _see(world)
        truth = _truth(world)
        tea = frame.tags[1]
        if "object_tea_box" in obs:
            dp, dr = _error(obs["object_tea_box"].T_base, truth["object_tea_box"])
            assert dp <= POS_MM and dr <= ROT_DEG, (dx, dp, dr)
        if dx == 0.0:
            assert tea.occluded and "object_tea_box" not in obs


def test_motion_blur_never_gives_a_wrong_pose(world):
    _place(world, [("cracker_box", 0.62, 0.05, 0.2), ("juice_bottle", 0.75, 0.25, 0.0)])
    eng = world["engine"]
    b = eng.model.body(object_body_name("cracker_box")).id
    dof = int(eng.model.jnt_dofadr[eng.model.body_jntadr[b]])
    truth = _truth(world)
    for speed in (0.3, 1.0, 3.0):                       # m/s across the image over a 15 ms exposure
        eng.data.qvel[dof:dof + 3] = [0.0, speed, 0.0]
        frame, obs, _ = _see(world)
        assert frame.blur_pixels > 0
        assert "object_juice_bottle" in obs             # the still object is found regardless
        if "object_cracker_box" in obs:
            dp, dr = _error(obs["object_cracker_box"].T_base, truth["object_cracker_box"])
            # blur smears the tag along the motion: the pose is that of the exposure's middle
            assert dp <= POS_MM + 1000 * speed * world["cfg"].camera.exposure / 2 + 1 and dr <= 3 * ROT_DEG
    eng.data.qvel[:] = 0


def test_the_tracker_tells_hidden_by_the_arm_from_gone(world):
    """Hovering right above an object the gripper hides its tag: the tracker keeps serving its
    last pose (hidden_by_arm); an object taken away while nothing hides it is not served."""
    cfg, eng = world["cfg"], world["engine"]
    _place(world, [("tea_box", 0.62, 0.00, 0.0), ("soap_box", 0.78, 0.28, 0.4)])
    tracker = ObjectTracker(hold_hidden=5.0)
    occ = ArmOccluder(world["model"])
    far = np.array([0.35, -0.15, 0.17, 0.0, 1.0, 0.0, 0.0])
    _f, obs, _ = _see(world, 0.0)
    tracker.update(0.0, obs, world["model"], world["T_base_cam"], far, occ)
    assert {"object_tea_box", "object_soap_box"} <= set(tracker.served())
    # the gripper hovers 0.15 m above the tea box's grasp point: the camera sees the hand, not the tag
    hover = np.array([0.62, 0.00, cfg.world.table_z + 0.035 + 0.15, 0.0, 1.0, 0.0, 0.0])
    assert occ.hides(obs["object_tea_box"].T_base[:3, 3], hover, world["T_base_cam"])
    assert not occ.hides(obs["object_soap_box"].T_base[:3, 3], hover, world["T_base_cam"])
    # (the render has no arm at that pose: the hidden tag is simulated by leaving it out)
    seen = {k: v for k, v in obs.items() if k != "object_tea_box"}
    tracker.update(1.0, seen, world["model"], world["T_base_cam"], hover, occ)
    assert tracker.tracks["object_tea_box"].state == TrackState.HIDDEN
    assert "object_tea_box" in tracker.served()
    tracker.update(7.0, seen, world["model"], world["T_base_cam"], hover, occ)    # hidden longer than hold_hidden
    assert "object_tea_box" not in tracker.served()
    assert "last seen 7.0 s ago" in tracker.reason("object_tea_box")
    # gone while nothing hid it, then the arm comes over its place: still not served
    tracker.update(7.2, {}, world["model"], world["T_base_cam"], far, occ)
    assert tracker.tracks["object_tea_box"].state == TrackState.NOT_SEEN
    tracker.update(7.4, {}, world["model"], world["T_base_cam"], hover, occ)
    assert tracker.tracks["object_tea_box"].state == TrackState.NOT_SEEN
    tracker.update(7.6, seen, world["model"], world["T_base_cam"], far, occ)
    # the soap box taken away with the arm elsewhere: not served, and said why
    eng.park("soap_box")
    mujoco.mj_forward(eng.model, eng.data)
    _f, obs2, _ = _see(world, 8.0)
    tracker.update(8.0, obs2, world["model"], world["T_base_cam"], far, occ)
    assert "object_soap_box" not in tracker.served()
    assert tracker.tracks["object_soap_box"].state == TrackState.NOT_SEEN
    assert "not seen where it was" in tracker.reason("object_soap_box")


def test_the_benchmark_command_measures_what_it_says(tmp_path):
    from smach_recovery.cli import main as cli_main

    out = tmp_path / "vision_eval"
    assert cli_main(["evaluate", "vision", "--scenes", "3", "--seed", "4", "--out", str(out)]) == 0
    import json
    m = json.loads((out / "metrics.json").read_text())
    assert m["scenes"] == 3 and m["objects_reported"] >= 3 * 3
    assert m["false_detections"]["ids"] == 0 and m["false_detections"]["objects"] == 0
    assert m["unoccluded_detection_rate"] >= 0.9
    assert m["pose_error"]["box_markers"]["position_mm"]["n"] == 3
    rows = (out / "errors.csv").read_text().splitlines()
    assert rows[0].startswith("scene,frame,where") and len(rows) == 1 + m["objects_reported"]
    assert cli_main(["evaluate", "vision", "--scenes", "0", "--out", str(out)]) == 2


def test_the_pipeline_serves_a_rendered_frame_as_the_goal_node_does(world):
    from smach_recovery.vision.pipeline import VisionPipeline

    _place(world, SCENES[1])
    pipe = VisionPipeline(world["table"], supports=support_planes(world["cfg"]))
    assert pipe.set_camera_info(world["camera"].camera_info().to_dict()) is None
    frame = world["camera"].render(world["camera"].snapshot(world["engine"], stamp=1.0))
    img = frame.image
    res = pipe.process(1.0, img.tobytes(), "rgb8", img.shape[1], img.shape[0], 3 * img.shape[1], world["T_base_cam"])
    truth = _truth(world)
    assert res.skipped is None and set(res.served) == set(truth)
    for name, pose in res.served.items():
        dp, dr = _error(pose_to_matrix(pose), truth[name])
        assert dp <= POS_MM and dr <= ROT_DEG, (name, dp, dr)
    assert pipe.stats()["frames"] == 1 and pipe.stats()["skipped"] == {}

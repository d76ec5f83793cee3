"""The mock hand camera (sim/mj_camera.py) and the AprilTag 36h11 tags on the objects
(sim/apriltag_bitmaps.py, sim/mj_scene.py ``tag_layout``): the bitmaps are the detector's codes,
a rendered bin is detected with the right ids and poses, the image effects leave a close tag
readable, the camera thread renders while the physics runs (and does not change it), and a bad
camera config is refused naming its key.

Needs EGL (headless OpenGL: MUJOCO_GL=egl, set here if unset), libapriltag3 and python3-apriltag
(the detector)."""

import math
import os
import threading

if not os.environ.get("MUJOCO_GL") and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"            # before mujoco's first import: headless OpenGL
import cv2
import mujoco
import numpy as np
import pytest
from apriltag import apriltag

from smach_recovery.errors import ConfigError
from smach_recovery.sim import SimConfig, Simulator
from smach_recovery.sim import apriltag_bitmaps
from smach_recovery.sim.apriltag_bitmaps import AprilTagLibraryError, tag_bitmap
from smach_recovery.sim.config import TAG_FACES
from smach_recovery.sim.mj_camera import (APRILTAG_PIXEL_OFFSET, CameraThread, HandCamera, camera_rng,
                                          tag_object_points)
from smach_recovery.sim.mj_engine import MjEngine
from smach_recovery.sim.mj_scene import BOX_MARKER_GAP, BOX_MARKER_OBJECT, COWORKER_HAND, build_mjcf, tag_geom_name, tag_layout

DOWN = (0.0, math.sqrt(0.5), -math.sqrt(0.5), 0.0)          # optical frame looking straight down
_DETECTOR = None


def detect(image):
    """{id: (4, 2) corners (OpenCV pixel convention, tag_object_points order)} of an RGB image."""
    global _DETECTOR
    if _DETECTOR is None:
        _DETECTOR = apriltag("tag36h11")
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
    out = {}
    for d in _DETECTOR.detect(gray):
        assert d["id"] not in out, f"tag {d['id']} detected twice"
        out[d["id"]] = np.asarray(d["lb-rb-rt-lt"])[[3, 2, 1, 0]] - APRILTAG_PIXEL_OFFSET
    return out


def wrong_ids(found, frame, tolerance=2.0):
    """Detections that are no tag of the scene or not where that tag is (false ids)."""
    return sorted(i for i, c in found.items()
                  if i not in frame.tags or not np.isfinite(frame.tags[i].corners).all()
                  or np.abs(c - frame.tags[i].corners).max() > tolerance)


def pose_error(camera, corners, truth):
    """(mm, deg) between solvePnP on the undistorted corners and the true tag pose."""
    info = camera.camera_info()
    und = cv2.undistortPoints(corners.reshape(-1, 1, 2), info.camera_matrix, info.dist_coeffs).reshape(-1, 2)
    ok, rvec, tvec = cv2.solvePnP(tag_object_points(truth.edge), und, np.eye(3), None,
                                  flags=cv2.SOLVEPNP_IPPE_SQUARE)
    assert ok
    R = cv2.Rodrigues(rvec)[0]
    dp = 1000 * float(np.linalg.norm(tvec.ravel() - truth.pose[:3, 3]))
    dr = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(R.T @ truth.pose[:3, :3]) - 1) / 2))))
    return dp, dr


def _quat(axis, angle):
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


def _qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def place(engine, cfg, items, settle=300):
    """Put objects (name, x, y, yaw, lying) on the table -- ``lying``: on a side (a box on its
    -y face, its +y face up) -- and let them settle."""
    specs = {s.name: s for s in cfg.objects}
    for name, x, y, yaw, lying in items:
        s = specs[name]
        q = _quat((0, 0, 1), yaw)
        h = s.size[2] / 2
        if lying:
            q = _qmul(q, _quat((1, 0, 0), math.pi / 2))
            h = s.size[1] / 2
        engine.place(name, [x, y, cfg.world.table_z + h + 0.001, *q])
    for _ in range(settle):
        mujoco.mj_step(engine.model, engine.data)


def _config(**camera):
    return SimConfig.from_dict({"engine": "mujoco", "camera": dict({"enabled": True}, **camera)})


@pytest.fixture(scope="module")
def world():
    cfg = _config()
    return cfg, MjEngine(cfg), HandCamera(cfg, camera_rng(cfg.seed))


# ----------------------------------------------------------------------------- bitmaps
@pytest.mark.parametrize("tag_id", [0, 1, 6, 13, 64, 311, 586])
def test_the_bitmaps_are_the_detectors_tag36h11_codes(tag_id):
    bm = tag_bitmap(tag_id)
    assert bm.shape == (10, 10) and bm.dtype == np.uint8 and not bm.flags.writeable
    assert (bm[0] == 255).all() and (bm[-1] == 255).all() and (bm[:, 0] == 255).all() and (bm[:, -1] == 255).all()
    assert (bm[1, 1:9] == 0).all() and (bm[8, 1:9] == 0).all() and (bm[1:9, 1] == 0).all() and (bm[1:9, 8] == 0).all()
    img = np.pad(np.kron(bm, np.ones((12, 12), np.uint8)), 30, constant_values=255)
    found = detect(img)
    assert list(found) == [tag_id]
    # upright: the first corner (top-left of the black square) is at the image's top left
    assert np.allclose(found[tag_id][0], [30 + 12 - 0.5, 30 + 12 - 0.5], atol=0.6)
    assert tag_bitmap(tag_id) is bm                                    # cached
    assert apriltag_bitmaps.family_info() == {"ncodes": 587, "total_width": 10, "width_at_border": 8, "nbits": 36}


def test_a_bad_tag_id_or_a_missing_library_is_named(monkeypatch):
    for bad in (-1, 587, 1.5, True):
        with pytest.raises(ValueError, match="0..586"):
            tag_bitmap(bad)
    monkeypatch.setattr(apriltag_bitmaps, "_LIBRARIES", ("libapriltag_missing.so.3",))
    monkeypatch.setattr(apriltag_bitmaps, "_state", {})
    monkeypatch.setattr(apriltag_bitmaps, "_cache", {})
    with pytest.raises(AprilTagLibraryError, match="AprilTag C library is not installed.*libapriltag3"):
        tag_bitmap(1)


# ----------------------------------------------------------------------------- the scene
def test_tags_fit_their_faces_and_follow_the_sizing_rule():
    cfg = SimConfig()
    everything = tag_layout(cfg)
    ids = [t.tag_id for t in everything]
    assert len(ids) == len(set(ids)) == 5 * len(cfg.objects) + 4        # every face of every object, 4 box markers
    markers = [t for t in everything if t.object == BOX_MARKER_OBJECT]
    assert [t.tag_id for t in markers] == list(cfg.camera.box_tag_ids) == [100, 101, 102, 103]
    ix, iy = cfg.world.box.inner_size
    for t in markers:              # on the table, face up, beyond the +x / +y walls by the gap, whole
        assert t.edge == cfg.world.tag_size and t.quat == (1.0, 0.0, 0.0, 0.0)
        assert t.pos[2] == pytest.approx(-cfg.world.box.floor_thickness + 0.0005)
        out = max(t.pos[0] - ix / 2, t.pos[1] - iy / 2) - cfg.world.box.wall_thickness
        assert out == pytest.approx(BOX_MARKER_GAP + t.edge * 10 / 16)
    layout = [t for t in everything if t.object != BOX_MARKER_OBJECT]
    by = {(t.object, t.face): t for t in layout}
    assert [by[("tea_box", f)].tag_id for f in TAG_FACES] == [1, 11, 12, 13, 14]
    m = cfg.camera.tag_margin
    assert by[("cracker_box", "+y")].edge == pytest.approx(0.06)        # 0.08 x 0.19 face: room for the full tag
    assert by[("tea_box", "top")].edge == pytest.approx((0.062 - 2 * m) * 0.8)    # 0.062 wide: shrunk
    r = 0.065 / 2
    assert by[("water_bottle", "+x")].edge == pytest.approx((r - 2 * m) * 0.8)    # a card at most r wide
    specs = {s.name: s for s in cfg.objects}
    for t in layout:                                                   # the printed square fits with its margin
        s = specs[t.object]
        if s.shape == "box":
            ext = {"top": s.size[:2], "+x": (s.size[1], s.size[2]), "-x": (s.size[1], s.size[2])}.get(
                t.face, (s.size[0], s.size[2]))
            assert 1.25 * t.edge + 2 * m <= min(ext) + 1e-9
        assert t.edge <= cfg.world.tag_size
    cfg2 = SimConfig.from_dict({"camera": {"tag_ids": {"tea_box": [200, -1, -1, 201, -1]}}})
    assert [(t.face, t.tag_id) for t in tag_layout(cfg2) if t.object == "tea_box"] == [("top", 200), ("+y", 201)]


def test_the_physics_model_carries_no_tags_and_the_tags_no_contacts_or_mass():
    off, on = SimConfig(engine="mujoco"), _config()
    assert build_mjcf(off) == build_mjcf(on)                # the camera changes nothing the physics sees
    assert "tag_" not in build_mjcf(on) and "hand_camera" not in build_mjcf(on)
    plain = mujoco.MjModel.from_xml_string(build_mjcf(on))
    vis = mujoco.MjModel.from_xml_string(build_mjcf(on, visual=True))
    # the camera's copy has one body more: the co-worker's hand, a mocap body after all the others
    assert (vis.nq, vis.nv, vis.nmocap, vis.nbody) == (plain.nq, plain.nv, plain.nmocap + 1, plain.nbody + 1)
    hand = vis.body(COWORKER_HAND).id
    assert hand == plain.nbody and int(vis.body_mocapid[hand]) == plain.nmocap
    assert all(int(vis.geom_contype[g]) == 0 and int(vis.geom_conaffinity[g]) == 0
               for g in range(vis.ngeom) if int(vis.geom_bodyid[g]) == hand)
    np.testing.assert_array_equal(vis.body_mass[:-1], plain.body_mass)
    np.testing.assert_array_equal(vis.body_inertia[:-1], plain.body_inertia)
    t = vis.geom(tag_geom_name("tea_box", "top"))
    assert (int(t.contype[0]), int(t.conaffinity[0])) == (0, 0)
    # the tags touch nothing: with sleeping off (whose thresholds scale with a body's extent,
    # which the tags enlarge -- why they stay out of the physics model) both models step the
    # same heap of falling objects bit for bit
    models = [mujoco.MjModel.from_xml_string(x.replace('<flag sleep="enable"', '<flag sleep="disable"'))
              for x in (build_mjcf(on), build_mjcf(on, visual=True))]
    rng = np.random.default_rng(5)
    start = MjEngine(on).data
    datas = []
    for m in models:
        d = mujoco.MjData(m)
        d.qpos[:], d.ctrl[:] = start.qpos, start.ctrl
        datas.append(d)
    for i, spec in enumerate(on.objects):
        a = models[0].jnt_qposadr[models[0].body_jntadr[models[0].body(f"obj_{spec.name}").id]]
        q = rng.normal(size=4)
        for d in datas:
            d.qpos[a:a + 7] = [0.62 + 0.06 * (i % 3), 0.08 + 0.06 * (i // 3), -0.1 + 0.1 * i, *(q / np.linalg.norm(q))]
    for _ in range(1200):
        for m, d in zip(models, datas):
            mujoco.mj_step(m, d)
    assert datas[0].ncon > 0
    np.testing.assert_array_equal(datas[0].qpos, datas[1].qpos)
    np.testing.assert_array_equal(datas[0].qvel, datas[1].qvel)


# ----------------------------------------------------------------------------- rendering
def test_camera_info_is_the_pinhole_of_the_configured_fov(world):
    cfg, _, cam = world
    info = cam.camera_info()
    f = 800 / 2 / math.tan(cfg.camera.vertical_fov / 2)
    assert (info.width, info.height, info.distortion_model) == (1280, 800, "plumb_bob")
    assert info.K == pytest.approx((f, 0, 639.5, 0, f, 399.5, 0, 0, 1))
    assert info.P == pytest.approx((f, 0, 639.5, 0, 0, f, 399.5, 0, 0, 0, 1, 0))
    assert info.R == (1, 0, 0, 0, 1, 0, 0, 0, 1) and info.D == tuple(cfg.camera.distortion)
    d = info.to_dict()
    assert set(d) >= {"header", "height", "width", "distortion_model", "D", "K", "R", "P"} and len(d["P"]) == 12


BIN_SCENES = {
    "upright": [("tea_box", 0.57, -0.04, 0.3, False), ("cracker_box", 0.58, 0.12, -0.5, False),
                ("juice_bottle", 0.58, 0.28, 0.0, False), ("water_bottle", 0.77, -0.05, 0.0, False),
                ("soap_box", 0.77, 0.12, 1.0, False), ("spray_bottle", 0.78, 0.28, 0.0, False)],
    # boxes on their sides: their side tags face the camera
    "lying": [("tea_box", 0.58, 0.00, 0.6, True), ("cracker_box", 0.70, 0.20, -0.3, True),
              ("soap_box", 0.80, -0.02, 2.0, True), ("water_bottle", 0.56, 0.30, 0.0, False)],
}


@pytest.mark.parametrize("scene", sorted(BIN_SCENES))
def test_a_static_bin_is_detected_with_the_right_ids_and_poses(world, scene):
    cfg, eng, cam = world
    for s in cfg.objects:
        eng.park(s.name)
    place(eng, cfg, BIN_SCENES[scene])
    frame = cam.render(cam.snapshot(eng))
    assert frame.image.shape == (800, 1280, 3) and frame.image.dtype == np.uint8
    visible = {i for i, t in frame.tags.items() if t.visible}
    expected = {1, 2, 3, 4, 5, 6} if scene == "upright" else {13, 23, 53, 4}
    assert expected <= visible
    found = detect(frame.image)
    assert visible <= set(found), f"missed {sorted(visible - set(found))}"
    assert not wrong_ids(found, frame)
    for i in visible:
        t = frame.tags[i]
        assert np.abs(found[i] - t.corners).max() < 1.0                  # the ground-truth corners
        dp, dr = pose_error(cam, found[i], t)
        assert dp <= 5.0 and dr <= 2.0, f"tag {i} ({t.object} {t.face}, {t.pixels:.0f} px): {dp:.2f} mm {dr:.2f} deg"


def test_a_frame_is_reproducible_and_its_noise_comes_from_the_seed(world):
    cfg, eng, cam = world
    snap = cam.snapshot(eng)
    a, b = cam.render(snap), cam.render(snap)
    np.testing.assert_array_equal(a.image, b.image)                    # same seed, same frame index
    c = cam.render(cam.snapshot(eng))
    assert (c.image != a.image).mean() > 0.3                           # the next frame: new noise and lighting
    other = HandCamera(cfg, camera_rng(cfg.seed + 1)).render(snap)       # another seed: other noise
    assert (other.image != a.image).mean() > 0.3
    errors = []

    def elsewhere():
        try:
            cam.render(snap)
        except RuntimeError as e:
            errors.append(str(e))
    th = threading.Thread(target=elsewhere)
    th.start()
    th.join()
    assert errors and "belongs to another thread" in errors[0]


def test_distortion_noise_and_motion_blur_leave_a_close_tag_readable():
    cfg = _config(distortion=[-0.2, 0.08, 0.002, -0.002, 0.0], noise_std=6.0, gain_std=0.15, offset_std=10.0)
    eng = MjEngine(cfg)
    place(eng, cfg, [("soap_box", 0.70, 0.10, 0.4, False)], settle=50)
    cam = HandCamera(cfg, camera_rng(3))
    top = cfg.world.table_z + 0.055
    # 0.35 m above the box, the tag off-centre (where the distortion bends it); the box slides
    # at 0.2 m/s and the camera drifts: ~7 px of blur over the 15 ms exposure
    cam.set_pose([0.76, 0.0, top + 0.35, *DOWN], twist=[0.0, 0.05, 0.0, 0.0, 0.0, 0.1])
    a = eng.obj_dadr["soap_box"]
    eng.data.qvel[a:a + 3] = [0.2, 0.0, 0.0]
    frame = cam.render(cam.snapshot(eng))
    eng.data.qvel[a:a + 3] = 0.0
    assert frame.blur_pixels > 4.0
    t = frame.tags[5]
    assert t.visible and t.pixels > 100
    found = detect(frame.image)
    assert 5 in found and not wrong_ids(found, frame)
    dp, dr = pose_error(cam, found[5], t)
    assert dp < 5.0 and dr < 3.0                       # blurred along the motion: not the static tolerance
    # at rest, without the effects' randomness, the same view is sharp
    cam.set_pose([0.76, 0.0, top + 0.35, *DOWN])
    still = cam.render(cam.snapshot(eng))
    assert still.blur_pixels == 0.0
    dp, dr = pose_error(cam, detect(still.image)[5], still.tags[5])
    assert dp < 2.0 and dr < 2.0


def test_the_camera_thread_renders_while_advance_runs_and_leaves_the_physics_alone():
    def run(with_camera):
        cfg = SimConfig.from_dict({"engine": "mujoco", "seed": 4, "camera": {"enabled": with_camera},
                                   "coworker": {"first_delay": [0.1, 0.2], "delay": [0.2, 0.4]}})
        sim = Simulator(cfg)
        lock = threading.Lock()                        # the physics thread's, around advance
        thread = CameraThread(HandCamera(cfg, camera_rng(cfg.seed)), lock=lock) if with_camera else None
        offered = []
        if thread:
            thread.start()
        try:
            for _ in range(30):                        # 1.5 s in 50 ms chunks (the batch interface's size)
                with lock:
                    sim.advance(0.05)
                if thread and thread.offer(sim):
                    offered.append(sim.time)
            frame = thread.wait_frame(after=-1, timeout=30) if thread else None
            if thread:
                while thread.frames + thread.dropped < len(offered):
                    thread.wait_frame(after=thread.latest().index, timeout=30)
        finally:
            if thread:
                thread.stop()
        return sim, thread, offered, frame

    sim, thread, offered, frame = run(True)
    plain, _, _, _ = run(False)
    np.testing.assert_array_equal(sim.engine.data.qpos, plain.engine.data.qpos)
    # the 5 Hz grid (0, 0.2, .. 1.4 s): a snapshot after the first advance that reaches each
    assert offered == pytest.approx([0.05, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4])
    assert thread.frames >= 2 and thread.frames + thread.dropped == len(offered)
    last = thread.latest()
    assert last.stamp == pytest.approx(offered[-1]) and last.image.shape == (800, 1280, 3)
    assert any(t.in_image for t in last.tags.values())
    assert frame.render_time > 0


# ----------------------------------------------------------------------------- config errors
@pytest.mark.parametrize("camera, key", [
    ({"vertical_fov": -0.5}, "camera.vertical_fov"),
    ({"width": 0}, "camera.width"),
    ({"pose": [0.6, 0.0, 0.8, 1.0, 1.0, 0.0, 0.0]}, "camera.pose"),
    ({"distortion": [0.1, 0.0, 0.0]}, "camera.distortion"),
    ({"tag_ids": {"tea_box": [1, 11, 12, 13, 900]}}, r"camera.tag_ids.tea_box\[4\]"),
    ({"tag_ids": {"teabox": [1, 11, 12, 13, 14]}}, "camera.tag_ids: unknown object"),
    ({"tag_ids": {"tea_box": [2, 11, 12, 13, 14]}}, "tag id 2 is already on tea_box top"),
    ({"tag_ids": {"tea_box": [1, 11, 12]}}, "camera.tag_ids.tea_box: expected a list of 5"),
    ({"exposure": -0.01}, "camera.exposure"),
    ({"focal": 500}, r"camera: unknown key\(s\) \['focal'\]"),
])
def test_a_bad_camera_config_is_refused_naming_the_key(camera, key):
    with pytest.raises(ConfigError, match=key):
        SimConfig.from_dict({"camera": camera})


def test_the_default_side_ids_must_be_tag36h11_ids_and_a_folding_distortion_is_refused():
    objects = [dict(name="big_id", tag_id=70, shape="box", size=[0.05, 0.05, 0.1], mass=0.1)]
    with pytest.raises(ConfigError, match=r"camera.tag_ids \(the default for big_id \+x.*701 is not a tag36h11 id"):
        SimConfig.from_dict({"objects": objects})
    SimConfig.from_dict({"objects": objects, "camera": {"tag_ids": {"big_id": [70, 71, 72, 73, 74]}}})
    cfg = _config(distortion=[-1.5, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ConfigError, match="camera.distortion"):
        HandCamera(cfg, camera_rng(0))


def test_a_box_marker_id_used_twice_is_refused():
    with pytest.raises(ConfigError, match=r"box_tag_ids\[0\]: tag id 1 is already on tea_box top"):
        SimConfig.from_dict({"camera": {"box_tag_ids": [1, 101, 102, 103]}})
    with pytest.raises(ConfigError, match="4 tag ids"):
        SimConfig.from_dict({"camera": {"box_tag_ids": [100, 101]}})
    cfg = SimConfig.from_dict({"camera": {"box_tag_ids": [-1, 101, -1, 103]}})
    assert [t.tag_id for t in tag_layout(cfg) if t.object == BOX_MARKER_OBJECT] == [101, 103]


def test_the_coworkers_hand_is_seen_putting_objects_down_and_pushing():
    """The hand that places an object stays over it for a moment (hiding its tag), then leaves;
    a push brings it to the arm; without an event it is out of the scene."""
    cfg = _config()
    sim = Simulator(cfg)
    cam = HandCamera(cfg, camera_rng(1))
    assert sim.coworker_hand() is None
    seen = None
    for _ in range(200):
        sim.advance(0.05)
        if sim.coworker_hand() is not None:
            seen = sim.time
            break
    assert seen is not None, "the co-worker placed nothing in 10 s"
    placed = sim.coworker.placed[-1]
    frame = cam.render(cam.snapshot(sim))
    tag = cfg.camera.face_ids(next(o for o in cfg.objects if o.name == placed))[0]
    assert frame.tags[tag].occluded, "the hand putting the object down hides its top tag"
    sim.advance(sim.HAND_LINGER + 0.1)
    assert sim.coworker_hand() is None
    frame = cam.render(cam.snapshot(sim))
    assert not frame.tags[tag].occluded
    sim.inject("HC", link="tool", force=[0.0, 8.0, 0.0], duration=0.3)
    sim.advance(0.1)
    hand = sim.coworker_hand()
    assert hand is not None and np.linalg.norm(hand - sim.endpoint_pose()[:3]) < 0.2

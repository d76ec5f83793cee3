"""The vision library's inputs (vision/camera_model.py, vision/tags.py) and the pipeline's
handling of bad ones: a malformed image, a wrong encoding, a CameraInfo with a zero focal length
or a tag id not in the table is skipped with its reason and counted -- never raised out of the
pipeline."""

import numpy as np
import pytest

from smach_recovery.errors import ConfigError
from smach_recovery.sim import SimConfig
from smach_recovery.vision import CameraModel, TagTable, VisionInputError, image_to_gray
from smach_recovery.vision.detector import Detection
from smach_recovery.vision.pipeline import VisionPipeline
from smach_recovery.vision.tags import TagSpec

INFO = {"header": {"frame_id": "left_hand_camera"}, "width": 64, "height": 48, "distortion_model": "plumb_bob",
        "D": [0.0] * 5, "K": [50.0, 0, 31.5, 0, 50.0, 23.5, 0, 0, 1]}


def _info(**kw):
    d = dict(INFO)
    d.update(kw)
    return d


def test_camera_info_is_read_and_a_bad_one_is_named():
    cam = CameraModel.from_camera_info(INFO)
    assert cam.width == 64 and cam.height == 48 and cam.frame_id == "left_hand_camera"
    assert cam.K[0, 0] == 50.0 and cam.D.shape == (5,)
    cases = [(_info(K=[0.0, 0, 31.5, 0, 0.0, 23.5, 0, 0, 1]), "focal length <= 0"),
             (_info(K=[50.0, 0, 310, 0, 50.0, 23.5, 0, 0, 1]), "outside"),
             (_info(K=[1, 2, 3]), "9 values"),
             (_info(D=[0.1, 0.2]), "D has 2 values"),
             (_info(distortion_model="fisheye_x"), "distortion_model"),
             (_info(width=0), "not a real image size"),
             (_info(K=[float("nan")] * 9), "non-finite")]
    for info, match in cases:
        with pytest.raises(VisionInputError, match=match) as e:
            CameraModel.from_camera_info(info)
        assert e.value.reason == "bad_camera_info"


def test_images_become_grey_and_bad_ones_are_named():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    g1 = image_to_gray(rgb.tobytes(), "rgb8", 64, 48)
    g2 = image_to_gray(rgb[:, :, ::-1].copy().tobytes(), "bgr8", 64, 48)
    assert g1.shape == (48, 64) and g1.dtype == np.uint8 and np.array_equal(g1, g2)
    mono = rng.integers(0, 256, (48, 64), dtype=np.uint8)
    padded = np.zeros((48, 70), np.uint8)
    padded[:, :64] = mono
    assert np.array_equal(image_to_gray(padded.tobytes(), "mono8", 64, 48, step=70), mono)
    cam = CameraModel.from_camera_info(INFO)
    for args, reason in [((rgb.tobytes(), "yuv422", 64, 48), "encoding"),
                         ((rgb.tobytes()[:1000], "rgb8", 64, 48), "short_data"),
                         ((rgb.tobytes(), "rgb8", 64, 48, 100), "size"),
                         ((rgb.tobytes(), "rgb8", 0, 48), "size")]:
        with pytest.raises(VisionInputError) as e:
            image_to_gray(*args)
        assert e.value.reason == reason
    with pytest.raises(VisionInputError, match="CameraInfo is for 64x48") as e:
        image_to_gray(np.zeros(32 * 24 * 3, np.uint8).tobytes(), "rgb8", 32, 24, camera=cam)


def test_the_tag_table_of_the_mock_world_has_every_object_and_the_box_markers():
    cfg = SimConfig()
    table = TagTable.from_sim_config(cfg)
    frames = table.frames()
    assert frames == sorted(["object_" + o.name for o in cfg.objects] + ["packaging_box"])
    box = table.tags_of("packaging_box")
    assert [t.tag_id for t in box] == [100, 101, 102, 103]
    assert all(abs(t.edge - cfg.world.tag_size) < 1e-12 for t in box)
    tea = table.get(1)
    assert tea.frame == "object_tea_box" and tea.face == "top"
    # the top tag's corners lie on the top face, centred
    c = tea.corners()
    assert np.allclose(c[:, 2], 0.070 / 2 + 0.0005) and np.allclose(c.mean(axis=0)[:2], 0.0)
    again = TagTable.from_dict(table.to_dict())
    assert [(s.tag_id, s.frame, s.face) for s in again] == [(s.tag_id, s.frame, s.face) for s in table]
    assert all(np.allclose(a.corners(), b.corners(), atol=1e-8) for a, b in zip(again, table))


def test_a_bad_tag_table_is_refused_naming_the_entry():
    with pytest.raises(ConfigError, match="tag id 3 is on both"):
        TagTable([TagSpec(3, "a", "top", 0.05, (0, 0, 0, 1, 0, 0, 0)), TagSpec(3, "b", "top", 0.05, (0, 0, 0, 1, 0, 0, 0))])
    with pytest.raises(ConfigError, match=r"tags\[0\]: missing \['edge'\]"):
        TagTable.from_dict({"tags": [{"id": 1, "frame": "x", "pose": [0, 0, 0, 1, 0, 0, 0]}]})
    with pytest.raises(ConfigError, match="non-zero quaternion"):
        TagTable.from_dict({"tags": [{"id": 1, "frame": "x", "edge": 0.05, "pose": [0, 0, 0, 0, 0, 0, 0]}]})
    with pytest.raises(ConfigError, match="edge"):
        TagTable.from_dict({"tags": [{"id": 1, "frame": "x", "edge": -1, "pose": [0, 0, 0, 1, 0, 0, 0]}]})
    with pytest.raises(ConfigError, match="'tags' list"):
        TagTable.from_dict({"tag": []})


class _FakeDetector:
    """Returns what it is given (the pipeline's bookkeeping without a rendered image)."""
    rejected_weak = 0

    def __init__(self, detections):
        self.detections = detections

    def detect(self, gray):
        return list(self.detections)


def test_the_pipeline_skips_and_counts_bad_input_and_warns_once_per_reason():
    warnings = []
    table = TagTable.from_sim_config(SimConfig())
    unknown = Detection(499, np.array([[10.0, 10], [20, 10], [20, 20], [10, 20]]), 0, 80.0)
    from smach_recovery.vision.tags import support_planes
    pipe = VisionPipeline(table, detector=_FakeDetector([unknown]), warn=warnings.append,
                          supports=support_planes(SimConfig()))
    img = np.zeros((48, 64, 3), np.uint8).tobytes()
    T = np.eye(4)
    T[2, 3] = 1.0
    res = pipe.process(1.0, img, "rgb8", 64, 48, 192, T)
    assert res.skipped == "no_camera_info" and not res.served
    assert pipe.set_camera_info(_info(K=[0.0] * 9)) == "bad_camera_info"
    assert pipe.set_camera_info(INFO) is None
    assert pipe.set_camera_info(_info(K=[0.0] * 9)) == "bad_camera_info"
    assert pipe.camera is not None and pipe.camera.K[0, 0] == 50.0          # the good one is kept
    assert pipe.process(1.0, img, "rgb8", 64, 48, 192, None).skipped == "no_camera_pose"
    assert pipe.process(1.1, img, "yuv422", 64, 48, 192, T).skipped == "encoding"
    assert pipe.process(1.2, img[:10], "rgb8", 64, 48, 192, T).skipped == "short_data"
    assert pipe.process(float("nan"), img, "rgb8", 64, 48, 192, T).skipped == "bad_stamp"
    for k in range(3):
        res = pipe.process(2.0 + k, img, "rgb8", 64, 48, 192, T)
        assert res.skipped is None and res.served == {}
    assert pipe.process(1.5, img, "rgb8", 64, 48, 192, T).skipped == "out_of_order"
    st = pipe.stats()
    assert st["frames"] == 3 and st["unknown_ids"] == {"499": 3}
    assert st["skipped"] == {"no_camera_info": 1, "bad_camera_info": 2, "no_camera_pose": 1, "encoding": 1,
                             "short_data": 1, "bad_stamp": 1, "out_of_order": 1}
    assert sum("499" in w for w in warnings) == 1 and sum("bad_camera_info" not in w and "focal" in w
                                                         for w in warnings) == 1


def test_support_planes_pick_the_box_floor_inside_the_box_and_the_table_elsewhere():
    from smach_recovery.vision.pose import support_under
    from smach_recovery.vision.tags import support_planes

    cfg = SimConfig()
    sup = support_planes(cfg)
    tz, ft = cfg.world.table_z, cfg.world.box.floor_thickness
    bx, by = cfg.world.box.position
    assert support_under(sup, (bx + 0.1, by - 0.1)) == tz + ft
    assert support_under(sup, (0.7, 0.2)) == tz                       # the bin: the table
    assert support_under(((0.5, [(0, 0), (1, 0), (1, 1), (0, 1)]),), (2.0, 2.0)) is None
    table = TagTable.from_sim_config(cfg)
    assert np.allclose(table.half_extent("object_tea_box"), np.array([0.075, 0.062, 0.070]) / 2)
    assert table.half_extent("packaging_box") is None
    assert TagTable.from_dict(table.to_dict()).sizes == table.sizes
    with pytest.raises(ConfigError, match="size of x"):
        TagTable.from_dict({"tags": [{"id": 1, "frame": "x", "edge": 0.05, "pose": [0, 0, 0, 1, 0, 0, 0]}],
                            "sizes": {"x": [0.1, -1, 0.1]}})

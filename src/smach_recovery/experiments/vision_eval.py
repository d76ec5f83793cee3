"""The AprilTag goal chain against the mock world's ground truth (issue 15 item 4).

``evaluate vision --scenes N --seed S --out DIR`` renders ``N`` seeded random scenes with the
mock hand camera (``sim/mj_camera.py``: the MuJoCo scene, distortion, lighting, noise) and runs
the goal node's chain on each image (:class:`~smach_recovery.vision.pipeline.VisionPipeline`'s
parts: detector, object poses, no tracking -- one frame, the hardest case):

* **scenes** -- 3-6 objects at random non-overlapping spots and yaws in the collection bin
  (boxes lying on a side with probability 0.3), 0-2 more standing in the packaging box's slots
  (the box distance), and with probability 0.5 one *occluder*: an object held in the air above
  another one at a random offset, covering part of its tag;
* **pose error** of every reported object against the simulator's true pose, split by where it
  is (bin / in the box / the box itself, from its markers) -- position (mm, of the object's
  centre) and rotation (deg);
* **detection rate** of the tags the camera can see (in the image, facing the camera within 60
  deg, >= 20 px) by the share of the printed tag (black square and white border) covered by
  something else (rays from the camera to a 7 x 7 grid over it; 0 %: unoccluded);
* **false detections**: decoded ids not in the scene or away from where that tag is (centre off
  by > 5 px or a third of the tag), and objects reported more than 2 cm / 5 deg from where they
  are; the detected corners' error against the true ones (px) beside;
* **time** per frame (grey conversion, detection, poses) on this machine, and the CPU share
  that is at the camera's frame rate.

Writes ``DIR/metrics.json`` (and ``DIR/errors.csv``, one row per reported object).
"""

import math
import os
import time

import numpy as np

from ..geometry import pose_to_matrix, rotation_angle
from ..sim.mj_scene import BOX_MARKER_OBJECT, object_body_name
from ..io import atomic_write_text, write_json

__all__ = ["evaluate_vision", "TARGETS"]

#: the issue's targets
TARGETS = {"position_mm": 5.0, "rotation_deg": 2.0, "unoccluded_detection_rate": 0.99, "false_detections": 0}
_OCCLUSION_BINS = [(0.0, 0.0), (0.0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 1.0)]
_GRID = 7


def _quat_z(yaw):
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def _lying(q):
    """``q`` then a quarter turn about x (a box on its -y face: its +y face up)."""
    c = math.sqrt(0.5)
    w0, x0, y0, z0 = q
    return np.array([c * w0 - c * x0, c * x0 + c * w0, c * y0 + c * z0, c * z0 - c * y0])


def bin_spot(rng, world, spots, gap=0.12, tries=500):
    """A random (x, y) in the bin ``gap`` m from every spot in ``spots`` (appended to it; the
    last draw if none is free)."""
    for _ in range(tries):
        x = rng.uniform(world.bin_min[0] + 0.05, world.bin_max[0] - 0.05)
        y = rng.uniform(world.bin_min[1] + 0.05, world.bin_max[1] - 0.05)
        if all(math.hypot(x - a, y - b) > gap for a, b in spots):
            break
    spots.append((x, y))
    return x, y


def random_scene(engine, cfg, rng):
    """Park everything, place a random scene; returns {name: 'bin' | 'box' | 'held'} and the
    occluder (name or None; 'held': in the air, as the gripper would hold it)."""
    import mujoco

    w = cfg.world
    for s in cfg.objects:
        engine.park(s.name)
    order = rng.permutation(len(cfg.objects))
    n_bin = int(rng.integers(3, len(cfg.objects) + 1))
    n_box = int(min(rng.integers(0, 3), len(cfg.objects) - n_bin))
    where, spots = {}, []
    for i in order[:n_bin]:
        s = cfg.objects[i]
        x, y = bin_spot(rng, w, spots)
        q, h = _quat_z(rng.uniform(-math.pi, math.pi)), s.size[2] / 2
        if s.shape == "box" and rng.uniform() < 0.3:
            q, h = _lying(q), s.size[1] / 2
        engine.place(s.name, [x, y, w.table_z + h + 0.001, *q])
        where[s.name] = "bin"
    bx, by = w.box.position
    slots = rng.permutation(len(w.box.slots))
    for k, i in enumerate(order[n_bin:n_bin + n_box]):
        s = cfg.objects[i]
        sx, sy, _ = w.box.slots[int(slots[k])]
        engine.place(s.name, [bx + sx, by + sy, w.table_z + w.box.floor_thickness + s.size[2] / 2 + 0.001,
                              *_quat_z(rng.uniform(-0.3, 0.3))])
        where[s.name] = "box"
    for _ in range(300):
        mujoco.mj_step(engine.model, engine.data)
    occluder = None
    rest = [cfg.objects[i] for i in order[n_bin + n_box:]]
    if rest and rng.uniform() < 0.5:
        target = cfg.objects[int(order[int(rng.integers(0, n_bin))])]
        occ = rest[0]
        b = engine.model.body(object_body_name(target.name)).id
        top = engine.data.xpos[b].copy()
        top[2] += 0.5 * max(target.size) + 0.5 * occ.size[2] + 0.04
        off = rng.uniform(-0.06, 0.06, size=2)
        engine.place(occ.name, [top[0] + off[0], top[1] + off[1], top[2], *_quat_z(rng.uniform(-math.pi, math.pi))])
        mujoco.mj_forward(engine.model, engine.data)
        occluder = occ.name
        where[occ.name] = "held"
    return where, occluder


def covered_share(camera, tag, p_cam):
    """Share of a printed tag (the black square and its white border: 10/8 of the edge) that
    something else hides from the camera (7 x 7 rays)."""
    import mujoco

    m, d = camera.model, camera._data
    g = camera.tag_geom[tag.tag_id]
    R = d.geom_xmat[g].reshape(3, 3)
    centre = d.geom_xpos[g] + R[:, 2] * m.geom_size[g, 2]
    u = (np.arange(_GRID) + 0.5) / _GRID - 0.5
    hidden = 0
    geomid = np.zeros(1, np.int32)
    for a in u:
        for b in u:
            p = centre + 1.25 * tag.edge * (a * R[:, 0] + b * R[:, 1])
            vec = p - p_cam
            L = float(np.linalg.norm(vec))
            hit = mujoco.mj_ray(m, d, p_cam, vec / L, None, 1, -1, geomid)
            if hit >= 0 and int(geomid[0]) != g and hit < L - 1e-4:
                hidden += 1
    return hidden / float(_GRID * _GRID)


def _truth_poses(engine, cfg, where):
    out = {}
    for name in where:
        b = engine.model.body(object_body_name(name)).id
        out["object_" + name] = pose_to_matrix(np.r_[engine.data.xpos[b], engine.data.xquat[b]])
    bx, by = cfg.world.box.position
    yaw = float(cfg.world.box.yaw)
    out["packaging_box"] = pose_to_matrix(np.r_[bx, by, cfg.world.table_z + cfg.world.box.floor_thickness,
                                                _quat_z(yaw)])
    return out


def _errors(T, truth):
    return (1000.0 * float(np.linalg.norm(T[:3, 3] - truth[:3, 3])),
            math.degrees(rotation_angle(truth[:3, :3], T[:3, :3])))


def _occlusion_bin(share):
    """The :data:`_OCCLUSION_BINS` entry of a covered share (0: its own bin)."""
    if share == 0.0:
        return _OCCLUSION_BINS[0]
    return next(b for b in _OCCLUSION_BINS[1:] if b[0] < share <= b[1])


def _summary(values):
    if not values:
        return None
    v = np.asarray(values, dtype=float)
    return {"n": int(v.size), "median": round(float(np.median(v)), 3), "p95": round(float(np.percentile(v, 95)), 3),
            "max": round(float(v.max()), 3)}


def evaluate_vision(out_dir, seed=0, scenes=100, log=print):
    """Run the benchmark; returns the metrics dict (also written to ``out_dir/metrics.json``)."""
    import cv2

    from ..sim import SimConfig
    from ..sim.mj_camera import MAX_VIEW_ANGLE, MIN_TAG_PIXELS, HandCamera, camera_rng
    from ..sim.mj_engine import MjEngine
    from ..vision import CameraModel, TagDetector, TagTable, estimate_objects, image_to_gray
    from ..vision.tags import support_planes

    os.makedirs(out_dir, exist_ok=True)
    cfg = SimConfig.from_dict({"engine": "mujoco", "seed": int(seed), "camera": {"enabled": True}})
    eng = MjEngine(cfg)
    cam = HandCamera(cfg, camera_rng(seed))
    model = CameraModel.from_camera_info(cam.camera_info().to_dict())
    table = TagTable.from_sim_config(cfg)
    det = TagDetector()
    T_base_cam = pose_to_matrix(np.array(cfg.camera.pose))
    p_cam = np.array(cfg.camera.pose[:3])
    supports = support_planes(cfg)                     # as the goal node has them
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(0x715,)))
    rows, times, cpu, corner_err = [], [], [], []
    per_bin = {b: [0, 0] for b in _OCCLUSION_BINS}
    false_ids, false_objects, missed_unoccluded = [], [], []
    visible_objects = 0
    found_objects = 0
    t_start = time.monotonic()
    for k in range(int(scenes)):
        where, occluder = random_scene(eng, cfg, rng)
        frame = cam.render(cam.snapshot(eng, stamp=0.2 * k))
        truth = _truth_poses(eng, cfg, where)
        w0, c0 = time.perf_counter(), time.thread_time()
        gray = image_to_gray(frame.image, "rgb8", frame.image.shape[1], frame.image.shape[0], camera=model)
        dets = det.detect(gray)
        obs, _stats = estimate_objects(dets, model, table, T_base_cam, supports=supports)
        times.append(time.perf_counter() - w0)
        cpu.append(time.thread_time() - c0)
        in_scene = {t.tag_id for t in frame.tags.values()
                    if t.object == BOX_MARKER_OBJECT or t.object in where}
        for d in dets:
            t = frame.tags.get(d.tag_id)
            # a false detection: an id not in view, or a decode away from where that tag is (its
            # centre off by more than 5 px or a third of its size); a true tag's corners a few px
            # off at a grazing angle are imprecision, reported as corner_error_px
            if d.tag_id not in in_scene or t is None or not np.isfinite(t.corners).all() \
                    or float(np.linalg.norm(d.center - t.corners.mean(axis=0))) > max(5.0, t.pixels / 3):
                false_ids.append({"scene": k, "tag": d.tag_id})
            else:
                corner_err.append(float(np.abs(d.corners - t.corners).max()))
        found = {d.tag_id for d in dets}
        seen_frames = set()
        for t in frame.tags.values():
            # one the camera can see (in the image, facing it, big enough) whatever covers it
            if not (t.in_image and t.view_angle <= MAX_VIEW_ANGLE and t.pixels >= MIN_TAG_PIXELS):
                continue
            if t.object != BOX_MARKER_OBJECT and t.object not in where:
                continue
            share = covered_share(cam, t, p_cam)
            counts = per_bin[_occlusion_bin(share)]
            counts[0] += 1
            counts[1] += int(t.tag_id in found)
            if share == 0.0:
                seen_frames.add(table.get(t.tag_id).frame)
                if t.tag_id not in found:
                    missed_unoccluded.append({"scene": k, "tag": t.tag_id, "pixels": round(t.pixels, 1),
                                              "view_angle_deg": round(math.degrees(t.view_angle), 1)})
        visible_objects += len(seen_frames)
        found_objects += len(seen_frames & set(obs))
        for name, o in obs.items():
            if name not in truth:
                false_objects.append({"scene": k, "frame": name, "why": "not in the scene"})
                continue
            dp, dr = _errors(o.T_base, truth[name])
            loc = "box_markers" if name == "packaging_box" else where[name[len("object_"):]]
            rows.append({"scene": k, "frame": name, "where": loc, "tags": len(o.tag_ids), "pixels": round(o.pixels, 1),
                         "position_mm": round(dp, 3), "rotation_deg": round(dr, 3), "error_px": round(o.error_px, 3)})
            if dp > 20.0 or dr > 5.0:
                false_objects.append({"scene": k, "frame": name, "why": f"{dp:.1f} mm, {dr:.1f} deg off"})
        if (k + 1) % 20 == 0 or k + 1 == scenes:
            log(f"vision: {k + 1}/{scenes} scenes ({time.monotonic() - t_start:.0f} s)")
    places = ("bin", "box", "box_markers", "held")
    pos = {w: [r["position_mm"] for r in rows if r["where"] == w] for w in places}
    rot = {w: [r["rotation_deg"] for r in rows if r["where"] == w] for w in places}
    within = [r for r in rows if r["position_mm"] <= TARGETS["position_mm"] and r["rotation_deg"] <= TARGETS["rotation_deg"]]
    rate = {f"{int(100 * lo)}-{int(100 * hi)} %" if hi > 0 else "0 %": {"tags": n, "detected": d,
                                                                      "rate": round(d / n, 4) if n else None}
            for (lo, hi), (n, d) in per_bin.items()}
    unocc = per_bin[(0.0, 0.0)]
    fps = float(cfg.camera.rate)
    m = {"what": "the AprilTag goal chain on rendered mock hand-camera frames (mock world, MuJoCo), one frame "
                 "per scene, no tracking",
         "seed": int(seed), "scenes": int(scenes), "camera": {"width": model.width, "height": model.height,
                                                             "fx": round(float(model.K[0, 0]), 2), "rate_hz": fps},
         "targets": TARGETS,
         "pose_error": {w: {"position_mm": _summary(pos[w]), "rotation_deg": _summary(rot[w])} for w in pos},
         "objects_reported": len(rows),
         "within_targets": {"n": len(within), "of": len(rows), "share": round(len(within) / max(len(rows), 1), 4)},
         "unoccluded_objects_found": {"found": found_objects, "of": visible_objects,
                                      "rate": round(found_objects / max(visible_objects, 1), 4)},
         "detection_rate_by_occlusion": rate,
         "unoccluded_detection_rate": round(unocc[1] / unocc[0], 4) if unocc[0] else None,
         "missed_unoccluded_tags": missed_unoccluded,
         "corner_error_px": _summary(corner_err),
         "false_detections": {"ids": len(false_ids), "objects": len(false_objects), "list": false_ids + false_objects},
         "time_per_frame_ms": {"wall": _summary([1000 * t for t in times]), "cpu": _summary([1000 * t for t in cpu])},
         "cpu_share_at_rate": round(float(np.mean(cpu)) * fps, 4) if cpu else None,
         "opencv": cv2.__version__, "wall_seconds": round(time.monotonic() - t_start, 1)}
    write_json(os.path.join(out_dir, "metrics.json"), m)
    lines = [",".join(["scene", "frame", "where", "tags", "pixels", "position_mm", "rotation_deg", "error_px"])]
    lines += [",".join(str(r[c]) for c in ("scene", "frame", "where", "tags", "pixels", "position_mm", "rotation_deg",
                                            "error_px")) for r in rows]
    atomic_write_text(os.path.join(out_dir, "errors.csv"), "\n".join(lines) + "\n")
    return m

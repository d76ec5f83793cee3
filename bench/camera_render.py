#!/usr/bin/env python3
"""How fast and how faithful is the mock hand camera (sim/mj_camera.py)?

1. Frame cost: render (MuJoCo, software OpenGL here) and post-processing (motion blur,
   distortion, lighting, noise) per frame, over ``--scenes`` randomised bins.
2. Detection: in each scene (3-6 objects at seeded random spots in the bin, random yaw, boxes on
   a side with probability 0.3), the share of *visible* tags (in the image, unoccluded, facing
   the camera within 60 deg, >= 20 px across: ``TagTruth.visible``) the AprilTag detector
   (python3-apriltag, tag36h11) finds, ids that are not in view (false ids), and the pose error
   of ``cv2.solvePnP`` (IPPE square) on the undistorted corners against the ground truth.
3. The physics: ``MjSimulator.advance`` (kitting world, co-worker placing objects, 50 ms chunks)
   with the camera thread off and on (5 fps of sim time, ``CameraThread.offer`` after each
   chunk): wall time and the physics thread's CPU per simulated second.

    source tools/env.sh && MUJOCO_GL=egl python3 bench/camera_render.py --scenes 30 --seconds 20
"""

import argparse
import math
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))


def random_bin(engine, cfg, rng):
    """Park everything, then put 3-6 objects at random non-overlapping spots in the bin."""
    import mujoco
    w = cfg.world
    for s in cfg.objects:
        engine.park(s.name)
    chosen = rng.permutation(len(cfg.objects))[:int(rng.integers(3, len(cfg.objects) + 1))]
    spots = []
    from smach_recovery.experiments.vision_eval import bin_spot
    for i in chosen:
        s = cfg.objects[i]
        x, y = bin_spot(rng, w, spots)
        yaw = rng.uniform(-math.pi, math.pi)
        q = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
        h = s.size[2] / 2
        if s.shape == "box" and rng.uniform() < 0.3:          # on its -y side: the +y face up
            c = math.sqrt(0.5)
            w0, x0, y0, z0 = q
            q = np.array([c * w0 - c * x0, c * x0 + c * w0, c * y0 + c * z0, c * z0 - c * y0])
            h = s.size[1] / 2
        engine.place(s.name, [x, y, w.table_z + h + 0.001, *q])
    for _ in range(300):
        mujoco.mj_step(engine.model, engine.data)


def wrong_ids(detections, frame, tolerance=2.0):
    """Detected ids that are no tag of the scene, or not where that tag is (corners more than
    ``tolerance`` px off; a tag partly out of the image still counts where it is)."""
    out = []
    for i, corners in detections.items():
        t = frame.tags.get(i)
        if t is None or not np.isfinite(t.corners).all() or np.abs(corners - t.corners).max() > tolerance:
            out.append(i)
    return out


def detection_bench(n_scenes, seed):
    import cv2
    from apriltag import apriltag

    from smach_recovery.sim import SimConfig
    from smach_recovery.sim.mj_camera import APRILTAG_PIXEL_OFFSET, HandCamera, camera_rng, tag_object_points
    from smach_recovery.sim.mj_engine import MjEngine

    cfg = SimConfig.from_dict({"engine": "mujoco", "seed": seed, "camera": {"enabled": True}})
    eng = MjEngine(cfg)
    t0 = time.perf_counter()
    cam = HandCamera(cfg, camera_rng(seed))
    setup = time.perf_counter() - t0
    info = cam.camera_info()
    K, D = info.camera_matrix, info.dist_coeffs
    det = apriltag("tag36h11")
    rng = np.random.default_rng(seed)
    render, post, truth, detect_s = [], [], [], []
    visible = found = false_ids = 0
    errors = []                                   # (pixels, mm, deg)
    for k in range(n_scenes + 1):
        random_bin(eng, cfg, rng)
        frame = cam.render(cam.snapshot(eng))
        if k == 0:                                # the first frame makes the GL context
            continue
        render.append(frame.render_time)
        post.append(frame.post_time)
        truth.append(frame.truth_time)
        gray = cv2.cvtColor(frame.image, cv2.COLOR_RGB2GRAY)
        t = time.perf_counter()
        dets = {d["id"]: np.asarray(d["lb-rb-rt-lt"])[[3, 2, 1, 0]] - APRILTAG_PIXEL_OFFSET for d in det.detect(gray)}
        detect_s.append(time.perf_counter() - t)
        false_ids += len(wrong_ids(dets, frame))
        for i, tr in frame.tags.items():
            if not tr.visible:
                continue
            visible += 1
            if i not in dets:
                continue
            found += 1
            und = cv2.undistortPoints(dets[i].reshape(-1, 1, 2), K, D).reshape(-1, 2)
            _, rvec, tvec = cv2.solvePnP(tag_object_points(tr.edge), und, np.eye(3), None,
                                         flags=cv2.SOLVEPNP_IPPE_SQUARE)
            R = cv2.Rodrigues(rvec)[0]
            dp = 1000 * float(np.linalg.norm(tvec.ravel() - tr.pose[:3, 3]))
            dr = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(R.T @ tr.pose[:3, :3]) - 1) / 2))))
            errors.append((tr.pixels, dp, dr))
    return {"setup": setup, "render": np.array(render), "post": np.array(post), "truth": np.array(truth),
            "detect": np.array(detect_s),
            "visible": visible, "found": found, "false_ids": false_ids, "errors": np.array(errors),
            "canvas": cam.canvas}


def advance_bench(seconds, seed, camera_on, chunk=0.05):
    from smach_recovery.sim import SimConfig, Simulator
    from smach_recovery.sim.mj_camera import CameraThread, HandCamera, camera_rng

    cfg = SimConfig.from_dict({"engine": "mujoco", "seed": seed, "camera": {"enabled": camera_on},
                               "coworker": {"first_delay": [0.2, 0.5], "delay": [0.5, 1.5]}})
    sim = Simulator(cfg)
    thread = CameraThread(HandCamera(cfg, camera_rng(seed))) if camera_on else None
    sim.advance(chunk)                                # outside the timing: the camera's first frame
    if thread:                                        # (it makes the GL context)
        thread.start()
        thread.offer(sim)
        thread.wait_frame(timeout=60)
    n = int(round(seconds / chunk))
    wall = cpu = 0.0
    worst = worst_offer = 0.0
    try:
        for _ in range(n):
            w0, c0 = time.perf_counter(), time.thread_time()
            sim.advance(chunk)
            if thread:
                o = time.perf_counter()
                thread.offer(sim)
                worst_offer = max(worst_offer, time.perf_counter() - o)
            dw = time.perf_counter() - w0
            wall += dw
            cpu += time.thread_time() - c0
            worst = max(worst, dw)
    finally:
        if thread:
            thread.stop()
    out = {"wall_per_s": wall / seconds, "cpu_per_s": cpu / seconds, "worst_chunk": worst, "worst_offer": worst_offer}
    if thread:
        k = max(thread.frames, 1)
        out.update(frames=thread.frames, dropped=thread.dropped, render=thread.render_seconds / k,
                   post=thread.post_seconds / k)
    return out


def realtime_bench(seconds, seed, chunk=0.05):
    """The camera thread beside a physics loop paced at real time (as the ROS node runs): the
    frame rate it reaches and whether the physics still keeps its deadlines."""
    from smach_recovery.sim import SimConfig, Simulator
    from smach_recovery.sim.mj_camera import CameraThread, HandCamera, camera_rng

    cfg = SimConfig.from_dict({"engine": "mujoco", "seed": seed, "camera": {"enabled": True},
                               "coworker": {"first_delay": [0.2, 0.5], "delay": [0.5, 1.5]}})
    sim = Simulator(cfg)
    thread = CameraThread(HandCamera(cfg, camera_rng(seed)))
    sim.advance(chunk)
    thread.start()
    thread.offer(sim)
    thread.wait_frame(timeout=60)
    f0, d0 = thread.frames, thread.dropped
    n = int(round(seconds / chunk))
    chunks, late = [], 0
    start = time.perf_counter()
    try:
        for k in range(n):
            w0 = time.perf_counter()
            sim.advance(chunk)
            thread.offer(sim)
            chunks.append(time.perf_counter() - w0)
            wait = start + (k + 1) * chunk - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            else:
                late += 1
        wall = time.perf_counter() - start
    finally:
        thread.stop()
    c = np.array(chunks)
    return {"fps": (thread.frames - f0) / wall, "dropped": thread.dropped - d0, "frames": thread.frames - f0,
            "chunk_p95": float(np.percentile(c, 95)), "chunk_max": float(c.max()), "late": late, "n": n}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", type=int, default=30)
    ap.add_argument("--seconds", type=float, default=20.0, help="sim seconds per advance() run")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--realtime", type=float, default=10.0, help="wall seconds of the real-time paced run")
    args = ap.parse_args()
    if os.environ.get("MUJOCO_GL", "").lower() not in ("egl", "osmesa"):
        print("note: MUJOCO_GL is not egl/osmesa; headless rendering needs MUJOCO_GL=egl", file=sys.stderr)

    r = detection_bench(args.scenes, args.seed)
    ms = lambda a: f"{1000 * np.mean(a):.0f} ms (p95 {1000 * np.percentile(a, 95):.0f})"
    print(f"## hand camera: {args.scenes} random bins, seed {args.seed}; canvas {r['canvas'][0]}x{r['canvas'][1]} "
          f"-> 1280x800; set-up {r['setup']:.2f} s\n")
    print("| per frame | time |\n|---|---|")
    print(f"| render (MuJoCo, EGL) | {ms(r['render'])} |")
    print(f"| post-processing (blur, distortion, light, noise) | {ms(r['post'])} |")
    print(f"| render + post | {ms(r['render'] + r['post'])} |")
    print(f"| ground truth (tag poses, occlusion rays) | {ms(r['truth'])} |")
    print(f"| AprilTag detection (not part of the camera) | {ms(r['detect'])} |\n")
    e = r["errors"]
    print("| detection | value |\n|---|---|")
    print(f"| visible tags found | {r['found']} / {r['visible']} ({100 * r['found'] / max(r['visible'], 1):.1f} %) |")
    print(f"| false ids (no tag of the scene there) | {r['false_ids']} |")
    if len(e):
        print(f"| position error median / p95 / max | {np.median(e[:, 1]):.2f} / {np.percentile(e[:, 1], 95):.2f} / "
              f"{e[:, 1].max():.2f} mm |")
        print(f"| rotation error median / p95 / max | {np.median(e[:, 2]):.2f} / {np.percentile(e[:, 2], 95):.2f} / "
              f"{e[:, 2].max():.2f} deg |")
        ok = (e[:, 1] <= 5) & (e[:, 2] <= 2)
        print(f"| within 5 mm and 2 deg | {ok.sum()} / {len(e)} ({100 * ok.mean():.1f} %) |")
        for lo, hi in ((20, 40), (40, 50), (50, 1e9)):
            s = (e[:, 0] >= lo) & (e[:, 0] < hi)
            if s.any():
                label = f">= {lo}" if hi > 1e8 else f"{lo}-{hi}"
                print(f"| tags {label} px: n, within 5 mm and 2 deg, rotation p95 | {s.sum()}, "
                      f"{100 * ok[s].mean():.1f} %, {np.percentile(e[s, 2], 95):.2f} deg |")
    print()
    # off, on, off, on: this machine's load drifts; the mean of each pair
    runs = [advance_bench(args.seconds, args.seed, k % 2 == 1) for k in range(4)]
    off, on = ({key: (a[key] + b[key]) / 2 if isinstance(a[key], float) else a[key] + b[key] for key in a}
               for a, b in ((runs[0], runs[2]), (runs[1], runs[3])))
    print(f"| advance(), 2 x {args.seconds:g} sim s in 50 ms chunks | camera off | camera thread on |\n|---|---|---|")
    print(f"| wall per sim s | {1000 * off['wall_per_s']:.0f} ms | {1000 * on['wall_per_s']:.0f} ms |")
    print(f"| physics thread CPU per sim s | {1000 * off['cpu_per_s']:.0f} ms | {1000 * on['cpu_per_s']:.0f} ms |")
    print(f"| slowest chunk (wall; mean of the two runs' slowest) | {1000 * off['worst_chunk']:.0f} ms | "
          f"{1000 * on['worst_chunk']:.0f} ms |")
    print(f"| slowest offer() (the snapshot copy; mean of the two runs') | - | {1000 * on['worst_offer']:.2f} ms |")
    print(f"| frames rendered / dropped (5 fps of sim time, both runs) | - | {on['frames']} / {on['dropped']} |")
    print(f"| worker (nice +10): render + post per frame | - | {1000 * on['render']:.0f} + "
          f"{1000 * on['post']:.0f} ms |")
    rt = realtime_bench(args.realtime, args.seed)
    print(f"\n| physics paced at real time ({args.realtime:g} s, 50 ms chunks), camera thread at 5 fps | value |")
    print("|---|---|")
    print(f"| frames delivered | {rt['frames']} ({rt['fps']:.1f} fps; {rt['dropped']} snapshots replaced "
          "before rendering) |")
    print(f"| advance() + offer() per 50 ms chunk, p95 / max | {1000 * rt['chunk_p95']:.0f} / "
          f"{1000 * rt['chunk_max']:.0f} ms |")
    print(f"| chunks past their real-time deadline | {rt['late']} / {rt['n']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

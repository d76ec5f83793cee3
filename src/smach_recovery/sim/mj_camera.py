"""Baxter's left hand camera over the MuJoCo world: rendered frames with AprilTag 36h11 tags.

:class:`HandCamera` renders the kitting scene as the camera sees it (``camera:`` in the
SimConfig, :class:`~.config.CameraConfig`): a 1280 x 800 pinhole view at the configured pose and
vertical field of view, then what a real camera adds -- motion blur along the image motion of the
moving objects and of the camera (a linear kernel over the exposure), the plumb-bob lens
distortion (``cv2.remap`` through a map computed once), a per-frame lighting gain and offset and
Gaussian sensor noise.  :meth:`HandCamera.camera_info` reports the intrinsics in the
``sensor_msgs/CameraInfo`` layout, so a consumer undistorts the detected corners as on the robot.

**Off the physics thread.**  Rendering costs 0.1-0.3 s a frame here (software OpenGL), the
physics loop must not wait for it:

* :meth:`HandCamera.snapshot` copies what a frame needs -- ``qpos`` and ``qvel`` (the objects'
  velocities give the motion blur) and the mocap flaps' poses, a few hundred numbers -- under a
  short lock (optional: the caller's lock around its ``advance``), stamped with the sim time;
* :meth:`HandCamera.render` turns a snapshot into a :class:`Frame` on the camera's own
  ``mujoco.MjData`` and ``mujoco.Renderer`` (an OpenGL context belongs to the thread that made
  it: the first ``render`` call makes it, later calls from another thread are refused);
* :class:`CameraThread` runs :meth:`render` in a worker: the physics loop calls
  :meth:`CameraThread.offer` after each ``advance`` (a snapshot when a frame is due on the
  ``camera.rate`` grid of sim time, else nothing) and never waits; a frame still pending when
  the next is due is replaced (latest wins, counted in ``dropped``).

The camera renders its own copy of the scene (``build_mjcf(cfg, visual=True)``: the tags, the
camera, a light); the physics model has none of it, so switching the camera on leaves the
physics bit-identical.  Headless, MuJoCo needs ``MUJOCO_GL=egl`` before it is first imported;
importing this module sets it when neither it nor ``DISPLAY`` is set.
With Mesa's software renderer the render uses ``LP_NUM_THREADS`` threads; unless the caller set
it, :class:`HandCamera` sets it to 1 before the first OpenGL context, so on this 2-core machine
the renderer takes one core and leaves the other to the physics.

**Randomness.**  Each frame's lighting and noise come from its own generator, seeded by a draw
from the ``rng`` passed in (:func:`camera_rng` derives one from the sim's seed) and the frame's
index: a frame is the same whichever thread renders it and whichever frames were dropped.

**Ground truth.**  Every frame carries the true pose of every tag in the camera's optical frame
(:class:`TagTruth`), its corners in the distorted image and whether it is *visible*: inside the
image, facing the camera (at most :data:`MAX_VIEW_ANGLE` off its normal), not occluded (rays from
the camera to its centre and black corners reach the tag first) and at least
:data:`MIN_TAG_PIXELS` across.

No ROS here: the ROS node (later) publishes :attr:`Frame.image` and :meth:`camera_info`.
"""

import math
import os
import threading
import time
from dataclasses import dataclass, field
from typing import Dict, Tuple

import numpy as np

from ..errors import ConfigError
from ..geometry import quat_from_axis_angle, quat_to_matrix
from .apriltag_bitmaps import tag_bitmap
from .config import SimConfig
from .mj_scene import (CAMERA_NAME, COWORKER_HAND, HAND_PARK, TAG_TEXELS, build_mjcf, object_body_name, tag_geom_name, tag_layout,
                       tag_texture_name)

# headless by default: MuJoCo picks its OpenGL back-end when it is first imported (GLFW unless
# MUJOCO_GL says otherwise), and GLFW needs a display
if not os.environ.get("MUJOCO_GL") and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

__all__ = ["HandCamera", "CameraThread", "CameraInfo", "Frame", "Snapshot", "TagTruth", "camera_rng",
           "tag_object_points", "fill_tag_textures", "MAX_VIEW_ANGLE", "MIN_TAG_PIXELS", "APRILTAG_PIXEL_OFFSET"]

#: rad: a tag seen more than this far off its normal is not counted as visible
MAX_VIEW_ANGLE = math.radians(60.0)
#: px: a tag whose black square is narrower than this (shortest projected edge) is not counted
MIN_TAG_PIXELS = 20.0
#: the AprilTag 3 detector puts pixel centres at +0.5 (pixel i spans [i, i + 1]); OpenCV (and
#: this module's K) at integers: subtract this from its corners before cv2 calls
APRILTAG_PIXEL_OFFSET = 0.5
#: a SeedSequence spawn key of the camera's generator (apart from the simulator's streams)
_CAMERA_STREAM = 0xCA3E

#: colours of the visual copy (the physics model has MuJoCo's grey)
_PALETTE = {
    "tea_box": (0.62, 0.78, 0.45), "cracker_box": (0.80, 0.22, 0.18), "juice_bottle": (0.95, 0.62, 0.12),
    "water_bottle": (0.55, 0.75, 0.95), "soap_box": (0.30, 0.52, 0.80), "spray_bottle": (0.35, 0.65, 0.40),
}
_TABLE_RGB, _BOX_RGB, _ROBOT_RGB = (0.42, 0.40, 0.38), (0.70, 0.56, 0.38), (0.18, 0.18, 0.2)


def camera_rng(seed):
    """The camera's generator for sim seed ``seed`` (independent of the simulator's streams)."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(_CAMERA_STREAM,)))


def tag_object_points(edge):
    """(4, 3) the black square's corners in the tag frame (x right, y up, z out): top-left,
    top-right, bottom-right, bottom-left -- the order of ``cv2.SOLVEPNP_IPPE_SQUARE``."""
    h = edge / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def fill_tag_textures(model, layout):
    """Write the tag36h11 bitmaps of ``layout`` into ``model.tex_data`` (each a ``10 *
    TAG_TEXELS`` square RGB texture declared by ``build_mjcf(visual=True)``); before a Renderer
    is made on ``model`` (it uploads the textures)."""
    k = np.ones((TAG_TEXELS, TAG_TEXELS), dtype=np.uint8)
    for t in layout:
        tex = model.texture(tag_texture_name(t.tag_id))
        w, h, nc = int(model.tex_width[tex.id]), int(model.tex_height[tex.id]), int(model.tex_nchannel[tex.id])
        img = np.kron(tag_bitmap(t.tag_id), k)
        if img.shape != (h, w):
            raise RuntimeError(f"texture {tex.name} is {w}x{h}, the tag is {img.shape[1]}x{img.shape[0]}")
        rgb = np.repeat(img[:, :, None], nc, axis=2)
        if nc == 4:
            rgb[:, :, 3] = 255
        adr = int(model.tex_adr[tex.id])
        model.tex_data[adr:adr + rgb.size] = rgb.ravel()


# ----------------------------------------------------------------------------- records
@dataclass(frozen=True)
class CameraInfo:
    """``sensor_msgs/CameraInfo`` fields (row-major K 3x3, R 3x3, P 3x4; D k1 k2 p1 p2 k3)."""
    width: int
    height: int
    distortion_model: str
    D: Tuple[float, ...]
    K: Tuple[float, ...]
    R: Tuple[float, ...]
    P: Tuple[float, ...]
    frame_id: str = "left_hand_camera"
    binning_x: int = 0
    binning_y: int = 0

    def to_dict(self):
        return {"header": {"frame_id": self.frame_id}, "height": self.height, "width": self.width,
                "distortion_model": self.distortion_model, "D": list(self.D), "K": list(self.K),
                "R": list(self.R), "P": list(self.P), "binning_x": self.binning_x, "binning_y": self.binning_y,
                "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False}}

    @property
    def camera_matrix(self):
        return np.array(self.K).reshape(3, 3)

    @property
    def dist_coeffs(self):
        return np.array(self.D)


@dataclass(frozen=True)
class Snapshot:
    """What one frame needs of the physics state (copied; the engine moves on)."""
    index: int
    stamp: float
    qpos: np.ndarray
    qvel: np.ndarray
    mocap_pos: np.ndarray
    mocap_quat: np.ndarray
    camera_pose: np.ndarray                  # (7,) optical frame, base frame
    camera_twist: np.ndarray                 # (6,) linear, angular velocity (base frame)
    hand: np.ndarray = None                   # (3,) the co-worker's hand; None: out of the scene


@dataclass(frozen=True)
class TagTruth:
    """A tag's ground truth in one frame: ``pose`` (4, 4) tag -> optical frame; ``corners``
    (4, 2) its black corners in the (distorted) image, OpenCV pixel convention, in
    :func:`tag_object_points` order; ``pixels`` its shortest projected edge; ``view_angle``
    (rad) between its normal and the line to the camera."""
    tag_id: int
    object: str
    face: str
    edge: float
    pose: np.ndarray
    corners: np.ndarray
    pixels: float
    view_angle: float
    in_image: bool
    occluded: bool
    visible: bool


@dataclass
class Frame:
    """One hand-camera image: ``image`` (height, width, 3) uint8 RGB; ``stamp`` the sim time of
    its snapshot; ``tags`` tag id -> :class:`TagTruth`; timings in s (wall, the rendering thread)."""
    index: int
    stamp: float
    image: np.ndarray
    tags: Dict[int, TagTruth] = field(default_factory=dict)
    render_time: float = 0.0                 # the scene and the OpenGL render
    post_time: float = 0.0                   # blur, distortion, light, noise
    truth_time: float = 0.0                  # the tags' ground truth (poses, occlusion rays)
    blur_pixels: float = 0.0                 # the longest motion-blur kernel applied (px)


# ----------------------------------------------------------------------------- the camera
class HandCamera:
    """The hand camera of config ``cfg`` (:class:`SimConfig`; its ``camera`` section).

    ``camera.enabled`` is for the caller (whether to make a camera at all); a HandCamera renders
    whatever its config says.

    Parameters
    ----------
    cfg : SimConfig
    rng : numpy.random.Generator
        One draw from it seeds every frame's lighting and noise (:func:`camera_rng` ``(cfg.seed)``).
    """

    def __init__(self, cfg, rng):
        if not isinstance(cfg, SimConfig):
            raise ConfigError(f"HandCamera needs a SimConfig, got {type(cfg).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"HandCamera needs a numpy.random.Generator, got {type(rng).__name__}")
        import cv2                                   # local: the physics does not need OpenCV
        self._cv2 = cv2
        self.cfg = cfg
        c = self.cam = cfg.camera
        self.width, self.height = int(c.width), int(c.height)
        self.f = self.height / 2.0 / math.tan(c.vertical_fov / 2.0)
        self.cx, self.cy = (self.width - 1) / 2.0, (self.height - 1) / 2.0
        self.K = np.array([[self.f, 0.0, self.cx], [0.0, self.f, self.cy], [0.0, 0.0, 1.0]])
        self.D = np.array(c.distortion, dtype=float)
        self._maps, canvas = self._distortion_maps()
        self.canvas = canvas                          # (width, height, vertical fov) of the render
        self.canvas_c = ((canvas[0] - 1) / 2.0, (canvas[1] - 1) / 2.0)
        self.layout = tag_layout(cfg)
        self.xml = build_mjcf(cfg, visual=True, canvas=canvas)
        import mujoco
        self._mj = mujoco
        m = self.model = mujoco.MjModel.from_xml_string(self.xml)
        fill_tag_textures(m, self.layout)
        self._colour(m)
        self.cam_id = m.camera(CAMERA_NAME).id
        self.hand_mocap = int(m.body_mocapid[m.body(COWORKER_HAND).id])
        self.tag_geom = {t.tag_id: m.geom(tag_geom_name(t.object, t.face)).id for t in self.layout}
        self._tags = {t.tag_id: t for t in self.layout}
        self.obj_body = {s.name: m.body(object_body_name(s.name)).id for s in cfg.objects}
        self.obj_dadr = {n: int(m.jnt_dofadr[m.body_jntadr[b]]) for n, b in self.obj_body.items()}
        self.obj_half = {s.name: np.array(s.size, dtype=float) / 2 for s in cfg.objects}
        self._pose = np.array(c.pose, dtype=float)
        self._twist = np.zeros(6)
        self._seed = int(rng.integers(0, 2 ** 63 - 1))
        self._index = 0
        self._data = None
        self._renderer = None
        self._thread = None

    # ------------------------------------------------------------------ set-up
    def _distortion_maps(self):
        """(remap maps from the distorted output to the pinhole canvas, canvas (w, h, fovy)).

        Each output pixel's undistorted direction is found once (``cv2.undistortPointsIter``); the
        canvas is the pinhole image (same focal length) that covers them all, so barrel
        distortion's wider view is rendered, not left black."""
        cv2 = self._cv2
        W, H, f = self.width, self.height, self.f
        u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
        pts = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
        und = cv2.undistortPointsIter(pts, self.K, self.D, None, None, crit).reshape(-1, 2)
        # the model must map these back onto the pixels: else the distortion is not invertible
        # over the image (a too strong k1 folds the image edge back)
        back = cv2.projectPoints(np.hstack([und, np.ones((len(und), 1))]), np.zeros(3), np.zeros(3),
                                 self.K, self.D)[0].reshape(-1, 2)
        err = float(np.abs(back - pts.reshape(-1, 2)).max())
        if not np.isfinite(err) or err > 0.05:
            raise ConfigError(f"camera.distortion: {list(self.D)} cannot be inverted over the "
                              f"{W}x{H} image (re-projection error {err:.3g} px); use smaller coefficients")
        ax, ay = float(np.abs(und[:, 0]).max()), float(np.abs(und[:, 1]).max())
        Wr = max(W, 2 * int(math.ceil(f * ax)) + 4)
        Hr = max(H, 2 * int(math.ceil(f * ay)) + 4)
        if Wr > 3 * W or Hr > 3 * H:
            raise ConfigError(f"camera.distortion: {list(self.D)} needs a {Wr}x{Hr} render for a {W}x{H} "
                              "image; use smaller coefficients")
        cxr, cyr = (Wr - 1) / 2.0, (Hr - 1) / 2.0
        mx = (f * und[:, 0] + cxr).reshape(H, W).astype(np.float32)
        my = (f * und[:, 1] + cyr).reshape(H, W).astype(np.float32)
        maps = cv2.convertMaps(mx, my, cv2.CV_16SC2)
        return maps, (Wr, Hr, 2.0 * math.atan(Hr / 2.0 / f))

    def _colour(self, m):
        mj = self._mj
        body_rgb = {m.body(object_body_name(n)).id: rgb for n, rgb in _PALETTE.items()
                    if mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, object_body_name(n)) >= 0}
        tags = {m.geom(tag_geom_name(t.object, t.face)).id for t in self.layout}
        robot = {m.body(b).id for b in ("gripper", "finger0", "finger1")}
        box = m.body("packaging_box").id
        for g in range(m.ngeom):
            if g in tags:
                continue
            b = int(m.geom_bodyid[g])
            if b in body_rgb:
                m.geom_rgba[g, :3] = body_rgb[b]
            elif b in robot:
                m.geom_rgba[g, :3] = _ROBOT_RGB
            elif b == box:
                m.geom_rgba[g, :3] = _BOX_RGB
        m.geom_rgba[m.geom("table").id, :3] = _TABLE_RGB

    # ------------------------------------------------------------------ the public side
    def camera_info(self):
        """The intrinsics as ``sensor_msgs/CameraInfo`` has them (:class:`CameraInfo`)."""
        K = self.K
        P = np.hstack([K, np.zeros((3, 1))])
        return CameraInfo(width=self.width, height=self.height, distortion_model="plumb_bob",
                          D=tuple(float(x) for x in self.D), K=tuple(float(x) for x in K.ravel()),
                          R=tuple(float(x) for x in np.eye(3).ravel()), P=tuple(float(x) for x in P.ravel()))

    def set_pose(self, pose, twist=None):
        """Move the camera: ``pose`` (7,) of its optical frame in the base frame, ``twist`` (6,)
        its linear and angular velocity (base frame; gives the motion blur).  Taken by the next
        :meth:`snapshot`."""
        pose = np.asarray(pose, dtype=float).copy()
        if pose.shape != (7,) or not np.isfinite(pose).all() or np.linalg.norm(pose[3:]) < 1e-9:
            raise ValueError(f"camera pose must be a finite [x y z qw qx qy qz], got {pose!r}")
        pose[3:] /= np.linalg.norm(pose[3:])
        twist = np.zeros(6) if twist is None else np.asarray(twist, dtype=float).copy()
        if twist.shape != (6,) or not np.isfinite(twist).all():
            raise ValueError(f"camera twist must be a finite (6,) [v w], got {twist!r}")
        self._pose, self._twist = pose, twist

    def snapshot(self, engine, stamp=None, lock=None):
        """A :class:`Snapshot` of ``engine`` (an :class:`~.mj_engine.MjEngine`, or anything with
        one as ``.engine``, e.g. an MjSimulator) at sim time ``stamp`` (default the engine's
        ``data.time``); the copy is made under ``lock`` if given (the physics thread's)."""
        hand = engine.coworker_hand(stamp) if hasattr(engine, "coworker_hand") else None
        engine = getattr(engine, "engine", engine)
        d = engine.data
        if engine.model.nq != self.model.nq or engine.model.nmocap + 1 != self.model.nmocap:
            raise ValueError("the engine's model is not this camera's scene (different qpos / mocap layout)")
        if lock is None:
            snap = (d.qpos.copy(), d.qvel.copy(), d.mocap_pos.copy(), d.mocap_quat.copy(), float(d.time))
        else:
            with lock:
                snap = (d.qpos.copy(), d.qvel.copy(), d.mocap_pos.copy(), d.mocap_quat.copy(), float(d.time))
        index = self._index
        self._index += 1
        return Snapshot(index, snap[4] if stamp is None else float(stamp), *snap[:4],
                        self._pose.copy(), self._twist.copy(), None if hand is None else np.array(hand, dtype=float))

    def render(self, snap):
        """The :class:`Frame` of snapshot ``snap``; in the thread that called it first."""
        me = threading.get_ident()
        if self._renderer is None:
            self._open(me)
        elif self._thread != me:
            raise RuntimeError("HandCamera.render: the renderer belongs to another thread (an OpenGL context "
                               "is used in the thread that made it); render from that thread only")
        mj, m, d = self._mj, self.model, self._data
        t0 = time.perf_counter()
        d.qpos[:] = snap.qpos
        d.qvel[:] = snap.qvel
        n = len(snap.mocap_pos)
        d.mocap_pos[:n] = snap.mocap_pos
        d.mocap_quat[:n] = snap.mocap_quat
        d.mocap_pos[self.hand_mocap] = HAND_PARK if snap.hand is None else snap.hand
        # the camera's MuJoCo frame: x right, y up, looking along -z (the optical frame's y, z flipped)
        R_opt = quat_to_matrix(snap.camera_pose[3:])
        R_mj = R_opt * np.array([1.0, -1.0, -1.0])
        mj.mj_kinematics(m, d)
        mj.mj_camlight(m, d)
        # the pose goes straight into the camera's world frame (a camera on the world body is
        # static to MuJoCo: changing cam_pos / cam_quat after compiling does not move it)
        d.cam_xpos[self.cam_id] = snap.camera_pose[:3]
        d.cam_xmat[self.cam_id] = R_mj.ravel()
        r = self._renderer
        r.update_scene(d, camera=self.cam_id)
        img = r.render()
        t1 = time.perf_counter()
        img, blur = self._post(img, snap, R_opt)
        t2 = time.perf_counter()
        truth = self._truth(snap, R_opt)
        return Frame(snap.index, snap.stamp, img, truth, t1 - t0, t2 - t1, time.perf_counter() - t2, blur)

    def close(self):
        """Free the renderer (from its own thread; a no-op elsewhere or if none)."""
        if self._renderer is not None and self._thread == threading.get_ident():
            self._renderer.close()
            self._renderer = None
            self._data = None

    # ------------------------------------------------------------------ rendering
    def _open(self, me):
        os.environ.setdefault("LP_NUM_THREADS", "1")       # Mesa's software renderer: one core
        mj = self._mj
        self._data = mj.MjData(self.model)
        try:
            self._renderer = mj.Renderer(self.model, height=int(self.canvas[1]), width=int(self.canvas[0]))
        except Exception as e:
            raise RuntimeError(f"HandCamera: cannot make an OpenGL context ({type(e).__name__}: {e}); headless, "
                               "set MUJOCO_GL=egl before mujoco is imported") from e
        self._thread = me

    def _project(self, P):
        """Canvas pixel coordinates (n, 2) of optical-frame points ``P`` (n, 3) (pinhole)."""
        z = np.maximum(P[:, 2], 1e-6)
        return np.stack([self.f * P[:, 0] / z + self.canvas_c[0], self.f * P[:, 1] / z + self.canvas_c[1]], axis=1)

    def _post(self, img, snap, R_opt):
        """Motion blur (canvas), distortion, lighting, noise -> the output image; the longest blur (px)."""
        cv2 = self._cv2
        c = self.cam
        rng = np.random.default_rng([self._seed, snap.index])
        gain = 1.0 + c.gain_std * rng.standard_normal()
        offset = c.offset_std * rng.standard_normal()
        noise_seed = int(rng.integers(1, 2 ** 31 - 1))
        img, blur = self._motion_blur(img, snap, R_opt)
        img = cv2.remap(img, self._maps[0], self._maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        out = cv2.addWeighted(img, gain, img, 0.0, offset, dtype=cv2.CV_32F)     # the scene's light
        if c.noise_std > 0:
            # the sensor's noise from OpenCV's generator (3x faster than numpy's here); it is
            # per thread, seeded for this frame right before use
            noise = np.empty_like(out)
            cv2.setRNGSeed(noise_seed)
            cv2.randn(noise, 0.0, float(c.noise_std))
            cv2.add(out, noise, out)
        np.maximum(out, 0.0, out=out)
        return cv2.convertScaleAbs(out), blur                   # rounded, saturated at 255

    def _kernel(self, dx, dy):
        """A normalised linear motion kernel along (dx, dy) px (centred)."""
        cv2 = self._cv2
        L = math.hypot(dx, dy)
        n = 2 * int(math.ceil(L / 2.0)) + 3
        k = np.zeros((n, n), np.float32)
        s = 16                                                   # sub-pixel end points (cv2 shift bits: 4)
        c = (n - 1) / 2.0
        p0 = (int(round((c - dx / 2) * s)), int(round((c - dy / 2) * s)))
        p1 = (int(round((c + dx / 2) * s)), int(round((c + dy / 2) * s)))
        cv2.line(k, p0, p1, 1.0, 1, cv2.LINE_AA, 4)
        total = float(k.sum())
        if total <= 0:
            k[int(c), int(c)] = 1.0
            total = 1.0
        return k / total

    def _motion_blur(self, img, snap, R_opt):
        """Blur along the image motion over the exposure: the whole image for the camera's own
        motion (flow at the table through the image centre), each moving object's projected
        footprint for its motion.  Returns (image, longest kernel px)."""
        cv2 = self._cv2
        T = float(self.cam.exposure)
        if T <= 0:
            return img, 0.0
        longest = 0.0
        p_cam = snap.camera_pose[:3]
        Rt = R_opt.T
        v, w = snap.camera_twist[:3], snap.camera_twist[3:]
        if np.abs(snap.camera_twist).max() > 0:
            # the table point on the optical axis, seen at the start and at the end of the exposure
            axis = R_opt[:, 2]
            depth = (self.cfg.world.table_z - p_cam[2]) / axis[2] if abs(axis[2]) > 1e-3 else 1.0
            X = p_cam + max(depth, 0.1) * axis
            ang = np.linalg.norm(w) * T
            R_end = (quat_to_matrix(quat_from_axis_angle(w, ang)) @ R_opt) if ang > 0 else R_opt
            a = self._project((Rt @ (X - p_cam))[None])[0]
            b = self._project((R_end.T @ (X - p_cam - v * T))[None])[0]
            dx, dy = b - a
            if math.hypot(dx, dy) >= 0.5:
                img = cv2.filter2D(img, -1, self._kernel(dx, dy), borderType=cv2.BORDER_REPLICATE)
                longest = math.hypot(dx, dy)
        d = self._data
        H, W = img.shape[:2]
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
        for name, b in self.obj_body.items():
            a = self.obj_dadr[name]
            vel = snap.qvel[a:a + 3]
            om = d.xmat[b].reshape(3, 3) @ snap.qvel[a + 3:a + 6]          # free joint: angular in the body frame
            if float(vel @ vel) < 1e-6 and float(om @ om) < 1e-4:
                continue
            c, R_b = d.xpos[b], d.xmat[b].reshape(3, 3)
            r = (signs * self.obj_half[name]) @ R_b.T                       # corner offsets (base frame)
            P0 = (r + c - p_cam) @ Rt.T
            P1 = (r + c + (vel + np.cross(om, r)) * T - p_cam) @ Rt.T
            if (P0[:, 2] < 0.02).any():
                continue
            u0, u1 = self._project(P0), self._project(P1)
            dx, dy = (u1 - u0).mean(axis=0)
            L = math.hypot(dx, dy)
            if L < 0.5:
                continue
            k = self._kernel(dx, dy)
            pad = k.shape[0]
            x0, y0 = np.floor(np.minimum(u0.min(0), u1.min(0))).astype(int) - pad
            x1, y1 = np.ceil(np.maximum(u0.max(0), u1.max(0))).astype(int) + pad
            x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, W), min(y1, H)
            if x1 <= x0 or y1 <= y0:
                continue
            roi = img[y0:y1, x0:x1].astype(np.float32)
            mask = np.zeros(roi.shape[:2], np.float32)
            hull = cv2.convexHull((u0 - [x0, y0]).astype(np.float32)).astype(np.int32)
            cv2.fillConvexPoly(mask, hull, 1.0, cv2.LINE_AA)
            # the object's smear over the (unblurred) background: blur(I m) + (1 - blur(m)) I
            mb = cv2.filter2D(mask, -1, k)
            smear = cv2.filter2D(roi * mask[:, :, None], -1, k)
            out = smear + (1.0 - mb)[:, :, None] * roi
            if not img.flags.writeable:
                img = img.copy()
            img[y0:y1, x0:x1] = np.clip(out + 0.5, 0, 255).astype(np.uint8)
            longest = max(longest, L)
        return img, longest

    # ------------------------------------------------------------------ ground truth
    def _truth(self, snap, R_opt):
        """Tag id -> :class:`TagTruth` (the data's kinematics are those of ``snap``)."""
        cv2, mj = self._cv2, self._mj
        m, d = self.model, self._data
        p_cam = snap.camera_pose[:3]
        Rt = R_opt.T
        out = {}
        geomid = np.zeros(1, np.int32)
        for tid, t in self._tags.items():
            g = self.tag_geom[tid]
            R_g = d.geom_xmat[g].reshape(3, 3)
            centre = d.geom_xpos[g] + R_g[:, 2] * (m.geom_size[g, 2])           # the printed face
            pts = centre + tag_object_points(t.edge) @ R_g.T                   # black corners (base)
            T = np.eye(4)
            T[:3, :3] = Rt @ R_g
            T[:3, 3] = Rt @ (centre - p_cam)
            to_cam = p_cam - centre
            dist = float(np.linalg.norm(to_cam))
            angle = float(math.acos(max(-1.0, min(1.0, float(R_g[:, 2] @ to_cam) / max(dist, 1e-9)))))
            P = (pts - p_cam) @ Rt.T
            in_front = bool((P[:, 2] > 0.02).all())
            if in_front:
                img_pts = cv2.projectPoints(P, np.zeros(3), np.zeros(3), self.K, self.D)[0].reshape(4, 2)
            else:
                img_pts = np.full((4, 2), np.nan)
            edges = np.linalg.norm(np.roll(img_pts, -1, axis=0) - img_pts, axis=1)
            pixels = float(edges.min()) if in_front else 0.0
            # inside the image, and (the distortion model is valid only there) the undistorted
            # directions inside the canvas' view
            in_image = bool(in_front and (img_pts[:, 0] >= 1).all() and (img_pts[:, 0] <= self.width - 2).all()
                            and (img_pts[:, 1] >= 1).all() and (img_pts[:, 1] <= self.height - 2).all())
            occluded = False
            if in_image:
                for p in np.vstack([centre, centre + 0.9 * (pts - centre)]):
                    vec = p - p_cam
                    L = float(np.linalg.norm(vec))
                    hit = mj.mj_ray(m, d, p_cam, vec / L, None, 1, -1, geomid)
                    if hit >= 0 and int(geomid[0]) != g and hit < L - 1e-4:
                        occluded = True
                        break
            visible = in_image and not occluded and angle <= MAX_VIEW_ANGLE and pixels >= MIN_TAG_PIXELS
            out[tid] = TagTruth(tid, t.object, t.face, t.edge, T, img_pts, pixels, angle, in_image, occluded, visible)
        return out


# ----------------------------------------------------------------------------- the worker
class CameraThread:
    """Renders :class:`HandCamera` frames in a worker thread while the physics runs.

    The physics loop calls :meth:`offer` after each ``advance``: when the sim time has reached the
    next frame time (a grid of ``rate`` Hz, default ``camera.rate``), it takes a snapshot (a copy,
    under ``lock`` if given) and hands it over; it never waits for a render.  :meth:`latest` is the
    newest finished frame.  Use as a context manager, or :meth:`start` / :meth:`stop`.

    ``nice`` (Linux): the worker raises its own nice value by this much (its software-renderer
    threads inherit it), so on a busy machine the physics thread gets the cores first and the
    frame rate gives way -- not the other way round.
    """

    def __init__(self, camera, rate=None, lock=None, nice=10):
        self.camera = camera
        self.nice = int(nice)
        self.rate = float(camera.cam.rate if rate is None else rate)
        if not self.rate > 0:
            raise ValueError(f"CameraThread: rate must be > 0 Hz, got {rate!r}")
        self.lock = lock
        self._cond = threading.Condition()
        self._pending = None
        self._latest = None
        self._stop = False
        self._error = None
        self._worker = None
        self._next_k = 0
        self.frames = 0
        self.dropped = 0
        self.render_seconds = 0.0
        self.post_seconds = 0.0

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()

    def start(self):
        if self._worker is not None:
            raise RuntimeError("CameraThread already started")
        self._stop = False
        self._worker = threading.Thread(target=self._run, name="hand_camera", daemon=True)
        self._worker.start()

    def stop(self, timeout=10.0):
        """Stop the worker (after its current frame) and free its renderer; re-raises a worker error."""
        if self._worker is not None:
            with self._cond:
                self._stop = True
                self._cond.notify_all()
            self._worker.join(timeout)
            if self._worker.is_alive():
                raise RuntimeError(f"CameraThread: the worker did not stop within {timeout} s")
            self._worker = None
        self._raise()

    def _raise(self):
        if self._error is not None:
            e, self._error = self._error, None
            raise RuntimeError(f"CameraThread: rendering failed: {type(e).__name__}: {e}") from e

    def offer(self, engine, stamp=None):
        """From the physics thread, after ``advance``: a snapshot if a frame is due at sim time
        ``stamp`` (default the engine's); returns True if one was taken."""
        self._raise()
        eng = getattr(engine, "engine", engine)
        t = float(eng.data.time if stamp is None else stamp)
        if t + 1e-9 < self._next_k / self.rate:
            return False
        snap = self.camera.snapshot(engine, t, self.lock)          # the simulator, if given: its co-worker hand too
        self._next_k = int(math.floor(t * self.rate + 1e-9)) + 1
        with self._cond:
            if self._pending is not None:
                self.dropped += 1
            self._pending = snap
            self._cond.notify_all()
        return True

    def latest(self):
        """The newest finished :class:`Frame` (None before the first)."""
        self._raise()
        with self._cond:
            return self._latest

    def wait_frame(self, after=-1, timeout=30.0):
        """Block until a frame with index > ``after`` is done (not for the physics thread)."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._latest is None or self._latest.index <= after:
                if self._error is not None:
                    break
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"CameraThread: no frame after {after} within {timeout} s")
                self._cond.wait(left)
        self._raise()
        return self._latest

    def _run(self):
        cam = self.camera
        if self.nice > 0 and hasattr(os, "setpriority"):
            # Linux: a thread's own nice value (its native id is its task id); the software
            # renderer's threads, made later by this thread, inherit it -- on a busy machine the
            # physics thread then gets the cores first and the frame rate gives way
            try:
                os.setpriority(os.PRIO_PROCESS, threading.get_native_id(),
                               os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) + self.nice)
            except OSError:
                pass
        try:
            while True:
                with self._cond:
                    while self._pending is None and not self._stop:
                        self._cond.wait()
                    if self._stop:
                        break
                    snap, self._pending = self._pending, None
                frame = cam.render(snap)
                with self._cond:
                    self._latest = frame
                    self.frames += 1
                    self.render_seconds += frame.render_time
                    self.post_seconds += frame.post_time
                    self._cond.notify_all()
        except BaseException as e:                          # handed to the physics side
            with self._cond:
                self._error = e
                self._cond.notify_all()
        finally:
            cam.close()

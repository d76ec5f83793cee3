"""Penalty-spring contact between the tool (fingers, palm, held object) and the world,
plus externally applied forces (anomaly injection).

The tool is represented by probe points fixed in the tool frame: three on each
fingertip (their y follows the finger width), four on the palm corners and, when
an object is held, eight on it (bottom corners and mid-height sides).  Every
probe inside the table half-space or inside a world OBB (box walls/floor, resting
objects) gets a normal force ``k d - c v_n`` (never pulling) along the nearest
face normal and a friction force ``-min(mu F_n, c_t |v_t|)`` against its sliding.
Forces and torques (about the end-effector origin) are summed in the base frame.
``stiffness``/``damping`` are per fingertip and per palm (their three/four probes
share them) and per probe of the held object (each corner or side contact).

The held object's bottom probes carry a preload ``m g / k``: when the object is
gripped while resting on a surface, that surface still carries its weight, and
lifting transfers the weight to the gripper over a few millimetres.
"""

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["ExternalForce", "ContactModel", "ARM", "TOOL", "HELD_OBJECT"]

ARM, TOOL, HELD_OBJECT = "arm", "tool", "held_object"
_ZEROS = np.zeros(3)
_ZEROS.setflags(write=False)
GRAVITY = 9.81


@dataclass
class ExternalForce:
    """A force applied to the robot or the held object for a while (e.g. a human bump).

    Parameters
    ----------
    start : float
        Sim time (s) it begins.
    duration : float
        How long it lasts (s).
    force : (3,) array
        Peak force (N, base frame).
    point : (3,) array
        Application point in the tool frame (m); its lever arm about the
        end-effector origin produces a torque.
    link : {'arm', 'tool', 'held_object'}
        ``arm``: on the arm links, proximal to the wrist FT sensor (moves the arm and
        shows in Baxter's joint-torque wrench estimate, not in the FT sensor);
        ``tool``: on the gripper (seen by the FT sensor); ``held_object``: on the
        held object (seen by the FT sensor and loads the grasp: may cause a slip).
    profile : {'half_sine', 'constant', 'ramp'}
    """
    start: float
    duration: float
    force: np.ndarray
    point: np.ndarray = field(default_factory=lambda: np.zeros(3))
    link: str = TOOL
    profile: str = "half_sine"

    def __post_init__(self):
        self.force = np.asarray(self.force, dtype=float).reshape(3)
        self.point = np.asarray(self.point, dtype=float).reshape(3)
        if self.link not in (ARM, TOOL, HELD_OBJECT):
            raise ValueError(f"ExternalForce.link must be 'arm', 'tool' or 'held_object', got {self.link!r}")
        if self.profile not in ("half_sine", "constant", "ramp"):
            raise ValueError(f"ExternalForce.profile must be half_sine|constant|ramp, got {self.profile!r}")
        if not self.duration > 0:
            raise ValueError(f"ExternalForce.duration must be > 0, got {self.duration!r}")

    @property
    def end(self):
        return self.start + self.duration

    def scale(self, t):
        """Profile value in [0, 1] at sim time ``t``."""
        s = (t - self.start) / self.duration
        if s < 0.0 or s > 1.0:
            return 0.0
        if self.profile == "half_sine":
            return math.sin(math.pi * s)
        if self.profile == "ramp":
            return s
        return 1.0


def _cross(a, b):
    """Row-wise cross product of (m, 3) arrays (a may broadcast as (1, 3))."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
                     a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


class ContactModel:
    """Computes the contact wrench on the tool each physics step.

    Parameters
    ----------
    contact_cfg : ContactConfig
    gripper_cfg : GripperConfig
    world : World
    """

    def __init__(self, contact_cfg, gripper_cfg, world):
        self.k = float(contact_cfg.stiffness)
        self.c = float(contact_cfg.damping)
        self.mu = float(contact_cfg.friction)
        self.ct = float(contact_cfg.tangential_damping)
        self.world = world
        g = gripper_cfg
        tip_z = g.pad_length / 2 + g.tip_extension
        xs = (-g.pad_width / 2, 0.0, g.pad_width / 2)
        self._fingers = np.array([[x, 1.0, tip_z] for x in xs] + [[x, -1.0, tip_z] for x in xs])
        self._finger_y = g.finger_thickness / 2
        pz = -(g.pad_length / 2 + g.palm_offset)
        hx, hy = g.palm_half_size
        self._palm = np.array([[sx * hx, sy * hy, pz] for sx in (-1, 1) for sy in (-1, 1)])
        self._held_key = None
        self._probe_key = None
        self._probe_cache = None
        self._held_probes = np.zeros((0, 3))
        self._held_preload = np.zeros(0)

    def _probes(self, width, held):
        """Probe points (P, 3) in the tool frame, their depth preloads (P,), the largest
        preload and their stiffness shares (P,) (cached per width and held-object pose)."""
        hp, preload = self._held(held)
        key = (width, self._held_key)
        if key != self._probe_key:
            fingers = self._fingers.copy()
            fingers[:, 1] *= width / 2 + self._finger_y
            pre = np.concatenate([np.zeros(10), preload])
            share = np.array([1 / 3] * 6 + [1 / 4] * 4 + [1.0] * len(hp))
            self._probe_cache = (np.vstack([fingers, self._palm, hp]), pre, float(pre.max()), share)
            self._probe_key = key
        return self._probe_cache

    def _held(self, held):
        """Probe points (tool frame) and depth preloads of the held object (cached per pose)."""
        if held is None:
            self._held_key = None
            return np.zeros((0, 3)), np.zeros(0)
        key = (held.grasp_id, held.moves)
        if key != self._held_key:
            hx, hy, hz = np.asarray(held.spec.size) / 2
            cx, cy = (hx / math.sqrt(2), hy / math.sqrt(2)) if held.spec.shape == "bottle" else (hx, hy)
            local = np.array([[sx * cx, sy * cy, -hz] for sx in (-1, 1) for sy in (-1, 1)]     # bottom rim
                             + [[hx, 0, 0], [-hx, 0, 0], [0, hy, 0], [0, -hy, 0]])            # sides
            self._held_probes = held.p_rel + local @ held.R_rel.T
            self._held_preload = np.array([held.spec.mass * GRAVITY / (4 * self.k)] * 4 + [0.0] * 4)
            self._held_key = key
        return self._held_probes, self._held_preload

    def compute(self, p, R, v, w, width, held):
        """Contact wrenches in the base frame, torques about the end-effector origin.

        Returns ``(f_tool, tau_tool, f_held, tau_held)``: on the fingers/palm, and on
        the held object (zeros when nothing is held).

        ``held`` is the :class:`~smach_recovery.sim.gripper.HeldObject` or None.
        """
        zeros = _ZEROS
        local, pre, margin, share = self._probes(width, held)
        n_tool = 10
        r = local @ R.T                               # lever arms (base frame)
        pts = r + p
        pmin = pts.min(axis=0) - margin
        if pmin[2] > self.world.top_z():              # quick exit: above everything
            return zeros, zeros, zeros, zeros
        # ---- table half-space
        depth = self.world.table_z - pts[:, 2] + pre
        normals = []
        depths = []
        idx = []
        if depth.max() > 0:
            ii = np.nonzero(depth > 0)[0]
            idx.append(ii)
            depths.append(depth[ii])
            up = np.zeros((len(ii), 3))
            up[:, 2] = 1.0
            normals.append(up)
        # ---- OBBs (broad phase: AABB of the probes against the obstacles' AABBs)
        centres, rots, halves, _ = self.world.obstacles()
        lo, hi = self.world.obstacle_aabbs()
        pmax = pts.max(axis=0) + margin
        near = np.nonzero(((pmin <= hi) & (pmax >= lo)).all(axis=1))[0]
        if len(near):
            cb, Rb = centres[near], rots[near]
            loc = (pts[None] - cb[:, None]) @ Rb                     # (B, P, 3) obstacle frames
            pen = halves[near][:, None, :] - np.abs(loc) + pre[None, :, None]
            inside = (pen > 0).all(axis=2)
            if inside.any():
                bi, pi = np.nonzero(inside)
                pen_i = pen[bi, pi]
                axis = np.argmin(pen_i, axis=1)
                k = np.arange(len(bi))
                sign = np.where(loc[bi, pi, axis] < 0, -1.0, 1.0)
                idx.append(pi)
                depths.append(pen_i[k, axis])
                normals.append(Rb[bi, :, axis] * sign[:, None])
        if not idx:
            return zeros, zeros, zeros, zeros
        ii = np.concatenate(idx) if len(idx) > 1 else idx[0]
        dep = np.concatenate(depths) if len(idx) > 1 else depths[0]
        nrm = np.vstack(normals) if len(idx) > 1 else normals[0]
        rr = r[ii]
        vel = v + _cross(w[None, :], rr)
        vn = (vel * nrm).sum(axis=1)
        fn = np.maximum((self.k * dep - self.c * vn) * share[ii], 0.0)
        vt = vel - vn[:, None] * nrm
        svt = np.sqrt((vt * vt).sum(axis=1))
        scale = np.minimum(self.mu * fn, self.ct * svt) / np.maximum(svt, 1e-12)
        f = fn[:, None] * nrm - vt * scale[:, None]
        tau = _cross(rr, f)
        mine = ii < n_tool
        if mine.all():
            return f.sum(axis=0), tau.sum(axis=0), zeros, zeros
        other = ~mine
        return f[mine].sum(axis=0), tau[mine].sum(axis=0), f[other].sum(axis=0), tau[other].sum(axis=0)

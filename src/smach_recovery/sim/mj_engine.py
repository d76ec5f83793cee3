"""MuJoCo physics of the mock Baxter: the model of :mod:`.mj_scene`, stepped in control periods.

:class:`MjEngine` owns ``mujoco.MjModel`` / ``MjData`` and offers what the simulator needs:

* :meth:`arm_ctrl` -- the impedance controller's set-points (carriage slides and wrist hinges)
  for a tool pose and twist (velocity feed-forward through the actuators' damping);
* :meth:`step` -- ``n`` physics steps with the controls interpolated linearly from the last
  ones to the new ones (the robot's 100 Hz command stream, smoothly applied), optional
  per-step external wrenches on bodies; returns the sensor rows of every step;
* objects: :meth:`object_pose`, :meth:`place` (teleport, at rest), :meth:`park` (off to the
  parking shelf), :meth:`set_friction`; the box flaps: :meth:`set_flap`;
* :meth:`contacts` -- the active contacts as geom pairs and the force on the second.

No randomness here: the engine is deterministic given its calls.
"""

import math
import os

# headless by default: MuJoCo picks its OpenGL back-end (for the hand camera's renderer) when it
# is first imported -- GLFW unless MUJOCO_GL says otherwise, and GLFW needs a display
if not os.environ.get("MUJOCO_GL") and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from . import mj_loop
from .arm import quat_matrix
from .mj_scene import (ARM_JOINTS, FINGER_JOINTS, FLAP_HEIGHT_MAX, FLAP_SIDES, SENSOR_LAYOUT,
                       build_mjcf, object_body_name, object_geom_name, wrist_from_tool)

__all__ = ["MjEngine"]


_NO_CONTACTS = ([], [], [])


class MjEngine:
    """The MuJoCo model and data of one world (see the module docstring).

    Parameters
    ----------
    cfg : SimConfig
    use_c : bool
        Step through the compiled loop of :mod:`.mj_loop` when it is available (the same
        numbers as the Python loop, faster); False: always the Python loop.
    """

    def __init__(self, cfg, use_c=True):
        self.cfg = cfg
        self.xml = build_mjcf(cfg)
        m = self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(m)
        self.dt = float(m.opt.timestep)
        self.L = float(cfg.arm.wrist_pivot_offset)
        home = np.asarray(cfg.arm.home_pose, dtype=float)
        self.wrist_home = wrist_from_tool(home, self.L)
        qh = home[3:7] / np.linalg.norm(home[3:7])
        self.R_home_list = quat_matrix(qh).tolist()
        self.q_home_inv = (float(qh[0]), -float(qh[1]), -float(qh[2]), -float(qh[3]))
        self.arm_act = np.array([m.actuator(j).id for j in ARM_JOINTS])
        self.finger_act = np.array([m.actuator(j).id for j in FINGER_JOINTS])
        self.finger_qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in FINGER_JOINTS])
        self.finger_dadr = np.array([m.jnt_dofadr[m.joint(j).id] for j in FINGER_JOINTS])
        self.arm_dadr = np.array([m.jnt_dofadr[m.joint(j).id] for j in ARM_JOINTS])
        self.payload = 0.0                  # N of held weight the controller compensates
        pos_lin = [m.actuator(j).gainprm[0] for j in ARM_JOINTS]
        vel_lin = [-m.actuator(j).biasprm[2] for j in ARM_JOINTS]
        self.ff = np.array(vel_lin) / np.array(pos_lin)        # kv / kp: velocity feed-forward lead
        self.ff_list = self.ff.tolist()
        a = cfg.arm
        self.ff_acc = [a.compliance_time_constant ** 2] * 3 + [a.rotational_compliance_time_constant ** 2] * 3
        self._last_rates = None
        off, self.sensor = 0, {}
        for name, width in SENSOR_LAYOUT:
            self.sensor[name] = slice(off, off + width)
            off += width
        if off != m.nsensordata:
            raise RuntimeError(f"scene sensors {m.nsensordata} != layout {off}")
        self.n_sensor = off
        self.objects = [s.name for s in cfg.objects]
        self.obj_body = {n: m.body(object_body_name(n)).id for n in self.objects}
        self.obj_geom = {n: m.geom(object_geom_name(n)).id for n in self.objects}
        self.obj_geoms = {n: [g for g in range(m.ngeom) if m.geom_bodyid[g] == b] for n, b in self.obj_body.items()}
        self.geom_object = {g: n for n, gs in self.obj_geoms.items() for g in gs}
        self.obj_qadr = {n: m.jnt_qposadr[m.body_jntadr[b]] for n, b in self.obj_body.items()}
        self.obj_dadr = {n: m.jnt_dofadr[m.body_jntadr[b]] for n, b in self.obj_body.items()}
        self.obj_friction = {n: float(m.geom_friction[g, 0]) for n, g in self.obj_geom.items()}
        self.park_pose = {n: self.data.qpos[a:a + 7].copy() for n, a in self.obj_qadr.items()}
        self.pad_geom = (m.geom("pad0").id, m.geom("pad1").id)
        robot_bodies = {m.body(b).id for b in ("carriage", "hand", "gripper", "finger0", "finger1")}
        self.robot_geoms = {g for g in range(m.ngeom) if m.geom_bodyid[g] in robot_bodies}
        self.body_id = {b: m.body(b).id for b in ("carriage", "hand", "gripper")}
        tags = {s: s.replace("+", "p").replace("-", "m") for s in FLAP_SIDES}
        self.flap_geom = {s: m.geom(f"box_flap_{t}").id for s, t in tags.items()}
        self.flap_mocap = {s: int(m.body_mocapid[m.body(f"box_flap_{t}").id]) for s, t in tags.items()}
        self.wall_geom = {s: m.geom(f"box_wall_{t}").id for s, t in tags.items()}
        self.box_geoms = {g for g in range(m.ngeom) if m.geom_bodyid[g] == m.body("packaging_box").id}
        d = self.data
        a0 = int(self.arm_dadr[0])
        if not np.array_equal(self.arm_dadr, np.arange(a0, a0 + len(self.arm_dadr))):
            raise RuntimeError(f"scene: the arm's dofs {self.arm_dadr.tolist()} are not contiguous")
        # views into MjData kept for the stepping loop (the same memory for the data's life)
        self._ctrl_view, self._sensordata, self._xfrc_view = d.ctrl, d.sensordata, d.xfrc_applied
        self._qfrc_arm = d.qfrc_applied[a0:a0 + len(self.arm_dadr)]
        self._elliptic = m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
        # the compiled step loop (same numbers; None: the Python loop below)
        self._c_loop = mj_loop.load() if use_c else None
        self._model_ptr, self._data_ptr, self._arm_dof0 = m._address, d._address, a0
        self.ctrl = np.zeros(m.nu)
        self.ctrl[self.finger_act] = cfg.gripper.max_width / 2
        self.data.qpos[self.finger_qadr] = cfg.gripper.max_width / 2
        self.data.ctrl[:] = self.ctrl
        mujoco.mj_forward(m, self.data)

    # ------------------------------------------------------------------ arm
    def arm_ctrl(self, p, q, v, w, previous=None, dt=None):
        """Actuator set-points (6,) for tool position ``p``, quaternion ``q`` (wxyz), linear and
        angular velocity ``v``, ``w`` (base frame).  ``previous`` (6,) unwraps the hinge angles
        next to it; ``dt``: s since the previous call (acceleration feed-forward; None: none)."""
        L = self.L
        qw, qx, qy, qz = (float(x) for x in q)
        # the tool's z axis (third column of R(q)) times L: wrist -> tool
        r0 = L * 2 * (qx * qz + qw * qy)
        r1 = L * 2 * (qy * qz - qw * qx)
        r2 = L * (1 - 2 * (qx * qx + qy * qy))
        wh = self.wrist_home
        # the hand's rotation relative to its home orientation, M = R_home^T R(q), from the
        # quaternion product q_home^-1 q; then its z-y-x angles
        hw, hx, hy, hz = self.q_home_inv
        mw = hw * qw - hx * qx - hy * qy - hz * qz
        mx = hw * qx + hx * qw + hy * qz - hz * qy
        my = hw * qy - hx * qz + hy * qw + hz * qx
        mz = hw * qz + hx * qy - hy * qx + hz * qw
        m20 = 2 * (mx * mz - mw * my)
        b = math.asin(max(-1.0, min(1.0, -m20)))
        a = math.atan2(2 * (mx * my + mw * mz), 1 - 2 * (my * my + mz * mz))
        c = math.atan2(2 * (my * mz + mw * mx), 1 - 2 * (mx * mx + my * my))
        if previous is not None:                          # unwrap next to the previous set-point
            two_pi = 2 * math.pi
            a = previous[3] + (a - previous[3] + math.pi) % two_pi - math.pi
            b = previous[4] + (b - previous[4] + math.pi) % two_pi - math.pi
            c = previous[5] + (c - previous[5] + math.pi) % two_pi - math.pi
        # velocity feed-forward: wrist velocity v - w x r; Euler rates of the z-y-x chain from
        # omega = da z + db Rz(a) y + dc Rz(a) Ry(b) x (home frame), solved in closed form
        w0, w1, w2 = (float(x) for x in w)
        Rh = self.R_home_list                              # omega in the home frame: R_home^T w
        wl0 = Rh[0][0] * w0 + Rh[1][0] * w1 + Rh[2][0] * w2
        wl1 = Rh[0][1] * w0 + Rh[1][1] * w1 + Rh[2][1] * w2
        wl2 = Rh[0][2] * w0 + Rh[1][2] * w1 + Rh[2][2] * w2
        ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
        if abs(cb) > 1e-6:
            dc = (ca * wl0 + sa * wl1) / cb
            db = -sa * wl0 + ca * wl1
            da = wl2 + sb * dc
        else:
            da = db = dc = 0.0
        pos = (p[0] - r0 - wh[0], p[1] - r1 - wh[1], p[2] - r2 - wh[2], a, b, c)
        rates = (v[0] - (w1 * r2 - w2 * r1), v[1] - (w2 * r0 - w0 * r2), v[2] - (w0 * r1 - w1 * r0), da, db, dc)
        # acceleration feed-forward (m / kp, per axis) from the set-point's change over ``dt``:
        # the controller compensates the arm's own inertia, so without a load the hand follows
        # the set-point (Baxter's trajectory controller with its dynamics model)
        last = self._last_rates
        self._last_rates = rates
        ff, fa = self.ff_list, self.ff_acc
        if dt and last is not None:
            return np.array([pos[i] + ff[i] * rates[i] + fa[i] * (rates[i] - last[i]) / dt for i in range(6)])
        return np.array([pos[i] + ff[i] * rates[i] for i in range(6)])

    def compensate_payload(self, weight):
        """The controller carries ``weight`` N (a held object) as a feed-forward force on the
        carriage's z slide, as Baxter's controller settles a payload onto its set-point."""
        self.payload = float(weight)
        self._qfrc_arm[2] = self.payload              # qfrc_applied at the z slide's dof

    def set_arm(self, pose):
        """Put the arm at tool ``pose`` (7,) at rest (start-up / tests)."""
        d = self.data
        c = self.arm_ctrl(pose[:3], pose[3:7], np.zeros(3), np.zeros(3))
        self._last_rates = None
        qadr = [self.model.jnt_qposadr[self.model.joint(j).id] for j in ARM_JOINTS]
        d.qpos[qadr] = c
        d.qvel[:] = 0.0
        self.ctrl[self.arm_act] = c
        d.ctrl[:] = self.ctrl
        mujoco.mj_forward(self.model, d)

    # ------------------------------------------------------------------ stepping
    def step(self, n, c_from, c_to, k0, K, xfrc=None, out=None, arm_force=None):
        """``n`` physics steps of a control period of ``K`` steps, from its step ``k0``: the
        controls (nu,) ramp linearly from ``c_from`` (the period's start) to ``c_to`` (its end),
        so the physics does not depend on how a period is split into calls.  ``xfrc``: None or
        ``[(body id, (n, 6) wrench rows [force, torque about the body's centre of mass], base
        frame)]``; ``arm_force``: None or (n, 6) generalised forces on the arm's joints (the
        vibration), added to the payload feed-forward.  Returns the sensor rows (n, n_sensor)
        (into ``out`` if given)."""
        rows = np.empty((n, self.n_sensor)) if out is None else out
        if self._c_loop is not None and n:          # adds the payload, resets the forces itself
            self._loop_c(n, c_from, c_to, k0, K, xfrc, rows, arm_force)
        else:
            if arm_force is not None:               # the vibration on top of the payload feed-forward
                arm_force = np.array(arm_force, dtype=np.float64)
                arm_force[:, 2] += self.payload
            self._loop_py(n, c_from, c_to, k0, K, xfrc, rows, arm_force)
            for b, _ in xfrc or ():
                self._xfrc_view[b] = 0.0
            if arm_force is not None:
                self._qfrc_arm[:] = 0.0
                self._qfrc_arm[2] = self.payload
        self.ctrl[:] = self._ctrl_view
        return rows

    def _loop_py(self, n, c_from, c_to, k0, K, xfrc, rows, arm_force):
        """The steps of :meth:`step` in Python (``arm_force`` with the payload added)."""
        m, d = self.model, self.data
        C = c_from + np.outer(np.arange(k0 + 1, k0 + n + 1) / K, c_to - c_from)
        # the arrays are views into MjData made once per call (each attribute access builds one)
        ctrl, qfrc, sens, xf = self._ctrl_view, self._qfrc_arm, self._sensordata, self._xfrc_view
        step = mujoco.mj_step
        if xfrc:
            for k in range(n):
                ctrl[:] = C[k]
                if arm_force is not None:
                    qfrc[:] = arm_force[k]
                for b, wr in xfrc:
                    xf[b] = wr[k]
                step(m, d)
                rows[k] = sens
        elif arm_force is not None:
            for k in range(n):
                ctrl[:] = C[k]
                qfrc[:] = arm_force[k]
                step(m, d)
                rows[k] = sens
        else:
            for k in range(n):
                ctrl[:] = C[k]
                step(m, d)
                rows[k] = sens

    def _loop_c(self, n, c_from, c_to, k0, K, xfrc, rows, arm_force):
        """The steps of :meth:`step` through the compiled loop (:mod:`.mj_loop`; the same numbers)."""
        f64 = np.float64
        c_from = np.ascontiguousarray(c_from, dtype=f64)
        c_to = np.ascontiguousarray(c_to, dtype=f64)
        if not (rows.flags.c_contiguous and rows.dtype == f64 and rows.shape == (n, self.n_sensor)):
            raise ValueError(f"step: out must be a C-contiguous float64 ({n}, {self.n_sensor}) array")
        if arm_force is not None:                   # (n, 6) read in place: contiguous float64 rows
            arm_force = np.ascontiguousarray(arm_force, dtype=f64)
            if arm_force.shape != (n, len(self.arm_dadr)):
                raise ValueError(f"step: arm_force must be ({n}, {len(self.arm_dadr)}), got {arm_force.shape}")
        qptr = None if arm_force is None else arm_force.ctypes.data
        if xfrc:
            ids = np.array([b for b, _ in xfrc], dtype=np.intc)
            wr = np.ascontiguousarray(np.stack([np.asarray(w, dtype=f64)[:n] for _, w in xfrc]))
            xptr, iptr, nb = wr.ctypes.data, ids.ctypes.data, len(ids)
        else:
            xptr = iptr = None
            nb = 0
        self._c_loop(self._model_ptr, self._data_ptr, n, k0, K, c_from.ctypes.data, c_to.ctypes.data,
                     qptr, self._arm_dof0, len(self.arm_dadr), self.payload, iptr, nb, xptr, rows.ctypes.data)

    # ------------------------------------------------------------------ objects
    def object_pose(self, name):
        """(7,) pose of object ``name`` [x y z qw qx qy qz]."""
        a = self.obj_qadr[name]
        return self.data.qpos[a:a + 7].copy()

    def object_velocity(self, name):
        """(6,) linear (base frame) and angular velocity of object ``name``."""
        a = self.obj_dadr[name]
        return self.data.qvel[a:a + 6].copy()

    def place(self, name, pose):
        """Teleport object ``name`` to ``pose`` (7,), at rest (and awake)."""
        m, d = self.model, self.data
        a, v = self.obj_qadr[name], self.obj_dadr[name]
        q = np.asarray(pose, dtype=float).copy()
        q[3:7] /= np.linalg.norm(q[3:7])
        d.qpos[a:a + 7] = q
        d.qvel[v:v + 6] = 0.0
        d.qvel[v] = -0.0                 # bytewise non-zero: wakes a sleeping island (MuJoCo's rule)
        mujoco.mj_kinematics(m, d)

    def park(self, name):
        """Send ``name`` back to its spot on the parking shelf (not in the world)."""
        self.place(name, self.park_pose[name])

    def set_friction(self, name, scale):
        """Object ``name``'s sliding friction = its configured friction x ``scale``."""
        for g in self.obj_geoms[name]:
            self.model.geom_friction[g, 0] = self.obj_friction[name] * float(scale)

    def set_flap(self, side, height):
        """Raise the flap on box side ``side`` (``+x|-x|+y|-y``, box frame) ``height`` m above
        the wall top (0: folded away, below the table)."""
        m, d = self.model, self.data
        wall = self.wall_geom[side]
        top = float(d.geom_xpos[wall, 2] + m.geom_size[wall, 2])
        h = min(max(float(height), 0.0), FLAP_HEIGHT_MAX)
        k = self.flap_mocap[side]
        d.mocap_pos[k, 2] = top + h - FLAP_HEIGHT_MAX / 2 if h > 0 else self.cfg.world.table_z - 1.0
        mujoco.mj_kinematics(m, d)

    # ------------------------------------------------------------------ contacts
    def contacts(self):
        """Active contacts: ``(geom1 [k], geom2 [k], force on geom2 [k][3] base frame)`` as lists
        (from the solver's contact forces; a handful per period, so plain Python is fastest)."""
        d = self.data
        n = d.ncon
        if n == 0:
            return _NO_CONTACTS
        con = d.contact
        adr = con.efc_address[:n].tolist()
        exclude = con.exclude[:n].tolist()
        dim = con.dim[:n].tolist()
        geom = con.geom[:n].tolist()
        frame = con.frame[:n].tolist()
        f = d.efc_force
        elliptic = self._elliptic
        g1, g2, out = [], [], []
        for i in range(n):
            a = adr[i]
            if a < 0 or exclude[i] != 0:
                continue
            k = dim[i]
            if elliptic:
                fn = float(f[a])
                if k > 1:
                    t1, t2 = float(f[a + 1]), float(f[a + 2])
                else:
                    t1 = t2 = 0.0
            else:                                    # pyramidal: normal force = sum of the edges
                fn = float(f[a:a + 2 * (k - 1)].sum()) if k > 1 else float(f[a])
                t1 = t2 = 0.0
            r = frame[i]                             # rows: normal, tangent 1, tangent 2
            out.append([r[0] * fn + r[3] * t1 + r[6] * t2, r[1] * fn + r[4] * t1 + r[7] * t2,
                        r[2] * fn + r[5] * t1 + r[8] * t2])
            g1.append(geom[i][0])
            g2.append(geom[i][1])
        return g1, g2, out

    def tool_pose(self):
        """(7,) the tool site's pose now."""
        s = self.data.sensordata
        return np.concatenate([s[self.sensor["tool_pos"]], s[self.sensor["tool_quat"]]])

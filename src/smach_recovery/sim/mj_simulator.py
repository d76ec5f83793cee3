"""The mock Baxter on MuJoCo: the :class:`~smach_recovery.sim.simulator.Simulator` API over real
contact physics.

What MuJoCo computes (:mod:`.mj_scene`, :mod:`.mj_engine`): the arm under the impedance
controller, the fingers, every contact (pads, palm, fingertips against objects, table, box
walls and flaps; objects against each other), friction, falling, toppling, sliding, slipping out
of the grasp, and the wrist FT sensor's true wrench.  What stays as before: the trajectory
controller's saturated set-point filter (:class:`~.arm.CartesianArm` layer 1, at the robot's
100 Hz command rate), the world's bookkeeping (:class:`~.world.World`: object statuses, the
bin, the box slots), the co-worker, the anomaly injector and the sensor read-out models (bias,
drift, noise, spikes, taxels, the capacitive channel) applied to the physical quantities.

Time: physics steps of ``physics_dt``; a **control period** of ``arm.control_period`` (10 ms) on a
fixed grid (sim time 0, 10 ms, 20 ms, ...): at each period start the set-point filter, the
co-worker, the anomaly injector and the gripper logic run once, and during the period the
actuator set-points ramp linearly to the period's end values.  How ``advance`` is called (in
1 ms or 1 s pieces) does not change the physics.
"""

import math

import numpy as np
from scipy.signal import lfilter

from ..errors import ConfigError
from .anomalies import AnomalyInjector
from .api import (ACC, ANG, CX, GFORCE, GRASP, GRIPPING, MOVING, N_COLS, POS, QUAT, RNG_STREAMS, VEL, WIDTH,
                  SimulatorAPI, held_patch)
from .arm import CartesianArm, Trajectory, quat_matrix
from .config import SimConfig
from .forces import ARM, HELD_OBJECT, TOOL
from .coworker import Coworker
from .gripper import KINETIC_RATIO, GripperState, HeldObject, tool_extents
from . import mj_loop
from .mj_engine import MjEngine
from .streams import SensorBatch, quats_to_matrices
from .world import FALLING, HELD, IN_WORLD, PENDING, REMOVED, World

__all__ = ["MjSimulator", "RNG_STREAMS"]


# record table columns (one row per physics step): POS .. GRASP shared (api.py), and the loads
FT, EPW = slice(16, 22), slice(22, 28)          # FT sensor true wrench (sensor frame); endpoint wrench (base)

_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)
_ZERO6 = [0.0] * 6
_IN_WORLD = frozenset(IN_WORLD)
#: N: a pad touches an object when its normal force passes this
TOUCH_FORCE = 0.3
_TOUCH2 = TOUCH_FORCE ** 2
#: m/s: an object moving faster than this is not at rest (falling, sliding, pushed)
REST_SPEED = 0.03


def _as_slice(index):
    """``index`` (ints) as the equal slice when it is a run of consecutive ints, else as it is."""
    idx = [int(i) for i in index]
    if idx and idx == list(range(idx[0], idx[0] + len(idx))):
        return slice(idx[0], idx[0] + len(idx))
    return np.asarray(index)


class MjWorld(World):
    """:class:`World` whose objects live in a MuJoCo engine: a status change with a pose
    teleports the object (the co-worker placing it, a knock), pending/removed park it, and a
    raised flap becomes geometry."""

    def __init__(self, world_cfg, objects, engine):
        super().__init__(world_cfg, objects)
        self.engine = engine

    def set_status(self, name, status, pose=None, teleport=True):
        super().set_status(name, status, pose)
        if not teleport:
            return
        if status in (PENDING, REMOVED):
            self.engine.park(name)
        elif pose is not None:
            self.engine.place(name, pose)

    def set_box_flap(self, side, height):
        super().set_box_flap(side, height)
        self.engine.set_flap(side, height)



class MjGripper:
    """Baxter's electric gripper on MuJoCo fingers: the commanded opening ramps at ``speed``;
    closing on an object the fingers stop on it and squeeze with (at most) ``grip_force``;
    the held object is whatever both pads touch.  ``slip_gain`` scales the held object's
    friction (the OS injection hook)."""

    #: m the finger command runs past a blocked finger: enough for the full squeeze (force limit)
    SQUEEZE_MARGIN = 0.012

    def __init__(self, cfg, engine):
        self.cfg = cfg
        self.engine = engine
        self.width = float(cfg.max_width)
        self.target = float(cfg.max_width)
        self.command_width = float(cfg.max_width)       # the ramped finger command (opening, m)
        self.force = 0.0
        self.moving = False
        self.held = None
        self.blocked = False
        self._grasps = 0
        self._gain = 1.0
        self._lost = 0
        self._p_meas = None
        self._sliding = False

    @property
    def slip_gain(self):
        return self._gain

    @slip_gain.setter
    def slip_gain(self, gain):
        self._gain = float(gain)
        if self.held is not None:
            self.engine.set_friction(self.held.name, self._gain * (KINETIC_RATIO if self._sliding else 1.0))

    def state(self):
        return GripperState(self.width, self.moving, self.held is not None,
                            self.held.name if self.held else None, self.force)

    def command(self, width):
        self.target = float(width)
        self.moving = abs(self.target - self.width) > 1e-4 or (self.held is not None and self.target < self.width)

    def control(self, period):
        """The finger set-point (half opening, m) at the end of the next period of ``period`` s."""
        c = self.cfg
        step = c.speed * period
        cmd = self.command_width
        if self.target > cmd:
            cmd = min(self.target, cmd + step)
        else:
            cmd = max(self.target, cmd - step)
            if self.blocked:                          # the motor stops on the object, squeezing
                cmd = max(cmd, self.width - 2 * self.SQUEEZE_MARGIN)
        self.command_width = cmd
        return cmd / 2

    def drop_held(self):
        """Forget the held object (released, slipped out, removed)."""
        if self.held is not None:
            self.engine.set_friction(self.held.name, 1.0)
        self.held = None
        self._gain = 1.0
        self._sliding = False
        self.force = 0.0
        if self.target < self.width:
            self.moving = True

    def update(self, t, period, width, tool_pose, pad_objects, pad_force, finger_speed, poses, specs):
        """After a period: the measured opening ``width`` and squeeze, grasp / release.
        Returns ``'grasp'``, ``'release'`` or None."""
        c = self.cfg
        event = None
        self.width = float(width)
        both = pad_objects[0] & pad_objects[1]
        self.blocked = bool(pad_objects[0] and pad_objects[1])
        held = self.held

        def relative(name, rotation=True):
            """Object ``name``'s position (and rotation, or the tool-to-base inverse to make it
            with) in the tool frame."""
            Rt = quat_matrix(tool_pose[3:7]).T      # tool -> base, inverted
            pose = poses[name]
            p_rel = Rt @ (pose[:3] - tool_pose[:3])
            return (p_rel, Rt @ quat_matrix(pose[3:7])) if rotation else (p_rel, Rt)

        if held is None and both and self.target < self.width:
            name = min(both)
            if len(both) > 1:                         # the one nearest the tool axis
                name = min(both, key=lambda n: float(np.linalg.norm(poses[n][:2] - tool_pose[:2])))
            p_rel, R_rel = relative(name)
            self._grasps += 1
            spec = specs[name]
            self.held = HeldObject(name, spec, p_rel, R_rel, tool_extents(spec, R_rel), self.width, self._grasps)
            self._gain = 1.0
            self._lost = 0
            self._p_meas = None
            self._sliding = False
            event = "grasp"
        elif held is not None:
            if held.name in pad_objects[0] or held.name in pad_objects[1]:
                self._lost = 0
            else:
                self._lost += 1
            if self._lost >= 3:                       # 30 ms without a pad on it: let go / slipped out
                self.drop_held()
                event = "release"
            else:
                p_rel, Rt = relative(held.name, rotation=False)      # the rotation only if it moved
                last = self._p_meas if self._p_meas is not None else held.p_rel
                v = (p_rel - last) / period
                self._p_meas = p_rel
                held.slip_v = v if float(v @ v) > 0.01 ** 2 else None
                # static vs kinetic friction (MuJoCo has one coefficient): a sliding object
                # meets 0.8 of the grip's static friction, so a slip runs on instead of stopping
                # as soon as the motion's inertia is gone
                sliding = held.slip_v is not None
                if sliding != self._sliding:
                    self._sliding = sliding
                    self.engine.set_friction(held.name, self._gain * (KINETIC_RATIO if sliding else 1.0))
                # where it sits on the pads (tactile patch, extents) at 0.2 mm resolution: the
                # rubber's sub-millimetre give under the arm's vibration is not a move
                if float(np.abs(p_rel - held.p_rel).max()) > 2e-4:
                    held.p_rel, held.R_rel = p_rel, Rt @ quat_matrix(poses[held.name][3:7])
                    held.extents = tool_extents(held.spec, held.R_rel)
                    held.moves += 1
        self.force = (pad_force[0] + pad_force[1]) / 2 if (self.held is not None or self.blocked) else 0.0
        if abs(self.target - self.width) < 1e-3 and finger_speed < 0.005:
            self.moving = False
        elif self.target < self.width and self.blocked and self.force >= 0.9 * c.grip_force:
            self.moving = False
        elif self.target > self.width or not self.blocked:
            self.moving = (finger_speed > 0.002 or abs(self.command_width - self.width) > 1e-3
                           or abs(self.target - self.command_width) > 1e-6)
        return event


class MjSimulator(SimulatorAPI):
    """The mock Baxter on MuJoCo (``Simulator(cfg)`` builds one; the API is :class:`SimulatorAPI`).

    Parameters
    ----------
    config : SimConfig
    """

    def __init__(self, config):
        if not isinstance(config, SimConfig):
            raise ConfigError(f"Simulator needs a SimConfig, got {type(config).__name__}")
        self._init_common(config)
        self.engine = MjEngine(config)
        self.K = max(1, int(round(config.arm.control_period / self.dt)))
        self.period = self.K * self.dt
        self.world = MjWorld(config.world, config.objects, self.engine)
        self.specs = {s.name: s for s in config.objects}
        self.arm = CartesianArm(config.arm, self.period)
        self.gripper = MjGripper(config.gripper, self.engine)
        self.coworker = Coworker(config.coworker, self.world, self.rngs["coworker"])
        self._init_readouts(config)
        self.last_contact = (_ZERO3, _ZERO3)
        self.anomalies = AnomalyInjector(self, config.anomalies, self.rngs["anomalies"])
        self._c_from = self.engine.ctrl.copy()
        self._c_to = self.engine.ctrl.copy()
        self._arm_c = mj_loop.function("smr_arm_period") if self.engine._c_loop is not None else None
        self._contacts_c = self._contact_sorter()
        # index arrays as slices where they are runs (a slice indexes a few times faster)
        self._arm_ctrl_idx, self._finger_ctrl_idx, self._finger_dofs = (
            _as_slice(self.engine.arm_act), _as_slice(self.engine.finger_act), _as_slice(self.engine.finger_dadr))
        if self._arm_c is not None:                 # the arrays the compiled law works in
            self._arm_prm, self._arm_io = self._arm_law_parameters(), np.zeros(44)
            self._arm_prm_ptr, self._arm_io_ptr = self._arm_prm.ctypes.data, self._arm_io.ctypes.data
        a = config.arm
        self._vib_phi = math.exp(-self.dt / a.vibration_time_constant)
        std = np.array([a.vibration_accel_std] * 3 + [a.vibration_angular_accel_std] * 3)
        self._vib_scale = (math.sqrt(1 - self._vib_phi ** 2) * std) if std.any() else None
        self._vib_gain = np.array([a.effective_mass] * 3 + [a.effective_inertia] * 3)
        self._vib_state = np.zeros((1, 6))
        self._vib_buf, self._vib_at = None, 0
        sn = self.engine.sensor
        if not (sn["tool_pos"].stop == sn["tool_quat"].start and sn["tool_quat"].stop == sn["tool_linvel"].start
                and sn["tool_linvel"].stop == sn["tool_angvel"].start):
            raise RuntimeError("scene: the tool's pose and twist sensors are not adjacent")
        self._tool_state = slice(sn["tool_pos"].start, sn["tool_angvel"].stop)
        if sn["finger_pos"].stop != sn["pad_touch"].start:
            raise RuntimeError("scene: the finger position and pad touch sensors are not adjacent")
        self._fingers_pads = slice(sn["finger_pos"].start, sn["pad_touch"].stop)
        self._rows_c = None
        if self.engine._c_loop is not None:
            if sn["ft_force"].stop != sn["ft_torque"].start or (FT.start, EPW.start, WIDTH, GFORCE, MOVING) != (
                    16, 22, 28, 29, 30):
                raise RuntimeError("the record layout is not the one smr_rows (mj_loop) writes")
            self._rows_c = mj_loop.function("smr_rows")
            self._rows_layout = np.array([sn["tool_pos"].start, sn["ft_force"].start, sn["finger_pos"].start,
                                          sn["pad_touch"].start, sn["arm_force"].start], dtype=np.intc)
            self._rows_layout_ptr = self._rows_layout.ctypes.data
        self._sync_arm(self.engine.data.sensordata, None)
        self._grip_key = None
        g, gate = self._grip_columns()
        self._last_row = self._rows(self.engine.data.sensordata[None].copy(), g[None], np.array([gate]))[0]

    def advance(self, duration):
        """Integrate ``duration`` seconds; returns the :class:`SensorBatch` of that interval
        (a remainder below ``physics_dt`` carries to the next call)."""
        n = self._steps_due(duration)
        t0 = self.time
        eng = self.engine
        sd = np.empty((n, eng.n_sensor))
        grip_cols = np.zeros((n, GRASP - MOVING + 1))      # MOVING .. GRASP per step
        gate = np.zeros(n)                                 # 1 where the pads' force is a squeeze
        done = 0
        while done < n:
            k0 = self._steps % self.K
            if k0 == 0:
                self._control_period()
            m = min(n - done, self.K - k0)
            xfrc = self._xfrc(m) if self.external_forces else None
            eng.step(m, self._c_from, self._c_to, k0, self.K, xfrc, out=sd[done:done + m],
                     arm_force=self._vibration(m))
            grip_cols[done:done + m], gate[done:done + m] = self._grip_columns()
            self._steps += m
            done += m
            if self._steps % self.K == 0:
                self._sync_arm(sd[done - 1], None)
        # the record table: N_COLS columns of records and the dynamic channel's response (2)
        table = np.empty((max(n, 1) + 1, N_COLS + 2))
        rows = table[:, :N_COLS]
        rows[0] = self._last_row
        if n:
            if self._rows_c is not None:             # the same numbers in C
                self._rows_c(sd.ctypes.data, n, eng.n_sensor, self._rows_layout_ptr, grip_cols.ctypes.data,
                             GRASP - MOVING + 1, gate.ctypes.data, eng.payload, self.cfg.gripper.sensor_offset,
                             self.dt, table.ctypes.data, N_COLS + 2)
            else:
                self._rows(sd, grip_cols, gate, out=rows[1:])
                np.subtract(rows[1:, VEL], rows[:-1, VEL], out=rows[1:, ACC])
                rows[1:, ACC] /= self.dt
            self._last_row = rows[n].copy()
            self._sync_arm(eng.data.sensordata, rows[n, ACC])
            self._sync_objects()
        else:
            rows[1] = rows[0]
        return self._sensors(t0, table, n)

    # ------------------------------------------------------------------ the control period
    def _control_period(self):
        t = self.time
        eng, grip, world = self.engine, self.gripper, self.world
        self._sync_objects()
        pad_objects, f_tool, f_sup = self._sorted_contacts()
        w0, w1, p0, p1 = eng._sensordata[self._fingers_pads].tolist()     # finger_pos, pad_touch
        pad_force = [p0, p1]
        finger_speed = max(abs(v) for v in eng.data.qvel[self._finger_dofs].tolist())
        # the tool and object poses matter only to a grasp being made or held
        if grip.held is not None or (pad_objects[0] and pad_objects[1]):
            tool_pose = eng.tool_pose()
            poses = {n: world.objects[n].pose for n in world.placed()}
        else:
            tool_pose = poses = None
        event = grip.update(t, self.period, w0 + w1, tool_pose, pad_objects, pad_force, finger_speed, poses,
                            self.specs)
        if event == "grasp":
            world.set_status(grip.held.name, HELD, teleport=False)
        elif event == "release":
            pass                                       # _sync_objects reclassifies it (falling / resting)
        held = grip.held
        eng.compensate_payload(held.spec.mass * 9.81 if held is not None else 0.0)
        self.last_contact = (f_tool, f_sup)
        self._squish(t, f_tool + f_sup, self.period)
        if t >= self.coworker.next_time:
            placed = self.coworker.update(t, self._hand_footprint())
            if placed is not None:            # the hand that put it there (seen by the hand camera)
                self._hand_over(placed)
        if t >= self.anomalies.next_time:
            self.anomalies.update(t)
        c = self._c_to.copy()
        c[self._arm_ctrl_idx] = self._arm_setpoints(t + self.period)
        c[self._finger_ctrl_idx] = grip.control(self.period)
        self._c_from, self._c_to = self._c_to, c

    def _arm_setpoints(self, t):
        """The arm's actuator set-points (6,) for the end of the period due at ``t``: the
        set-point filter one period on (:meth:`CartesianArm.step_setpoint`), then Baxter's
        impedance set-points (:meth:`MjEngine.arm_ctrl`) -- in C when the compiled loop is in
        use (``smr_arm_period`` of :mod:`.mj_loop`: the same numbers, ~9 µs a period instead of ~24)."""
        arm, eng = self.arm, self.engine
        prev = self._c_to[self._arm_ctrl_idx]
        if self._arm_c is None:
            pc, vc, qc, wc = arm.step_setpoint(t, self.period)
            return eng.arm_ctrl(pc, qc, vc, wc, previous=prev, dt=self.period)
        src = arm.reference_source(t)
        io = self._arm_io
        last = eng._last_rates
        io[13:38] = arm._pc + arm._vc + arm._qc + arm._wc + prev.tolist() + (list(last) if last is not None else _ZERO6)
        if isinstance(src, Trajectory):              # sampled in C
            buf = src.packed()
            self._arm_c(self._arm_io_ptr, self._arm_prm_ptr, last is not None, buf.ctypes.data, len(src.t),
                        src.t_end, t)
        else:
            p_r, q_r, v_r, w_r = src
            io[:13] = p_r + q_r + v_r + w_r
            self._arm_c(self._arm_io_ptr, self._arm_prm_ptr, last is not None, None, 0, 0.0, 0.0)
        v = io.tolist()
        arm._pc, arm._vc, arm._qc, arm._wc = v[13:16], v[16:19], v[19:23], v[23:26]
        eng._last_rates = tuple(v[32:38])
        return io[38:44].copy()

    def _arm_law_parameters(self):
        """The constants of the compiled control law (see ``smr_arm_period`` in :mod:`.mj_loop`)."""
        arm, eng, c = self.arm, self.engine, self.cfg.arm
        om = arm.omega
        prm = [om * om, 2 * om, c.velocity_feedforward, c.max_linear_acceleration, c.max_linear_velocity,
               c.max_angular_acceleration, c.max_angular_velocity, self.period, eng.L]
        prm += [float(x) for x in eng.wrist_home] + list(eng.q_home_inv)
        prm += [x for row in eng.R_home_list for x in row] + list(eng.ff_list) + list(eng.ff_acc)
        return np.array(prm, dtype=np.float64)

    def _sorted_contacts(self):
        """This period's contacts as :meth:`_classify_contacts` sorts them -- in C when the
        compiled loop is in use and the cones are elliptic (``smr_contacts`` of :mod:`.mj_loop`: the
        same numbers)."""
        if self._contacts_c is None:
            return self._classify_contacts(self.engine.contacts())
        held = self.gripper.held
        self._contacts_c(self.engine._data_ptr, *self._contacts_args,
                         self._obj_index[held.name] if held is not None else -1, _TOUCH2,
                         self._con_f_ptr, self._con_touch_ptr)
        m0, m1 = self._con_touch.tolist()
        if m0 or m1:
            names = self._obj_names
            touching = tuple({names[i] for i in range(len(names)) if mask >> i & 1} for mask in (m0, m1))
        else:
            touching = (set(), set())
        f = self._con_f
        return touching, f[:3].copy(), f[3:].copy()

    def _contact_sorter(self):
        """The compiled contact sort and its constant arguments (None: sort in Python)."""
        eng = self.engine
        fn = mj_loop.function("smr_contacts") if eng._c_loop is not None and eng._elliptic else None
        if fn is None:
            return None
        self._obj_names = list(eng.obj_geoms)
        if len(self._obj_names) > 30:
            return None                               # the touch masks hold 30 objects
        self._obj_index = {n: i for i, n in enumerate(self._obj_names)}
        ngeom = eng.model.ngeom
        robot = np.zeros(ngeom, dtype=np.intc)
        robot[sorted(eng.robot_geoms)] = 1
        owner = np.full(ngeom, -1, dtype=np.intc)
        for i, n in enumerate(self._obj_names):
            owner[list(eng.obj_geoms[n])] = i
        self._con_arrays = (robot, owner)             # kept alive: C reads them every period
        self._contacts_args = (robot.ctypes.data, owner.ctypes.data, int(eng.pad_geom[0]), int(eng.pad_geom[1]))
        self._con_f, self._con_touch = np.zeros(6), np.zeros(2, dtype=np.intc)
        self._con_f_ptr, self._con_touch_ptr = self._con_f.ctypes.data, self._con_touch.ctypes.data
        return fn

    def _classify_contacts(self, contacts):
        """(objects touching pad 0 / pad 1 (sets), environment force on the robot (3,), on the
        held object (3,)), base frame."""
        eng = self.engine
        held = self.gripper.held
        held_name = held.name if held is not None else None
        pads = eng.pad_geom
        touching = (set(), set())
        # the sums in Python floats, in contact order (the same doubles as numpy's in-place adds)
        t0 = t1 = t2 = s0 = s1 = s2 = 0.0
        robot = eng.robot_geoms
        owner = eng.geom_object
        for g1, g2, f in zip(*contacts):
            r1, r2 = g1 in robot, g2 in robot
            if r1 and r2:
                continue
            if r1 or r2:
                if r1:
                    rg, og, fr = g1, g2, [-f[0], -f[1], -f[2]]         # fr: force on the robot geom
                else:
                    rg, og, fr = g2, g1, f
                name = owner.get(og)
                if name is not None and rg in pads and fr[0] * fr[0] + fr[1] * fr[1] + fr[2] * fr[2] > TOUCH_FORCE ** 2:
                    touching[pads.index(rg)].add(name)
                if name is None or name != held_name:
                    t0 += fr[0]
                    t1 += fr[1]
                    t2 += fr[2]
            elif held_name is not None:
                n1, n2 = owner.get(g1), owner.get(g2)
                if n2 == held_name and n1 != held_name:
                    s0 += f[0]
                    s1 += f[1]
                    s2 += f[2]
                elif n1 == held_name and n2 != held_name:
                    s0 -= f[0]
                    s1 -= f[1]
                    s2 -= f[2]
        return touching, np.array([t0, t1, t2]), np.array([s0, s1, s2])

    def _sync_arm(self, sd, acc):
        v = sd[self._tool_state].tolist()        # tool_pos, tool_quat, tool_linvel, tool_angvel
        qw, qx, qy, qz = v[3:7]
        n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        self.arm.sync(v[0:3], [qw / n, qx / n, qy / n, qz / n], v[7:10], v[10:13],
                      [0.0, 0.0, 0.0] if acc is None else acc.tolist())

    def _sync_objects(self):
        """World poses from the physics; moving objects reclassified (falling, or resting in the
        box / bin / on the table).  Sleeping objects have not moved."""
        eng, w = self.engine, self.world
        held = self.gripper.held
        held_name = held.name if held is not None else None
        awake = eng.data.body_awake.tolist()
        body = eng.obj_body
        off_table = []
        for name, obj in w.objects.items():              # World.placed(), in its order
            if obj.status not in _IN_WORLD:
                continue
            if held_name == name:
                obj.pose = eng.object_pose(name)
                if obj.status != HELD:
                    w.set_status(name, HELD, teleport=False)
                continue
            if not awake[body[name]] and obj.status != FALLING:
                continue
            pose = obj.pose = eng.object_pose(name)
            where = w.resting_place(pose[:3].tolist())
            if where is None:                            # past the table's edge: it drops off
                off_table.append(name)
                continue
            v0, v1, v2 = eng.object_velocity(name)[:3].tolist()
            status = FALLING if v0 * v0 + v1 * v1 + v2 * v2 > REST_SPEED ** 2 else where
            if status == FALLING:
                obj.fall_status = where
            if status != obj.status:
                w.set_status(name, status, teleport=False)
        for name in off_table:
            self._off_the_table(name)

    def _off_the_table(self, name):
        """``name`` rolled or slid past the table's edge (``world.table_min`` / ``table_max``; the
        physics' table is an unbounded plane, on which a bottle on its side rolls on for good):
        it falls to the floor, out of the world -- parked, logged in :attr:`off_table_log` -- and
        the co-worker picks it up and puts it back in the bin later."""
        self.off_table_log.append((self.time, name))
        self.remove_object(name, requeue=True, by_hand=False)

    # ------------------------------------------------------------------ nominal vibration
    #: physics steps of vibration drawn and filtered at once (the same numbers as step by step)
    VIBRATION_BLOCK = 1000

    def _vibration(self, m):
        """(m, 6) generalised forces of the arm's vibration for the next ``m`` steps: a coloured
        (AR(1), ``vibration_time_constant``) acceleration of ``vibration_accel_std`` /
        ``vibration_angular_accel_std`` on the arm's mass and the wrist's inertia (sub-millimetre
        jitter), or None when both are 0.  Drawn ``VIBRATION_BLOCK`` steps ahead from the arm's
        own random stream (the stream and the filter run in step order, so the forces do not
        depend on the block size or on how ``advance`` is called)."""
        if self._vib_scale is None:
            return None
        buf, at = self._vib_buf, self._vib_at
        if buf is None or at + m > len(buf):
            rest = buf[at:] if buf is not None else np.zeros((0, 6))
            k = max(self.VIBRATION_BLOCK, m - len(rest))
            e = self.rngs["arm"].standard_normal((k, 6)) * self._vib_scale
            d, self._vib_state = lfilter([1.0], [1.0, -self._vib_phi], e, axis=0, zi=self._vib_state)
            buf, at = np.vstack([rest, d * self._vib_gain]), 0
            self._vib_buf = buf
        self._vib_at = at + m
        return buf[at:at + m]

    # ------------------------------------------------------------------ external forces
    def _xfrc(self, m):
        """Per-step wrenches on bodies for the next ``m`` steps from the active external forces."""
        eng = self.engine
        d = eng.data
        t0 = self.time
        ts = t0 + self.dt * np.arange(m)
        R = quat_matrix(self.arm.q)
        tool = self.arm.p
        out = {}
        keep = []
        for ef in self.external_forces:
            if t0 < ef.end:
                keep.append(ef)
            scale = np.array([ef.scale(t) for t in ts])
            if not scale.any():
                continue
            if ef.link == HELD_OBJECT:
                if self.gripper.held is None:
                    continue
                body = eng.obj_body[self.gripper.held.name]
            elif ef.link == TOOL:
                body = eng.body_id["gripper"]
            else:
                body = eng.body_id["carriage"]
            f = np.asarray(ef.force, float)
            lever_ee = R @ np.asarray(ef.point, float)            # application point - tool origin
            if ef.link == ARM:
                # a push on the forearm moves the wrist (carriage) and turns the forearm, which
                # carries the hand: its torque about the end effector acts on the hand
                parts = ((body, np.concatenate([f, _ZERO3])),
                         (eng.body_id["hand"], np.concatenate([_ZERO3, np.cross(lever_ee, f)])))
            else:
                lever = tool + lever_ee - d.xipos[body]
                parts = ((body, np.concatenate([f, np.cross(lever, f)])),)
            for b, wrench in parts:
                out.setdefault(b, np.zeros((m, 6)))
                out[b] += scale[:, None] * wrench[None]
        self.external_forces = keep
        return list(out.items())

    # ------------------------------------------------------------------ records
    def _grip_columns(self):
        """The gripper's record columns MOVING..GRASP (one row) and the squeeze gate, now."""
        grip = self.gripper
        held = grip.held
        # the same until the gripper's state or the held object's seat changes (HeldObject.moves)
        key = (grip.moving, grip.blocked, -1 if held is None else held.grasp_id, -1 if held is None else held.moves)
        if key == self._grip_key:
            return self._grip_cols
        out = np.zeros(GRASP - MOVING + 1)
        out[0] = grip.moving
        out[GRIPPING - MOVING] = held is not None
        if held is not None:
            out[CX - MOVING:] = held_patch(held, self.cfg.tactile.line_width)
        out.flags.writeable = False                   # shared by the calls until the key changes
        self._grip_key, self._grip_cols = key, (out, float(held is not None or grip.blocked))
        return self._grip_cols

    def _rows(self, sd, grip_cols, gate, out=None):
        """Record rows (n, N_COLS) of sensor rows ``sd`` (n, n_sensor) and the gripper's columns
        (written into ``out`` if given; every column but ACC, which needs the previous row)."""
        s = self.engine.sensor
        n = len(sd)
        rows = np.zeros((n, N_COLS)) if out is None else out
        rows[:, POS] = sd[:, s["tool_pos"]]
        rows[:, QUAT] = sd[:, s["tool_quat"]]
        rows[:, VEL] = sd[:, s["tool_linvel"]]
        rows[:, ANG] = sd[:, s["tool_angvel"]]
        # MuJoCo's force sensor: what the parent exerts on the gripper; the FT reports the load
        # the gripper puts on the sensor (tool weight along +tool z when pointing down)
        np.negative(sd[:, s["ft_force"]], out=rows[:, FT.start:FT.start + 3])
        np.negative(sd[:, s["ft_torque"]], out=rows[:, FT.start + 3:FT.stop])
        self._endpoint_true(sd, rows[:, FT], out=rows[:, EPW])
        np.add(sd[:, s["finger_pos"].start], sd[:, s["finger_pos"].start + 1], out=rows[:, WIDTH])
        pads = s["pad_touch"].start
        np.add(sd[:, pads], sd[:, pads + 1], out=rows[:, GFORCE])
        rows[:, GFORCE] /= 2.0                                   # the pads' mean
        rows[:, GFORCE] *= gate
        rows[:, MOVING:GRASP + 1] = grip_cols
        return rows

    def _endpoint_true(self, sd, ft, out):
        """Baxter's joint-torque view of the load (n, 6) into ``out``, base frame, torque about the
        tool: minus the impedance actuators' effort.  Gravity compensation carries the gripper
        (Baxter knows its mass), so an empty, still hand reads ~0 and a held object its weight.
        ``ft``: the FT sensor's rows (n, 6), the load on it in the sensor frame."""
        eng = self.engine
        frc = sd[:, eng.sensor["arm_force"]]
        np.negative(frc[:, :3], out=out[:, :3])
        out[:, 2] -= eng.payload                     # the payload feed-forward is effort too
        # torques: the hinge efforts are generalised forces of the z-y-x chain; use the FT torque
        # seen in the base frame about the tool as the hand's share (what the wrist carries)
        R = quats_to_matrices(sd[:, eng.sensor["tool_quat"]])
        off = self.cfg.gripper.sensor_offset          # sensor -> tool (0, 0, offset), tool frame
        tau_tool = ft[:, 3:6].copy()                  # - off x f
        tau_tool[:, 0] += off * ft[:, 1]
        tau_tool[:, 1] -= off * ft[:, 0]
        # R tau as ((R_i0 t0 + R_i1 t1) + R_i2 t2), the order smr_rows (mj_loop) computes it in
        np.add(R[:, :, 0] * tau_tool[:, 0:1] + R[:, :, 1] * tau_tool[:, 1:2], R[:, :, 2] * tau_tool[:, 2:3],
               out=out[:, 3:6])
        return out

    # ------------------------------------------------------------------ queries
    def object_poses(self):
        """Dict name -> (7,) pose of every object currently in the world."""
        return {n: self.world.objects[n].pose.copy() for n in self.world.placed()}

    # ------------------------------------------------------------------ sensors
    def _sensors(self, t0, table, n_steps):
        """The SensorBatch of ``[t0, now)`` from the record ``table`` (n_steps + 1 rows, or 2 for no
        step; its last two columns are filled here with the dynamic channel's response)."""
        t1 = self.time
        rows = table[:, :N_COLS]
        resp = table[:, N_COLS:]
        resp[0] = self.dynamic.last_output()
        if n_steps:
            q = rows[1:, QUAT]
            w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
            a = rows[1:, ACC]                                # acceleration along the tool's y (closing) axis
            acc_y = (a[:, 0] * 2 * (x * y - w * z) + a[:, 1] * (1 - 2 * (x * x + z * z))
                     + a[:, 2] * 2 * (y * z + w * x))
            resp[1:] = self.dynamic.filter(rows[1:, GFORCE], acc_y)
        else:
            resp[1] = resp[0]
        at = self._stream_sampler(t0, t1, table)
        ts, r = at("wrench")
        wrench = self.ft.corrupt(ts, r[:, FT])
        te, r = at("endpoint")
        pose, twist = self._endpoint_readout(te, r)
        ep_wrench = self.endpoint_model.sample(te, r[:, EPW])
        pads = self._pad_and_gripper_readouts(at, t1 - t0, N_COLS)
        return SensorBatch(t_start=t0, t_end=t1, endpoint_t=te, endpoint_pose=pose, endpoint_twist=twist,
                           endpoint_wrench=ep_wrench, wrench_t=ts, wrench=wrench, **pads)

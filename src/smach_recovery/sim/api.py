"""The mock Baxter's public command/query API and the sensor read-out.

:class:`SimulatorAPI` is mixed into the MuJoCo world :class:`~.mj_simulator.MjSimulator`
(kept apart from the physics so that another engine or the real robot's interface can
implement the same API).  It expects ``cfg``, ``dt``, ``_steps``, ``arm`` (a
:class:`~.arm.CartesianArm`), ``gripper``, ``world``, ``coworker``, ``anomalies``,
``external_forces``, ``active_tag``, ``clocks``, ``rngs``, ``tactile``, ``dynamic``,
``squish_log`` and ``_squish_time``; the physics and the wrench read-outs are the world's own.

Record tables (one row per physics step) share the columns of :data:`POS` .. :data:`GRASP`;
columns 16-27 are the world's own loads.
"""

import math

import numpy as np

from ..errors import DataError
from ..geometry import as_pose, quat_to_matrix, quat_yaw
from .anomalies import DISTURBANCE_KINDS
from . import mj_loop
from .arm import Trajectory, validate_trajectory
from .forces import ExternalForce
from .streams import StreamClock, interp_index, interp_rows
from .tactile import DynamicModel, TactileModel
from .wrench import EndpointWrenchModel, FTSensor
from .world import IN_BIN, IN_BOX, ON_TABLE, PENDING, REMOVED

__all__ = ["SimulatorAPI", "RNG_STREAMS", "POS", "QUAT", "VEL", "ANG", "ACC", "WIDTH", "GFORCE", "MOVING",
           "GRIPPING", "CX", "CZ", "HX", "HZ", "GRASP", "N_COLS", "held_patch"]

POS, QUAT, VEL, ANG, ACC = slice(0, 3), slice(3, 7), slice(7, 10), slice(10, 13), slice(13, 16)
WIDTH, GFORCE, MOVING, GRIPPING, CX, CZ, HX, HZ, GRASP = range(28, 37)
N_COLS = 37

#: one child random stream per component, in this order (new components are appended, so existing
#: streams -- and the world -- do not change)
RNG_STREAMS = ("coworker", "arm", "wrench", "endpoint", "tactile", "dynamic", "gripper", "anomalies",
               "sensor_faults")


def held_patch(held, line_width):
    """``(cx, cz, hx, hz, grasp id)``: where a held object presses on the pads (tool x, z) and the
    half sizes of its patch -- a bottle's line contact ``line_width`` wide along its axis."""
    ext, bottle = held.extents, held.spec.shape == "bottle"
    axis = held.R_rel[:, 2]
    lw = line_width / 2
    vertical = abs(axis[2]) >= abs(axis[0])
    return (held.p_rel[0], held.p_rel[2], lw if bottle and vertical else ext[0],
            lw if bottle and not vertical else ext[2], held.grasp_id)


class SimulatorAPI:
    """The commands, queries and read-outs common to both worlds (docs/mock_baxter.md, "API")."""

    #: the hand is "at the bin" below this height above the table (m): the co-worker keeps clear
    HAND_KEEP_OUT_HEIGHT = 0.45

    # ------------------------------------------------------------------ set-up
    def _init_common(self, config):
        """The configuration, the physics step and the random streams (before the components)."""
        self.config = config
        self.cfg = config                    # short alias
        self.dt = float(config.physics_dt)
        seqs = np.random.SeedSequence(config.seed).spawn(len(RNG_STREAMS))
        self.rngs = {name: np.random.default_rng(s) for name, s in zip(RNG_STREAMS, seqs)}

    # ------------------------------------------------------------------ the co-worker's hand (camera only)
    #: s the co-worker's hand stays in view after putting an object down or taking one away
    HAND_LINGER = 0.6
    #: the way the hand withdraws (unit): up and away across the table, where the co-worker stands
    HAND_AWAY = np.array([0.45, 0.0, 0.89])

    def _hand_event(self, t0, t1, where):
        """The co-worker's hand is at ``where`` (3,) from ``t0`` to ``t1`` s, then withdraws over
        :attr:`HAND_LINGER` s.  Only the hand camera shows it (no contact, no physics)."""
        events = self.__dict__.setdefault("_hand_events", [])
        events.append((float(t0), float(t1), np.asarray(where, dtype=float).copy()))
        del events[:-20]

    def _hand_over(self, name):
        """The co-worker's hand just above object ``name`` (it puts it down or takes it away)."""
        obj = self.world.objects[name]
        self._hand_event(self.time, self.time, np.asarray(obj.pose[:3], dtype=float)
                         + [0.0, 0.0, 0.5 * float(obj.spec.size[2]) + 0.02])

    def coworker_hand(self, t=None):
        """(3,) where the co-worker's hand is at sim time ``t`` (default now), None if out of the
        scene: by an object it has just put in the bin or taken away, on the arm while it pushes."""
        t = self.time if t is None else float(t)
        for t0, t1, where in reversed(self.__dict__.get("_hand_events", ())):
            if t0 <= t <= t1 + self.HAND_LINGER:
                s = max(0.0, t - t1) / self.HAND_LINGER
                return where + 0.35 * s * self.HAND_AWAY
        return None

    def _init_readouts(self, config):
        """The sensor read-out models, stream clocks and the bookkeeping both worlds keep."""
        # the compiled read-out helpers (mj_loop: the same numbers as numpy / scipy), or None
        c_filter = mj_loop.function("smr_lfilter1")
        self._interp_c = mj_loop.function("smr_interp")
        self.ft = FTSensor(config.wrench_noise, config.gripper, self.rngs["wrench"])
        self.endpoint_model = EndpointWrenchModel(config.endpoint_noise, self.rngs["endpoint"], c_filter=c_filter)
        self.tactile = TactileModel(config.tactile, config.gripper, self.rngs["tactile"])
        # a left pad dead for the whole run, as in some of the real recordings (its own stream:
        # drawing it changes no other random number of the world)
        self.tactile.dead[0] = bool(self.rngs["sensor_faults"].uniform() < config.tactile.dead_pad_probability)
        self.dynamic = DynamicModel(config.dynamic, self.dt, self.rngs["dynamic"], c_filter=c_filter)
        r = config.rates
        self.clocks = {"endpoint": StreamClock(r.endpoint_state), "wrench": StreamClock(r.wrench),
                       "tactile": StreamClock(r.tactile_static), "dynamic": StreamClock(r.tactile_dynamic),
                       "gripper": StreamClock(r.gripper_state)}
        self.external_forces = []
        self.active_tag = 0
        self.squish_log = []                 # sim times the squish detection paused the arm
        self.off_table_log = []              # (sim time, name): objects that rolled off the table
        self._squish_time = 0.0
        self._steps = 0
        self._pending = 0.0                  # requested time not yet integrated (< dt)

    # ------------------------------------------------------------------ time
    @property
    def time(self):
        """Sim seconds since start (a multiple of ``physics_dt``)."""
        return self._steps * self.dt

    def _steps_due(self, duration):
        """Physics steps an ``advance(duration)`` runs: durations that are not multiples of
        ``physics_dt`` are honoured on average (the remainder carries to the next call, so
        wall-clock driven callers do not drift)."""
        duration = float(duration)
        if not math.isfinite(duration) or duration < 0:
            raise DataError(f"advance duration must be a finite number >= 0 s, got {duration!r}")
        self._pending += duration
        n = int(math.floor(self._pending / self.dt + 1e-9))
        self._pending = max(0.0, self._pending - n * self.dt)
        return n

    # ------------------------------------------------------------------ commands
    def command_trajectory(self, times, poses):
        """Track ``poses`` (N, 7) at ``times`` (N,) seconds from now (replaces any running one).

        Raises
        ------
        DataError, WorkspaceError
        """
        a = self.cfg.arm
        times, poses = validate_trajectory(times, poses, a.workspace_min, a.workspace_max)
        self.arm.command(Trajectory(self.time, self.arm.pose(), times, poses))

    def stop(self):
        """Hold the current pose."""
        self.arm.command(None)

    @property
    def trajectory_active(self):
        """True until the last waypoint is due, reached within tolerance and the arm is still."""
        return not self.arm.settled(self.time)

    def command_gripper(self, width):
        """Move the fingers to ``width`` m in ``[0, max_width]`` (closing stops on an object)."""
        width = float(width)
        if not math.isfinite(width) or not 0.0 <= width <= self.cfg.gripper.max_width + 1e-12:
            raise DataError(f"gripper width must be in [0, {self.cfg.gripper.max_width}] m, got {width!r}")
        self.gripper.command(width)

    def add_external_force(self, force):
        """Apply an :class:`ExternalForce` (anomaly injection); expired ones are dropped."""
        if not isinstance(force, ExternalForce):
            raise DataError(f"add_external_force needs an ExternalForce, got {type(force).__name__}")
        self.external_forces.append(force)
        # the hand that pushes: at the application point, on the side it pushes from
        pose = self.endpoint_pose()
        f = np.asarray(force.force, dtype=float)
        at = pose[:3] + quat_to_matrix(pose[3:]) @ np.asarray(force.point, dtype=float)
        at = at - 0.06 * f / max(float(np.linalg.norm(f)), 1e-9)
        self._hand_event(force.start, force.start + force.duration, at)

    def set_active_tag(self, tag):
        """The running task node / skill tag (0 idle); drives the anomaly injector."""
        tag = int(tag)
        if tag != self.active_tag:
            self.active_tag = tag
            self.anomalies.on_tag(self.time, tag)

    def inject(self, kind, delay=0.0, **params):
        """Inject anomaly ``kind`` (HC|TC|OS|NO|WC) now or ``delay`` s from now (see
        :meth:`AnomalyInjector.inject`); it appears in :attr:`anomaly_log` at its onset.  The
        nominal disturbances ``brush`` and ``ft_glitch`` (:meth:`AnomalyInjector.disturb`) are not
        anomalies: they are kept in ``anomalies.disturbances``, never in the log."""
        if kind in DISTURBANCE_KINDS:
            self.anomalies.disturb(kind, delay=delay, **params)
        else:
            self.anomalies.inject(kind, delay=delay, **params)

    @property
    def anomaly_log(self):
        """Ground truth: the :class:`AnomalyRecord` of every anomaly so far (onset order)."""
        return sorted(self.anomalies.log, key=lambda r: r.onset)

    def remove_object(self, name, requeue=False, by_hand=True):
        """Take object ``name`` out of the world (e.g. the co-worker grabs it back).

        ``requeue``: the co-worker puts it back into the bin later (last in its queue, after its
        usual delay); otherwise it is gone for good.  ``by_hand``: the co-worker's hand is seen
        taking it (the hand camera); False for an object that left by itself (off the table)."""
        obj = self._object(name)
        if obj.pose is not None and by_hand:
            self._hand_over(name)
        if self.gripper.held is not None and self.gripper.held.name == name:
            self.gripper.drop_held()
        if name in self.coworker.order:
            self.coworker.order.remove(name)
        self.world.set_status(name, REMOVED)
        obj.pose = None
        if requeue:
            self.world.set_status(name, PENDING)
            self.coworker.requeue(name, self.time)

    def place_object(self, name, pose):
        """Put object ``name`` at ``pose`` (7,) resting (e.g. a co-worker moving it, or a test setup).

        Its status becomes bin/box/table from where it is; a held object is let go first.
        """
        obj = self._object(name)
        pose = as_pose(pose, f"pose of {name}")
        if self.gripper.held is not None and self.gripper.held.name == name:
            self.gripper.drop_held()
        if name in self.coworker.order:
            self.coworker.order.remove(name)
        w = self.world
        status = IN_BOX if w.in_box_footprint(pose[:2]) else (IN_BIN if w.in_bin(pose[:2]) else ON_TABLE)
        w.set_status(name, status, pose)
        return obj

    # ------------------------------------------------------------------ queries
    def gripper_state(self):
        return self.gripper.state()

    def endpoint_pose(self):
        return self.arm.pose()

    def endpoint_twist(self):
        return self.arm.twist()

    def object_info(self, name):
        return self._object(name).spec

    def box_pose(self):
        return self.world.box_pose()

    def box_slots(self):
        """(S, 3) place slots in the box frame (``world.box.slots``; 6 by default)."""
        return self.world.box_slots()

    def world_summary(self):
        out = self.world.summary(len(self.coworker.placed))
        out["sensor_faults"] = {"dead_tactile_pads": [f for f in range(2) if self.tactile.dead[f]]}
        out["scene"] = self.scene_view()
        return out

    def scene_view(self):
        """What a person next to the robot sees of the cell (the scripted operator's input):
        the box wall's top height, the flaps standing on it (side -> m above the wall top), how
        far the held object hangs below the tool (m; None without one) and its half width, the
        box's slot centres (base xy) and the objects standing in the box (xy, top z, half
        width)."""
        w = self.world
        held = self.gripper.held
        hang = None
        if held is not None and held.name in w.objects:
            obj = w.objects[held.name].pose
            hang = max(0.0, float(self.arm.state_list()[2]) - (float(obj[2]) - float(held.spec.size[2]) / 2))
        slots = (w.box_R @ w.box_slots().T).T + w.box_origin
        in_box = [{"name": n, "xy": [float(v) for v in w.objects[n].pose[:2]],
                   "top": float(w.objects[n].pose[2] + w.objects[n].spec.size[2] / 2),
                   "half": float(np.max(w.objects[n].spec.size[:2]) / 2)}
                  for n in w.placed((IN_BOX,)) if held is None or n != held.name]
        return {"box_wall_top": float(w.box_origin[2] + w.box_wall_height),
                "flaps": {k: float(v) for k, v in w.flaps.items()},
                "held_object": None if held is None else held.name, "held_hang": hang,
                "held_half": None if held is None else float(np.max(held.spec.size[:2]) / 2),
                "box_slots": [[float(v) for v in q[:2]] for q in slots], "box_yaw": float(w.box_yaw),
                "box_objects": in_box,
                # what stands in the bin and on the table: name, centre xy, yaw (rad), half
                # extents along the object's own x and y, top z, shape
                "table_objects": [_table_object(n, w.objects[n]) for n in w.placed((IN_BIN, ON_TABLE))
                                  if held is None or n != held.name]}

    def _object(self, name):
        if name not in self.world.objects:
            raise DataError(f"unknown object {name!r}; objects are {sorted(self.world.objects)}")
        return self.world.objects[name]

    def _hand_footprint(self):
        """Footprint (xy, yaw, half extents) of the gripper and what it holds while it is
        down near the table, else None."""
        p = self.arm.state_list()
        if p[2] - self.world.table_z > self.HAND_KEEP_OUT_HEIGHT:
            return None
        half = 0.07                                      # palm / open fingers
        held = self.gripper.held
        if held is not None:
            half = max(half, float(np.max(held.spec.size[:2])) / 2 + 0.02)
        return (np.array(p[:2], dtype=float), 0.0, np.array([half, half]))

    def _squish(self, t, f, dt):
        """Baxter's squish detection: an environment contact force above ``arm.squish_force``
        for ``arm.squish_time`` pauses the trajectory for ``arm.squish_pause`` s (``dt``: s since
        the last check)."""
        a = self.cfg.arm
        if not (a.squish_enabled or self.anomalies.squish_armed) or a.squish_pause <= 0 \
                or float(f @ f) <= a.squish_force ** 2:
            self._squish_time = 0.0
            return
        self._squish_time += dt
        if self._squish_time >= a.squish_time and self.arm.pause(t, a.squish_pause):
            self.squish_log.append(t)
            self._squish_time = 0.0

    # ------------------------------------------------------------------ sensors
    def _stream_sampler(self, t0, t1, table):
        """``at(stream) -> (stamps, table rows interpolated at them)`` for the samples of
        ``[t0, t1)`` (each stream's clock advances; one interpolation per distinct rate)."""
        takes, by_rate = {}, {}
        for k, c in self.clocks.items():         # clocks of one rate share their stamps
            hit = by_rate.get((c.rate, c.next))
            if hit is None:
                hit = by_rate[(c.rate, c.next)] = (c.take(t1), c.next)
                takes[k] = hit[0]
            else:
                c.next = hit[1]
                takes[k] = hit[0].copy()              # each batch field its own array
        cache = {}
        dt = self.dt
        interp = self._interp_c

        def at(stream):
            ts = takes[stream]
            key = self.clocks[stream].rate
            if key not in cache:
                if interp is not None and table.flags.c_contiguous:
                    out = np.empty((len(ts), table.shape[1]))
                    interp(table.ctypes.data, len(table), table.shape[1], ts.ctypes.data, len(ts), t0, dt,
                           out.ctypes.data)
                    cache[key] = out
                else:
                    i, f = interp_index(ts, t0, dt, len(table))
                    cache[key] = interp_rows(table, i, f)
            return ts, cache[key]
        return at

    def _endpoint_readout(self, te, r):
        """Endpoint pose (read-out noise added) and true twist at stamps ``te`` from rows ``r``."""
        pose = r[:, 0:7].copy()
        if len(te):
            pose[:, 3:] /= np.sqrt((pose[:, 3:] ** 2).sum(axis=1))[:, None]
            pose[:, :3] += self.rngs["endpoint"].standard_normal((len(te), 3)) * self.cfg.endpoint_noise.position_std
        return pose, r[:, VEL.start:ANG.stop].copy()           # [v w]: adjacent columns

    def _pad_and_gripper_readouts(self, at, span, resp_col):
        """The tactile, dynamic and gripper-state fields of a :class:`SensorBatch` (a dict);
        ``resp_col``: the table column of the dynamic channel's high-passed response."""
        tt, r = at("tactile")
        acc_norm = np.sqrt((r[:, ACC] ** 2).sum(axis=1))
        tactile = self.tactile.sample(tt, span, r[:, GFORCE] * (r[:, GRIPPING] > 0.5), r[:, CX:HZ + 1],
                                      np.round(r[:, GRASP]), acc_norm)
        td, r = at("dynamic")
        dynamic = self.dynamic.sample(r[:, resp_col:resp_col + 2])
        tg, r = at("gripper")
        width = r[:, WIDTH] + self.rngs["gripper"].standard_normal(len(tg)) * self.cfg.endpoint_noise.gripper_width_std
        return dict(tactile_t=tt, tactile=tactile, dynamic_t=td, dynamic=dynamic,
                    gripper_t=tg, gripper_width=np.maximum(width, 0.0), gripper_force=r[:, GFORCE],
                    gripper_moving=r[:, MOVING] > 0.5, gripper_gripping=r[:, GRIPPING] > 0.5)


def _table_object(name, obj):
    """One entry of :meth:`SimulatorAPI.scene_view`'s ``table_objects``."""
    return {"name": name, "xy": [float(v) for v in obj.pose[:2]], "yaw": quat_yaw(obj.pose[3:]),
            "half": [float(obj.spec.size[0]) / 2, float(obj.spec.size[1]) / 2],
            "top": float(obj.pose[2] + obj.spec.size[2] / 2), "shape": obj.spec.shape}

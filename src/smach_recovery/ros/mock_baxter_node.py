"""The mock Baxter: runs the simulation core against the wall clock and speaks
the real robot's ROS interface.

Parameters
----------
~config : str, default ``config/mock_baxter.yaml``
    The simulation YAML (seed, rates, arm, gripper, world, co-worker, noise).
~seed : int            overrides ``seed`` in the YAML
~rates/<stream> : int  overrides a stream rate (endpoint_state, wrench, tactile_static, tactile_dynamic)
~loop_rate : float, default 100   simulation/publication loop rate (Hz); samples are published in batches
~settle_timeout : float, default 2  simulated s after a trajectory's last waypoint before the action aborts (obstructed)
~tf_rate : float, default 30      rate of the ground-truth tf frames
~ground_truth_tf : bool, default true   publish the objects' and the box's true frames on tf (false when
    the AprilTag goal node supplies them from the camera)
~truth_prefix : str, default ""    with ~ground_truth_tf false, publish the true frames under this prefix
    instead (e.g. ``truth/``: ``truth/object_<name>``), to check the camera's frames against them
~camera : bool, default the config's ``camera.enabled``   render Baxter's left hand camera (MuJoCo,
    its own thread at ``camera.rate``, never waited for by the physics: sim/mj_camera.py)

Publishes
---------
/robot/limb/right/endpoint_state (smach_recovery/EndpointState)
/robotiq_force_torque_wrench (geometry_msgs/WrenchStamped)
/TactileSensor4/StaticData (smach_recovery/StaticData), /TactileSensor4/Dynamic (smach_recovery/Dynamic)
/robot/end_effector/right_gripper/state (smach_recovery/GripperState)
tf: base -> right_gripper; base -> object_<name>, base -> packaging_box (~ground_truth_tf)
With ~camera: /cameras/left_hand_camera/image (sensor_msgs/Image, rgb8),
/cameras/left_hand_camera/camera_info (sensor_msgs/CameraInfo), static tf base -> left_hand_camera
(the optical frame)

Provides
--------
/robot/limb/right/follow_cartesian_trajectory (action smach_recovery/FollowCartesianTrajectory)
/robot/end_effector/right_gripper/command (smach_recovery/GripperCommand)
/mock_baxter/world_summary (smach_recovery/GetJson)
/mock_baxter/inject_anomaly (smach_recovery/InjectAnomaly): the co-worker causes HC/TC/OS/NO/WC, or a nominal
    disturbance that is no anomaly (brush, ft_glitch: false-alarm bait, never in the ground truth)
/mock_baxter/anomaly_log (smach_recovery/GetJson): ground truth of every anomaly so far

Subscribes
----------
/smach_recovery/skill_tag (smach_recovery/SkillTag): the running node, which drives the
    anomaly plan of the ``anomalies:`` config section (as in batch mode)
"""

import json
import threading
import time
import warnings

import actionlib
import numpy as np
import rospy
import tf2_ros
from geometry_msgs.msg import WrenchStamped

from smach_recovery.msg import (Dynamic, DynamicData, EndpointState, FollowCartesianTrajectoryAction, SkillTag,
                                FollowCartesianTrajectoryResult, FollowCartesianTrajectoryFeedback,
                                GripperState, StaticData, TaxelArray)
from smach_recovery.srv import (GetJson, GetJsonResponse, GripperCommand, GripperCommandResponse, InjectAnomaly,
                                InjectAnomalyResponse)

from ..errors import SmachRecoveryError
from ..sim import SimConfig, Simulator, WorkspaceError, mj_loop
from . import names
from .batch_publisher import BatchPublisher
from .convert import msg_to_pose, pose_to_msg, stamped_transforms, twist_to_msg, wrench_to_msg
from .params import load_node_config

__all__ = ["MockBaxterNode", "main"]

#: s a sensor subscriber may block the (synchronous) publication before rospy drops its connection
SEND_TIMEOUT = 0.25


class MockBaxterNode:
    def __init__(self, cfg: SimConfig, loop_rate=100.0, tf_rate=30.0, base_frame="base", settle_timeout=2.0,
                 ground_truth_tf=True, camera=None, truth_prefix=""):
        self.sim = Simulator(cfg)
        self.lock = threading.RLock()
        self.ground_truth_tf = bool(ground_truth_tf)
        self.truth_prefix = "" if self.ground_truth_tf else str(truth_prefix or "")
        self.camera = None
        if cfg.camera.enabled if camera is None else camera:
            from .camera_publisher import CameraPublisher
            self.camera = CameraPublisher(cfg, self.lock, base_frame=base_frame, stamp=self._stamp)
        self.loop_period = 1.0 / float(loop_rate)
        self.settle_timeout = float(settle_timeout)
        self.lag_max = 0.0                   # s the simulation fell behind the wall clock (worst)
        self.tf_period = 1.0 / float(tf_rate)
        self.base_frame = base_frame
        self.t0 = None                      # ROS time of sim time 0
        self.dropped_goals = 0
        # synchronous publishers, written from the BatchPublisher's thread only (ros/batch_publisher.py:
        # a queued rospy publisher costs ~80 us of CPU per message, a synchronous one ~7)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="The publisher should be created with an explicit",
                                    category=SyntaxWarning)
            self.pub_state = rospy.Publisher(names.ENDPOINT_STATE, EndpointState, queue_size=None)
            self.pub_wrench = rospy.Publisher(names.WRENCH, WrenchStamped, queue_size=None)
            self.pub_static = rospy.Publisher(names.TACTILE_STATIC, StaticData, queue_size=None)
            self.pub_dynamic = rospy.Publisher(names.TACTILE_DYNAMIC, Dynamic, queue_size=None)
            self.pub_gripper = rospy.Publisher(names.GRIPPER_STATE, GripperState, queue_size=None)
        self._sensor_pubs = (self.pub_wrench, self.pub_static, self.pub_dynamic, self.pub_state, self.pub_gripper)
        self._seen_connections = [None] * len(self._sensor_pubs)   # the connection lists guarded last
        self.publisher = BatchPublisher(self._publish, max_batches=max(1, int(round(0.5 * float(loop_rate)))),
                                        on_error=self._on_publish_error, name="mock_baxter_sensors")
        self.tf = tf2_ros.TransformBroadcaster()
        self.srv_gripper = rospy.Service(names.GRIPPER_COMMAND, GripperCommand, self._on_gripper)
        self.srv_summary = rospy.Service(names.WORLD_SUMMARY, GetJson, self._on_summary)
        self.srv_inject = rospy.Service(names.INJECT_ANOMALY, InjectAnomaly, self._on_inject)
        self.srv_truth = rospy.Service(names.ANOMALY_GROUND_TRUTH, GetJson, self._on_truth)
        self.sub_tag = rospy.Subscriber(names.SKILL_TAG, SkillTag, self._on_tag, queue_size=10)
        self.action = actionlib.SimpleActionServer(names.TRAJECTORY_ACTION, FollowCartesianTrajectoryAction,
                                                   execute_cb=self._on_trajectory, auto_start=False)
        self.action.register_preempt_callback(self._on_preempt)
        self.holds = []                      # (wall time, sim time) of every hold on a cancel
        self._msg_wrench = WrenchStamped()
        self._msg_wrench.header.frame_id = "robotiq_ft_frame"
        self._msg_static = StaticData()
        self._msg_static.header.frame_id = "right_gripper"
        self._msg_static.taxels = [TaxelArray(), TaxelArray()]
        self._msg_dynamic = Dynamic()
        self._msg_dynamic.data = [DynamicData(), DynamicData()]
        self._msg_state = EndpointState()
        self._msg_state.header.frame_id = base_frame
        self._msg_grip = GripperState()

    # ------------------------------------------------------------------ loop
    def spin(self):
        self.publisher.start()
        self.action.start()
        self.t0 = rospy.Time.now().to_sec()
        if self.camera is not None:
            self.camera.start()
        wall0 = time.monotonic()
        next_tf = 0.0
        dropped_seen = 0
        while not rospy.is_shutdown():
            target = time.monotonic() - wall0
            with self.lock:
                lag = target - self.sim.time
                self.lag_max = max(self.lag_max, lag)
                if lag > 0:
                    batch = self.sim.advance(min(lag, 0.1))   # never jump more than 100 ms at once
                else:
                    batch = None
            if batch is not None:
                self.publisher.offer(batch)
                if self.publisher.dropped > dropped_seen:
                    dropped_seen = self.publisher.dropped
                    rospy.logwarn_throttle(10.0, "mock_baxter: %d sensor batches dropped (a subscriber is not "
                                           "reading)" % dropped_seen)
                if self.camera is not None:
                    self.camera.offer(self.sim)
            if lag > 1.0:
                rospy.logwarn_throttle(10.0, "mock_baxter: simulation %.2f s behind the wall clock (machine "
                                       "overloaded); sensor stamps follow the simulation" % lag)
            if self.sim.time >= next_tf:
                self._publish_tf()
                next_tf = self.sim.time + self.tf_period
            sleep = self.loop_period - ((time.monotonic() - wall0) - target)
            if sleep > 0:
                time.sleep(sleep)

    def _on_publish_error(self, exc):
        if not rospy.is_shutdown():
            rospy.logwarn_throttle(10.0, "mock_baxter: publishing a sensor batch failed: %s" % exc)

    def _stamp(self, t):
        return rospy.Time.from_sec(self.t0 + float(t))

    def _guard_connections(self):
        """Give every subscriber connection of the sensor publishers a send timeout: a synchronous
        publisher writes to one subscriber after the other, so a subscriber that stops reading (a
        stopped process, its socket buffers full) would hold up every other one.  After
        ``SEND_TIMEOUT`` s rospy drops that connection (any error in a connection's write closes
        it) and the others go on.  Uses rospy's publisher internals (``impl.connections``, a list
        rospy replaces whenever a subscriber comes or goes, of TCPROS transports with a
        ``socket``); where they are missing nothing is done."""
        for k, pub in enumerate(self._sensor_pubs):
            conns = getattr(getattr(pub, "impl", None), "connections", None)
            if conns is None or conns is self._seen_connections[k]:
                continue
            self._seen_connections[k] = conns
            for conn in list(conns):
                sock = getattr(conn, "socket", None)
                if sock is not None:
                    try:
                        sock.settimeout(SEND_TIMEOUT)
                    except OSError:
                        pass                                # closed meanwhile

    def _publish(self, b):
        self._guard_connections()
        m = self._msg_wrench
        for t, w in zip(b.wrench_t, b.wrench):
            m.header.stamp = self._stamp(t)
            wrench_to_msg(w, m.wrench)
            self.pub_wrench.publish(m)
        s = self._msg_static
        for t, tax in zip(b.tactile_t, b.tactile):
            s.header.stamp = self._stamp(t)
            s.taxels[0].values = tax[0].tolist()
            s.taxels[1].values = tax[1].tolist()
            self.pub_static.publish(s)
        d = self._msg_dynamic
        for t, v in zip(b.dynamic_t, b.dynamic):
            d.header.stamp = self._stamp(t)
            d.data[0].value = float(v[0])
            d.data[1].value = float(v[1])
            self.pub_dynamic.publish(d)
        e = self._msg_state
        for t, p, tw, w in zip(b.endpoint_t, b.endpoint_pose, b.endpoint_twist, b.endpoint_wrench):
            e.header.stamp = self._stamp(t)
            pose_to_msg(p, e.pose)
            twist_to_msg(tw, e.twist)
            wrench_to_msg(w, e.wrench)
            self.pub_state.publish(e)
        if len(b.gripper_t):
            gm = self._msg_grip
            gm.max_width = float(self.sim.config.gripper.max_width)
            for t, w, moving, gripping in zip(b.gripper_t, b.gripper_width, b.gripper_moving, b.gripper_gripping):
                gm.header.stamp = self._stamp(t)
                gm.width, gm.moving, gm.gripping = float(w), bool(moving), bool(gripping)
                self.pub_gripper.publish(gm)

    def _publish_tf(self):
        with self.lock:
            stamp = self._stamp(self.sim.time)
            frames = {}
            if self.ground_truth_tf or self.truth_prefix:
                pre = self.truth_prefix
                frames = {pre + "object_" + n: p for n, p in self.sim.object_poses().items()}
                frames[pre + "packaging_box"] = self.sim.box_pose()
            frames["right_gripper"] = self.sim.endpoint_pose()
        self.tf.sendTransform(stamped_transforms(stamp, self.base_frame, frames))

    # ------------------------------------------------------------ interfaces
    def _on_trajectory(self, goal):
        result = FollowCartesianTrajectoryResult()
        times = np.asarray(goal.time_from_start, dtype=float)
        try:
            poses = np.array([msg_to_pose(p) for p in goal.poses], dtype=float).reshape(-1, 7)
            if len(times) != len(poses) or len(times) == 0:
                raise ValueError(f"{len(times)} times but {len(poses)} poses (need equal, non-zero)")
            with self.lock:
                self.sim.command_trajectory(times, poses)
        except (SmachRecoveryError, ValueError) as exc:
            self.dropped_goals += 1
            result.error_code = -2 if isinstance(exc, WorkspaceError) else -1
            result.error_string = f"rejected trajectory: {exc}"
            rospy.logwarn("mock_baxter: %s", result.error_string)
            with self.lock:
                pose_to_msg(self.sim.endpoint_pose(), result.final_pose)
            self.action.set_aborted(result, result.error_string)
            return
        duration = float(times[-1]) if len(times) else 0.0
        with self.lock:
            start = self.sim.time                 # sim time: a loaded machine slows sim and deadline alike
        deadline = start + duration + self.settle_timeout
        feedback = FollowCartesianTrajectoryFeedback()
        rate = rospy.Rate(50)
        while not rospy.is_shutdown():
            if self.action.is_preempt_requested():
                with self.lock:
                    self.sim.stop()
                    pose_to_msg(self.sim.endpoint_pose(), result.final_pose)
                result.error_code, result.error_string = -3, "preempted"
                self.action.set_preempted(result, "preempted")
                return
            with self.lock:
                active = self.sim.trajectory_active
                pose = self.sim.endpoint_pose()
                now = self.sim.time
            if not active:
                break
            if now > deadline:                   # obstructed: hold where we are, report it
                with self.lock:
                    self.sim.stop()
                    pose_to_msg(self.sim.endpoint_pose(), result.final_pose)
                result.error_code = -4
                result.error_string = (f"trajectory did not reach its last waypoint within "
                                       f"{duration + self.settle_timeout:.2f} s (obstructed?)")
                self.action.set_aborted(result, result.error_string)
                return
            feedback.progress = min(1.0, (now - start) / max(duration, 1e-6))
            pose_to_msg(pose, feedback.pose)
            self.action.publish_feedback(feedback)
            rate.sleep()
        pose_to_msg(pose, result.final_pose)
        result.error_code, result.error_string = 0, ""
        self.action.set_succeeded(result)

    def _on_preempt(self):
        """A cancel of the running trajectory (e.g. an anomaly flag): hold at once, in this
        callback -- not at the execute loop's next 20 ms tick."""
        with self.lock:
            self.sim.stop()
            self.holds.append((time.time(), self.sim.time))
            del self.holds[:-1000]

    def _on_gripper(self, req):
        try:
            with self.lock:
                self.sim.command_gripper(float(req.width))
        except (SmachRecoveryError, ValueError) as exc:
            with self.lock:
                g = self.sim.gripper_state()
            return GripperCommandResponse(False, float(g.width), bool(g.gripping), f"rejected: {exc}")
        deadline = time.monotonic() + 5.0
        time.sleep(0.02)
        while req.wait and time.monotonic() < deadline and not rospy.is_shutdown():
            with self.lock:
                g = self.sim.gripper_state()
            if not g.moving:
                break
            time.sleep(0.01)
        with self.lock:
            g = self.sim.gripper_state()
        return GripperCommandResponse(True, float(g.width), bool(g.gripping), "")

    def _on_tag(self, msg):
        with self.lock:
            self.sim.set_active_tag(int(msg.tag))

    def _on_inject(self, req):
        try:
            params = json.loads(req.params_json) if req.params_json.strip() else {}
            if not isinstance(params, dict):
                raise ValueError(f"params_json must be a JSON object, got {req.params_json!r}")
            with self.lock:
                self.sim.inject(req.kind, delay=float(req.delay), **params)
        except (SmachRecoveryError, ValueError, TypeError) as exc:
            return InjectAnomalyResponse(False, f"rejected: {exc}")
        return InjectAnomalyResponse(True, f"{req.kind} scheduled in {req.delay:.2f} s")

    def _on_truth(self, _req):
        with self.lock:
            log = [r.to_dict() for r in self.sim.anomaly_log]
        t0 = self.t0 or 0.0
        for r in log:
            r["stamp"] = t0 + r["onset"]            # ROS time of the onset
        return GetJsonResponse(json.dumps(log, default=_json_default))

    def _on_summary(self, _req):
        with self.lock:
            summary = self.sim.world_summary()
            holds = list(self.holds)
        summary["wall_clock_lag_max_s"] = round(float(self.lag_max), 4)
        if self.camera is not None:
            summary["camera"] = self.camera.stats()
        t0 = self.t0 or 0.0
        summary["holds"] = [round(t0 + sim_t, 6) for _wall, sim_t in holds]   # ROS stamps (robot clock)
        summary["holds_wall"] = [round(wall, 6) for wall, _sim_t in holds]    # wall clock (= ROS time)
        return GetJsonResponse(json.dumps(summary, default=_json_default))


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def main():
    rospy.init_node("mock_baxter")
    try:
        data, path = load_node_config("mock_baxter.yaml", overlay_keys=(
            "seed", "rates/endpoint_state", "rates/wrench", "rates/tactile_static", "rates/tactile_dynamic"))
        cfg = SimConfig.from_dict(data)
        loop_rate = float(rospy.get_param("~loop_rate", 100.0))
        settle_timeout = float(rospy.get_param("~settle_timeout", 2.0))
        tf_rate = float(rospy.get_param("~tf_rate", 30.0))
        ground_truth_tf = bool(rospy.get_param("~ground_truth_tf", True))
        truth_prefix = str(rospy.get_param("~truth_prefix", ""))
        camera = rospy.get_param("~camera", "")
        camera = None if camera in ("", None) else bool(camera)
    except (SmachRecoveryError, ValueError, TypeError) as exc:
        rospy.logfatal("mock_baxter: bad configuration: %s", exc)
        raise SystemExit(2)
    rospy.loginfo("mock_baxter: config %s, seed %s", path, cfg.seed)
    node = MockBaxterNode(cfg, loop_rate=loop_rate, tf_rate=tf_rate, settle_timeout=settle_timeout,
                          ground_truth_tf=ground_truth_tf, camera=camera, truth_prefix=truth_prefix)
    rospy.loginfo("mock_baxter: physics step %g s, %s", cfg.physics_dt, mj_loop.status())
    try:
        node.spin()
    finally:
        node.publisher.stop()
        if node.camera is not None:
            node.camera.stop()

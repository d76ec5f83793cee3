"""Kinesthetic teaching over ROS: the robot's teaching button as services, the demonstration as a rosbag.

:class:`RosTeachingOperator` is the ``operator`` of a :class:`~smach_recovery.task.adaptation.Teaching`
in the kitting node.  When the critic finds an anomaly persistent the task holds and the
operator

* publishes what the robot needs on ``/smach_recovery/teaching/request`` (std_msgs/String, JSON:
  node, anomaly, the new node's compound key, the parent's goal, where the arm holds; latched)
  and logs it;
* offers the teaching button: ``/smach_recovery/teaching/start`` starts ``rosbag record`` of the
  demonstration topics (poses, wrench, tactile, gripper -- the nominal teaching bag's topics),
  ``/smach_recovery/teaching/finish`` closes the bag and hands the endpoint poses between start
  and finish to the learner, ``/smach_recovery/teaching/cancel`` drops the demonstration
  (std_srvs/Trigger each).  A button pressed when nothing waits, or out of order, is answered
  ``success: false`` with the reason, and nothing changes;
* waits (the task stays paused) until finish or cancel, or ``timeout`` s.

A refused demonstration (too short, too jerky: :func:`~smach_recovery.task.adaptation.check_demonstration`)
makes :class:`Teaching` ask again: the request is published anew and the buttons work again.
"""

import json
import os
import subprocess
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import rospy
from std_msgs.msg import String
from std_srvs.srv import Trigger, TriggerResponse

from ..errors import DataError, SmachRecoveryError
from ..task.adaptation import Demonstration, TeachingCancelled
from . import names
from .bagio import read_endpoint, read_gripper_width
from .launching import interrupt
from .trial_recorder import _interrupt_with_parent

__all__ = ["RosTeachingOperator", "DEMO_TOPICS"]

#: what a demonstration bag records (the nominal teaching bag's topics)
DEMO_TOPICS = (names.ENDPOINT_STATE, names.SKILL_TAG, names.WRENCH, names.TACTILE_STATIC, names.TACTILE_DYNAMIC,
               names.GRIPPER_STATE)


class RosTeachingOperator:
    """The teaching button and the demonstration recorder (see the module docs).

    Parameters
    ----------
    bag_dir : str
        Where demonstration bags go (``teach_<key>_<n>.bag``).
    timeout : float
        s to wait for a demonstration before the teaching is given up (the task then halts).
    """

    def __init__(self, bag_dir, timeout=600.0, topics=DEMO_TOPICS):
        self.bag_dir = os.path.abspath(os.path.expanduser(bag_dir))
        self.timeout = float(timeout)
        self.topics = list(topics)
        self._lock = threading.Lock()
        self._request = None              # the TeachRequest waiting for a demonstration
        self._recording = None            # (Popen, bag path, start wall time, start ROS time)
        self._done = threading.Event()
        self._result = None               # Demonstration, or an exception to raise
        self._count = 0
        self._asked = 0                   # requests published (each demonstration attempt is one)
        self._spawner = ThreadPoolExecutor(max_workers=1, thread_name_prefix="teaching-recorder")
        rospy.on_shutdown(lambda: self._stop_recording())
        self.pub = rospy.Publisher(names.TEACHING_REQUEST, String, queue_size=1, latch=True)
        rospy.Service(names.TEACHING_START, Trigger, self._start)
        rospy.Service(names.TEACHING_FINISH, Trigger, self._finish)
        rospy.Service(names.TEACHING_CANCEL, Trigger, self._cancel)

    # ------------------------------------------------------------------ Teaching's operator
    def __call__(self, request):
        with self._lock:
            self._request = request
            self._result = None
            self._done.clear()
            self._asked += 1
        payload = dict(request.to_dict(), waiting=True, topics=self.topics, request_id=self._asked,
                       message=(f"teaching needed: demonstrate '{request.key}' (anomaly {request.label} persists "
                                f"at node {request.node_id} '{request.node}'); call {names.TEACHING_START}, move "
                                f"the arm, then {names.TEACHING_FINISH} (or {names.TEACHING_CANCEL})"))
        self.pub.publish(String(json.dumps(payload)))
        rospy.logwarn("teaching: %s", payload["message"])
        deadline = time.monotonic() + self.timeout
        try:
            while not self._done.wait(0.2):
                if rospy.is_shutdown():
                    raise TeachingCancelled("ROS is shutting down")
                if time.monotonic() > deadline:
                    raise TeachingCancelled(f"no demonstration within {self.timeout:.0f} s")
            result = self._result
        finally:
            with self._lock:
                self._request = None
                self._stop_recording()
            self.pub.publish(String(json.dumps({"waiting": False, "key": request.key})))
        if isinstance(result, Exception):
            raise result
        return result

    # ------------------------------------------------------------------ the buttons
    def _start(self, _req):
        with self._lock:
            if self._request is None:
                return TriggerResponse(False, "nothing waits for a demonstration")
            if self._recording is not None:
                return TriggerResponse(False, f"already recording {self._recording[1]}")
            self._count += 1
            os.makedirs(self.bag_dir, exist_ok=True)
            bag = os.path.join(self.bag_dir, f"teach_{self._request.key}_{self._count}.bag")
            # started from the node's own long-lived thread: rosbag is asked for SIGINT when the
            # thread that started it dies (PR_SET_PDEATHSIG), and a service handler's thread ends
            # with the call
            proc = self._spawner.submit(subprocess.Popen, ["rosbag", "record", "--quiet", "-O", bag] + self.topics,
                                        stdin=subprocess.DEVNULL, preexec_fn=_interrupt_with_parent).result()
            self._recording = (proc, bag, time.monotonic(), rospy.get_time())
        subscribed = _wait_for_recorder(self.topics[0], proc)
        if not subscribed:
            return TriggerResponse(False, f"rosbag did not subscribe to {self.topics[0]} within 10 s")
        return TriggerResponse(True, f"recording {bag}")

    def _finish(self, _req):
        with self._lock:
            if self._request is None:
                return TriggerResponse(False, "nothing waits for a demonstration")
            if self._recording is None:
                return TriggerResponse(False, f"not recording: call {names.TEACHING_START} first")
            bag = self._recording[1]
            self._stop_recording()
            try:
                stamps, poses = read_endpoint(bag)
                width = read_gripper_width(bag)
            except SmachRecoveryError as exc:                  # a bag that cannot be read: say so
                self._result = DataError(f"demonstration bag {bag}: {exc}")
                self._done.set()
                return TriggerResponse(False, str(self._result))
            # everything the bag holds was published between start and finish (the stamps follow
            # the robot's clock -- a simulation behind the wall clock stamps earlier -- so they are
            # not compared with this node's time)
            self._result = Demonstration(stamps, poses, source=bag, gripper_width=width)
            self._done.set()
        return TriggerResponse(True, f"{len(stamps)} poses recorded in {bag}")

    def _cancel(self, _req):
        with self._lock:
            if self._request is None:
                return TriggerResponse(False, "nothing waits for a demonstration")
            self._stop_recording()
            self._result = TeachingCancelled("the operator cancelled the demonstration")
            self._done.set()
        return TriggerResponse(True, "cancelled")

    def _stop_recording(self, timeout=20.0):
        """SIGINT rosbag and wait until the bag is closed: ``rosbag record`` is a wrapper whose
        recorder child finishes writing after the wrapper exited (``X.bag.active`` is renamed to
        ``X.bag`` when the bag is complete)."""
        if self._recording is None:
            return
        proc, bag = self._recording[0], self._recording[1]
        deadline = time.monotonic() + timeout
        interrupt(proc, timeout)
        while time.monotonic() < deadline and (os.path.exists(bag + ".active") or not os.path.exists(bag)):
            time.sleep(0.1)
        self._recording = None


def _wait_for_recorder(topic, proc, timeout=10.0):
    """True once a ``rosbag record`` node subscribes to ``topic`` (the operator must not move
    before the recording runs); False on a timeout or when rosbag exited."""
    master = rospy.get_master()
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            _code, _msg, (_pubs, subs, _srvs) = master.getSystemState()
        except (OSError, ValueError, TypeError):
            subs = []
        for name, nodes in subs:
            if name == topic and any(n.startswith("/record_") for n in nodes):
                time.sleep(0.3)          # the connection itself takes a moment after registering
                return True
        time.sleep(0.1)
    return False

"""The recovery loop's ROS edges: the flag subscriber and the classification and critic clients.

* :class:`FlagSubscriber` -- ``/anomaly_detection_signal`` into a
  :class:`~smach_recovery.task.anomaly.FlagWatch` (a malformed flag -- NaN stamp, no node -- is
  counted and dropped; the subscriber callback never raises);
* :class:`ClassificationClient` -- ``/anomaly_classification`` as a
  :class:`~smach_recovery.task.anomaly.Classifier`;
* :class:`CriticClient` -- ``/recovery_critic/decide``, ``/outcome`` and ``/answer`` as a
  :class:`~smach_recovery.task.anomaly.Critic`.

A service that is not there, or dies during a call, raises
:class:`~smach_recovery.task.recovery_state.Unavailable` (the machine holds and retries); an answer
``ok: false`` raises the error it names.
"""

import math
import threading

import rospy

from smach_recovery.msg import AnomalySignal
from smach_recovery.srv import AnomalyClassification, RecoveryAnswer, RecoveryDecision, RecoveryOutcome

from ..recovery import Decision
from ..task.anomaly import AnomalyFlag, ClassificationError, ClassifiedAnomaly
from ..task.recovery_state import Unavailable
from ..errors import DataError
from . import names

__all__ = ["FlagSubscriber", "ClassificationClient", "CriticClient"]


class FlagSubscriber:
    """Posts every flag on ``topic`` to ``watch``; keeps the last ``keep`` flags (as dicts)."""

    def __init__(self, watch, topic=names.ANOMALY_SIGNAL, keep=500):
        self.watch = watch
        self.keep = int(keep)
        self.flags = []
        self.false_alarms = []           # resumed false alarms (filled by the task node)
        self.rejected = 0
        self._lock = threading.Lock()
        self._sub = rospy.Subscriber(topic, AnomalySignal, self._on_flag, queue_size=20)
        # resumed false alarms go out on their own topic: the feature buffer relaxes the node's
        # detector for the resumed execution (introspection.online.NodeSwitchingDetector.accept_false_alarm)
        self._pub_false_alarm = rospy.Publisher(names.FALSE_ALARM, AnomalySignal, queue_size=10)

    def report_false_alarm(self, flag, window_rows):
        """The task resumed ``flag`` as a false alarm: keep it and publish it on ``/smach_recovery/false_alarm``."""
        with self._lock:
            self.false_alarms.append({"stamp": round(float(flag.stamp), 6), "node_id": int(flag.node_id),
                                      "window_rows": int(window_rows)})
        msg = AnomalySignal()
        msg.header.stamp = rospy.Time.from_sec(float(flag.stamp))
        msg.node_id, msg.score, msg.threshold = int(flag.node_id), float(flag.score), float(flag.threshold)
        self._pub_false_alarm.publish(msg)

    def _on_flag(self, msg):
        try:
            stamp = msg.header.stamp.to_sec()
            if not (math.isfinite(stamp) and stamp > 0) or msg.node_id <= 0:
                raise ValueError(f"stamp {stamp!r}, node {msg.node_id}")
            flag = AnomalyFlag(stamp, int(msg.node_id), float(msg.score), float(msg.threshold))
        except (ValueError, TypeError) as exc:
            with self._lock:
                self.rejected += 1
            rospy.logwarn_throttle(10.0, f"kitting_task: dropped a malformed anomaly flag ({exc})")
            return
        received = rospy.get_time()
        tripped = self.watch.post(flag)
        with self._lock:
            self.flags.append(dict(flag.to_dict(), received=round(received, 6), tripped=bool(tripped)))
            del self.flags[:-self.keep]

    def snapshot(self):
        with self._lock:
            return list(self.flags)


class ClassificationClient:
    """``classify(flag)`` over the classification service (it waits for the post-window)."""

    def __init__(self, service=names.ANOMALY_CLASSIFICATION, timeout=15.0):
        self.service = service
        self.timeout = float(timeout)

    def classify(self, flag):
        try:
            rospy.wait_for_service(self.service, timeout=min(self.timeout, 2.0))
            t0 = rospy.get_time()
            resp = rospy.ServiceProxy(self.service, AnomalyClassification)(
                anomaly_start_time_in_secs=float(flag.stamp), happen_in_state="", node_id=int(flag.node_id))
        except (rospy.ROSException, rospy.ServiceException) as exc:
            raise Unavailable(f"{self.service}: {exc}") from None
        if not resp.ok:
            raise ClassificationError(f"{self.service}: {resp.message}")
        end = float(resp.end_score)
        return ClassifiedAnomaly(label=resp.predicted_label, confidence=float(resp.predicted_proba),
                                 best_label=resp.best_label, signal_returned=bool(resp.signal_returned),
                                 end_score=end if math.isfinite(end) else None, window_rows=int(resp.window_rows),
                                 latency=rospy.get_time() - t0)


class CriticClient:
    """The recovery critic's services as a :class:`~smach_recovery.task.anomaly.Critic`."""

    def __init__(self, decide=names.RECOVERY_DECIDE, outcome=names.RECOVERY_OUTCOME, answer=names.RECOVERY_ANSWER,
                 timeout=5.0):
        self.decide_name, self.outcome_name, self.answer_name = decide, outcome, answer
        self.timeout = float(timeout)

    def _call(self, name, srv, **kw):
        try:
            rospy.wait_for_service(name, timeout=self.timeout)
            resp = rospy.ServiceProxy(name, srv)(**kw)
        except (rospy.ROSException, rospy.ServiceException) as exc:
            raise Unavailable(f"{name}: {exc}") from None
        if not resp.ok:
            raise DataError(f"{name}: {resp.message}")
        return resp

    def decide(self, node_id, label, confidence, stamp, signal_returned):
        r = self._call(self.decide_name, RecoveryDecision, node_id=int(node_id), label=str(label),
                       confidence=float(confidence), stamp=float(stamp), signal_returned=bool(signal_returned))
        return Decision(r.decision, r.target or None, r.key, "", str(label), int(r.failures),
                        target_node_id=int(r.target_node_id), reason=r.reason)

    def answer(self, node_id, label, target_behavior=None, teach=False):
        r = self._call(self.answer_name, RecoveryAnswer, node_id=int(node_id), label=str(label),
                       target_behavior=int(target_behavior or 0), teach=bool(teach))
        return Decision(r.decision, r.target or None, r.key, "", str(label), int(r.failures),
                        target_node_id=int(r.target_node_id), reason=r.reason)

    def outcome(self, node_id, label, resolved):
        return self._call(self.outcome_name, RecoveryOutcome, node_id=int(node_id), label=str(label),
                          resolved=bool(resolved))

"""Measures the rates topics actually sustain (rospy.AnyMsg: no deserialisation cost)."""

import threading

import rospy

__all__ = ["TopicRateMonitor"]


class TopicRateMonitor:
    def __init__(self, topics):
        self._lock = threading.Lock()
        self._counts = {t: 0 for t in topics}
        self._first = {}
        self._last = {}
        self._subs = [rospy.Subscriber(t, rospy.AnyMsg, self._callback, callback_args=t, queue_size=1000,
                                       tcp_nodelay=True) for t in topics]

    def _callback(self, _msg, topic):
        now = rospy.get_time()
        with self._lock:
            self._counts[topic] += 1
            self._first.setdefault(topic, now)
            self._last[topic] = now

    def rates(self):
        """topic -> {"messages": n, "seconds": s, "hz": n/s} over the time each topic was seen."""
        out = {}
        with self._lock:
            for topic, n in self._counts.items():
                span = self._last.get(topic, 0.0) - self._first.get(topic, 0.0)
                out[topic] = {"messages": n, "seconds": round(span, 3),
                              "hz": round((n - 1) / span, 1) if n > 1 and span > 0 else 0.0}
        return out

    def close(self):
        for sub in self._subs:
            sub.unregister()


def main():
    """Node: measure the sensor topics' rates; serve them as JSON on ~rates.

    Parameters: ~topics (list of str, default the mock Baxter's sensor topics).
    Provides: ~rates (smach_recovery/GetJson).
    """
    import json

    from smach_recovery.srv import GetJson, GetJsonResponse

    from . import names

    rospy.init_node("topic_rate_monitor")
    topics = rospy.get_param("~topics", list(names.SENSOR_TOPICS) + [names.GRIPPER_STATE])
    if not isinstance(topics, list) or not all(isinstance(t, str) for t in topics):
        rospy.logfatal("topic_rate_monitor: ~topics must be a list of topic names, got %r", topics)
        raise SystemExit(2)
    monitor = TopicRateMonitor(topics)
    rospy.Service("~rates", GetJson, lambda _req: GetJsonResponse(json.dumps(monitor.rates())))
    rospy.spin()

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

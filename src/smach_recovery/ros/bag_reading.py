"""Reading rosbags: opening (reindexing an interrupted recording) and our trial topics as arrays.

Needs the ``rosbag`` Python library (Debian's python3-rosbag), never a roscore.

* :func:`open_bag` — an interrupted recording (``record.bag.active``, or a bag whose
  index was cut off) is reindexed on a temporary copy (the original is never modified);
  what the chunks still hold is used, and a note says so.
* :func:`read_trial_streams` — the topics of one kitting trial (:mod:`.names`) as
  float64 arrays by header stamp, in recording order.
"""

import contextlib
import os
import shutil
import tempfile

import numpy as np
import rosbag

from ..errors import DataError
from . import names

__all__ = ["TRIAL_TOPICS", "STREAM_TOPIC", "open_bag", "topic_types", "read_trial_streams"]

#: the topics of one kitting trial that :func:`read_trial_streams` reads
TRIAL_TOPICS = (names.ENDPOINT_STATE, names.WRENCH, names.TACTILE_STATIC, names.TACTILE_DYNAMIC,
                names.SKILL_TAG, names.ANOMALY_SIGNAL)
#: the topic each feature stream is read from
STREAM_TOPIC = {"endpoint": names.ENDPOINT_STATE, "wrench": names.WRENCH,
                "tactile": names.TACTILE_STATIC, "dynamic": names.TACTILE_DYNAMIC}


@contextlib.contextmanager
def open_bag(path):
    """Open a bag for reading; yields ``(bag, note)``.

    An unindexed bag (recording interrupted: ``*.bag.active``, or its index cut off) is
    copied to a temporary directory, reindexed there and opened from the copy; ``note``
    then says so and how many messages were recovered (``None`` for a healthy bag).
    Raises :class:`DataError` naming the file and the cause if the bag cannot be read.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise DataError(f"bag not found: {path}")
    tmpdir = None
    try:
        try:
            bag = rosbag.Bag(path, "r")
            note = None
        except rosbag.ROSBagUnindexedException:
            tmpdir = tempfile.mkdtemp(prefix="sr_reindex_")
            bag, note = _reindexed_copy(path, tmpdir)
        except (rosbag.ROSBagException, OSError, ValueError, EOFError) as exc:
            raise DataError(f"cannot read bag {path}: {type(exc).__name__}: {exc}") from None
        with bag:
            yield bag, note
    finally:
        if tmpdir is not None:
            shutil.rmtree(tmpdir, ignore_errors=True)


def _reindexed_copy(path, tmpdir):
    copy = os.path.join(tmpdir, "reindexed.bag")
    try:
        shutil.copyfile(path, copy)
        with rosbag.Bag(copy, "a", allow_unindexed=True) as bag:
            for _pos in bag.reindex():
                pass
        bag = rosbag.Bag(copy, "r")
    except (rosbag.ROSBagException, OSError, ValueError, EOFError, KeyError) as exc:
        raise DataError(f"cannot read bag {path}: it is unindexed (recording interrupted?) and "
                        f"reindexing a temporary copy failed: {type(exc).__name__}: {exc}") from None
    n = bag.get_message_count()
    if n == 0:
        bag.close()
        raise DataError(f"cannot read bag {path}: it is unindexed (recording interrupted?) and no "
                        "complete message could be recovered from it")
    return bag, (f"unindexed bag (interrupted recording?): reindexed a temporary copy, "
                 f"{n} messages recovered")


def topic_types(bag):
    """``{topic: message type}`` of the topics recorded in ``bag``."""
    return {t: info.msg_type for t, info in bag.get_type_and_topic_info().topics.items()}


def _stamp(msg):
    return msg.header.stamp.to_sec()


class _Rows:
    """A float64 (n, width) array filled row by row; preallocated from the bag's per-topic message
    count (memory ~ 8 bytes per value, not a Python tuple per message), grown if it is exceeded."""

    def __init__(self, capacity, width):
        self.a = np.empty((max(int(capacity), 16), width), dtype=np.float64)
        self.n = 0

    def next(self):
        if self.n == len(self.a):
            self.a = np.concatenate([self.a, np.empty_like(self.a)], axis=0)
        self.n += 1
        return self.a[self.n - 1]

    def get(self):
        return self.a[:self.n]


def read_trial_streams(bag, progress=None, every=100000):
    """The raw streams of one trial bag, by header stamp, in recording order.

    Returns a dict: ``endpoint`` ``(t, pose (n,7) [x y z qw qx qy qz], twist (n,6),
    wrench (n,6))``, ``wrench`` ``(t, (m,6))``, ``tactile`` ``(t, (k,56))`` (finger-major),
    ``dynamic`` ``(t, (j,2))``, ``tag`` ``(t, tags)``, ``anomaly`` stamps, ``malformed``
    (tactile messages without 2 x 28 taxels or 2 dynamic readings, skipped), ``messages``
    (read), ``topics`` (present -> type).
    """
    info = bag.get_type_and_topic_info().topics
    topics = topic_types(bag)
    count = {t: (info[t].message_count if t in info else 0) for t in TRIAL_TOPICS}
    ep = _Rows(count[names.ENDPOINT_STATE], 20)          # stamp + pose 7 + twist 6 + wrench 6
    w = _Rows(count[names.WRENCH], 7)                    # stamp + wrench 6
    tc = _Rows(count[names.TACTILE_STATIC], 57)          # stamp + 2 x 28 taxels
    dy = _Rows(count[names.TACTILE_DYNAMIC], 3)          # stamp + 2 fingers
    tag_t, tags, anomaly = [], [], []
    malformed = 0
    total = sum(count.values())
    n = 0
    for topic, msg, _bt in bag.read_messages(topics=list(TRIAL_TOPICS)):
        n += 1
        if progress is not None and n % every == 0:
            progress(n, total)
        if topic == names.WRENCH:
            f, tq = msg.wrench.force, msg.wrench.torque
            w.next()[:] = (_stamp(msg), f.x, f.y, f.z, tq.x, tq.y, tq.z)
        elif topic == names.TACTILE_STATIC:
            if len(msg.taxels) != 2 or any(len(x.values) != 28 for x in msg.taxels):
                malformed += 1
                continue
            row = tc.next()
            row[0] = _stamp(msg)
            row[1:29] = msg.taxels[0].values
            row[29:57] = msg.taxels[1].values
        elif topic == names.TACTILE_DYNAMIC:
            if len(msg.data) != 2:
                malformed += 1
                continue
            dy.next()[:] = (_stamp(msg), msg.data[0].value, msg.data[1].value)
        elif topic == names.ENDPOINT_STATE:
            p, q = msg.pose.position, msg.pose.orientation
            lv, av = msg.twist.linear, msg.twist.angular
            f, tq = msg.wrench.force, msg.wrench.torque
            ep.next()[:] = (_stamp(msg), p.x, p.y, p.z, q.w, q.x, q.y, q.z, lv.x, lv.y, lv.z,
                            av.x, av.y, av.z, f.x, f.y, f.z, tq.x, tq.y, tq.z)
        elif topic == names.SKILL_TAG:
            tag_t.append(_stamp(msg))
            tags.append(int(msg.tag))
        elif topic == names.ANOMALY_SIGNAL:
            anomaly.append(_stamp(msg))
    E, W, C, D = ep.get(), w.get(), tc.get(), dy.get()
    return {
        "endpoint": (E[:, 0].copy(), E[:, 1:8], E[:, 8:14], E[:, 14:20]),
        "wrench": (W[:, 0].copy(), W[:, 1:7]),
        "tactile": (C[:, 0].copy(), C[:, 1:57]),
        "dynamic": (D[:, 0].copy(), D[:, 1:3]),
        "tag": (np.asarray(tag_t, dtype=np.float64), np.asarray(tags, dtype=np.int64)),
        "anomaly": np.asarray(anomaly, dtype=np.float64),
        "malformed": malformed, "messages": n, "topics": topics,
    }

"""Records one trial as the original stack's experiment folder (paper, Appendix B).

``<root>/experiment_at_<YYYY-mm-dd_HH-MM-SS>/record.bag`` holds the sensor topics, the
active node (skill tag) and the ``/anomaly_detection_signal`` flags; on shutdown
``anomaly_labels.txt`` gets one label per line.  On the mock Baxter the labels are the
ground truth of ``/mock_baxter/anomaly_log`` (in onset order); on a robot, pass them
(``~labels``) or write the file by hand after the trial.

``rosbag record`` runs as a child process and is stopped with SIGINT, so it closes the
bag (index and all) -- also when the recorder is killed (the child is asked for SIGINT when
its parent dies).  If rosbag itself is killed it leaves ``record.bag.active``, which the
dataset code re-indexes into a readable copy.

Parameters
----------
~root : str, required            folder the experiment folders go into
~topics : str                    space-separated topics (default: the sensor topics, the tag, the flags)
~labels : str, default ""        comma-separated labels to write instead of the ground truth
~ground_truth : bool, default true   read /mock_baxter/anomaly_log at shutdown (if it exists)
"""

import json
import os
import signal
import subprocess
import time

import rospy

from ..errors import SmachRecoveryError
from ..io import atomic_write_text
from . import names
from .launching import interrupt

__all__ = ["DEFAULT_TOPICS", "experiment_dir", "TrialRecorder", "main"]

DEFAULT_TOPICS = (names.WRENCH, names.TACTILE_STATIC, names.TACTILE_DYNAMIC, names.ENDPOINT_STATE,
                  names.SKILL_TAG, names.ANOMALY_SIGNAL, names.GRIPPER_STATE)


def _interrupt_with_parent():
    """In the rosbag child: get SIGINT when the recorder dies, however it dies (Linux
    PR_SET_PDEATHSIG), so rosbag still closes the bag."""
    try:
        import ctypes
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGINT, 0, 0, 0)   # PR_SET_PDEATHSIG
    except OSError:
        pass


def experiment_dir(root, when=None):
    """A new ``experiment_at_<time>`` folder under ``root`` (suffixed if the second is taken)."""
    stamp = time.strftime("%Y-%m-%d_%H-%M-%S", time.localtime(when or time.time()))
    base = os.path.join(root, f"experiment_at_{stamp}")
    path, n = base, 1
    while os.path.exists(path):
        path, n = f"{base}_{n}", n + 1
    os.makedirs(path)
    return path


class TrialRecorder:
    def __init__(self, root, topics=DEFAULT_TOPICS, labels=None, ground_truth=True):
        self.dir = experiment_dir(root)
        self.bag = os.path.join(self.dir, "record.bag")
        self.labels = labels
        self.ground_truth = ground_truth
        self.truth = []                  # the latest ground-truth log seen (poll_ground_truth)
        self._truth_proxy = None
        self.proc = subprocess.Popen(["rosbag", "record", "--quiet", "-O", self.bag] + list(topics),
                                     stdin=subprocess.DEVNULL, preexec_fn=_interrupt_with_parent)

    def stop(self, timeout=15.0):
        """SIGINT rosbag (it closes the bag), then write the labels."""
        interrupt(self.proc, timeout)
        labels = self.labels if self.labels is not None else self._ground_truth_labels()
        atomic_write_text(os.path.join(self.dir, "anomaly_labels.txt"), "".join(f"{x}\n" for x in labels))
        return self.dir

    def poll_ground_truth(self):
        """Cache the mock Baxter's anomaly log (called while the trial runs: at shutdown the
        service may already be gone)."""
        if not self.ground_truth:
            return
        from smach_recovery.srv import GetJson
        try:
            if self._truth_proxy is None:
                rospy.wait_for_service(names.ANOMALY_GROUND_TRUTH, 0.5)
                self._truth_proxy = rospy.ServiceProxy(names.ANOMALY_GROUND_TRUTH, GetJson)
            self.truth = json.loads(self._truth_proxy().json)
        except (rospy.ROSException, rospy.ServiceException, ValueError):
            pass                         # not a mock Baxter (or not up yet): no ground truth

    def _ground_truth_labels(self):
        return [e["label"] for e in sorted(self.truth, key=lambda e: float(e["onset"]))]


def main():
    rospy.init_node("trial_recorder")
    try:
        root = rospy.get_param("~root")
        topics = rospy.get_param("~topics", " ".join(DEFAULT_TOPICS)).split()
        labels = rospy.get_param("~labels", "")
        labels = [x.strip() for x in labels.split(",") if x.strip()] if labels else None
        rec = TrialRecorder(root, topics, labels, bool(rospy.get_param("~ground_truth", True)))
    except KeyError as exc:
        rospy.logfatal("trial_recorder: missing required parameter %s", exc)
        raise SystemExit(2)
    except (OSError, SmachRecoveryError) as exc:
        rospy.logfatal("trial_recorder: %s", exc)
        raise SystemExit(2)
    rospy.loginfo("trial_recorder: recording %s into %s", topics, rec.bag)
    rospy.on_shutdown(lambda: rospy.loginfo("trial_recorder: wrote %s", rec.stop()))
    while not rospy.is_shutdown():
        rec.poll_ground_truth()
        try:
            rospy.sleep(1.0)
        except rospy.ROSInterruptException:
            break

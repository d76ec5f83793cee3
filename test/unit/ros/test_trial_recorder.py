import os
import signal
import subprocess
import sys
import time


from smach_recovery.ros.trial_recorder import experiment_dir


def test_experiment_dir_is_new_and_named_like_the_original_stack(tmp_path):
    when = time.mktime((2018, 1, 1, 10, 0, 0, 0, 1, -1))
    a = experiment_dir(str(tmp_path), when)
    b = experiment_dir(str(tmp_path), when)            # same second: a suffix, never the same folder
    assert os.path.basename(a) == "experiment_at_2018-01-01_10-00-00"
    assert os.path.basename(b) == "experiment_at_2018-01-01_10-00-00_1"
    assert os.path.isdir(a) and os.path.isdir(b)


def test_child_is_interrupted_when_the_recorder_dies(tmp_path):
    # a stand-in for rosbag: records SIGINT in a file; its parent (the "recorder") is SIGKILLed
    flag = tmp_path / "got_sigint"
    child = ("import signal, sys, time\n"
             f"signal.signal(signal.SIGINT, lambda *a: (open({str(flag)!r}, 'w').close(), sys.exit(0)))\n"
             "time.sleep(30)\n")
    parent = ("import subprocess, sys, time\n"
              "from smach_recovery.ros.trial_recorder import _interrupt_with_parent\n"
              f"p = subprocess.Popen([sys.executable, '-c', {child!r}], preexec_fn=_interrupt_with_parent)\n"
              "print(p.pid, flush=True)\n"
              "time.sleep(30)\n")
    with subprocess.Popen([sys.executable, "-c", parent], stdout=subprocess.PIPE, text=True,
                          env=dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))) as proc:
        int(proc.stdout.readline())
        time.sleep(0.5)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    deadline = time.monotonic() + 5.0
    while not flag.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert flag.exists(), "the child did not get SIGINT when its parent was killed"

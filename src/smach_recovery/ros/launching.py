"""roslaunch on a private master, for benchmarks and fixture tools.

``with private_roslaunch(xml, log_path) as (proc, port):`` writes the launch XML to a
temporary file, points ``ROS_MASTER_URI`` (of this process, hence of rospy and of
every child) at a free local port, starts ``roslaunch --port PORT`` and, on the way
out, stops it with SIGINT (a clean shutdown: recorders close their bags), waits, and
removes the file.  ``include_launch(name, **args)`` writes one ``<include>`` of a launch
file of this package with its ``<arg>`` values.
"""

import contextlib
import os
import signal
import socket
import subprocess
import tempfile
from xml.sax.saxutils import quoteattr

__all__ = ["free_port", "private_roslaunch", "include_launch", "interrupt"]


def interrupt(proc, timeout):
    """SIGINT ``proc`` (roslaunch, rosbag: a clean shutdown that closes bags) and wait for it;
    killed after ``timeout`` s.  Nothing to do when it already ended."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def include_launch(name, **args):
    """``<include file="$(find smach_recovery)/launch/NAME">`` with one ``<arg>`` per keyword."""
    lines = [f'  <include file="$(find smach_recovery)/launch/{name}">']
    lines += [f"    <arg name={quoteattr(k)} value={quoteattr(str(v))}/>" for k, v in args.items()]
    lines.append("  </include>")
    return "\n".join(lines)


def free_port():
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def private_roslaunch(launch_xml, log_path=None, timeout=60.0):
    port = free_port()
    os.environ["ROS_MASTER_URI"] = f"http://127.0.0.1:{port}"
    fd, path = tempfile.mkstemp(suffix=".launch")
    with os.fdopen(fd, "w") as f:
        f.write(launch_xml)
    log = open(log_path, "w") if log_path else None
    proc = subprocess.Popen(["roslaunch", "--port", str(port), path],
                            stdout=log, stderr=subprocess.STDOUT if log else None)
    try:
        yield proc, port
    finally:
        interrupt(proc, timeout)
        if log is not None:
            log.close()
        os.unlink(path)

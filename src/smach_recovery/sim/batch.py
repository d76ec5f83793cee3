"""In-process adapters: the task graph's interfaces on top of a :class:`Simulator`.

:class:`SimRobot` implements :class:`~smach_recovery.task.interfaces.RobotInterface`
and :class:`SimFrames` implements :class:`~smach_recovery.task.interfaces.FrameSource`
(ground-truth frames), so the same state machine runs in batch mode -- as fast as
the CPU allows -- or, with ``realtime=True``, paced by the wall clock.  Every
:class:`SensorBatch` produced goes to ``on_batch`` (e.g. a trial recorder) and,
with ``keep_batches=True``, is kept in :attr:`SimRobot.batches`.
"""

import time as _time
from typing import Callable, List, Optional

import numpy as np

from ..task.interfaces import ABORTED, PREEMPTED, SUCCEEDED, GripperResult, TrajectoryResult
from .streams import SensorBatch

__all__ = ["SimRobot", "SimFrames"]

#: spawn key of the command-latency random stream (apart from the simulator's RNG_STREAMS)
_LATENCY_STREAM = 1001


class SimRobot:
    """A :class:`RobotInterface` driving a simulator in-process.

    Parameters
    ----------
    sim : Simulator
    realtime : bool
        Sleep so that sim time follows the wall clock (default: as fast as possible).
    chunk : float
        Sim seconds per ``advance`` call while waiting (s).
    on_batch : callable(SensorBatch, tag) or None
        Called with every batch and the active skill tag.
    keep_batches : bool
        Keep every batch in :attr:`batches` (see :meth:`recorded`).
    settle_timeout : float
        Extra sim seconds after a trajectory's last waypoint before it is aborted.
    clock, sleep : callables
        Wall clock and sleep used when ``realtime`` (injectable for tests).
    command_latency : (low, high) s or None
        Simulated time between a trajectory command and the arm receiving it (default: the
        simulator config's ``interface.command_latency``); see
        :class:`~smach_recovery.sim.config.InterfaceConfig`.
    """

    def __init__(self, sim, realtime=False, chunk=0.02, on_batch: Optional[Callable] = None,
                 keep_batches=False, settle_timeout=2.0, clock=_time.monotonic, sleep=_time.sleep,
                 command_latency=None):
        self.sim = sim
        cfg = getattr(sim, "config", None)
        if command_latency is None:
            command_latency = cfg.interface.command_latency if cfg is not None else (0.0, 0.0)
        self.command_latency = (float(command_latency[0]), float(command_latency[1]))
        # its own stream (not one of the simulator's): the world's draws stay what they were
        seed = int(getattr(cfg, "seed", 0))
        self._latency_rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(_LATENCY_STREAM,)))
        self.realtime = bool(realtime)
        self.chunk = float(chunk)
        self.on_batch = on_batch
        self.keep_batches = keep_batches
        self.settle_timeout = float(settle_timeout)
        self.batches: List[SensorBatch] = []
        self.active_tag = 0
        self.tag_log = [(sim.time, 0)]         # (sim time, tag) whenever the tag changes
        self.hold_log = []                     # sim times hold() stopped the arm
        self._clock, self._sleep = clock, sleep
        self._wall0 = None
        self._sim0 = None

    # ------------------------------------------------------------------ time
    def _advance(self, duration):
        batch = self.sim.advance(duration)
        if self.keep_batches:
            self.batches.append(batch)
        if self.on_batch is not None:
            self.on_batch(batch, self.active_tag)
        if self.realtime:
            if self._wall0 is None:
                self._wall0, self._sim0 = self._clock(), self.sim.time - duration
            lead = (self.sim.time - self._sim0) - (self._clock() - self._wall0)
            if lead > 0:
                self._sleep(lead)
        return batch

    def wait(self, duration):
        """Let ``duration`` sim seconds pass (the world, e.g. the co-worker, goes on)."""
        end = self.sim.time + float(duration)
        while self.sim.time < end - 1e-9:
            self._advance(min(self.chunk, end - self.sim.time))

    def recorded(self):
        """All kept batches joined into one :class:`SensorBatch` (``keep_batches=True``)."""
        return SensorBatch.concatenate(self.batches)

    def start_up(self):
        """Let the world run for the sampled start-up delay before a task starts (see
        ``InterfaceConfig.startup_delay``); returns the delay (s)."""
        cfg = getattr(self.sim, "config", None)
        lo, hi = cfg.interface.startup_delay if cfg is not None else (0.0, 0.0)
        delay = lo + (hi - lo) * float(self._latency_rng.random()) if hi > 0 else 0.0
        if delay > 0:
            self.wait(delay)
        return delay

    def _command_latency(self):
        """Let the world go on for the sampled command latency (see ``InterfaceConfig``)."""
        lo, hi = self.command_latency
        if hi <= 0.0:
            return
        self.wait(lo + (hi - lo) * float(self._latency_rng.random()) ** 3)

    # ------------------------------------------------------------------ RobotInterface
    def robot_time(self):
        """The robot's clock now (sim time: the stamps of the sensor streams)."""
        return self.sim.time

    def current_pose(self):
        return self.sim.endpoint_pose()

    def execute_trajectory(self, times, poses, timeout=None, preempt=None):
        """Track the trajectory; block (in sim time) until it settles or ``timeout`` s pass.

        ``preempt``: a callable checked after every chunk; when it returns True the arm holds
        where it is and the result is ``preempted`` (a flag's trip callback usually called
        :meth:`hold` already, inside the chunk that raised it)."""
        times = np.asarray(times, dtype=float)
        self._command_latency()
        if preempt is not None and preempt():
            self.sim.stop()
            return TrajectoryResult(PREEMPTED, self.sim.endpoint_pose(), "preempted before it started")
        self.sim.command_trajectory(times, poses)
        budget = float(timeout) if timeout is not None else float(times[-1]) + self.settle_timeout
        limit = self.sim.time + budget
        while self.sim.trajectory_active:
            if preempt is not None and preempt():
                self.sim.stop()
                return TrajectoryResult(PREEMPTED, self.sim.endpoint_pose(), "preempted")
            if self.sim.time >= limit - 1e-9:
                self.sim.stop()
                return TrajectoryResult(ABORTED, self.sim.endpoint_pose(),
                                        f"trajectory did not reach its last waypoint within {budget:.3f} s "
                                        f"(stopped at sim time {self.sim.time:.3f} s)")
            self._advance(min(self.chunk, limit - self.sim.time))
        return TrajectoryResult(SUCCEEDED, self.sim.endpoint_pose(), "")

    def hold(self):
        """Stop the arm where it is now (a flag preempts the running node)."""
        self.sim.stop()
        self.hold_log.append(self.sim.time)

    def set_gripper(self, width, timeout=None):
        """Move the fingers; block (in sim time) until they stop or ``timeout`` s (default 3) pass."""
        self.sim.command_gripper(width)
        limit = self.sim.time + (3.0 if timeout is None else float(timeout))
        while self.sim.gripper_state().moving and self.sim.time < limit - 1e-9:
            self._advance(min(self.chunk, limit - self.sim.time))
        st = self.sim.gripper_state()
        msg = "" if not st.moving else "gripper still moving at timeout"
        return GripperResult(width=st.width, gripping=st.gripping, message=msg)

    def gripper_state(self):
        """The fingers now: ``GripperResult(width, gripping)`` (gripping: stopped on an object)."""
        st = self.sim.gripper_state()
        return GripperResult(width=st.width, gripping=st.gripping, message="")

    def set_active_tag(self, tag):
        tag = int(tag)
        if tag != self.active_tag:
            self.tag_log.append((self.sim.time, tag))
        self.active_tag = tag
        if hasattr(self.sim, "set_active_tag"):
            self.sim.set_active_tag(tag)            # drives the anomaly injector


class SimFrames:
    """Ground-truth :class:`FrameSource`: ``object_<name>``, ``packaging_box``, ``right_gripper``.

    Parameters
    ----------
    sim : Simulator
    robot : SimRobot or None
        When a frame is not (yet) known, :meth:`lookup` lets sim time pass up to
        ``timeout`` through ``robot.wait`` (so the batches are recorded), or through
        ``sim.advance`` if no robot is given.
    poll : float
        Sim seconds between checks while waiting.
    """

    def __init__(self, sim, robot=None, poll=0.05):
        self.sim = sim
        self.robot = robot
        self.poll = float(poll)

    def _current(self):
        frames = {f"object_{n}": p for n, p in self.sim.object_poses().items()}
        frames["packaging_box"] = self.sim.box_pose()
        frames["right_gripper"] = self.sim.endpoint_pose()
        return frames

    def frames(self, prefix=""):
        return sorted(n for n in self._current() if n.startswith(prefix))

    def lookup(self, frame, timeout=1.0):
        end = self.sim.time + max(0.0, float(timeout))
        while True:
            pose = self._current().get(frame)
            if pose is not None:
                return np.asarray(pose, dtype=float).copy()
            if self.sim.time >= end - 1e-9:
                raise LookupError(f"frame {frame!r} unknown after waiting {timeout} s; "
                                  f"known frames: {self.frames()}")
            step = min(self.poll, end - self.sim.time)
            if self.robot is not None:
                self.robot.wait(step)
            else:
                self.sim.advance(step)

"""Publishing a node's sensor batches from one thread of its own (no rospy import here).

rospy's queued publishers (``queue_size=N``) hand every message to a writer thread per
connection: a lock, a condition variable and a thread switch per message, ~80 µs of CPU on
this machine against ~7 µs for a synchronous publish (``queue_size=None``).  At the mock
Baxter's 3 kHz of sensor messages that is most of its CPU.  :class:`BatchPublisher` keeps the
simulation loop free of socket writes the other way: the loop hands over a whole batch (one
switch per loop period, not per message) and this thread publishes its messages synchronously.
A subscriber that stops reading blocks this thread only (and, with synchronous publishers, the
other subscribers behind it: the node gives each subscriber socket a send timeout, so rospy drops
a connection that stays blocked -- mock_baxter_node.SEND_TIMEOUT); the loop goes on, at most
``max_batches`` batches wait and older ones are dropped (counted in :attr:`dropped`), as a
queued publisher drops its oldest messages.
"""

import collections
import threading

from ..errors import ConfigError

__all__ = ["BatchPublisher"]


class BatchPublisher:
    """Calls ``publish(batch)`` for every :meth:`offer`-ed batch, in order, on its own thread.

    Parameters
    ----------
    publish : callable
        ``publish(batch)``: publishes one batch's messages (synchronous publishers).
    max_batches : int
        Batches that may wait; a further one drops the oldest waiting batch.
    on_error : callable or None
        ``on_error(exc)`` for an exception raised by ``publish`` (the thread goes on with the
        next batch); None: the exception is counted in :attr:`errors` only.
    name : str
        The thread's name.
    """

    def __init__(self, publish, max_batches=50, on_error=None, name="batch_publisher"):
        if int(max_batches) < 1:
            raise ConfigError(f"BatchPublisher: max_batches must be >= 1, got {max_batches!r}")
        self._publish = publish
        self._on_error = on_error
        self._queue = collections.deque()
        self._max = int(max_batches)
        self._cond = threading.Condition()
        self._stopping = False
        self._busy = False
        self.dropped = 0                 # batches dropped because max_batches were waiting
        self.published = 0               # batches published
        self.errors = 0                  # batches whose publish raised
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self):
        self._thread.start()
        return self

    def offer(self, batch):
        """Queue ``batch`` for publication (never blocks)."""
        with self._cond:
            if self._stopping:
                return
            if len(self._queue) >= self._max:
                self._queue.popleft()
                self.dropped += 1
            self._queue.append(batch)
            self._cond.notify()

    def flush(self, timeout=None):
        """Wait until every offered batch is published; False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: not self._queue and not self._busy, timeout)

    def stop(self, timeout=2.0):
        """Publish what is waiting (up to ``timeout`` s), then end the thread."""
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout)

    @property
    def waiting(self):
        with self._cond:
            return len(self._queue)

    def _run(self):
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._queue or self._stopping)
                if not self._queue:
                    return                                   # stopping, nothing left
                batches = list(self._queue)
                self._queue.clear()
                self._busy = True
            for batch in batches:
                try:
                    self._publish(batch)
                    self.published += 1
                except Exception as exc:                     # noqa: BLE001 -- a publisher must not die
                    self.errors += 1
                    if self._on_error is not None:
                        self._on_error(exc)
            with self._cond:
                self._busy = False
                self._cond.notify_all()

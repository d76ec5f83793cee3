"""BatchPublisher: the mock Baxter's sensor batches published from a thread of their own
(no roscore: the publish function is a plain callable)."""

import threading

import pytest

from smach_recovery.errors import ConfigError
from smach_recovery.ros.batch_publisher import BatchPublisher


def test_every_batch_is_published_in_order_on_another_thread():
    seen, threads = [], set()

    def publish(batch):
        seen.append(batch)
        threads.add(threading.get_ident())

    pub = BatchPublisher(publish, max_batches=1000).start()
    for i in range(500):
        pub.offer(i)
    assert pub.flush(timeout=5.0)
    pub.stop()
    assert seen == list(range(500)) and pub.published == 500 and pub.dropped == 0
    assert threads and threading.get_ident() not in threads


def test_a_blocked_subscriber_never_blocks_the_offering_loop_and_old_batches_go_first():
    gate, inside = threading.Event(), threading.Event()
    seen = []

    def publish(batch):
        inside.set()
        gate.wait(10.0)                      # a socket write that does not return
        seen.append(batch)

    pub = BatchPublisher(publish, max_batches=3).start()
    pub.offer(0)                             # taken by the thread, blocked in publish
    assert inside.wait(10.0)
    assert not pub.flush(timeout=0.05)
    for i in range(1, 11):                   # the loop goes on: offer never waits
        pub.offer(i)
    assert pub.waiting == 3 and pub.dropped == 7
    gate.set()
    assert pub.flush(timeout=5.0)
    pub.stop()
    assert seen == [0, 8, 9, 10]             # the newest three survive, in order


def test_a_failing_publish_is_reported_and_the_thread_goes_on():
    errors, seen = [], []

    def publish(batch):
        if batch == 1:
            raise RuntimeError("connection reset")
        seen.append(batch)

    pub = BatchPublisher(publish, on_error=errors.append).start()
    for i in range(3):
        pub.offer(i)
    assert pub.flush(timeout=5.0)
    pub.stop()
    assert seen == [0, 2] and pub.errors == 1 and "connection reset" in str(errors[0])


def test_stop_publishes_what_waits_and_later_offers_are_ignored():
    seen = []
    pub = BatchPublisher(seen.append)
    for i in range(4):                       # not started yet: the batches wait
        pub.offer(i)
    pub.start()
    pub.stop()
    pub.offer(99)
    assert seen == [0, 1, 2, 3]


def test_a_queue_without_room_is_refused():
    with pytest.raises(ConfigError, match="max_batches must be >= 1"):
        BatchPublisher(print, max_batches=0)

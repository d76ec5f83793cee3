"""A loose guard on the cost of advance(); the measured numbers are in docs/mock_baxter.md."""

from smach_recovery.sim.benchmark import measure


def test_advance_is_much_faster_than_real_time():
    # target on an idle machine: < 0.1 CPU s per sim s; generous bound for shared CI machines
    assert measure("free_motion", chunk=0.01, duration=1.0) < 0.4

"""Fixtures of the mock Baxter tests (seeds are printed on failure via the test ids)."""

import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))

from smach_recovery.sim import SimConfig, Simulator, SimRobot  # noqa: E402
from smach_recovery.sim.config import CoworkerConfig  # noqa: E402
from smach_recovery.sim.world import yaw_quat  # noqa: E402

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
YAML = os.path.join(REPO, "config", "mock_baxter.yaml")


def quiet_config(seed=0, **overrides):
    """Default config without the co-worker (tests place objects themselves)."""
    return SimConfig(seed=seed, coworker=CoworkerConfig(enabled=False), **overrides)


def sim_with_object(name, xy=(0.70, 0.10), yaw=0.3, seed=0, **overrides):
    sim = Simulator(quiet_config(seed, **overrides))
    spec = sim.object_info(name)
    sim.place_object(name, np.concatenate([[xy[0], xy[1], sim.cfg.world.table_z + spec.size[2] / 2],
                                           yaw_quat(yaw)]))
    return sim, SimRobot(sim, keep_batches=True)


@pytest.fixture
def yaml_path():
    return YAML

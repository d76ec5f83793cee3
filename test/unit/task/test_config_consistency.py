"""The task's cell description (config/task.yaml) must agree with the mock world (config/mock_baxter.yaml)."""

import numpy as np
import pytest

from smach_recovery.config import ConfigReader, default_config_path, load_yaml
from smach_recovery.errors import ConfigError
from smach_recovery.sim import SimConfig
from smach_recovery.task.geometry_config import CellGeometry


def load():
    sim = SimConfig.from_yaml(default_config_path("mock_baxter.yaml"))
    cell = CellGeometry.from_reader(ConfigReader(load_yaml(default_config_path("task.yaml")), "task").sub("cell"))
    return sim, cell


def test_bin_box_and_workspace_agree():
    sim, cell = load()
    np.testing.assert_allclose(cell.bin_lower, sim.world.bin_min)
    np.testing.assert_allclose(cell.bin_upper, sim.world.bin_max)
    np.testing.assert_allclose(cell.workspace.lower, sim.arm.workspace_min)
    np.testing.assert_allclose(cell.workspace.upper, sim.arm.workspace_max)
    assert cell.box_wall_height == sim.world.box.wall_height
    np.testing.assert_allclose(cell.box_slots, np.asarray(sim.world.box.slots, dtype=float))


def test_object_catalogue_agrees():
    sim, cell = load()
    assert sorted(cell.object_sizes) == sorted(o.name for o in sim.objects)
    for o in sim.objects:
        np.testing.assert_allclose(cell.object_sizes[o.name], o.size, err_msg=o.name)


def test_transit_height_clears_the_tallest_object_carried_over_the_tallest():
    sim, cell = load()
    tallest = max(o.size[2] for o in sim.objects)
    assert cell.transit_z - tallest / 2 > sim.world.table_z + tallest


def test_config_reader_bool_is_strict():
    r = ConfigReader({"gripper": {"verify_grasp": False, "bad": "yes"}}, "task")
    assert r.bool("gripper.verify_grasp", True) is False
    assert r.bool("gripper.missing", True) is True
    with pytest.raises(ConfigError, match=r"task: gripper\.bad: expected true/false, got str 'yes'"):
        r.bool("gripper.bad", True)

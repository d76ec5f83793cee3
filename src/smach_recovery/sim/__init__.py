"""The mock Baxter's simulation core (MuJoCo physics, numpy sensor read-outs, no ROS).

Flat API::

    from smach_recovery.sim import SimConfig, Simulator, SensorBatch, SimRobot, SimFrames
    cfg = SimConfig.from_yaml("config/mock_baxter.yaml")
    sim = Simulator(cfg)
    batch = sim.advance(0.5)

See ``docs/mock_baxter.md`` for the models, frames and units.
"""

from .anomalies import SCENARIOS, AnomalyPlan, AnomalyRecord, PlannedAnomaly, anomaly_labels_text
from .arm import WorkspaceError
from .batch import SimFrames, SimRobot
from .config import ObjectSpec, SimConfig
from .forces import ExternalForce
from .gripper import GripperState
from .simulator import Simulator
from .streams import SensorBatch

__all__ = [
    "SimConfig",
    "Simulator",
    "SensorBatch",
    "SimRobot",
    "SimFrames",
    "WorkspaceError",
    "ObjectSpec",
    "GripperState",
    "ExternalForce",
    "AnomalyPlan",
    "AnomalyRecord",
    "PlannedAnomaly",
    "SCENARIOS",
    "anomaly_labels_text",
]

"""Validated configuration of the mock Baxter (every tunable, with defaults).

:class:`SimConfig` is a tree of frozen dataclasses.  :meth:`SimConfig.from_dict`
checks every key of a plain dict (as loaded from ``config/mock_baxter.yaml``)
and raises :class:`~smach_recovery.errors.ConfigError` naming the dotted key,
the value it got and the type/range it expected.  Unknown keys are errors too
(they are usually typos).  Vectors are stored as tuples so configs compare
with ``==`` and are hashable; components turn them into arrays.

Units: metres, seconds, kilograms, newtons, radians; rates in Hz.
"""

import math
from dataclasses import dataclass, field
from typing import Tuple

from ..config import (Section, check_boolean, check_choice, check_identifier, check_interval, check_mapping,
                      check_number, check_vector, nonneg, number)
from ..errors import ConfigError
from ..labels import ANOMALY_LABELS

__all__ = [
    "SimConfig",
    "RatesConfig",
    "ArmConfig",
    "GripperConfig",
    "WrenchNoiseConfig",
    "EndpointNoiseConfig",
    "TactileConfig",
    "DynamicConfig",
    "BoxConfig",
    "WorldConfig",
    "ObjectSpec",
    "CoworkerConfig",
    "AnomalyConfig",
    "CameraConfig",
    "TAG_FACES",
    "ANOMALY_KINDS",
    "DEFAULT_OBJECTS",
]

_INF = float("inf")

# the checkers and the Section machinery are the shared ones (smach_recovery.config); the short
# names keep the tables below readable
_number, _vector, _interval = check_number, check_vector, check_interval
_choice, _boolean, _identifier, _mapping = check_choice, check_boolean, check_identifier, check_mapping


def _not_a_list(value, key):
    raise ConfigError(f"{key}: expected a list of object names, got {value!r}")
_Section = Section
_nonneg = nonneg


def _pos(lo_open=True, hi=_INF):
    return number(0.0, hi, lo_open=lo_open)


def _slots(value, key):
    if not isinstance(value, (list, tuple)) or not value:
        raise ConfigError(f"{key}: expected a non-empty list of [x, y, z] slot positions, got {value!r}")
    return tuple(_vector(v, f"{key}[{i}]", 3) for i, v in enumerate(value))


# ----------------------------------------------------------------------------- sections
@dataclass(frozen=True)
class RatesConfig(_Section):
    """Sample rates (Hz) of the published streams."""
    endpoint_state: float = 100.0
    wrench: float = 1000.0
    tactile_static: float = 1000.0
    tactile_dynamic: float = 1000.0
    gripper_state: float = 100.0

    _CHECKS = {n: (lambda v, k: _number(v, k, 0.0, 10000.0, lo_open=True))
               for n in ("endpoint_state", "wrench", "tactile_static", "tactile_dynamic", "gripper_state")}


@dataclass(frozen=True)
class InterfaceConfig(_Section):
    """What the batch runner's in-process robot interface (:class:`~smach_recovery.sim.SimRobot`)
    adds to stand in for the ROS link between the task node and the robot.

    ``command_latency`` [low, high] s: between a node's start of a trajectory command and the
    arm receiving it, the world goes on for ``low + (high - low) * u**3`` s (``u`` uniform,
    seeded from the world seed): the task node's goal lookup and DMP planning plus the
    action round trip, which take no simulated time in a batch run but do over ROS (measured
    by ``bench/ros_false_alarms.py``: the arm starts 0.1-0.5 s after the skill tag on an idle
    machine, up to seconds on a loaded one).

    ``startup_delay`` [low, high] s: the world (the co-worker, the sensors) runs for a uniform
    draw from this interval before the task starts, as the ROS nodes come up after the robot
    (the kitting node starts 3-8 s after the mock Baxter): the first move-to-pre-pick then
    often finds an object already waiting instead of starting at t = 0 with an empty bin.

    The ROS node (the mock Baxter) ignores both: there they are real."""
    command_latency: Tuple[float, ...] = (0.05, 1.5)
    startup_delay: Tuple[float, ...] = (1.0, 8.0)

    _CHECKS = {"command_latency": lambda v, k: _interval(v, k, 0.0, 30.0),
               "startup_delay": lambda v, k: _interval(v, k, 0.0, 600.0)}


@dataclass(frozen=True)
class ArmConfig(_Section):
    """Cartesian end-effector tracker of Baxter's right arm (see ``arm.py``)."""
    home_pose: Tuple[float, ...] = (0.62, -0.30, 0.12, 0.0, 1.0, 0.0, 0.0)
    workspace_min: Tuple[float, ...] = (0.20, -0.90, -0.26)
    workspace_max: Tuple[float, ...] = (1.10, 0.60, 0.65)
    time_constant: float = 0.05
    velocity_feedforward: float = 0.8
    max_linear_velocity: float = 1.0
    max_linear_acceleration: float = 3.0
    max_angular_velocity: float = 2.0
    max_angular_acceleration: float = 8.0
    compliance_time_constant: float = 0.05
    rotational_compliance_time_constant: float = 0.11
    wrist_pivot_offset: float = 0.2
    effective_mass: float = 3.0
    effective_inertia: float = 0.2
    max_force: float = 60.0
    max_torque: float = 10.0
    vibration_accel_std: float = 0.1
    vibration_angular_accel_std: float = 0.15
    vibration_time_constant: float = 0.02
    settle_position_tolerance: float = 0.003
    settle_orientation_tolerance: float = 0.02
    settle_velocity_tolerance: float = 0.02
    squish_enabled: bool = False
    squish_force: float = 16.0
    squish_time: float = 0.05
    squish_pause: float = 2.0
    control_period: float = 0.01

    _CHECKS = {
        "home_pose": lambda v, k: _vector(v, k, 7),
        "workspace_min": lambda v, k: _vector(v, k, 3),
        "workspace_max": lambda v, k: _vector(v, k, 3),
        "time_constant": _pos(hi=2.0),
        "velocity_feedforward": lambda v, k: _number(v, k, 0.0, 1.0),
        "max_linear_velocity": _pos(hi=5.0),
        "max_linear_acceleration": _pos(hi=50.0),
        "max_angular_velocity": _pos(hi=10.0),
        "max_angular_acceleration": _pos(hi=100.0),
        "compliance_time_constant": _pos(hi=1.0),
        "rotational_compliance_time_constant": _pos(hi=1.0),
        "wrist_pivot_offset": _nonneg(1.0),
        "effective_mass": _pos(hi=100.0),
        "effective_inertia": _pos(hi=10.0),
        "max_force": _pos(hi=1000.0),
        "max_torque": _pos(hi=200.0),
        "vibration_accel_std": _nonneg(10.0),
        "vibration_angular_accel_std": _nonneg(10.0),
        "vibration_time_constant": _pos(hi=1.0),
        "settle_position_tolerance": _pos(hi=0.1),
        "settle_orientation_tolerance": _pos(hi=1.0),
        "settle_velocity_tolerance": _pos(hi=1.0),
        "squish_enabled": _boolean,
        "squish_force": _pos(hi=1000.0),
        "squish_time": _nonneg(10.0),
        "squish_pause": _nonneg(60.0),
        "control_period": _pos(hi=0.1),
    }

    def _check(self, path):
        for i, axis in enumerate("xyz"):
            if self.workspace_min[i] >= self.workspace_max[i]:
                raise ConfigError(f"{path}.workspace_min[{i}] must be < workspace_max[{i}] ({axis}), "
                                  f"got {self.workspace_min[i]} >= {self.workspace_max[i]}")
            if not self.workspace_min[i] <= self.home_pose[i] <= self.workspace_max[i]:
                raise ConfigError(f"{path}.home_pose[{i}]={self.home_pose[i]} is outside the workspace "
                                  f"[{self.workspace_min[i]}, {self.workspace_max[i]}] ({axis})")


@dataclass(frozen=True)
class GripperConfig(_Section):
    """Baxter electric parallel gripper with tactile finger pads (see ``gripper.py``).

    Tool frame: origin at the centre between the finger pads, x along the pad
    width, y the closing axis, z the approach direction (out of the fingertips).
    """
    max_width: float = 0.10
    speed: float = 0.10
    grip_force: float = 30.0
    pad_width: float = 0.020
    pad_length: float = 0.035
    finger_thickness: float = 0.012
    tip_extension: float = 0.008
    palm_half_size: Tuple[float, ...] = (0.035, 0.07)
    palm_offset: float = 0.06
    tool_mass: float = 0.9
    tool_com: Tuple[float, ...] = (0.0, 0.0, -0.08)
    sensor_offset: float = 0.14

    _CHECKS = {
        "max_width": _pos(hi=0.3),
        "speed": _pos(hi=2.0),
        "grip_force": _pos(hi=200.0),
        "pad_width": _pos(hi=0.1),
        "pad_length": _pos(hi=0.2),
        "finger_thickness": _pos(hi=0.05),
        "tip_extension": _nonneg(0.1),
        "palm_half_size": lambda v, k: _vector(v, k, 2, 0.0, 0.5),
        "palm_offset": _nonneg(0.5),
        "tool_mass": _nonneg(10.0),
        "tool_com": lambda v, k: _vector(v, k, 3, -1.0, 1.0),
        "sensor_offset": _nonneg(1.0),
    }


@dataclass(frozen=True)
class WrenchNoiseConfig(_Section):
    """Robotiq FT sensor: raw (not tared) output noise model."""
    bias_force_std: float = 3.0
    bias_torque_std: float = 0.15
    drift_force: float = 0.1
    drift_torque: float = 0.006
    force_std: float = 0.32
    torque_std: float = 0.011
    spike_rate: float = 0.3
    spike_force: float = 2.0
    spike_torque: float = 0.06

    _CHECKS = {n: _nonneg() for n in ("bias_force_std", "bias_torque_std", "drift_force", "drift_torque",
                                      "force_std", "torque_std", "spike_rate", "spike_force", "spike_torque")}


@dataclass(frozen=True)
class EndpointNoiseConfig(_Section):
    """Baxter's endpoint wrench estimate (from joint torques) and pose read-out noise."""
    force_std: float = 1.2
    torque_std: float = 0.15
    bias_force_std: float = 1.5
    bias_torque_std: float = 0.1
    filter_time_constant: float = 0.03
    proximal_gain: float = 0.7
    position_std: float = 0.00005
    gripper_width_std: float = 0.0001

    _CHECKS = {
        "force_std": _nonneg(), "torque_std": _nonneg(), "bias_force_std": _nonneg(),
        "bias_torque_std": _nonneg(), "filter_time_constant": _nonneg(1.0),
        "proximal_gain": _nonneg(2.0), "position_std": _nonneg(0.01), "gripper_width_std": _nonneg(0.01),
    }


@dataclass(frozen=True)
class TactileConfig(_Section):
    """4x7 taxel pads (StaticData): offsets, pressure response and false contacts."""
    baseline_mean: float = 1500.0
    offset_std: float = 13.0
    noise_std: float = 11.0
    saturation: float = 4095.0
    pressure_gain: float = 82.0
    area_exponent: float = 0.5
    texture_std: float = 0.25
    deflection_gradient: float = 0.6
    line_width: float = 0.0035
    false_contact_rate: float = 0.4
    false_contact_accel_gain: float = 1.0
    false_contact_duration: Tuple[float, float] = (0.004, 0.04)
    false_contact_amplitude: Tuple[float, float] = (120.0, 900.0)
    false_contact_taxels: Tuple[float, float] = (1, 4)
    dead_pad_probability: float = 0.18    # real left pad flat at 0 through 8 of 44 recordings

    _CHECKS = {
        "baseline_mean": _nonneg(), "offset_std": _nonneg(), "noise_std": _nonneg(),
        "dead_pad_probability": lambda v, k: _number(v, k, 0.0, 1.0),
        "saturation": _pos(), "pressure_gain": _nonneg(), "area_exponent": lambda v, k: _number(v, k, 0.0, 1.0),
        "texture_std": _nonneg(1.0), "deflection_gradient": lambda v, k: _number(v, k, 0.0, 1.0), "line_width": _pos(hi=0.05),
        "false_contact_rate": _nonneg(1000.0), "false_contact_accel_gain": _nonneg(),
        "false_contact_duration": lambda v, k: _interval(v, k, 0.0, 10.0),
        "false_contact_amplitude": lambda v, k: _interval(v, k, 0.0),
        "false_contact_taxels": lambda v, k: tuple(int(x) for x in _interval(v, k, 1, 28)),
    }


@dataclass(frozen=True)
class DynamicConfig(_Section):
    """Capacitive dynamic channel (mV): high-passed pad force + vibration + noise."""
    offset_mv: Tuple[float, float] = (12.0, -8.0)
    offset_std: float = 3.0
    noise_std: float = 1.5
    force_gain: float = 6.0
    vibration_gain: float = 2.0
    highpass_time_constant: float = 0.04

    _CHECKS = {
        "offset_mv": lambda v, k: _vector(v, k, 2), "offset_std": _nonneg(), "noise_std": _nonneg(),
        "force_gain": _nonneg(), "vibration_gain": _nonneg(), "highpass_time_constant": _pos(hi=10.0),
    }


@dataclass(frozen=True)
class BoxConfig(_Section):
    """Packaging box.  Its frame is the centre of the inner floor plane (z up).

    ``slots`` are place targets (x, y, z) in the box frame, by default a 3 (x) by 2 (y)
    grid over the floor, slot ``k = 3 * j + i`` (i along x, j along y; the same list as
    ``box.slots`` in ``config/task.yaml``).
    """
    position: Tuple[float, ...] = (0.60, -0.55)
    yaw: float = 0.0
    inner_size: Tuple[float, ...] = (0.38, 0.30)
    wall_height: float = 0.11
    wall_thickness: float = 0.008
    wall_collision_thickness: float = 0.06
    floor_thickness: float = 0.004
    slots: Tuple[Tuple[float, ...], ...] = (
        (-0.125, -0.075, 0.0), (0.0, -0.075, 0.0), (0.125, -0.075, 0.0),
        (-0.125, 0.075, 0.0), (0.0, 0.075, 0.0), (0.125, 0.075, 0.0))

    _CHECKS = {
        "position": lambda v, k: _vector(v, k, 2),
        "yaw": lambda v, k: _number(v, k, -math.pi, math.pi),
        "inner_size": lambda v, k: _vector(v, k, 2, 0.01, 2.0),
        "wall_height": _pos(hi=1.0),
        "wall_thickness": _pos(hi=0.1),
        "wall_collision_thickness": _nonneg(0.5),
        "floor_thickness": _nonneg(0.1),
        "slots": lambda v, k: _slots(v, k),
    }

    def _check(self, path):
        for i, s in enumerate(self.slots):
            if abs(s[0]) > self.inner_size[0] / 2 or abs(s[1]) > self.inner_size[1] / 2:
                raise ConfigError(f"{path}.slots[{i}]={list(s)} is outside the box interior "
                                  f"(half sizes {self.inner_size[0] / 2}, {self.inner_size[1] / 2})")


@dataclass(frozen=True)
class WorldConfig(_Section):
    """Table, collection bin (a rectangle on the table) and packaging box."""
    table_z: float = -0.20
    table_min: Tuple[float, ...] = (0.15, -1.00)
    table_max: Tuple[float, ...] = (1.25, 0.75)
    bin_min: Tuple[float, ...] = (0.50, -0.12)
    bin_max: Tuple[float, ...] = (0.85, 0.40)
    box: BoxConfig = field(default_factory=BoxConfig)
    tag_size: float = 0.06

    _CHECKS = {
        "table_z": lambda v, k: _number(v, k, -2.0, 2.0),
        "table_min": lambda v, k: _vector(v, k, 2),
        "table_max": lambda v, k: _vector(v, k, 2),
        "bin_min": lambda v, k: _vector(v, k, 2),
        "bin_max": lambda v, k: _vector(v, k, 2),
        "box": lambda v, k: BoxConfig.from_dict(v, k),
        "tag_size": _pos(hi=1.0),
    }

    def _check(self, path):
        for i in range(2):
            if self.bin_min[i] >= self.bin_max[i]:
                raise ConfigError(f"{path}.bin_min[{i}] must be < bin_max[{i}], got "
                                  f"{self.bin_min[i]} >= {self.bin_max[i]}")
            if not self.table_min[i] <= self.bin_min[i] < self.bin_max[i] <= self.table_max[i]:
                raise ConfigError(f"{path}: the bin [{self.bin_min[i]}, {self.bin_max[i]}] (axis {i}) must lie "
                                  f"on the table [{self.table_min[i]}, {self.table_max[i]}] (table_min / table_max)")


@dataclass(frozen=True)
class ObjectSpec(_Section):
    """One household object.  Its frame is its centroid, z up along its height.

    ``size`` is (x, y, z) extents; for a bottle x = y = diameter.  The AprilTag
    (36h11) sits on the top face, centred, tag frame z out of the face.
    """
    name: str = ""
    tag_id: int = 0
    shape: str = "box"
    size: Tuple[float, ...] = (0.05, 0.05, 0.10)
    mass: float = 0.1
    friction: float = 0.5

    _CHECKS = {
        "name": lambda v, k: _identifier(v, k),
        "tag_id": lambda v, k: _number(v, k, 0, 586, integer=True),
        "shape": lambda v, k: _choice(v, k, {"box", "bottle"}),
        "size": lambda v, k: _vector(v, k, 3, 0.005, 1.0),
        "mass": _pos(hi=20.0),
        "friction": _pos(hi=3.0),
    }

    def _check(self, path):
        if not self.name:
            raise ConfigError(f"{path}.name: required")
        if self.shape == "bottle" and self.size[0] != self.size[1]:
            raise ConfigError(f"{path}.size: a bottle needs size[0] == size[1] (diameter), got {self.size}")

    @property
    def volume(self):
        x, y, z = self.size
        return math.pi * (x / 2) ** 2 * z if self.shape == "bottle" else x * y * z

    @property
    def tag_pose(self):
        """(7,) pose of the tag on the top face, in the object frame."""
        return (0.0, 0.0, self.size[2] / 2.0, 1.0, 0.0, 0.0, 0.0)


DEFAULT_OBJECTS = (
    ObjectSpec("tea_box", 1, "box", (0.075, 0.062, 0.070), 0.031, 0.6),
    ObjectSpec("cracker_box", 2, "box", (0.080, 0.060, 0.190), 0.210, 0.6),
    ObjectSpec("juice_bottle", 3, "bottle", (0.079, 0.079, 0.204), 1.055, 0.35),
    ObjectSpec("water_bottle", 4, "bottle", (0.065, 0.065, 0.210), 0.520, 0.4),
    ObjectSpec("soap_box", 5, "box", (0.095, 0.065, 0.055), 0.135, 0.5),
    ObjectSpec("spray_bottle", 6, "bottle", (0.068, 0.068, 0.230), 0.620, 0.45),
)


@dataclass(frozen=True)
class CoworkerConfig(_Section):
    """The simulated human who puts objects in the bin one at a time."""
    enabled: bool = True
    first_delay: Tuple[float, float] = (0.5, 2.0)
    delay: Tuple[float, float] = (1.0, 6.0)
    margin: float = 0.04
    yaw_range: Tuple[float, float] = (-math.pi, math.pi)
    max_attempts: int = 500
    #: the objects the co-worker puts in the bin (empty: all); the others it keeps at hand, to
    #: put in the robot's way (a TC's neighbour)
    places: Tuple[str, ...] = ()

    _CHECKS = {
        "places": lambda v, k: tuple(_identifier(n, f"{k}[{i}]") for i, n in enumerate(
            v if isinstance(v, (list, tuple)) else _not_a_list(v, k))),
        "enabled": _boolean,
        "first_delay": lambda v, k: _interval(v, k, 0.0),
        "delay": lambda v, k: _interval(v, k, 0.0),
        "margin": _nonneg(0.2),
        "yaw_range": lambda v, k: _interval(v, k, -2 * math.pi, 2 * math.pi),
        "max_attempts": lambda v, k: _number(v, k, 1, 100000, integer=True),
    }


ANOMALY_KINDS = ANOMALY_LABELS      # the labels an injected anomaly can have


#: per-entry anomaly parameters a config may give (the injectors' keyword parameters)
_ENTRY_PARAMS = {"stays": _boolean, "link": lambda v, k: _choice(v, k, {"arm", "tool", "held_object"}),
                 "force": lambda v, k: _number(v, k, 0.0, 500.0), "duration": lambda v, k: _number(v, k, 0.0, 5.0),
                 # TC: the side of the tool's closing axis the neighbour stands on, how far it
                 # reaches past the open finger's centre line, only neighbours the palm clears
                 "side": lambda v, k: _choice(v, k, {-1, 1}), "overlap": lambda v, k: _number(v, k, 0.0, 0.012),
                 "below_palm": _boolean, "cleared_after_pick": _boolean, "at_grasp": _boolean,
                 # when in the node's skill (fraction of its duration) the anomaly is made
                 "at": lambda v, k: _number(v, k, 0.0, 1.0)}


def _entries(value, key):
    """``[{kind, node, visit, params}, ...]`` -> tuple of (kind, node, visit[, params])."""
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{key}: expected a list of {{kind, node, visit}}, got {value!r}")
    out = []
    for i, e in enumerate(value):
        e = _mapping(e, f"{key}[{i}]")
        unknown = sorted(set(e) - {"kind", "node", "visit", "params"})
        if unknown or "kind" not in e or "node" not in e:
            raise ConfigError(f"{key}[{i}]: expected keys kind, node (and visit, params), got {sorted(e)}")
        kind = _choice(e["kind"], f"{key}[{i}].kind", set(ANOMALY_KINDS))
        entry = (kind, _number(e["node"], f"{key}[{i}].node", 1, 99, integer=True),
                 _number(e.get("visit", 0), f"{key}[{i}].visit", 0, 1000, integer=True))
        if e.get("params"):
            params = _mapping(e["params"], f"{key}[{i}].params")
            bad = sorted(set(params) - set(_ENTRY_PARAMS))
            if bad:
                raise ConfigError(f"{key}[{i}].params: unknown {bad}; known: {sorted(_ENTRY_PARAMS)}")
            entry += (tuple(sorted((k, _ENTRY_PARAMS[k](v, f"{key}[{i}].params.{k}")) for k, v in params.items())),)
        out.append(entry)
    return tuple(out)


def _probabilities(value, key):
    """``{node id: {kind: p}}`` -> sorted tuple of (node, kind, p)."""
    value = _mapping(value, key)
    out = []
    for node, per in value.items():
        try:
            nid = int(node)
        except (TypeError, ValueError):
            raise ConfigError(f"{key}: node ids must be integers 1..99, got {node!r}") from None
        if isinstance(node, bool) or not 1 <= nid <= 99 or str(nid) != str(node).strip():
            raise ConfigError(f"{key}: node ids must be integers 1..99, got {node!r}")
        per = _mapping({} if per is None else per, f"{key}.{nid}")
        for kind, p in per.items():
            if isinstance(kind, bool):
                raise ConfigError(f"{key}.{nid}: got the key {kind!r}; quote \"NO\" (YAML 1.1 reads NO as false)")
            _choice(kind, f"{key}.{nid}", set(ANOMALY_KINDS))
            out.append((nid, kind, _number(p, f"{key}.{nid}.{kind}", 0.0, 1.0)))
    return tuple(sorted(out))


@dataclass(frozen=True)
class AnomalyConfig(_Section):
    """Anomaly injection by the scripted co-worker (``anomalies.py``); off by default.

    ``scenario``: ``none`` (only :meth:`Simulator.inject`), ``random`` (per node visit, each
    class with ``probabilities[node][kind]``, at most ``max_per_trial``), or a named set
    (``exp3``, ``exp3_wc``; one labelled anomaly per trial: entry ``scenario_index`` of the
    set, or drawn from the seed if -1, at visit ``visit`` of its node, drawn if -1), or ``list``
    (every ``entries`` item ``{kind, node, visit}``: that class at that visit of that node; visits
    count re-enactments too).  Delays are fractions of the node's trajectory duration.
    """
    enabled: bool = False
    scenario: str = "none"
    scenario_index: int = -1
    visit: int = 0
    max_per_trial: int = 1
    probabilities: Tuple = (
        (1, "HC", 0.1), (2, "HC", 0.05), (2, "NO", 0.1), (2, "TC", 0.1), (3, "HC", 0.05), (3, "OS", 0.1),
        (4, "HC", 0.05), (4, "OS", 0.1), (4, "WC", 0.05), (5, "HC", 0.1))
    entries: Tuple = ()
    monitor_timeout: float = 15.0
    hc_delay: Tuple[float, float] = (0.1, 0.75)
    hc_force: Tuple[float, float] = (10.0, 45.0)
    hc_duration: Tuple[float, float] = (0.15, 0.5)
    hc_tool_probability: float = 0.55
    hc_held_object_probability: float = 0.3
    hc_tool_force_scale: float = 0.45
    hc_lever: Tuple[float, float] = (0.2, 0.5)
    hc_vertical: float = 0.3
    tc_delay: Tuple[float, float] = (0.0, 0.15)
    tc_overlap: Tuple[float, float] = (0.006, 0.012)
    tc_transient: bool = True
    wc_flap_stays: bool = False
    os_delay: Tuple[float, float] = (0.4, 0.8)
    os_grip_ratio: Tuple[float, float] = (0.7, 1.05)
    no_delay: Tuple[float, float] = (0.2, 0.8)
    no_knock_probability: float = 0.4
    no_requeue: bool = True
    wc_depth: Tuple[float, float] = (0.01, 0.08)
    brush_rate: float = 0.0
    brush_force: Tuple[float, float] = (2.0, 7.0)
    brush_duration: Tuple[float, float] = (0.1, 0.4)
    glitch_rate: float = 0.0
    glitch_std: Tuple[float, float] = (1.0, 4.0)
    glitch_duration: Tuple[float, float] = (0.03, 0.3)

    _CHECKS = {
        "enabled": _boolean,
        "scenario": lambda v, k: _choice(v, k, {"none", "random", "exp3", "exp3_wc", "list"}),
        "scenario_index": lambda v, k: _number(v, k, -1, 1000, integer=True),
        "visit": lambda v, k: _number(v, k, -1, 1000, integer=True),
        "max_per_trial": lambda v, k: _number(v, k, 0, 1000, integer=True),
        "probabilities": _probabilities,
        "entries": _entries,
        "monitor_timeout": _pos(hi=600.0),
        "hc_delay": lambda v, k: _interval(v, k, 0.0, 1.0),
        "hc_force": lambda v, k: _interval(v, k, 0.0, 500.0),
        "hc_duration": lambda v, k: _interval(v, k, 0.001, 10.0),
        "hc_tool_probability": lambda v, k: _number(v, k, 0.0, 1.0),
        "hc_held_object_probability": lambda v, k: _number(v, k, 0.0, 1.0),
        "hc_tool_force_scale": lambda v, k: _number(v, k, 0.0, 10.0),
        "hc_lever": lambda v, k: _interval(v, k, 0.0, 2.0),
        "hc_vertical": lambda v, k: _number(v, k, 0.0, 1.0),
        "tc_delay": lambda v, k: _interval(v, k, 0.0, 1.0),
        "tc_overlap": lambda v, k: _interval(v, k, 0.0, 0.012),
        "tc_transient": _boolean,
        "wc_flap_stays": _boolean,
        "os_delay": lambda v, k: _interval(v, k, 0.0, 1.0),
        "os_grip_ratio": lambda v, k: _interval(v, k, 0.0, 10.0),
        "no_delay": lambda v, k: _interval(v, k, 0.0, 1.0),
        "no_knock_probability": lambda v, k: _number(v, k, 0.0, 1.0),
        "no_requeue": _boolean,
        "wc_depth": lambda v, k: _interval(v, k, 0.0, 0.5),
        "brush_rate": _nonneg(100.0),
        "brush_force": lambda v, k: _interval(v, k, 0.0, 100.0),
        "brush_duration": lambda v, k: _interval(v, k, 0.001, 10.0),
        "glitch_rate": _nonneg(100.0),
        "glitch_std": lambda v, k: _interval(v, k, 0.0, 100.0),
        "glitch_duration": lambda v, k: _interval(v, k, 0.001, 10.0),
    }

    def probability(self, node, kind):
        for n, k, p in self.probabilities:
            if n == node and k == kind:
                return p
        return 0.0

    def to_dict(self):
        out = super().to_dict()
        table = {}
        for n, k, p in self.probabilities:
            table.setdefault(n, {})[k] = p
        out["probabilities"] = table
        return out


#: the faces of an object that carry a tag, in this order in ``CameraConfig.tag_ids`` entries:
#: the top (+z of the object frame) and the four sides (their outward normals along +-x, +-y)
TAG_FACES = ("top", "+x", "-x", "+y", "-y")
#: the default side-tag ids: object with catalogue ``tag_id`` t has t on its top face and
#: ``SIDE_TAG_STRIDE * t + f`` on side face f (1..4 in :data:`TAG_FACES` order)
SIDE_TAG_STRIDE = 10
_TAG_ID_MAX = 586                   # tag36h11 has 587 codes


def _tag_ids(value, key):
    """``{object name: [top, +x, -x, +y, -y]}`` (ids 0..586, -1: no tag) -> sorted tuple of
    (name, ids); names are checked against the objects by :class:`SimConfig`."""
    value = _mapping({} if value is None else value, key)
    out = []
    for name, ids in value.items():
        name = _identifier(name, f"{key} (object name)")
        if not isinstance(ids, (list, tuple)) or len(ids) != len(TAG_FACES):
            raise ConfigError(f"{key}.{name}: expected a list of {len(TAG_FACES)} tag ids "
                              f"{list(TAG_FACES)} (-1: no tag on that face), got {ids!r}")
        out.append((name, tuple(_number(v, f"{key}.{name}[{i}]", -1, _TAG_ID_MAX, integer=True)
                                for i, v in enumerate(ids))))
    return tuple(sorted(out))


def _box_tag_ids(value, key):
    """The packaging box's four marker ids (0..586, -1: none)."""
    if not isinstance(value, (list, tuple)) or len(value) != 4:
        raise ConfigError(f"{key}: expected a list of 4 tag ids (-1: no marker there), got {value!r}")
    return tuple(_number(v, f"{key}[{i}]", -1, _TAG_ID_MAX, integer=True) for i, v in enumerate(value))


@dataclass(frozen=True)
class CameraConfig(_Section):
    """Baxter's left hand camera as MuJoCo renders it (``sim/mj_camera.py``), and the AprilTag
    36h11 tags printed on the objects' top and side faces.

    ``pose`` [x y z qw qx qy qz] (base frame) is the camera's **optical** frame as ROS has it
    (z along the line of sight, x to the right of the image, y down it): Baxter's left arm is
    not simulated, so the camera stands where the left hand would hold it, by default 1 m
    above the table looking straight down at the collection bin and the packaging box.
    ``vertical_fov`` (rad) gives the pinhole intrinsics (fy = fx = height / 2 / tan(fov / 2),
    principal point at the image centre); ``distortion`` (k1, k2, p1, p2, k3) is the plumb-bob
    model the image is warped with (``camera_info`` reports it, so a consumer undistorts as on
    the robot).  Per frame: lighting gain ~ N(1, ``gain_std``) and offset ~ N(0, ``offset_std``)
    (grey levels), Gaussian sensor noise ``noise_std`` (grey levels), motion blur over
    ``exposure`` s along the image motion of moving objects and of the camera.  ``rate`` (Hz,
    sim time) is the frame rate of the camera thread.

    Tags: the edge of the black square (the AprilTag convention) is ``world.tag_size`` where
    the face has room for the printed tag -- the black square and its one-cell white border,
    10/8 of the edge -- plus ``tag_margin`` on each side; on a narrower face the tag shrinks to
    fit (``sim/mj_scene.py``: ``tag_layout``).  ``tag_ids`` maps an object name to its five
    ids ``[top, +x, -x, +y, -y]`` (-1: no tag there); an object not listed has its catalogue
    ``tag_id`` on top and ``10 * tag_id + f`` on side f = 1..4.  ``box_tag_ids`` are the
    packaging box's markers: ``world.tag_size`` tags printed on a mat the box stands on, two
    beyond its +y wall and two beyond its +x wall (``sim/mj_scene.py``: ``box_markers``; -1:
    none), so the camera finds the box while objects fill it.  Every id must be unique.

    ``enabled`` says whether a camera is made at all (by the ROS node, later; a
    :class:`~.mj_camera.HandCamera` made by hand renders regardless); false, the default,
    renders nothing.  The physics model never carries the tags or the camera (the camera
    renders from its own copy of the scene), so the physics is the same either way."""
    enabled: bool = False
    pose: Tuple[float, ...] = (0.66, -0.155, 0.80, 0.0, 0.7071067811865476, -0.7071067811865476, 0.0)
    width: int = 1280
    height: int = 800
    vertical_fov: float = 0.767944870877505
    distortion: Tuple[float, ...] = (-0.06, 0.03, 0.0004, -0.0003, 0.0)
    rate: float = 5.0
    exposure: float = 0.015
    gain_std: float = 0.04
    offset_std: float = 3.0
    noise_std: float = 2.0
    tag_margin: float = 0.002
    tag_ids: Tuple = ()
    box_tag_ids: Tuple[int, ...] = (100, 101, 102, 103)

    _CHECKS = {
        "enabled": _boolean,
        "pose": lambda v, k: _vector(v, k, 7),
        "width": lambda v, k: _number(v, k, 16, 4096, integer=True),
        "height": lambda v, k: _number(v, k, 16, 4096, integer=True),
        "vertical_fov": lambda v, k: _number(v, k, 0.0, 2.8, lo_open=True),
        "distortion": lambda v, k: _vector(v, k, 5, -10.0, 10.0),
        "rate": _pos(hi=100.0),
        "exposure": _nonneg(1.0),
        "gain_std": _nonneg(0.5),
        "offset_std": _nonneg(100.0),
        "noise_std": _nonneg(100.0),
        "tag_margin": _nonneg(0.05),
        "tag_ids": _tag_ids,
        "box_tag_ids": _box_tag_ids,
    }

    def _check(self, path):
        q = self.pose[3:7]
        if abs(math.sqrt(sum(x * x for x in q)) - 1.0) > 1e-3:
            raise ConfigError(f"{path}.pose: the quaternion [qw qx qy qz] must have unit norm, got {list(q)}")

    def face_ids(self, spec):
        """The five tag ids (:data:`TAG_FACES` order, -1: none) of object ``spec`` (ObjectSpec)."""
        for name, ids in self.tag_ids:
            if name == spec.name:
                return ids
        t = spec.tag_id
        return (t,) + tuple(SIDE_TAG_STRIDE * t + f for f in range(1, len(TAG_FACES)))

    def check_tags(self, objects, path):
        """Every ``tag_ids`` name is an object, every id is a tag36h11 id, no id is used twice."""
        names = {o.name for o in objects}
        unknown = sorted(n for n, _ in self.tag_ids if n not in names)
        if unknown:
            raise ConfigError(f"{path}.tag_ids: unknown object(s) {unknown}; the objects are {sorted(names)}")
        seen = {}
        for o in objects:
            listed = any(n == o.name for n, _ in self.tag_ids)
            for face, tid in zip(TAG_FACES, self.face_ids(o)):
                rule = "its tag_id" if face == "top" else f"{SIDE_TAG_STRIDE} x tag_id + face"
                where = (f"{path}.tag_ids.{o.name}[{TAG_FACES.index(face)}]" if listed
                         else f"{path}.tag_ids (the default for {o.name} {face}: {rule})")
                if tid < 0:
                    continue
                if tid > _TAG_ID_MAX:
                    raise ConfigError(f"{where}: tag id {tid} is not a tag36h11 id (0..{_TAG_ID_MAX}); "
                                      "list the object's ids in camera.tag_ids")
                if tid in seen:
                    raise ConfigError(f"{where}: tag id {tid} is already on {seen[tid]}")
                seen[tid] = f"{o.name} {face}"
        for k, tid in enumerate(self.box_tag_ids):
            if tid >= 0 and tid in seen:
                raise ConfigError(f"{path}.box_tag_ids[{k}]: tag id {tid} is already on {seen[tid]}")
            seen[tid] = f"packaging_box marker {k}"

    def to_dict(self):
        out = super().to_dict()
        out["tag_ids"] = {name: list(ids) for name, ids in self.tag_ids}
        return out


def _objects(value, key):
    if not isinstance(value, (list, tuple)) or not value:
        raise ConfigError(f"{key}: expected a non-empty list of objects, got {value!r}")
    specs = tuple(ObjectSpec.from_dict(v, f"{key}[{i}]") for i, v in enumerate(value))
    for attr in ("name", "tag_id"):
        seen = [getattr(s, attr) for s in specs]
        dup = sorted({x for x in seen if seen.count(x) > 1})
        if dup:
            raise ConfigError(f"{key}: duplicate {attr} {dup}")
    return specs


def _engine(value, key):
    if value == "legacy":
        raise ConfigError(f"{key}: the hand-written 'legacy' world was removed (issue 13); the mock Baxter "
                          f"runs on MuJoCo: use 'mujoco' or drop the key")
    return _choice(value, key, ("mujoco",))


@dataclass(frozen=True)
class SimConfig(_Section):
    """Root configuration of the mock Baxter."""
    seed: int = 0
    engine: str = "mujoco"
    physics_dt: float = 0.001
    rates: RatesConfig = field(default_factory=RatesConfig)
    interface: InterfaceConfig = field(default_factory=InterfaceConfig)
    arm: ArmConfig = field(default_factory=ArmConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    wrench_noise: WrenchNoiseConfig = field(default_factory=WrenchNoiseConfig)
    endpoint_noise: EndpointNoiseConfig = field(default_factory=EndpointNoiseConfig)
    tactile: TactileConfig = field(default_factory=TactileConfig)
    dynamic: DynamicConfig = field(default_factory=DynamicConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    objects: Tuple[ObjectSpec, ...] = DEFAULT_OBJECTS
    coworker: CoworkerConfig = field(default_factory=CoworkerConfig)
    anomalies: AnomalyConfig = field(default_factory=AnomalyConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)

    _CHECKS = {
        "seed": lambda v, k: _number(v, k, 0, 2 ** 63 - 1, integer=True),
        "engine": _engine,
        "physics_dt": lambda v, k: _number(v, k, 1e-5, 0.01),
        "rates": lambda v, k: RatesConfig.from_dict(v, k),
        "interface": lambda v, k: InterfaceConfig.from_dict(v, k),
        "arm": lambda v, k: ArmConfig.from_dict(v, k),
        "gripper": lambda v, k: GripperConfig.from_dict(v, k),
        "wrench_noise": lambda v, k: WrenchNoiseConfig.from_dict(v, k),
        "endpoint_noise": lambda v, k: EndpointNoiseConfig.from_dict(v, k),
        "tactile": lambda v, k: TactileConfig.from_dict(v, k),
        "dynamic": lambda v, k: DynamicConfig.from_dict(v, k),
        "world": lambda v, k: WorldConfig.from_dict(v, k),
        "objects": _objects,
        "coworker": lambda v, k: CoworkerConfig.from_dict(v, k),
        "anomalies": lambda v, k: AnomalyConfig.from_dict(v, k),
        "camera": lambda v, k: CameraConfig.from_dict(v, k),
    }

    @classmethod
    def from_dict(cls, data, path="mock_baxter"):
        """Validate ``data`` (a dict, e.g. from YAML); missing keys take their defaults."""
        return super().from_dict(data, path)

    @classmethod
    def from_yaml(cls, path):
        """Load and validate a YAML file (top level = the keys of :class:`SimConfig`)."""
        from ..config import load_yaml  # local: only this loader needs PyYAML
        return cls.from_dict(load_yaml(path), path=str(path))

    def _check(self, path):
        too_wide = [o.name for o in self.objects
                    if min(o.size[0], o.size[1]) > self.gripper.max_width - 0.005]
        if too_wide:
            raise ConfigError(f"{path}.objects: {too_wide} do not fit the gripper "
                              f"(max_width {self.gripper.max_width} m)")
        # the world interpolates its streams between physics steps (up to 1 kHz, the real
        # sensors' rate, whatever the step)
        fastest = max(1.0 / self.physics_dt, 1000.0)
        for name, rate in vars(self.rates).items():
            if rate > fastest * (1.0 + 1e-9):
                raise ConfigError(f"{path}.rates.{name}={rate} Hz is faster than the {fastest:g} Hz "
                                  f"the engine interpolates")
        self.camera.check_tags(self.objects, f"{path}.camera")
        unknown = sorted(set(self.coworker.places) - {o.name for o in self.objects})
        if unknown:
            raise ConfigError(f"{path}.coworker.places: {unknown} are not objects of the world "
                              f"({sorted(o.name for o in self.objects)})")

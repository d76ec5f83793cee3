"""Anomalies in the mock world: the scripted co-worker's mischief, with ground truth.

Five classes (the paper's labels), each produced *physically* -- the injector only
changes the world (a push, an object put somewhere, a flap raised, grip friction
lowered); the signals come out of the arm, contact, gripper and sensor models:

``HC`` human collision
    a half-sine push (random direction, magnitude, duration) on the arm links
    (``arm``: the FT sensor sees only the tool's inertia), on the gripper (``tool``)
    or, while holding, on the held object (``held_object``: loads the grasp; may
    start a slip -- the paper's HC -> OS chain, logged as a second anomaly).
``TC`` tool collision
    on the vertical pick descent the co-worker puts (or shifts) another object next
    to the target, so that one finger lands on its top; the arm presses on it until
    Baxter's squish detection pauses it (``arm.squish_*``), again and again, until
    the node's trajectory times out (aborted).
``OS`` object slip
    the held object gets slippery (``gripper.slip_gain`` lowered to a fraction of
    what its weight needs): it slides out of the pads under gravity and inertia.
``NO`` no object
    before the grasp the co-worker takes the target back (or knocks it to another
    spot in the bin): the gripper closes on air.
``WC`` wall collision
    on move-to-box the co-worker leaves a box flap standing up on the wall the arm
    crosses, just high enough for the held object (a tall one first) or the
    fingers to hit it laterally; squish pauses, the trajectory times out.

Nominal disturbances (``brush_rate``, ``glitch_rate``): light brushes on the arm and
FT noise bursts that are *not* anomalies (kept in :attr:`AnomalyInjector.disturbances`,
never labelled), so detectors can false-alarm on them.

Driving: :meth:`Simulator.set_active_tag` (``SimRobot.set_active_tag`` forwards it)
tells the injector which node runs; :class:`AnomalyPlan` decides per node visit what
to inject (a named scenario, per-class probabilities, or explicit entries), and the
timing is a random fraction of the node's trajectory.  :meth:`Simulator.inject` does
it now, from a test.  Every anomaly is recorded once in :attr:`AnomalyInjector.log`
as an :class:`AnomalyRecord` ``(onset, label, node_id, params)`` where ``onset`` is
the sim time the *physical* anomaly starts (push start, first finger contact, slip
start, gripper starting to close on air, first wall contact) and
``params['cause_time']`` when the co-worker acted.  Injections whose anomaly never
happened (e.g. the finger missed) go to :attr:`AnomalyInjector.missed`.

Randomness: the injector draws only from the simulator's ``anomalies`` generator, so
with anomalies off nothing else changes; the same seed and calls give the same
anomalies.  Every monitor has a deadline (``monitor_timeout``): nothing here can block.
"""

import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import numpy as np

from ..errors import DataError
from ..task.anomaly import RECOVERY_TAG_BASE
from .arm import quat_matrix
from ..labels import LABEL_NAMES
from .config import ANOMALY_KINDS
from .forces import ARM, HELD_OBJECT, TOOL, ExternalForce
from .coworker import footprints_overlap
from .world import IN_BIN, IN_BOX, ON_TABLE, PENDING, quat_yaw, yaw_quat

__all__ = ["AnomalyRecord", "PlannedAnomaly", "AnomalyPlan", "AnomalyInjector", "SCENARIOS",
           "LABEL_NAMES", "anomaly_labels_text", "DISTURBANCE_KINDS"]

#: nominal disturbances a test can cause (:meth:`AnomalyInjector.disturb`): not anomalies
DISTURBANCE_KINDS = ("brush", "ft_glitch")

#: the paper's Exp. 3 per-node lists in our node ids (paper node 2 = our 2 and 3,
#: paper node 3 = our 4, paper node 4 = our 5); ``exp3_wc`` adds WC on move-to-box.
SCENARIOS = {
    "exp3": (("HC", 1), ("HC", 2), ("TC", 2), ("NO", 2), ("HC", 3), ("OS", 3),
             ("HC", 4), ("OS", 4), ("HC", 5)),
}
SCENARIOS["exp3_wc"] = SCENARIOS["exp3"] + (("WC", 4),)

_CONTACT_ONSET = 1.5          # N of environment contact force that marks a collision onset
G = 9.81


def _without_cause(params):
    """An injection's parameters without its ``cause_time`` (kept for later re-records)."""
    return {k: v for k, v in params.items() if k != "cause_time"}


def anomaly_labels_text(records):
    """``anomaly_labels.txt`` content: one label per line, in onset order."""
    return "".join(f"{r.label}\n" for r in sorted(records, key=lambda r: r.onset))


@dataclass
class AnomalyRecord:
    """Ground truth of one anomaly."""
    onset: float                  # sim time the physical anomaly starts (s)
    label: str                    # HC | TC | OS | NO | WC
    node_id: int                  # active skill tag at the onset (0 = between nodes)
    params: dict = field(default_factory=dict)

    def to_dict(self):
        return {"onset": round(float(self.onset), 6), "label": self.label, "node_id": int(self.node_id),
                "params": _jsonable(self.params)}


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return [_jsonable(v) for v in x.tolist()]
    if isinstance(x, (np.floating, float)):
        return round(float(x), 6)
    if isinstance(x, (np.integer,)):
        return int(x)
    return x


@dataclass(frozen=True)
class PlannedAnomaly:
    """Inject ``kind`` at visit ``visit`` (0-based; None = every visit) of node ``node``."""
    kind: str
    node: int
    visit: Optional[int] = 0
    params: Tuple = ()            # (key, value) pairs passed to the class action

    def __post_init__(self):
        if self.kind not in ANOMALY_KINDS:
            raise DataError(f"anomaly kind must be one of {ANOMALY_KINDS}, got {self.kind!r}")


class AnomalyPlan:
    """What to inject at which node visit: explicit entries plus per-class probabilities.

    Parameters
    ----------
    entries : list of PlannedAnomaly
    probabilities : dict (node, kind) -> p
        Drawn independently at every visit of ``node`` (in ANOMALY_KINDS order).
    max_per_trial : int
        Cap on the probabilistic draws (entries always run).
    """

    def __init__(self, entries=(), probabilities=None, max_per_trial=1):
        self.entries = list(entries)
        self.probabilities = dict(probabilities or {})
        self.max_per_trial = int(max_per_trial)
        self._drawn = 0

    @classmethod
    def scenario(cls, name, index, visit=0):
        """Entry ``index`` of the named set (see :data:`SCENARIOS`) at ``visit`` of its node."""
        if name not in SCENARIOS:
            raise DataError(f"unknown anomaly scenario {name!r}; known: {sorted(SCENARIOS)}")
        items = SCENARIOS[name]
        if not 0 <= index < len(items):
            raise DataError(f"anomaly scenario {name!r} has entries 0..{len(items) - 1}, got {index}")
        kind, node = items[index]
        return cls([PlannedAnomaly(kind, node, visit)])

    @classmethod
    def from_config(cls, cfg, rng):
        if not cfg.enabled or cfg.scenario == "none":
            return cls()
        if cfg.scenario == "list":
            return cls([PlannedAnomaly(e[0], e[1], e[2], tuple(sorted(dict(e[3]).items())) if len(e) > 3 else ())
                        for e in cfg.entries])
        if cfg.scenario == "random":
            probs = {(n, k): p for n, k, p in cfg.probabilities if p > 0}
            return cls(probabilities=probs, max_per_trial=cfg.max_per_trial)
        n = len(SCENARIOS[cfg.scenario])
        index = cfg.scenario_index if cfg.scenario_index >= 0 else int(rng.integers(n))
        visit = cfg.visit if cfg.visit >= 0 else int(rng.integers(6))
        return cls.scenario(cfg.scenario, index % n, visit)

    def select(self, node, visit, rng):
        """Kinds (with params) to inject at this visit of ``node``."""
        out = [(e.kind, dict(e.params)) for e in self.entries
               if e.node == node and (e.visit is None or e.visit == visit)]
        for kind in ANOMALY_KINDS:
            p = self.probabilities.get((node, kind), 0.0)
            if p > 0 and self._drawn < self.max_per_trial and rng.random() < p:
                self._drawn += 1
                out.append((kind, {}))
        return out


class _Monitor:
    """A per-step check ``fn(t) -> True when done`` with a deadline and a timeout action."""
    __slots__ = ("fn", "deadline", "on_timeout")

    def __init__(self, fn, deadline, on_timeout=None):
        self.fn, self.deadline, self.on_timeout = fn, deadline, on_timeout


class AnomalyInjector:
    """Injects the planned anomalies into a :class:`Simulator` (see the module docs).

    Parameters
    ----------
    sim : Simulator
    cfg : AnomalyConfig
    rng : numpy.random.Generator
    plan : AnomalyPlan or None
        Default: from ``cfg`` (nothing unless ``cfg.enabled``).
    """

    def __init__(self, sim, cfg, rng, plan=None):
        self.sim = sim
        self.cfg = cfg
        self.rng = rng
        self.plan = plan if plan is not None else AnomalyPlan.from_config(cfg, rng)
        self.log: List[AnomalyRecord] = []
        self.missed: List[dict] = []
        self.disturbances: List[dict] = []
        self.cleared: List[dict] = []          # neighbours the co-worker took away after an accidental TC
        self.visits: Dict[int, int] = {}
        self.tag = 0
        self._actions = []                 # [time, seq, fn]
        self._monitors: List[_Monitor] = []
        self._seq = 0
        self.next_time = math.inf
        self._flap_node = None
        self._flap_params = None           # the standing flap's WC parameters (re-recorded on re-runs)
        self._tc_standing = {}             # node -> (neighbour, params) of a TC neighbour left standing
        self._slot_standing = None         # (node, obstacle, params) of an object left in a place slot
        self._last_tag = 0                 # the last skill tag > 0
        self.slot_obstacles: List[str] = []   # objects put into place slots (in the held one's way)
        self.squish_armed = False          # Baxter's squish reaction on around an injected TC/WC
        # what each anomaly class (ANOMALY_KINDS) does to the world
        self._injectors = {"HC": self._inject_hc, "TC": self._inject_tc, "OS": self._inject_os,
                           "NO": self._inject_no, "WC": self._inject_wc}

    # ------------------------------------------------------------------ driving
    def on_tag(self, t, tag):
        """The active skill tag changed to ``tag`` at sim time ``t``."""
        tag = int(tag)
        self.tag = tag
        self.squish_armed = False
        if tag <= 0:
            return
        # the node going on after its own transit back onto its path (tag 1000 + node): the
        # same run, not another meeting with a condition left standing
        rejoined = self._last_tag == RECOVERY_TAG_BASE + tag
        self._last_tag = tag
        if tag == 1 and self.sim.world.flaps and self._flap_node is not None and not self.cfg.wc_flap_stays:
            for side in list(self.sim.world.flaps):       # the co-worker folds the flap back
                self.sim.world.set_box_flap(side, 0.0)
            self._flap_node = None
            self._flap_params = None
        if tag in self._tc_standing and not rejoined:
            name, params = self._tc_standing[tag]
            obj = self.sim.world.objects[name]
            target = params.get("target")
            if obj.status in (IN_BIN, ON_TABLE) and target in self.sim.world.objects and \
                    self.sim.world.objects[target].status in (IN_BIN, ON_TABLE) and \
                    float(np.linalg.norm(obj.pose[:2] - np.asarray(params["neighbour_xy"], float))) < 0.01:
                # the neighbour still stands where a finger lands on it: a persistent tool collision
                self._persisting("TC", tag, params, t, tool_only=True)
            else:
                del self._tc_standing[tag]
        if self._slot_standing is not None and tag == self._slot_standing[0] and not rejoined:
            node, name, params = self._slot_standing
            obj = self.sim.world.objects[name]
            held = self.sim.gripper.held
            reach = 0.0 if held is None else (float(np.max(held.spec.size[:2])) + float(np.max(obj.spec.size[:2]))) / 2
            if obj.status == IN_BOX and held is not None and held.name == params["object"] and \
                    float(np.linalg.norm(obj.pose[:2] - np.asarray(params["slot_xy"], float))) < reach - 0.01:
                # the object is still in the way in the slot of the object still held (pushed
                # about by the last descent, perhaps): the re-run lands on it again (another
                # object goes to another slot)
                self._persisting("TC", tag, params, t)
            else:
                self._slot_standing = None
        if tag == self._flap_node and self.sim.world.flaps and self._flap_params is not None and not rejoined:
            # the flap left standing is still in the way: the node met it, and every re-run of it
            # that meets it again is another wall collision (a persistent one, paper Exp. 4)
            self._persisting("WC", tag, self._flap_params, t)
        if not rejoined:                   # visits count the node's runs
            visit = self.visits.get(tag, 0)
            self.visits[tag] = visit + 1
            for kind, params in self.plan.select(tag, visit, self.rng):
                self._when_trajectory(t, kind, tag, params)
        if self.cfg.enabled:
            self._nominal_disturbances(t)

    def inject(self, kind, delay=0.0, **params):
        """Inject ``kind`` ``delay`` s from now in the current state (API for tests).

        Class parameters (all optional): HC ``force`` (N, scalar or (3,) base-frame vector),
        ``duration``, ``link`` (arm|tool|held_object), ``point`` (tool frame); TC
        ``neighbour``, ``side`` (+1/-1 along tool y), ``overlap``, ``stays`` (left standing: a
        persistent TC; default not ``tc_transient``); OS ``ratio`` (grip
        friction / what the weight needs); NO ``action`` (remove|knock); WC ``side``
        (+x|-x|+y|-y), ``height`` (flap height above the wall, else from the running
        trajectory and ``depth``).
        """
        if kind not in ANOMALY_KINDS:
            raise DataError(f"inject: kind must be one of {ANOMALY_KINDS}, got {kind!r}")
        t = self.sim.time + max(0.0, float(delay))
        self._schedule(t, lambda tt: self._act(kind, tt, self.tag, params))

    def update(self, t):
        """Run due actions and the active monitors (called by the simulator's step)."""
        while self._actions and self._actions[0][0] <= t + 1e-12:
            _, _, fn = self._actions.pop(0)
            fn(t)
        if self._monitors:
            keep = []
            for m in self._monitors:
                if m.fn(t):
                    continue
                if t >= m.deadline:
                    if m.on_timeout is not None:
                        m.on_timeout(t)
                    continue
                keep.append(m)
            self._monitors = keep
        self._refresh_next()

    # ------------------------------------------------------------------ plumbing
    def _refresh_next(self):
        nxt = self._actions[0][0] if self._actions else math.inf
        if self._monitors:
            nxt = min(nxt, self.sim.time)
        self.next_time = nxt

    def _schedule(self, t, fn):
        self._seq += 1
        self._actions.append([t, self._seq, fn])
        self._actions.sort(key=lambda a: (a[0], a[1]))
        self._refresh_next()

    def _watch(self, fn, timeout=None, on_timeout=None):
        timeout = self.cfg.monitor_timeout if timeout is None else timeout
        self._monitors.append(_Monitor(fn, self.sim.time + timeout, on_timeout))
        self._refresh_next()

    def _miss(self, kind, node, why, params=None):
        self.missed.append({"time": round(self.sim.time, 6), "label": kind, "node_id": node, "reason": why,
                            "params": _jsonable(params or {})})

    def _record(self, onset, kind, params, node=None):
        rec = AnomalyRecord(float(onset), kind, self.tag if node is None else node, params)
        self.log.append(rec)
        return rec

    def _when_trajectory(self, t_tag, kind, node, params):
        """Wait for the node's trajectory, then schedule ``kind`` at a random fraction of it."""
        arm = self.sim.arm
        lo, hi = {"HC": self.cfg.hc_delay, "TC": self.cfg.tc_delay, "OS": self.cfg.os_delay,
                  "NO": self.cfg.no_delay, "WC": (0.0, 0.0)}[kind]
        frac = float(self.rng.uniform(lo, hi))
        if "at" in params:                         # the entry says when (fraction of the skill)
            frac = float(params["at"])

        def seen(t):
            if self.tag == RECOVERY_TAG_BASE + node:
                return False                       # the node's own transit first: wait for its skill
            traj = arm.trajectory
            if traj is None or traj.t[0] < t_tag - 1e-9 or self.tag != node:
                return self.tag != node            # the node ended without a trajectory: give up
            start = traj.t[0]
            self._schedule(max(t, start + frac * (traj.t_end - start)),
                           lambda tt: self._act(kind, tt, node, params))
            return True

        self._watch(seen, on_timeout=lambda tt: self._miss(kind, node, "no trajectory in the node"))

    def _act(self, kind, t, node, params):
        try:
            inject = self._injectors[kind]
        except KeyError:
            raise DataError(f"anomaly kind must be one of {ANOMALY_KINDS}, got {kind!r}") from None
        inject(t, node, dict(params))

    # ------------------------------------------------------------------ geometry helpers
    def _tool(self):
        pose = self.sim.arm.pose()
        return pose, quat_matrix(pose[3:])

    def _target_below(self, radius=0.06):
        """Name of the resting object right below the gripper (nearest in xy), or None."""
        pose, _ = self._tool()
        best, dist = None, radius
        w = self.sim.world
        for name in w.placed((IN_BIN, ON_TABLE)):
            d = float(np.linalg.norm(w.objects[name].pose[:2] - pose[:2]))
            if d < dist:
                best, dist = name, d
        return best

    def _footprint(self, name, xy, yaw):
        spec = self.sim.world.objects[name].spec
        return (np.asarray(xy, dtype=float), yaw, np.array(spec.size[:2]) / 2)

    def _free(self, name, xy, yaw, ignore=(), margin=0.002, in_box=False):
        w = self.sim.world
        mine = self._footprint(name, xy, yaw)
        for other in w.placed((IN_BIN, ON_TABLE, IN_BOX)):
            if other == name or other in ignore:
                continue
            o = w.objects[other]
            if footprints_overlap(mine, self._footprint(other, o.pose[:2], quat_yaw(o.pose[3:])), margin):
                return False
        if w.in_box_footprint(xy) != bool(in_box):
            return False
        return True

    def _hold_lost_watch(self, node, cause, horizon=3.0):
        """After a push on a held object: a slip-out within ``horizon`` s is an OS (chain)."""
        grip = self.sim.gripper
        held = grip.held
        if held is None:
            return
        state = {"slip": None}

        def check(t):
            h = grip.held
            if h is held:
                if h.slip_v is not None and state["slip"] is None:
                    state["slip"] = t
                return False
            if h is None and grip.target < held.grip_width:          # lost, not opened
                onset = state["slip"] if state["slip"] is not None else t
                self._record(onset, "OS", {"cause_time": t, "object": held.name, "chained_from": cause,
                                           "slipped_out_at": t}, node=self.tag or node)
            return True

        self._watch(check, timeout=horizon)

    # ------------------------------------------------------------------ the classes
    def _inject_hc(self, t, node, p):
        c, rng, sim = self.cfg, self.rng, self.sim
        grip = sim.gripper
        holding = grip.held is not None
        link = p.get("link")
        if link is None:
            u = rng.random()
            if holding and u < c.hc_held_object_probability:
                link = HELD_OBJECT
            elif u < c.hc_held_object_probability * holding + c.hc_tool_probability:
                link = TOOL
            else:
                link = ARM
        if link == HELD_OBJECT and not holding:
            link = TOOL
        force = p.get("force")
        if force is None or np.ndim(force) == 0:
            if force is None:
                mag = float(rng.uniform(*c.hc_force)) * (1.0 if link == ARM else c.hc_tool_force_scale)
            else:
                mag = float(force)
            a = rng.uniform(-math.pi, math.pi)
            z = rng.uniform(-c.hc_vertical, c.hc_vertical)
            d = np.array([math.cos(a), math.sin(a), z])
            force = mag * d / np.linalg.norm(d)
        force = np.asarray(force, dtype=float)
        duration = float(p.get("duration", rng.uniform(*c.hc_duration)))
        point = p.get("point")
        if point is None:
            if link == ARM:           # up the forearm: behind the wrist (tool -z), a bit off-axis
                point = [rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), -rng.uniform(*c.hc_lever)]
            elif link == TOOL:        # the gripper body / fingers
                point = [rng.uniform(-0.03, 0.03), rng.uniform(-0.06, 0.06), rng.uniform(-0.10, 0.02)]
            else:
                h = grip.held
                point = h.p_rel + np.array([0.0, 0.0, rng.uniform(0.0, h.extents[2])])
        point = np.asarray(point, dtype=float)
        sim.add_external_force(ExternalForce(start=t, duration=duration, force=force, point=point, link=link))
        self._record(t, "HC", {"cause_time": t, "link": link, "force": force, "magnitude": float(np.linalg.norm(force)),
                               "duration": duration, "point": point, "holding": holding,
                               "object": grip.held.name if holding else None}, node=self.tag or node)
        if holding:
            self._hold_lost_watch(node, "HC", horizon=duration + 2.0)

    def _inject_tc(self, t, node, p):
        sim, rng, w = self.sim, self.rng, self.sim.world
        g = sim.cfg.gripper
        if sim.gripper.held is not None and p.get("target") is None:
            return self._inject_tc_slot(t, node, p)      # placing: an object already in the slot
        target = p.get("target") or self._target_below()
        if target is None:
            return self._miss("TC", node, "no object below the gripper")
        pose, R = self._tool()
        tip = g.pad_length / 2 + g.tip_extension
        traj = sim.arm.trajectory
        final_z = float(traj.p[-1][2]) if traj is not None else float(w.objects[target].pose[2])
        tip_final = final_z - tip
        tip_now = pose[2] - tip
        if p.get("at_grasp") and traj is not None:
            R = quat_matrix(np.asarray(traj.q[-1], float))     # the grasp the descent ends in
        ydir = R[:2, 1] / max(np.linalg.norm(R[:2, 1]), 1e-9)
        xdir = np.array([-ydir[1], ydir[0]])
        tool_yaw = math.atan2(ydir[1], ydir[0]) - math.pi / 2
        tpos = w.objects[target].pose
        probe_line = sim.gripper.width / 2 + g.finger_thickness / 2
        standing = {name for name, _ in self._tc_standing.values()}
        names = [n for n in self._neighbours(p, target) if n not in standing]   # not one already in the way
        sides = [int(p["side"])] if "side" in p else list(rng.permutation([-1, 1]))
        stays = self._stays(p)
        for name in names:
            spec = w.objects[name].spec
            top = w.table_z + spec.size[2]
            if not (top > tip_final + 0.01 and tip_now > top + 0.01):
                continue
            if p.get("below_palm") and top > final_z + g.pad_length / 2 + g.palm_offset - 0.008:
                continue          # the entry wants one the palm clears at the grasp (Exp. 6 AOA)
            for side in sides:
                for _ in range(12):
                    turn = float(rng.integers(2)) * math.pi / 2 if spec.shape == "box" else 0.0
                    yaw = tool_yaw + turn + rng.uniform(-0.1, 0.1)
                    ext_y = w.footprint_half(spec, yaw - tool_yaw)[1]
                    overlap = float(p.get("overlap", rng.uniform(*self.cfg.tc_overlap)))
                    clear = w.footprint_half(w.objects[target].spec, quat_yaw(tpos[3:]) - tool_yaw)[1] + 0.002
                    near = max(probe_line - overlap, clear)
                    overlap = probe_line - near
                    xy = tpos[:2] + side * ydir * (near + ext_y) + xdir * rng.uniform(-0.015, 0.015)
                    if self._free(name, xy, yaw, ignore=(), margin=0.001):
                        status = w.objects[name].status
                        sim.place_object(name, np.concatenate([[xy[0], xy[1], w.table_z + spec.size[2] / 2],
                                                               yaw_quat(yaw)]))
                        params = {"cause_time": t, "target": target, "neighbour": name, "moved_from": status,
                                  "side": side, "overlap": overlap, "neighbour_xy": xy}
                        self.squish_armed = True
                        self._contact_onset("TC", node, params, tool_only=True)
                        if not stays:
                            self._clear_when_backed_off(name, top)
                        else:                    # it stays: every re-run of the descent meets it
                            self._tc_standing[node] = (name, _without_cause(params))
                            if p.get("cleared_after_pick"):
                                self._clear_when_picked(name, target, top)
                        return None
        return self._miss("TC", node, "no neighbour fits next to the target", {"target": target})

    def _neighbours(self, p, other):
        """The objects a TC may put in the way: the entry's ``neighbour``, else every one not yet
        put down or standing in the bin or on the table but ``other``, in a seeded random order."""
        if p.get("neighbour"):
            return [p["neighbour"]]
        w = self.sim.world
        names = [n for n, o in w.objects.items() if o.status == PENDING] + \
            [n for n in w.placed((IN_BIN, ON_TABLE)) if n != other]
        self.rng.shuffle(names)
        return names

    def _stays(self, p):
        """Is the TC's neighbour left standing?  The entry's ``stays`` param, else not
        ``tc_transient``."""
        return bool(p["stays"]) if "stays" in p else not self.cfg.tc_transient

    def _inject_tc_slot(self, t, node, p):
        """A tool collision while placing: the co-worker has put an object where the held one is
        to go (the slot the descent ends in), standing on the box floor; the held object lands on
        it (paper Exp. 4c, "@4TC").  It stays unless ``tc_transient`` (then the co-worker takes it
        away once the robot has backed off)."""
        sim, rng, w = self.sim, self.rng, self.sim.world
        traj = sim.arm.trajectory
        held = sim.gripper.held
        if traj is None:
            return self._miss("TC", node, "no place trajectory to put an object in the way of")
        pose, _R = self._tool()
        bottom_now = float(sim.object_poses()[held.name][2]) - held.spec.size[2] / 2
        drop = float(pose[2]) - bottom_now                    # tool above the held object's bottom
        bottom_final = float(traj.p[-1][2]) - drop
        xy = np.asarray(traj.p[-1][:2], dtype=float)
        floor = float(w.box_origin[2])
        names = self._neighbours(p, held.name)
        if not p.get("neighbour"):
            # one the co-worker put in the way before, still in the box: moved into this slot
            names = [n for n in self.slot_obstacles if w.objects[n].status == IN_BOX] + names
        for name in names:
            spec = w.objects[name].spec
            top = floor + spec.size[2]
            # it must stand below the held object now and above where the descent ends
            if not (top > bottom_final + 0.01 and bottom_now > top + 0.01):
                continue
            yaw = float(w.box_yaw) + float(rng.uniform(-0.2, 0.2))      # stood square in the box, roughly
            if not self._free(name, xy, yaw, ignore=(held.name,), margin=0.002, in_box=True):
                continue
            status = w.objects[name].status
            sim.place_object(name, np.concatenate([[xy[0], xy[1], floor + spec.size[2] / 2], yaw_quat(yaw)]))
            if name not in self.slot_obstacles:
                self.slot_obstacles.append(name)
            params = {"cause_time": t, "neighbour": name, "moved_from": status, "slot_xy": xy.tolist(),
                      "object": held.name, "place": True}
            self.squish_armed = True
            self._contact_onset("TC", node, params)
            if not self._stays(p):
                self._clear_when_backed_off(name, top, reach=drop)
            else:                                # it stays: every re-run of the descent meets it
                self._slot_standing = (node, name, _without_cause(params))
            return None
        return self._miss("TC", node, "no object fits under the held one in the slot", {"object": held.name})

    def _clear_when_picked(self, name, target, top, clearance=0.03):
        """A neighbour left standing until the robot has ``target``: once the target is in the
        hand and lifted ``clearance`` above the neighbour's top, the co-worker takes the
        neighbour back (into its hands: with ``coworker.places`` it is not put in the bin again)."""
        sim = self.sim

        def check(t):
            obj = sim.world.objects[name]
            if obj.status not in (IN_BIN, ON_TABLE):
                return True                          # already gone (moved, picked)
            held = sim.gripper.held
            if held is None or held.name != target:
                return False
            tgt = sim.world.objects[target]
            if tgt.pose is None or float(tgt.pose[2]) - float(tgt.spec.size[2]) / 2 < top + clearance:
                return False
            sim.remove_object(name, requeue=True)
            self.cleared.append({"time": round(t, 6), "object": name})
            for node in [n for n, (nb, _) in self._tc_standing.items() if nb == name]:
                del self._tc_standing[node]
            return True

        self._watch(check, timeout=1e9)             # as long as the robot takes to get it

    def _clear_when_backed_off(self, name, top, clearance=0.03, reach=None):
        """An accidental tool collision: once the fingertips (or what is ``reach`` m below the
        tool: a held object's bottom) are ``clearance`` above the neighbour's top (the robot
        backed off), the co-worker takes the neighbour away and puts it back into the bin later
        (``tc_transient``)."""
        sim, g = self.sim, self.sim.cfg.gripper
        tip = g.pad_length / 2 + g.tip_extension if reach is None else float(reach)

        touched = []

        def check(t):
            obj = sim.world.objects[name]
            if obj.status not in (IN_BIN, ON_TABLE, IN_BOX):
                return True                          # already gone (picked, moved)
            tip_z = sim.endpoint_pose()[2] - tip
            if not touched:                          # first the collision ...
                if tip_z <= top + 0.005:
                    touched.append(t)
                return False
            if tip_z > top + clearance:              # ... then the robot backed off
                sim.remove_object(name, requeue=True)
                self.cleared.append({"time": round(t, 6), "object": name})
                return True
            return False

        self._watch(check)

    def _persisting(self, kind, node, params, t, tool_only=False):
        """A condition left in place (a standing flap, a neighbour): the node's re-run that meets
        it again is another anomaly of ``kind`` (no miss logged when it does not)."""
        self.squish_armed = True
        self._contact_onset(kind, node, dict(params, cause_time=t, persisting=True), tool_only=tool_only,
                            on_timeout=None)

    def _contact_onset(self, kind, node, params, tool_only=False, on_timeout="miss"):
        sim = self.sim

        def check(t):
            f_tool, f_sup = sim.last_contact
            f = f_tool if tool_only else f_tool + f_sup
            if float(f @ f) > _CONTACT_ONSET ** 2:
                params["contact_force"] = float(np.sqrt(f @ f))
                self._record(t, kind, params, node=self.tag or node)
                if sim.gripper.held is not None:
                    self._hold_lost_watch(node, kind, horizon=4.0)
                return True
            return False

        if on_timeout == "miss":
            on_timeout = lambda tt: self._miss(kind, node, "no contact happened", params)   # noqa: E731
        self._watch(check, on_timeout=on_timeout)

    def _inject_os(self, t, node, p):
        grip = self.sim.gripper
        held = grip.held
        if held is None:
            return self._miss("OS", node, "nothing held")
        spec = held.spec
        ratio = float(p.get("ratio", self.rng.uniform(*self.cfg.os_grip_ratio)))
        need = spec.mass * G / (2.0 * spec.friction * max(grip.force, 1e-6))   # slip_gain that just holds the weight
        old = grip.slip_gain
        grip.slip_gain = ratio * need
        params = {"cause_time": t, "object": held.name, "ratio": ratio, "slip_gain": grip.slip_gain, "mass": spec.mass}
        state = {"slip": None}

        def check(t):
            h = grip.held
            if h is held:
                if h.slip_v is not None and state["slip"] is None:
                    state["slip"] = t
                    self._record(t, "OS", params, node=self.tag or node)
                return False
            grip.slip_gain = old                      # the next grasp is nominal again
            params["slipped_out"] = h is None and grip.target < held.grip_width
            params["slipped_out_at"] = t
            if state["slip"] is None and params["slipped_out"]:
                self._record(t, "OS", params, node=self.tag or node)
            return True

        def timeout(t):
            grip.slip_gain = old
            if state["slip"] is None:
                self._miss("OS", node, "the object did not slip", params)

        self._watch(check, on_timeout=timeout)
        return None

    def _inject_no(self, t, node, p):
        sim, rng, w = self.sim, self.rng, self.sim.world
        target = p.get("target") or self._target_below()
        if target is None:
            return self._miss("NO", node, "no object below the gripper")
        action = p.get("action") or ("knock" if rng.random() < self.cfg.no_knock_probability else "remove")
        params = {"cause_time": t, "target": target, "action": action}
        if action == "knock":
            spec = w.objects[target].spec
            pose, _ = self._tool()
            # it lands where the co-worker could have put it (the co-worker's placement margin
            # from every neighbour): knocked against a neighbour, the re-pick would be a tool
            # collision, a different anomaly
            margin = float(sim.cfg.coworker.margin)
            for _ in range(200):
                yaw = float(rng.uniform(-math.pi, math.pi))
                half = w.footprint_half(spec, yaw)
                lo, hi = w.bin_min + half, w.bin_max - half
                xy = rng.uniform(lo, hi)
                if np.linalg.norm(xy - pose[:2]) > 0.15 and self._free(target, xy, yaw, margin=margin):
                    sim.place_object(target, np.concatenate([[xy[0], xy[1], w.table_z + spec.size[2] / 2],
                                                             yaw_quat(yaw)]))
                    params["to_xy"] = xy
                    break
            else:
                action = params["action"] = "remove"
        if action == "remove":
            sim.remove_object(target, requeue=self.cfg.no_requeue)
        grip = sim.gripper

        def check(t):
            if grip.moving and grip.target < grip.width - 1e-6 and grip.held is None:
                self._record(t, "NO", params, node=self.tag or node)
                return True
            return False

        self._watch(check, on_timeout=lambda tt: self._miss("NO", node, "the gripper never closed", params))
        return None

    def _inject_wc(self, t, node, p):
        sim, w = self.sim, self.sim.world
        box = sim.cfg.world.box
        wall_top = w.box_origin[2] + box.wall_height
        side, height = p.get("side"), p.get("height")
        depth = float(p.get("depth", self.rng.uniform(*self.cfg.wc_depth)))
        if height is None or side is None:
            traj = sim.arm.trajectory
            if traj is None:
                return self._miss("WC", node, "no trajectory to put a flap in the way of (give side and height)")
            pose, R = self._tool()
            g = sim.cfg.gripper
            low = -(g.pad_length / 2 + g.tip_extension)              # lowest point below the tool origin (z)
            held = sim.gripper.held
            if held is not None:
                obj_z = sim.object_poses()[held.name][2]
                low = min(low, obj_z - held.spec.size[2] / 2 - pose[2])
            thick = max(box.wall_thickness, box.wall_collision_thickness)
            half = w.box_inner / 2
            found = None
            pts = [traj.p[0]]
            for a_, b_ in zip(traj.p[:-1], traj.p[1:]):                # dense: <= 5 mm apart
                n = max(1, int(np.ceil(np.linalg.norm(b_ - a_) / 0.005)))
                pts.extend(a_ + (b_ - a_) * (np.arange(1, n + 1)[:, None] / n))
            for q in pts:
                loc = w.box_R[:2, :2].T @ (np.asarray(q[:2]) - w.box_origin[:2])
                out = np.abs(loc) - half
                if (np.abs(loc) <= half + thick + 0.02).all() and out.max() > -0.01:
                    k = int(np.argmax(out))
                    found = (("+" if loc[k] > 0 else "-") + "xy"[k], float(q[2]) + low)
                    break
            if found is None:
                return self._miss("WC", node, "the trajectory does not cross a box wall")
            side = side or found[0]
            height = max(0.01, found[1] + depth - wall_top)
        w.set_box_flap(side, float(height))
        self._flap_node = node
        self.squish_armed = True
        params = {"cause_time": t, "side": side, "flap_height": float(height), "depth": depth,
                  "object": sim.gripper.held.name if sim.gripper.held is not None else None}
        self._flap_params = _without_cause(params)
        self._contact_onset("WC", node, params)
        return None

    # ------------------------------------------------------------------ false-alarm bait
    def _nominal_disturbances(self, t, horizon=3.0):
        c, rng = self.cfg, self.rng
        for _ in range(int(rng.poisson(c.brush_rate * horizon))):
            t0 = t + float(rng.uniform(0.0, horizon))
            a = rng.uniform(-math.pi, math.pi)
            f = float(rng.uniform(*c.brush_force)) * np.array([math.cos(a), math.sin(a), 0.0])
            self._brush(t0, f, float(rng.uniform(*c.brush_duration)), float(rng.uniform(*c.hc_lever)))
        for _ in range(int(rng.poisson(c.glitch_rate * horizon))):
            t0 = t + float(rng.uniform(0.0, horizon))
            self._glitch(t0, float(rng.uniform(*c.glitch_duration)), float(rng.uniform(*c.glitch_std)))

    def _brush(self, t0, force, duration, lever):
        force = np.asarray(force, float)
        self.sim.add_external_force(ExternalForce(start=t0, duration=duration, force=force,
                                                  point=[0.0, 0.0, -lever], link=ARM))
        self.disturbances.append({"time": t0, "kind": "brush", "force": force.tolist(), "duration": duration})

    def _glitch(self, t0, duration, std):
        self.sim.ft.glitches.append((t0, t0 + duration, std, std * 0.05))
        self.disturbances.append({"time": t0, "kind": "ft_glitch", "std": std, "duration": duration})

    def disturb(self, kind, delay=0.0, **params):
        """A nominal disturbance ``delay`` s from now (API for tests; never an anomaly, never in
        :attr:`log`): ``brush`` -- ``force`` (N, (3,) base frame, default 5 N along x),
        ``duration`` (s, default 0.2), ``lever`` (m below the wrist, default 0.3); ``ft_glitch``
        -- ``std`` (N of FT noise, default 3), ``duration`` (s, default 0.1)."""
        t0 = self.sim.time + max(0.0, float(delay))
        allowed = {"brush": {"force", "duration", "lever"}, "ft_glitch": {"std", "duration"}}
        if kind not in allowed:
            raise DataError(f"disturb: kind must be one of {sorted(allowed)}, got {kind!r}")
        extra = sorted(set(params) - allowed[kind])
        if extra:
            raise DataError(f"disturb {kind}: unknown parameter(s) {extra}; expected some of {sorted(allowed[kind])}")
        try:
            if kind == "brush":
                force = np.asarray(params.get("force", [5.0, 0.0, 0.0]), float).reshape(3)
                duration, lever = float(params.get("duration", 0.2)), float(params.get("lever", 0.3))
                ok = np.isfinite(force).all() and np.linalg.norm(force) <= 100.0 and 0.0 <= lever <= 2.0
            else:
                std, duration = float(params.get("std", 3.0)), float(params.get("duration", 0.1))
                ok = np.isfinite(std) and 0.0 <= std <= 100.0
        except (TypeError, ValueError) as exc:
            raise DataError(f"disturb {kind}: bad parameter ({exc})") from None
        if not (ok and np.isfinite(duration) and 0.001 <= duration <= 10.0):
            raise DataError(f"disturb {kind}: parameters out of range {params} (force <= 100 N, std <= 100 N, "
                            f"lever in [0, 2] m, duration in [0.001, 10] s)")
        if kind == "brush":
            self._brush(t0, force, duration, lever)
        else:
            self._glitch(t0, duration, std)

"""The simulated human co-worker who puts the objects in the collection bin.

Objects are placed one at a time in a random order, upright, at a random yaw
and a random position inside the bin whose footprint does not overlap (with a
``margin``) any object already resting in the bin, nor the robot's hand when it is
down at the bin (``hand``: the gripper and what it holds -- a person does not put an
object under a working gripper).  The first object comes
``first_delay`` seconds after start, each next one ``delay`` seconds after the
previous (uniform ranges).  If no free spot is found the co-worker waits a
second and tries again.  Later anomaly injection hooks onto this class (it owns
the human's timeline).
"""

import math

import numpy as np

from .world import IN_BIN, ON_TABLE, yaw_quat, quat_yaw

__all__ = ["Coworker", "footprints_overlap"]


def _rect_frame(centre, yaw, half):
    c, s = math.cos(yaw), math.sin(yaw)
    ax = np.array([[c, s], [-s, c]])
    return np.asarray(centre, dtype=float), ax, np.asarray(half, dtype=float)


def footprints_overlap(a, b, margin=0.0):
    """Separating-axis test of two yawed rectangles ``(centre (2,), yaw, half (2,))``.

    True if they are closer than ``margin`` along every axis (i.e. overlap once
    each is grown by ``margin / 2``).
    """
    ca, axa, ha = _rect_frame(*a)
    cb, axb, hb = _rect_frame(*b)
    d = cb - ca
    for n in (axa[0], axa[1], axb[0], axb[1]):
        ra = ha[0] * abs(axa[0] @ n) + ha[1] * abs(axa[1] @ n)
        rb = hb[0] * abs(axb[0] @ n) + hb[1] * abs(axb[1] @ n)
        if abs(d @ n) > ra + rb + margin:
            return False
    return True


class Coworker:
    """Places the pending objects into the bin over time.

    Parameters
    ----------
    cfg : CoworkerConfig
    world : World
    rng : numpy.random.Generator
    """

    def __init__(self, cfg, world, rng):
        self.cfg = cfg
        self.world = world
        self.rng = rng
        names = [n for n in world.objects if not cfg.places or n in cfg.places]
        self.order = [names[i] for i in rng.permutation(len(names))] if cfg.enabled else []
        self.placed = []
        self.next_time = float(rng.uniform(*cfg.first_delay)) if self.order else math.inf

    def _footprint(self, name, pose):
        spec = self.world.objects[name].spec
        return (pose[:2], quat_yaw(pose[3:]), np.array(spec.size[:2]) / 2)

    def _find_spot(self, name, hand=None):
        w, cfg, rng = self.world, self.cfg, self.rng
        spec = w.objects[name].spec
        others = [self._footprint(n, w.objects[n].pose) for n in w.placed((IN_BIN, ON_TABLE))]
        if hand is not None:
            others.append(hand)
        for _ in range(cfg.max_attempts):
            yaw = float(rng.uniform(*cfg.yaw_range))
            half = w.footprint_half(spec, yaw)
            lo, hi = w.bin_min + half, w.bin_max - half
            if np.any(lo > hi):
                continue
            xy = rng.uniform(lo, hi)
            mine = (xy, yaw, np.array(spec.size[:2]) / 2)
            if not any(footprints_overlap(mine, o, cfg.margin) for o in others):
                return np.concatenate([[xy[0], xy[1], w.table_z + spec.size[2] / 2], yaw_quat(yaw)])
        return None

    def requeue(self, name, t):
        """``name`` goes back to the end of the queue (placed after the usual delay from ``t``);
        one the co-worker does not put in the bin (``places``) stays at hand."""
        if self.cfg.places and name not in self.cfg.places:
            return
        if name not in self.order:
            self.order.append(name)
        if not math.isfinite(self.next_time):
            self.next_time = t + float(self.rng.uniform(*self.cfg.delay))

    def update(self, t, hand=None):
        """Place the next object if it is due at sim time ``t``; returns its name or None.

        ``hand``: footprint ``(xy, yaw, half extents)`` to keep clear, or None."""
        if t < self.next_time or not self.order:
            return None
        name = self.order[0]
        pose = self._find_spot(name, hand)
        if pose is None:
            self.next_time = t + 1.0
            return None
        self.order.pop(0)
        self.world.set_status(name, IN_BIN, pose)
        self.placed.append(name)
        self.next_time = t + float(self.rng.uniform(*self.cfg.delay)) if self.order else math.inf
        return name

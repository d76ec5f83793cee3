"""Sensor stream clocks and the :class:`SensorBatch` an ``advance`` call returns.

Each stream ``s`` at rate ``r`` has samples at exactly ``n / r`` seconds of sim
time, ``n = 0, 1, 2, ...``.  A call covering ``[t0, t1)`` returns the samples
with ``t0 <= n / r < t1``; the clock keeps the next ``n`` so consecutive calls
tile time with no duplicated or missing sample, whatever the call durations.
"""

import math
from dataclasses import dataclass, fields

import numpy as np

from ..errors import DataError

__all__ = ["StreamClock", "SensorBatch", "interp_index", "interp_rows", "quats_to_matrices"]


class StreamClock:
    """Next-sample bookkeeping of one stream at ``rate`` Hz."""

    def __init__(self, rate):
        self.rate = float(rate)
        self.next = 0

    def _index_at(self, t):
        """Smallest n with n / rate >= t (robust to float round-off)."""
        x = t * self.rate
        r = round(x)
        return int(r) if abs(x - r) < 1e-6 else int(math.ceil(x))

    def take(self, t1):
        """Sample times (k,) from the last call up to (excluding) ``t1``; advances the clock."""
        end = self._index_at(t1)
        n = np.arange(self.next, max(end, self.next))
        self.next = max(end, self.next)
        return n / self.rate


def interp_index(ts, t0, dt, n_rows):
    """Row index ``i`` and fraction ``f`` so that a row-sampled signal at ``ts`` is
    ``rows[i] * (1 - f) + rows[i + 1] * f`` (rows at ``t0 + j * dt``)."""
    x = (ts - t0) / dt
    i = np.minimum(np.maximum(np.floor(x + 1e-9).astype(int), 0), n_rows - 2)
    f = np.minimum(np.maximum(x - i, 0.0), 1.0)
    return i, f


def interp_rows(rows, i, f):
    """Linear interpolation of ``rows`` (n, ...) at indices/fractions from :func:`interp_index`."""
    a = rows[i]
    b = rows[i + 1]
    shape = (len(f),) + (1,) * (rows.ndim - 1)
    return a + (b - a) * f.reshape(shape)


# R(q) is quadratic in q: its 9 entries are a fixed linear map of the 10 products q_i q_j
# (ww xx yy zz wx wy wz xy xz yz), divided by |q|^2 (the homogeneous form, so q need not be unit)
_QI = np.array([0, 1, 2, 3, 0, 0, 0, 1, 1, 2])
_QJ = np.array([0, 1, 2, 3, 1, 2, 3, 2, 3, 3])
_QMAP = np.zeros((10, 9))
for _entry, _terms in enumerate([
        ((0, 1), (1, 1), (2, -1), (3, -1)), ((7, 2), (6, -2)), ((8, 2), (5, 2)),
        ((7, 2), (6, 2)), ((0, 1), (1, -1), (2, 1), (3, -1)), ((9, 2), (4, -2)),
        ((8, 2), (5, -2)), ((9, 2), (4, 2)), ((0, 1), (1, -1), (2, -1), (3, 1))]):
    for _k, _c in _terms:
        _QMAP[_k, _entry] = _c
del _entry, _terms, _k, _c


def quats_to_matrices(q):
    """(m, 3, 3) rotation matrices of (m, 4) quaternions [qw qx qy qz] (any norm > 0)."""
    q = np.asarray(q, dtype=float)
    prod = q[:, _QI] * q[:, _QJ]
    return ((prod @ _QMAP) / prod[:, :4].sum(axis=1)[:, None]).reshape(-1, 3, 3)


@dataclass
class SensorBatch:
    """Every sample the mock Baxter's streams produced in ``[t_start, t_end)`` (sim seconds).

    Attributes
    ----------
    endpoint_t : (n,)          endpoint_state stamps (``rates.endpoint_state``)
    endpoint_pose : (n, 7)     [x y z qw qx qy qz], base frame
    endpoint_twist : (n, 6)    [vx vy vz wx wy wz], base frame
    endpoint_wrench : (n, 6)   Baxter's joint-torque estimate of the external wrench at the
                               end effector, base frame (noisy, filtered)
    wrench_t : (m,)            Robotiq FT stamps (``rates.wrench``)
    wrench : (m, 6)            raw [fx fy fz tx ty tz] in the FT sensor frame
    tactile_t : (k,)           StaticData stamps (``rates.tactile_static``)
    tactile : (k, 2, 28)       raw taxel pressure, finger 0 (+y) and 1 (-y), taxel = 4 * row + col
    dynamic_t : (j,)           Dynamic stamps (``rates.tactile_dynamic``)
    dynamic : (j, 2)           capacitive reading per finger (mV)
    gripper_t : (g,)           gripper state stamps (``rates.gripper_state``)
    gripper_width : (g,)       finger opening (m)
    gripper_force : (g,)       squeeze force (N)
    gripper_moving : (g,) bool
    gripper_gripping : (g,) bool
    """
    t_start: float
    t_end: float
    endpoint_t: np.ndarray
    endpoint_pose: np.ndarray
    endpoint_twist: np.ndarray
    endpoint_wrench: np.ndarray
    wrench_t: np.ndarray
    wrench: np.ndarray
    tactile_t: np.ndarray
    tactile: np.ndarray
    dynamic_t: np.ndarray
    dynamic: np.ndarray
    gripper_t: np.ndarray
    gripper_width: np.ndarray
    gripper_force: np.ndarray
    gripper_moving: np.ndarray
    gripper_gripping: np.ndarray

    def arrays(self):
        """Dict of the array fields (e.g. for :func:`smach_recovery.io.write_npz`)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("t_start", "t_end")}

    @classmethod
    def concatenate(cls, batches):
        """Join consecutive batches (must tile time: each starts where the previous ended)."""
        batches = list(batches)
        if not batches:
            raise DataError("SensorBatch.concatenate needs at least one batch")
        for a, b in zip(batches, batches[1:]):
            if abs(a.t_end - b.t_start) > 1e-9:
                raise DataError(f"SensorBatch.concatenate: batches do not tile time "
                                f"(one ends at {a.t_end}, the next starts at {b.t_start})")
        names = batches[0].arrays().keys()
        joined = {n: np.concatenate([getattr(b, n) for b in batches], axis=0) for n in names}
        return cls(t_start=batches[0].t_start, t_end=batches[-1].t_end, **joined)

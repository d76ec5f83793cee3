"""Force/torque read-outs: the wrist Robotiq FT sensor and Baxter's endpoint wrench estimate.

Robotiq FT sensor (``/robotiq_force_torque_wrench``)
    Mounted between the wrist and the gripper.  **Sensor frame**: same axes as
    the tool frame (z along the approach direction, out of the fingers; x along
    the pad width; y the closing axis), origin on the tool axis
    ``gripper.sensor_offset`` metres behind the end-effector origin.  It reports
    the wrench that everything distal to it (gripper, fingers, held object)
    exerts on it, about its origin, in its own frame: the tool's weight and
    inertia ``m_t (g - a)``, the held object's load (weight, inertia, and
    whatever supports it), contact forces on fingers/palm/object and external
    forces on the tool.  Like the real sensor it is **not tared**: a constant
    random offset (``bias_*_std``), a slow random-walk drift, white noise and
    occasional single-sample spikes are added.

Endpoint wrench (``/robot/limb/right/endpoint_state``)
    Baxter estimates the external wrench at the end effector from joint
    torques; its own gripper's mass is compensated.  Base frame, torques about
    the end-effector origin, sign as the FT sensor (load on the robot).  It sees
    forces on the arm links too (``proximal_gain``), is low-pass filtered,
    biased and much noisier.
"""

import numpy as np

from .mj_loop import lfilter_order1

__all__ = ["FTSensor", "EndpointWrenchModel", "GRAVITY_VEC"]

GRAVITY_VEC = np.array([0.0, 0.0, -9.81])


def _per_axis(force, torque):
    """(6,) array of a force value on the three force axes and a torque value on the torque axes."""
    return np.array([force] * 3 + [torque] * 3)


def _gaps(ts, last_t):
    """(m,) time since the previous sample of each stamp in ``ts`` (m >= 1), the first from ``last_t``."""
    gaps = np.empty(len(ts))
    gaps[0] = ts[0] - last_t
    np.subtract(ts[1:], ts[:-1], out=gaps[1:])
    return gaps


def _cross_const(a, b):
    """Cross products (m, 3) of a constant vector ``a`` (3,) with the rows of ``b`` (m, 3)."""
    out = np.empty_like(b)
    out[:, 0] = a[1] * b[:, 2] - a[2] * b[:, 1]
    out[:, 1] = a[2] * b[:, 0] - a[0] * b[:, 2]
    out[:, 2] = a[0] * b[:, 1] - a[1] * b[:, 0]
    return out


class FTSensor:
    """Raw 6-axis wrench samples from interpolated physics records.

    Parameters
    ----------
    noise : WrenchNoiseConfig
    gripper_cfg : GripperConfig
    rng : numpy.random.Generator
    """

    def __init__(self, noise, gripper_cfg, rng):
        self.noise = noise
        self.rng = rng
        self.offset = np.array([0.0, 0.0, -gripper_cfg.sensor_offset])    # sensor origin, tool frame
        self.tool_mass = float(gripper_cfg.tool_mass)
        self.tool_com = np.asarray(gripper_cfg.tool_com, dtype=float)
        self.bias = np.concatenate([rng.normal(0.0, noise.bias_force_std, 3),
                                    rng.normal(0.0, noise.bias_torque_std, 3)])
        self.drift = np.zeros(6)
        self._last_t = 0.0
        self._step_std = _per_axis(noise.drift_force, noise.drift_torque)
        self._white_std = _per_axis(noise.force_std, noise.torque_std)
        self._spike_std = _per_axis(noise.spike_force, noise.spike_torque)
        self.glitches = []                   # (t_start, t_end, force std, torque std): noise bursts

    def true_wrench(self, R, acc, force_ee, torque_ee):
        """Noise-free sensor-frame wrench (m, 6).

        ``force_ee``/``torque_ee`` (m, 3): everything distal except the tool's own
        weight/inertia, base frame, torque about the end-effector origin.  Computed
        in the sensor frame, where the lever arms are constant.
        """
        f_ee = np.einsum("mji,mj->mi", R, force_ee)                # R^T f
        f_tool = self.tool_mass * np.einsum("mji,mj->mi", R, GRAVITY_VEC - acc)
        torque = (np.einsum("mji,mj->mi", R, torque_ee) + _cross_const(-self.offset, f_ee)
                  + _cross_const(self.tool_com - self.offset, f_tool))
        return np.hstack([f_ee + f_tool, torque])

    def sample(self, ts, R, acc, force_ee, torque_ee):
        """Raw sensor samples (m, 6) at stamps ``ts`` (m,)."""
        m = len(ts)
        if m == 0:
            return np.zeros((0, 6))
        return self.corrupt(ts, self.true_wrench(R, acc, force_ee, torque_ee))

    def corrupt(self, ts, true):
        """The raw read-out (m, 6) at stamps ``ts`` of the noise-free sensor-frame wrench ``true``
        (m, 6): bias, drift, white noise, spikes and glitches added."""
        m = len(ts)
        if m == 0:
            return np.zeros((0, 6))
        nz, rng = self.noise, self.rng
        dt = _gaps(ts, self._last_t)
        walk = (rng.standard_normal((m, 6)) * self._step_std * np.sqrt(dt)[:, None]).cumsum(axis=0)
        walk += self.drift
        self.drift = walk[-1].copy()
        self._last_t = float(ts[-1])
        white = rng.standard_normal((m, 6)) * self._white_std
        out = true + self.bias
        out += walk
        out += white
        span = float(ts[-1] - ts[0]) + float(dt[-1])
        n_spikes = rng.poisson(nz.spike_rate * span)
        if n_spikes:
            where = rng.integers(0, m, n_spikes)
            amp = rng.standard_normal((n_spikes, 6)) * self._spike_std
            np.add.at(out, where, amp)
        if self.glitches:
            self.glitches = [g for g in self.glitches if g[1] > ts[0]]
            for g0, g1, fs, tq in self.glitches:
                sel = (ts >= g0) & (ts < g1)
                k = int(sel.sum())
                if k:
                    out[sel] += rng.standard_normal((k, 6)) * _per_axis(fs, tq)
        return out


class EndpointWrenchModel:
    """Baxter's endpoint wrench estimate (see module docstring).

    Parameters
    ----------
    noise : EndpointNoiseConfig
    rng : numpy.random.Generator
    c_filter : callable or None
        ``mj_loop.function("smr_lfilter1")`` (the low-pass in C, the same numbers) or None
        (``scipy.signal.lfilter``).
    """

    def __init__(self, noise, rng, c_filter=None):
        self.noise = noise
        self.rng = rng
        self._c_filter = c_filter            # smr_lfilter1 (mj_loop) or None (scipy)
        self.bias = np.concatenate([rng.normal(0.0, noise.bias_force_std, 3),
                                    rng.normal(0.0, noise.bias_torque_std, 3)])
        self.state = None
        self._last_t = 0.0
        self._std = _per_axis(noise.force_std, noise.torque_std)

    def sample(self, ts, wrench_distal, wrench_proximal=None):
        """Estimated wrench (n, 6) at stamps ``ts`` from base-frame true wrenches (n, 6)
        (``wrench_proximal``: forces on the arm's links, or None for none)."""
        n = len(ts)
        if n == 0:
            return np.zeros((0, 6))
        nz = self.noise
        x = wrench_distal if wrench_proximal is None else wrench_distal + nz.proximal_gain * wrench_proximal
        x = x + self.rng.standard_normal((n, 6)) * self._std
        y0 = x[0].copy() if self.state is None else self.state
        tau = nz.filter_time_constant
        ts = np.asarray(ts, dtype=float)
        if tau <= 0:
            out = x.copy()
        else:
            # first-order low-pass y_i = y_(i-1) + alpha_i (x_i - y_(i-1)), alpha_i = 1 - exp(-gap_i / tau)
            alpha = 1.0 - np.exp(-_gaps(ts, self._last_t) / tau)
            if float(alpha.max() - alpha.min()) < 1e-12:            # evenly spaced stamps: one C filter
                a = float(alpha[0])
                out = lfilter_order1(self._c_filter, [a], [1.0, a - 1.0], x, ((1.0 - a) * y0)[None])
            else:
                out = np.empty_like(x)
                y = y0
                for i in range(n):
                    y = y + alpha[i] * (x[i] - y)
                    out[i] = y
        self.state = out[-1].copy()
        self._last_t = float(ts[-1])
        return out + self.bias

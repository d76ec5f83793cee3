"""Finger-pad tactile sensors: 4x7 static taxels and the dynamic (capacitive) channel.

Static taxels (``/TactileSensor4/StaticData``)
    Each pad is a 4 (columns, along tool x) by 7 (rows, along tool z) grid of
    ``pad_width/4`` x ``pad_length/7`` taxels; taxel ``4 * row + col``, row 0 at
    the fingertip.  Finger 1 faces finger 0, so its columns are mirrored.
    A reading is ``offset + pressure + noise`` in raw units (rounded, clipped to
    ``[0, saturation]``):

    * per-taxel offsets, fixed per sensor, scaled so their standard deviation
      over a pad is exactly ``offset_std`` (the real pads read ~16-18 at rest);
    * the contact pressure of a held object: the overlap of each taxel with the
      contact patch -- a box face gives a broad patch (its extent on the pad), a
      bottle a stripe ``line_width`` wide along its axis -- times the grip
      force, divided by the patch area to the power ``area_exponent``, times a
      per-grasp surface texture (``texture_std``) and a finger-deflection
      gradient (fingers bend, so pressure grows towards the palm); the patch
      moves with where the object sits between the pads (and when it slips);
    * "false contacts" from loose electronics: bursts of ``false_contact_taxels``
      random taxels on one pad, ``false_contact_duration`` long, flickering at
      up to ``false_contact_amplitude``; they arrive as a Poisson process whose
      rate grows with the end-effector acceleration
      (``rate * (1 + accel_gain * |a|)``).

Dynamic channel (``/TactileSensor4/Dynamic``)
    One reading per finger (mV): a first-order high-pass of
    ``force_gain * pad force + vibration_gain * (acceleration along the closing
    axis)`` -- transients at contact onsets/releases and with vibration -- plus
    an offset and white noise.
"""

import numpy as np

from .mj_loop import lfilter_order1

__all__ = ["TactileModel", "DynamicModel", "N_TAXELS", "contact_coverage"]

N_ROWS, N_COLS = 7, 4
N_TAXELS = N_ROWS * N_COLS


def _overlap(lo, hi, a, b):
    """Length of the overlap of intervals [lo, hi] (taxels) and [a, b] (patch), broadcast."""
    return np.maximum(np.minimum(hi, b) - np.maximum(lo, a), 0.0)


_GRIDS = {}


def _taxel_grid(pad_width, pad_length):
    """(px, pz, x lo, x hi, z lo, z hi) of the taxels of a pad (each (28,)), cached per pad size."""
    key = (float(pad_width), float(pad_length))
    grid = _GRIDS.get(key)
    if grid is None:
        px, pz = pad_width / N_COLS, pad_length / N_ROWS
        col_x = (np.arange(N_COLS) - (N_COLS - 1) / 2) * px
        row_z = ((N_ROWS - 1) / 2 - np.arange(N_ROWS)) * pz          # row 0 at the tip (+z)
        X = np.tile(col_x, N_ROWS)
        Z = np.repeat(row_z, N_COLS)
        grid = _GRIDS[key] = (px, pz, X - px / 2, X + px / 2, Z - pz / 2, Z + pz / 2)
    return grid


def contact_coverage(cx, cz, hx, hz, pad_width, pad_length):
    """Fraction (m, 28) of each taxel covered by rectangular patches.

    ``cx, cz`` (m,) patch centres and ``hx, hz`` (m,) half sizes, pad coordinates (tool x, z).
    """
    px, pz, x_lo, x_hi, z_lo, z_hi = _taxel_grid(pad_width, pad_length)
    cov_x = _overlap(x_lo, x_hi, (cx - hx)[:, None], (cx + hx)[:, None]) / px
    cov_z = _overlap(z_lo, z_hi, (cz - hz)[:, None], (cz + hz)[:, None]) / pz
    return cov_x * cov_z


class TactileModel:
    """Static taxel readings of both pads.

    Parameters
    ----------
    cfg : TactileConfig
    gripper_cfg : GripperConfig
    rng : numpy.random.Generator
    """

    def __init__(self, cfg, gripper_cfg, rng):
        self.cfg = cfg
        self.g = gripper_cfg
        self.rng = rng
        z = rng.standard_normal((2, N_TAXELS))
        z = (z - z.mean(axis=1, keepdims=True)) / z.std(axis=1, keepdims=True)
        self.offsets = cfg.baseline_mean + cfg.offset_std * z
        row_z = np.repeat(((N_ROWS - 1) / 2 - np.arange(N_ROWS)) / ((N_ROWS - 1) / 2), N_COLS)
        self.deflection = 1.0 - cfg.deflection_gradient * row_z               # higher towards the palm
        self._textures = {}
        self._shapes = {}
        self._bursts = []                 # [start, end, finger, taxel indices, amplitude]
        self.dead = np.zeros(2, dtype=bool)   # a dead pad reads 0 on every taxel (set by the simulator)

    def texture(self, grasp_id):
        """Per-grasp multiplicative surface texture (2, 28), drawn once per grasp."""
        tex = self._textures.get(grasp_id)
        if tex is None:
            tex = np.clip(1.0 + self.cfg.texture_std * self.rng.standard_normal((2, N_TAXELS)), 0.05, None)
            self._textures = {grasp_id: tex}          # only the current grasp is needed
        return tex

    def pressure(self, force, patch, grasp_id, out=None):
        """Contact pressure (m, 2, 28) for a grip ``force`` (m,) on patches ``patch`` (m, 4)
        ``[cx cz hx hz]`` (pad coords); added into ``out`` (m, 2, 28) if given (and returned)."""
        c = self.cfg
        on = force > 1e-6
        if out is None:
            out = np.zeros((len(force), 2, N_TAXELS))
        if not on.any():
            return out
        every = bool(on.all())                    # the usual case while holding: no masking
        f, pt = (force, patch) if every else (force[on], patch[on])
        # the patch changes far more slowly than the samples come (once per control period at
        # most): its pressure shape once per distinct patch, kept while it stays the same;
        # runs of equal patches (a patch that comes back is a cache hit in _shape)
        change = (pt[1:] != pt[:-1]).any(axis=1)
        load = (c.pressure_gain * f)[:, None, None]
        if not change.any():
            pressure = load * self._shape(tuple(pt[0].tolist()), grasp_id)[None]
        else:
            starts = [0] + (np.flatnonzero(change) + 1).tolist()
            shapes = [self._shape(tuple(row), grasp_id) for row in pt[starts].tolist()]
            pressure = load * np.stack(shapes)[np.concatenate([[0], np.cumsum(change)])]   # (u, 2, 28)
        if every:
            out += pressure
        else:
            out[on] += pressure
        return out

    def _shape(self, patch, grasp_id):
        """Pressure per unit force (2, 28) of contact patch ``(cx, cz, hx, hz)`` (cached)."""
        key = patch + (grasp_id,)
        hit = self._shapes.get(key)
        if hit is not None:
            return hit
        c = self.cfg
        cx, cz, hx, hz = patch
        # both pads at once: finger 1 faces finger 0, its x axis mirrored
        cov = contact_coverage(np.array([cx, -1.0 * cx]), np.array([cz, cz]), np.array([hx, hx]),
                               np.array([hz, hz]), self.g.pad_width, self.g.pad_length)
        tex = self.texture(grasp_id)
        out = np.empty((2, N_TAXELS))
        for finger in (0, 1):
            area = max(float(cov[finger].sum()), 0.5)
            out[finger] = cov[finger] * self.deflection * tex[finger] / area ** c.area_exponent
        if len(self._shapes) > 64:
            self._shapes.clear()
        self._shapes[key] = out
        return out

    def sample(self, ts, span, force, patch, grasp_id, accel_norm):
        """Raw readings (k, 2, 28) at stamps ``ts`` (k,) of an interval ``span`` s long;
        ``patch`` (k, 4) ``[cx cz hx hz]``, the other arguments (k,) per stamp."""
        c, rng = self.cfg, self.rng
        k = len(ts)
        if k == 0:
            return np.zeros((0, 2, N_TAXELS))
        out = rng.standard_normal((k, 2, N_TAXELS))
        out *= c.noise_std                                          # offsets + noise, in place
        np.add(self.offsets[None], out, out=out)
        if np.any(force > 1e-6):
            gid = int(grasp_id[np.argmax(force)])
            self.pressure(force, patch, gid, out=out)
        self._new_bursts(ts, span, accel_norm)
        keep = []
        for burst in self._bursts:
            start, end, finger, taxels, amp = burst
            i0, i1 = np.searchsorted(ts, (start, end)).tolist()    # stamps in [start, end): ts is sorted
            if i1 > i0:
                flicker = amp * rng.uniform(0.3, 1.0, (i1 - i0, len(taxels)))
                rows = out[i0:i1, finger]                          # a view: the write goes to out
                rows[:, taxels] += flicker
            if end > ts[-1]:
                keep.append(burst)
        self._bursts = keep
        np.rint(out, out=out)                                      # np.round(out), without its wrapper
        np.maximum(out, 0.0, out=out)                              # np.clip(out, 0, saturation)
        np.minimum(out, c.saturation, out=out)
        if self.dead.any():
            out[:, self.dead, :] = 0.0
        return out

    def _new_bursts(self, ts, span, accel_norm):
        c, rng = self.cfg, self.rng
        if c.false_contact_rate <= 0 or span <= 0:
            return
        gain = 1.0 + c.false_contact_accel_gain * accel_norm
        lam_max = c.false_contact_rate * float(gain.max())
        n = rng.poisson(lam_max * span)
        for _ in range(n):
            j = int(rng.integers(0, len(ts)))
            if rng.uniform() * lam_max > c.false_contact_rate * gain[j]:
                continue                              # thinning: rate follows the acceleration
            lo, hi = c.false_contact_taxels
            taxels = rng.choice(N_TAXELS, int(rng.integers(lo, hi + 1)), replace=False)
            start = float(ts[j])
            self._bursts.append([start, start + rng.uniform(*c.false_contact_duration), int(rng.integers(0, 2)),
                                 taxels, rng.uniform(*c.false_contact_amplitude)])


class DynamicModel:
    """Capacitive dynamic channel, one per finger (see module docstring).

    Parameters
    ----------
    cfg : DynamicConfig
    dt : float
        Physics step of the input records (s).
    rng : numpy.random.Generator
    c_filter : callable or None
        ``mj_loop.function("smr_lfilter1")`` (the low-pass in C, the same numbers) or None
        (``scipy.signal.lfilter``).
    """

    def __init__(self, cfg, dt, rng, c_filter=None):
        self.cfg = cfg
        self.rng = rng
        self._c_filter = c_filter            # smr_lfilter1 (mj_loop) or None (scipy)
        self.alpha = cfg.highpass_time_constant / (cfg.highpass_time_constant + dt)
        self.offset = np.asarray(cfg.offset_mv, dtype=float) + rng.normal(0.0, cfg.offset_std, 2)
        self._x = None
        self._y = [0.0, 0.0]

    def filter(self, pad_force, accel_y):
        """High-passed response (n, 2) to physics-step records ``pad_force`` (n,), ``accel_y`` (n,)."""
        c = self.cfg
        n = len(pad_force)
        x = np.empty((n, 2))
        f, v = c.force_gain * pad_force, c.vibration_gain * accel_y
        np.add(f, v, out=x[:, 0])
        np.subtract(f, v, out=x[:, 1])
        if self._x is None:
            self._x = [float(x[0, 0]), float(x[0, 1])]
        a = self.alpha
        # y[i] = a (y[i-1] + x[i] - x[i-1]) as a linear filter (in C), from the carried state,
        # both fingers in one call (column by column, as two calls would)
        zi = np.array([[a * self._y[0] - a * self._x[0], a * self._y[1] - a * self._x[1]]])
        out = lfilter_order1(self._c_filter, [a, -a], [1.0, -a], x, zi)
        self._x = [float(x[-1, 0]), float(x[-1, 1])]
        self._y = [float(out[-1, 0]), float(out[-1, 1])]
        return out

    def last_output(self):
        """(2,) high-passed response at the last filtered step."""
        return np.array(self._y)

    def sample(self, response):
        """Readings (j, 2) from the interpolated high-passed response (j, 2)."""
        return self.offset + response + self.rng.standard_normal(response.shape) * self.cfg.noise_std

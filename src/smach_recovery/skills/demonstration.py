"""Turning recorded end-effector poses into demonstrations (pure numpy).

A recording is ``stamps`` (N,) seconds + ``poses`` (N, 7) ``[x y z qw qx qy qz]``
plus a skill-tag stream ``tag_stamps`` (M,) + ``tags`` (M,) (0 idle, >0 the
running node id, as published on the tag topic).  :func:`segment_by_tag` cuts
the recording into one segment per tag activation, trims the standstill
before and after the motion and resamples it to a fixed ``dt``.
"""

import numpy as np

from ..errors import DataError
from ..geometry import quat_conjugate, quat_multiply
from ._quat import make_continuous, quat_exp, quat_log, slerp_batch

__all__ = [
    "validate_demonstration",
    "first_motion",
    "resample",
    "trim_standstill",
    "smooth",
    "segment_by_tag",
]


def validate_demonstration(times, poses, min_samples=10, max_gap=None, what="demonstration"):
    """Check a trajectory and return ``(times, poses)`` as float arrays.

    Quaternions are normalised and made sign-continuous.  Raises
    :class:`DataError` naming ``what`` and the problem: wrong shapes, NaN/inf,
    zero quaternion, non-increasing times, fewer than ``min_samples`` samples,
    or a gap between samples larger than ``max_gap`` seconds (if given).
    """
    times = np.asarray(times, dtype=float)
    poses = np.asarray(poses, dtype=float)
    if times.ndim != 1:
        raise DataError(f"{what}: times must have shape (T,), got {times.shape}")
    if poses.ndim != 2 or poses.shape[1] != 7:
        raise DataError(f"{what}: poses must have shape (T, 7) [x y z qw qx qy qz], got {poses.shape}")
    if len(times) != len(poses):
        raise DataError(f"{what}: {len(times)} times but {len(poses)} poses")
    if len(times) < min_samples:
        raise DataError(f"{what}: too short, {len(times)} samples (need at least {min_samples})")
    if not np.all(np.isfinite(times)):
        raise DataError(f"{what}: times contain NaN or inf")
    bad = ~np.all(np.isfinite(poses), axis=1)
    if np.any(bad):
        raise DataError(f"{what}: poses contain NaN or inf at sample {int(np.argmax(bad))}")
    steps = np.diff(times)
    if np.any(steps <= 0.0):
        i = int(np.argmax(steps <= 0.0))
        raise DataError(f"{what}: times must be strictly increasing, got t[{i}]={times[i]:.6f} "
                        f">= t[{i + 1}]={times[i + 1]:.6f}")
    if max_gap is not None and np.any(steps > max_gap):
        i = int(np.argmax(steps > max_gap))
        raise DataError(f"{what}: gap of {steps[i]:.3f} s after t={times[i]:.3f} "
                        f"(max allowed {max_gap:.3f} s)")
    norms = np.linalg.norm(poses[:, 3:], axis=1)
    if np.any(norms < 1e-9):
        raise DataError(f"{what}: zero quaternion at sample {int(np.argmax(norms < 1e-9))}")
    out = poses.copy()
    out[:, 3:] = make_continuous(poses[:, 3:])
    return times.copy(), out


def resample(times, poses, dt):
    """Resample to a uniform grid ``times[0] + k*dt`` (k = 0..floor(duration/dt)).

    Positions are interpolated linearly, orientations by slerp.  The last grid
    point is at most ``dt`` before ``times[-1]``; if the duration is within
    1e-6 s of a multiple of ``dt`` the final sample is kept exactly.
    """
    times, poses = validate_demonstration(times, poses, min_samples=2, what="resample input")
    if not (np.isfinite(dt) and dt > 0):
        raise DataError(f"resample: dt must be a positive number, got {dt}")
    n = int(np.floor((times[-1] - times[0]) / dt + 1e-6)) + 1
    grid = times[0] + dt * np.arange(n)
    grid[-1] = min(grid[-1], times[-1])
    idx = np.clip(np.searchsorted(times, grid, side="right") - 1, 0, len(times) - 2)
    frac = np.clip((grid - times[idx]) / (times[idx + 1] - times[idx]), 0.0, 1.0)
    pos = poses[idx, :3] + frac[:, None] * (poses[idx + 1, :3] - poses[idx, :3])
    quat = slerp_batch(poses[idx, 3:], poses[idx + 1, 3:], frac)
    return grid, np.hstack([pos, make_continuous(quat)])


def smooth(times, poses, sigma):
    """Gaussian smoothing (std ``sigma`` s) of a uniformly sampled trajectory.

    Positions are filtered directly; orientations as rotation vectors relative
    to the first sample (fine for the small rotations of one skill, < pi).
    The ends are padded with the first / last sample, so a trajectory that
    starts and ends at rest keeps its start and goal.
    """
    times, poses = validate_demonstration(times, poses, min_samples=2, what="smooth input")
    if sigma <= 0:
        return times, poses
    dt = float(np.median(np.diff(times)))
    k = max(1, int(round(3.0 * sigma / dt)))
    kernel = np.exp(-0.5 * (np.arange(-k, k + 1) * dt / sigma) ** 2)
    kernel /= kernel.sum()
    ref = poses[0, 3:]
    rotvec = quat_log(quat_multiply(quat_conjugate(ref), poses[:, 3:]))
    data = np.hstack([poses[:, :3], rotvec])
    padded = np.vstack([np.repeat(data[:1], k, axis=0), data, np.repeat(data[-1:], k, axis=0)])
    out = np.stack([np.convolve(padded[:, d], kernel, mode="valid") for d in range(6)], axis=1)
    quat = quat_multiply(ref, quat_exp(out[:, 3:]))
    return times, np.hstack([out[:, :3], make_continuous(quat)])


def _speeds(times, poses, window):
    """Linear (m/s) and angular (rad/s) speed from central differences over ±window s."""
    n = len(times)
    dt = np.median(np.diff(times))
    k = max(1, int(round(window / dt)))
    hi = np.minimum(np.arange(n) + k, n - 1)
    lo = np.maximum(np.arange(n) - k, 0)
    span = times[hi] - times[lo]
    lin = np.linalg.norm(poses[hi, :3] - poses[lo, :3], axis=1) / span
    rel = quat_multiply(quat_conjugate(poses[lo, 3:]), poses[hi, 3:])
    ang = np.linalg.norm(quat_log(rel), axis=1) / span
    return lin, ang


def trim_standstill(times, poses, speed_threshold=0.005, angular_threshold=0.03,
                    window=0.05, pad=0.05, relative_threshold=0.03):
    """Drop the leading and trailing samples where the arm stands still.

    Speeds are central differences over +-``window`` s (robust to sensor
    noise).  A sample moves when its linear speed exceeds
    ``max(speed_threshold, relative_threshold * peak linear speed)`` (m/s) or
    its angular speed exceeds ``max(angular_threshold, relative_threshold *
    peak angular speed)`` (rad/s).  ``pad``
    seconds of standstill are kept on either side so the motion onset is
    preserved.  Returns ``(times, poses)``; raises :class:`DataError` if the
    trajectory never moves.
    """
    times, poses = validate_demonstration(times, poses, min_samples=3, what="trim_standstill input")
    lin, ang = _speeds(times, poses, window)
    moving = ((lin > max(speed_threshold, relative_threshold * lin.max()))
              | (ang > max(angular_threshold, relative_threshold * ang.max())))
    if not np.any(moving):
        raise DataError(f"trim_standstill: the arm never moves (max speed {lin.max():.4f} m/s, "
                        f"{ang.max():.4f} rad/s; thresholds {speed_threshold} m/s, {angular_threshold} rad/s)")
    first = int(np.argmax(moving))
    last = len(moving) - 1 - int(np.argmax(moving[::-1]))
    t0 = times[first] - pad
    t1 = times[last] + pad
    keep = (times >= t0 - 1e-12) & (times <= t1 + 1e-12)
    return times[keep], poses[keep]


def _tag_intervals(tag_stamps, tags):
    """(tag, onset, end) for every run of a constant non-zero tag; end may be inf."""
    tag_stamps = np.asarray(tag_stamps, dtype=float)
    tags = np.asarray(tags)
    if tag_stamps.ndim != 1 or tags.shape != tag_stamps.shape:
        raise DataError(f"tag stream: tag_stamps {tag_stamps.shape} and tags {tags.shape} must be equal (M,)")
    if len(tags) == 0:
        return []
    if not np.all(np.isfinite(tag_stamps)) or np.any(np.diff(tag_stamps) < 0):
        raise DataError("tag stream: tag_stamps must be finite and non-decreasing")
    if not np.issubdtype(tags.dtype, np.integer):
        if not np.all(np.isfinite(tags)) or np.any(tags != np.round(tags)):
            raise DataError(f"tag stream: tags must be integers (0 idle, >0 node id), got dtype {tags.dtype}")
        tags = tags.astype(np.int64)
    if np.any(tags < 0):
        raise DataError(f"tag stream: tags must be >= 0, got {int(tags.min())}")
    change = np.flatnonzero(np.r_[True, tags[1:] != tags[:-1]])
    intervals = []
    for j, i in enumerate(change):
        end = tag_stamps[change[j + 1]] if j + 1 < len(change) else np.inf
        if tags[i] > 0:
            intervals.append((int(tags[i]), float(tag_stamps[i]), float(end)))
    return intervals


def first_motion(times, poses, low=0.015, high=0.05, window=0.05):
    """The first motion of a recording, cut before a second, separate motion.

    A second motion starts where, after the first one has peaked, the linear speed
    falls below ``low`` (m/s) and then rises above ``high`` again (hysteresis, so
    vibration while the hand rests does not count); the cut is at the slowest point
    in between.  E.g. a place, the gripper opening, then a withdrawal: only the place
    is the demonstrated skill.  A recording with one motion is returned whole.
    """
    times, poses = validate_demonstration(times, poses, min_samples=2, what="recording")
    lin, _ang = _speeds(times, poses, window)
    peak_seen, rest_start = False, None
    for i, v in enumerate(lin):
        if not peak_seen:
            peak_seen = v > high
        elif rest_start is None:
            if v < low:
                rest_start = i
        elif v > high:
            cut = rest_start + int(np.argmin(lin[rest_start:i]))
            return times[:cut + 1], poses[:cut + 1]
    return times, poses


def segment_by_tag(stamps, poses, tag_stamps, tags, dt=0.01, trim=True,
                   speed_threshold=0.005, angular_threshold=0.03,
                   min_samples=20, max_gap=0.1, first_motion_only=False):
    """Cut a recording into demonstrations, one per activation of a skill tag.

    A segment for tag ``k > 0`` runs from the tag's onset stamp (the first tag
    message with that value) up to, not including, the stamp of the next tag
    change (or the end of the recording).  Each segment is validated (gaps
    larger than ``max_gap`` s, fewer than ``min_samples`` samples ->
    :class:`DataError` naming the tag and its onset), trimmed of leading and
    trailing standstill (if ``trim``), and resampled to ``dt``.

    With ``first_motion_only``, each segment is first cut to its first continuous motion
    (:func:`first_motion`), so what a node does after its skill (a gripper action, a
    withdrawal) is not learned as part of the skill.

    Returns ``{tag: [(times, poses), ...]}`` in order of onset; ``times`` are
    absolute (the recording's clock) on the uniform grid.
    """
    stamps, poses = validate_demonstration(stamps, poses, min_samples=1, what="recording")
    out = {}
    for tag, onset, end in _tag_intervals(tag_stamps, tags):
        what = f"segment of tag {tag} starting at t={onset:.3f}"
        sel = (stamps >= onset) & (stamps < end)
        t, p = stamps[sel], poses[sel]
        if end < np.inf and len(t) and end - t[-1] > max_gap:
            raise DataError(f"{what}: no samples in the last {end - t[-1]:.3f} s before the tag change")
        if len(t) and t[0] - onset > max_gap:
            raise DataError(f"{what}: no samples in the first {t[0] - onset:.3f} s after the tag onset")
        t, p = validate_demonstration(t, p, min_samples=min_samples, max_gap=max_gap, what=what)
        if first_motion_only:
            t, p = first_motion(t, p, speed_threshold, angular_threshold)
        if trim:
            try:
                t, p = trim_standstill(t, p, speed_threshold, angular_threshold)
            except DataError as exc:
                raise DataError(f"{what}: {exc}") from None
        t, p = resample(t, p, dt)
        t, p = validate_demonstration(t, p, min_samples=min_samples, what=what + " after trimming")
        out.setdefault(tag, []).append((t, p))
    return out

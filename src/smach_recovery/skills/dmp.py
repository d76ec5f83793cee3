r"""Cartesian DMP motor skills (position + quaternion orientation).

A :class:`CartesianSkill` wraps ``movement_primitives.dmp.CartesianDMP``
(movement_primitives 0.9.1) with ``smooth_scaling=True``, which is the
formulation of Pastor et al. (2009) used by the paper:

.. math::

    \tau \dot v = K (g - x) - D v - K (g - x_0) s + K f(s), \qquad
    \tau \dot x = v, \qquad \tau \dot s = -\alpha_s s

with :math:`K = \alpha_y \beta_y`, :math:`D = \alpha_y` (critically damped for
:math:`\beta_y = \alpha_y / 4`) and a forcing term :math:`f(s)` that is a
normalised sum of Gaussians in the phase :math:`s`, multiplied by :math:`s`.
Orientation uses the quaternion DMP of Ude et al. (2014) (``g - x`` is the
rotation vector of :math:`g x^{-1}`) instead of the paper's XYZ Euler angles.

Deviations from the library defaults (measured; see ``docs/skills.md``):

* **Integration.** The library's default position integrator (RK4) evaluates
  the forcing term one output step ahead (phase at ``t, t+dt/2, t+dt`` instead
  of ``t-dt, t-dt/2, t``), so every rollout leads its demonstration by one
  ``dt`` (2.9 mm RMSE on a 0.45 m, 2 s reach).  We use the library's Euler
  integrator (``int_dt`` = 1 ms), as the quaternion part already does.
* **Goal convergence at t = T.** The library's canonical system reaches
  ``s = 0.01`` at ``t = T``; with the ``-K(g - x0)s`` term that leaves about
  2.5 % of a goal/start shift unconverged at ``t = T`` (4 mm for a 15 cm
  shift).  The paper chooses :math:`\tau` so the DMP is 95 % converged at
  ``t = T``; we choose the canonical system so the phase is ``goal_phase``
  (default 1e-3, i.e. 99.9 %) at ``t = T`` -- the residual drops to ~0.25 % of
  the shift -- and then remove the remaining sub-millimetre residual with a
  minimum-jerk blend over the rollout (``converge=True``), so the trajectory
  ends exactly on the requested goal at exactly ``t = duration``.
* **Noise.** Weights are fitted to the demonstration's second derivative;
  ``learn`` smooths the demonstration (Gaussian, 20 ms) first.
"""

import math

import numpy as np
from movement_primitives.dmp import CartesianDMP, canonical_system_alpha
from movement_primitives.dmp._dmp import DMP_STEP_FUNCTIONS
from movement_primitives.dmp._forcing_term import ForcingTerm

from ..errors import DataError
from ..geometry import as_pose, quat_conjugate, quat_multiply, yaw_quat
from ..geometry import quat_yaw as yaw_of
from ._quat import make_continuous, quat_angles, quat_exp, quat_log
from .adaptive import AdaptiveGoal
from .demonstration import resample, smooth, validate_demonstration

__all__ = ["CartesianSkill", "FORMAT_VERSION", "FRAMES", "yaw_of"]

#: frames a skill's shape may be learned in (:meth:`CartesianSkill.learn`)
FRAMES = ("base", "goal_yaw")


def _turn(poses, yaw):
    """``poses`` ((N, 7) or (7,)) turned by ``yaw`` about the base z axis (through the origin)."""
    poses = np.asarray(poses, float)
    out = np.array(poses, dtype=float, copy=True)
    if not yaw:                                  # the base frame: nothing to turn
        return out
    c, s = math.cos(yaw), math.sin(yaw)
    p = poses[..., :3]
    out[..., 0] = c * p[..., 0] - s * p[..., 1]
    out[..., 1] = s * p[..., 0] + c * p[..., 1]
    out[..., 3:] = quat_multiply(np.broadcast_to(yaw_quat(yaw), poses[..., 3:].shape), poses[..., 3:])
    return out

#: Version of the array layout written by :meth:`CartesianSkill.to_arrays`.
FORMAT_VERSION = 1

_POSITION_STEP = "euler-cython" if "euler-cython" in DMP_STEP_FUNCTIONS else "euler"
_RBF_OVERLAP = 0.8  # the library's value


class _ForcingTerm(ForcingTerm):
    """The library's forcing term with a faster path for the scalar phase the
    integrators query every ``int_dt`` (same formula; the generic path costs
    ~25 us per call in numpy broadcasting overhead)."""

    def forcing_term(self, z):
        if isinstance(z, float) or np.ndim(z) == 0:
            act = np.exp(-self.widths * (z - self.centers) ** 2)
            return (z / act.sum()) * self.weights_.dot(act)[:, None]
        return super().forcing_term(z)


class _PhaseCartesianDMP(CartesianDMP):
    """``CartesianDMP`` whose phase reaches ``goal_phase`` (not 0.01) at t = execution_time.

    Overrides the (private, version-pinned) ``_init_forcing_term`` hook, which
    the library calls on construction and whenever ``execution_time_`` is set.
    """

    def __init__(self, goal_phase, **kwargs):
        self.goal_phase = float(goal_phase)
        super().__init__(smooth_scaling=True, **kwargs)

    def _init_forcing_term(self):
        alpha_z = canonical_system_alpha(self.goal_phase, self.execution_time_, 0.0)
        self.forcing_term_pos = _ForcingTerm(
            3, self.n_weights_per_dim, self.execution_time_, 0.0, _RBF_OVERLAP, alpha_z)
        self.forcing_term_rot = _ForcingTerm(
            3, self.n_weights_per_dim, self.execution_time_, 0.0, _RBF_OVERLAP, alpha_z)


def _minimum_jerk(x):
    x = np.clip(x, 0.0, 1.0)
    return x ** 3 * (10.0 - 15.0 * x + 6.0 * x ** 2)


def _as_float(value, name, low=None):
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise DataError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(value) or (low is not None and value <= low):
        raise DataError(f"{name} must be a finite number > {low}, got {value}")
    return value


class CartesianSkill:
    """A motor skill: one DMP over ``[x y z qw qx qy qz]`` learned from one demonstration.

    Build with :meth:`learn` (from a demonstration) or :meth:`from_arrays`
    (from a library file).  Attributes: ``name``, ``duration`` (s, the
    demonstration's), ``start`` and ``goal`` ((7,) the demonstration's first and
    last pose), ``weights`` ((6, n_weights_per_dim): rows x y z then the
    rotation-vector components), ``alpha_y``/``beta_y`` ((6,)), ``goal_phase``,
    ``int_dt``, ``n_samples`` (demonstration length), ``fit`` (dict of
    reproduction errors measured at learning time) and ``adaptive_goal``
    (:class:`AdaptiveGoal` or None).

    Instances are immutable in use: :meth:`generate` builds a fresh library DMP
    per call, so one skill may be used from several threads.
    """

    def __init__(self, name, weights, duration, start, goal, alpha_y=25.0, beta_y=None,
                 goal_phase=1e-3, int_dt=1e-3, n_samples=0, fit=None, adaptive_goal=None, frame="base"):
        if frame not in FRAMES:
            raise DataError(f"skill {name!r}: frame must be one of {FRAMES}, got {frame!r}")
        self.frame = frame
        if not isinstance(name, str) or not name:
            raise DataError(f"skill name must be a non-empty string, got {name!r}")
        self.name = name
        weights = np.array(weights, dtype=float)
        if weights.ndim != 2 or weights.shape[0] != 6 or weights.shape[1] < 2:
            raise DataError(f"skill {name}: weights must have shape (6, n>=2), got {weights.shape}")
        if not np.all(np.isfinite(weights)):
            raise DataError(f"skill {name}: weights contain NaN or inf")
        self.weights = weights
        self.duration = _as_float(duration, f"skill {name}: duration", 0.0)
        self.start = as_pose(start, f"skill {name}: start")
        self.goal = as_pose(goal, f"skill {name}: goal")
        self.alpha_y = self._gain(alpha_y, "alpha_y")
        self.beta_y = self._gain(self.alpha_y / 4.0 if beta_y is None else beta_y, "beta_y")
        self.goal_phase = _as_float(goal_phase, f"skill {name}: goal_phase", 0.0)
        if self.goal_phase >= 1.0:
            raise DataError(f"skill {name}: goal_phase must be in (0, 1), got {self.goal_phase}")
        self.int_dt = _as_float(int_dt, f"skill {name}: int_dt", 0.0)
        self.n_samples = int(n_samples)
        self.fit = dict(fit or {})
        if adaptive_goal is not None and not isinstance(adaptive_goal, AdaptiveGoal):
            raise DataError(f"skill {name}: adaptive_goal must be an AdaptiveGoal, got {type(adaptive_goal).__name__}")
        self.adaptive_goal = adaptive_goal

    def _gain(self, value, what):
        arr = np.broadcast_to(np.asarray(value, dtype=float), (6,)).copy()
        if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise DataError(f"skill {self.name}: {what} must be positive and finite, got {arr.tolist()}")
        return arr

    @property
    def n_weights_per_dim(self):
        return self.weights.shape[1]

    def __repr__(self):
        return (f"CartesianSkill({self.name!r}, duration={self.duration:.3f}s, "
                f"n_weights_per_dim={self.n_weights_per_dim})")

    # ------------------------------------------------------------------ learning
    @classmethod
    def learn(cls, name, times, poses, n_weights_per_dim=30, alpha_y=25.0, beta_y=None,
              goal_phase=1e-3, int_dt=1e-3, regularization=0.0, resample_dt=0.01,
              smoothing=0.02, min_samples=20, max_gap=0.1, adaptive_goal=None, frame="base"):
        """Learn a skill from ONE demonstration.

        Parameters
        ----------
        name : str
        times : array (T,)
            Strictly increasing stamps (s); shifted so the demonstration starts at 0.
        poses : array (T, 7)
            ``[x y z qw qx qy qz]`` in the base frame; quaternions are
            normalised and made sign-continuous.
        n_weights_per_dim : int, default 30
            Gaussians per dimension of the forcing term.
        alpha_y, beta_y : float or (6,), default 25 and alpha_y / 4
            Transformation-system gains (D = alpha_y, K = alpha_y * beta_y).
        goal_phase : float, default 1e-3
            Phase value at t = T (the library uses 0.01); see the module docstring.
        int_dt : float, default 1 ms
            Euler integration step.
        regularization : float, default 0
            Ridge coefficient of the weight regression.
        resample_dt : float or None, default 0.01
            The demonstration is resampled to this uniform step first (the
            library's finite differences assume uniform sampling).
        smoothing : float, default 0.02
            Std (s) of a Gaussian smoothing of the resampled demonstration
            (0 disables it; start and goal are then the raw first/last pose).
            The weights are fitted to the demonstration's second derivative,
            so white sensor noise of sigma_n on the positions costs roughly
            5 * sigma_n of reproduction RMSE; 0.02-0.03 s removes most of it.
        min_samples, max_gap :
            Validation: fewer samples or a larger gap (s) raise :class:`DataError`.
        frame : ``"base"`` (default) or ``"goal_yaw"``
            The frame the motion's shape is learned in.  The DMP's forcing term is not scaled
            by the start-goal offset, so in the base frame a taught sideways move stays the same
            base-frame move for any goal; with ``goal_yaw`` the demonstration is expressed in
            the frame turned by its goal's yaw (the tool x axis about the base z) and each
            rollout in the frame of the goal it is given: the shape turns with the goal (an
            adaptive skill taught at one object, e.g. a sliding approach from the side of the
            grasp, works at an object that lies turned).
        """
        what = f"demonstration of skill {name}"
        times, poses = validate_demonstration(times, poses, min_samples=min_samples,
                                              max_gap=max_gap, what=what)
        times = times - times[0]
        if resample_dt is not None:
            times, poses = resample(times, poses, resample_dt)
        if smoothing:
            times, poses = smooth(times, poses, float(smoothing))
        n_weights_per_dim = int(n_weights_per_dim)
        if n_weights_per_dim < 2:
            raise DataError(f"{what}: n_weights_per_dim must be >= 2, got {n_weights_per_dim}")
        if len(times) < max(min_samples, n_weights_per_dim):
            raise DataError(f"{what}: too short, {len(times)} samples after resampling "
                            f"(need at least {max(min_samples, n_weights_per_dim)})")
        regularization = float(regularization)
        if not regularization >= 0.0:
            raise DataError(f"{what}: regularization must be >= 0, got {regularization}")
        skill = cls(name, np.zeros((6, n_weights_per_dim)), times[-1], poses[0], poses[-1],
                    alpha_y=alpha_y, beta_y=beta_y, goal_phase=goal_phase, int_dt=int_dt,
                    n_samples=len(times), adaptive_goal=adaptive_goal, frame=frame)
        dmp = skill._make_dmp(skill.duration, resample_dt or 0.01)
        dmp.imitate(times, skill._to_frame(poses, poses[-1]), regularization_coefficient=regularization)
        skill.weights = np.vstack([dmp.forcing_term_pos.weights_, dmp.forcing_term_rot.weights_])
        if not np.all(np.isfinite(skill.weights)):
            raise DataError(f"{what}: the weight regression produced NaN/inf "
                            f"(try regularization > 0 or fewer weights)")
        skill.fit = skill.reproduction_error(times, poses)
        return skill

    def reproduction_error(self, times, poses):
        """Errors of the raw rollout (no convergence blend) against a trajectory
        with this skill's start, goal and duration; dict of floats (m, rad)."""
        times, poses = validate_demonstration(times, poses, min_samples=2, what="reference")
        times = times - times[0]
        t, y = self.generate(poses[0], poses[-1], duration=times[-1],
                             dt=float(np.median(np.diff(times))), converge=False)
        # compare on the reference's stamps
        idx = np.clip(np.round(times / (t[1] - t[0])).astype(int), 0, len(t) - 1)
        dpos = np.linalg.norm(y[idx, :3] - poses[:, :3], axis=1)
        drot = quat_angles(y[idx, 3:], poses[:, 3:])
        return {
            "pos_rmse": float(np.sqrt(np.mean(dpos ** 2))),
            "pos_max": float(dpos.max()),
            "rot_rmse": float(np.sqrt(np.mean(drot ** 2))),
            "rot_max": float(drot.max()),
            "final_pos": float(dpos[-1]),
            "final_rot": float(drot[-1]),
        }

    # ---------------------------------------------------------------- frames
    def _frame_yaw(self, goal):
        """The rotation (rad about base z) of the frame a rollout toward ``goal`` runs in."""
        if self.frame == "base":
            return 0.0
        return yaw_of(goal[3:])

    def _to_frame(self, poses, goal):
        """``poses`` (N, 7) or (7,) in the skill's frame for ``goal`` (base frame in)."""
        return _turn(poses, -self._frame_yaw(np.asarray(goal, float)))

    # ---------------------------------------------------------------- generation
    def _make_dmp(self, duration, dt):
        dmp = _PhaseCartesianDMP(
            self.goal_phase, execution_time=duration, dt=dt,
            n_weights_per_dim=self.n_weights_per_dim, int_dt=self.int_dt,
            alpha_y=self.alpha_y, beta_y=self.beta_y)
        dmp.forcing_term_pos.weights_[:, :] = self.weights[:3]
        dmp.forcing_term_rot.weights_[:, :] = self.weights[3:]
        return dmp

    def generate(self, start=None, goal=None, duration=None, dt=0.01, converge=True):
        """Roll the skill out from ``start`` to ``goal`` in ``duration`` seconds.

        Parameters
        ----------
        start, goal : (7,) poses, default the demonstration's
        duration : float, default the demonstration's (sets tau)
        dt : float, default 0.01
            Maximum output step; the step actually used is
            ``duration / ceil(duration / dt)`` so the last sample is at ``duration``.
        converge : bool, default True
            Remove the DMP's (sub-millimetre) residual ``goal - y(T)`` with a
            minimum-jerk blend so the last pose equals ``goal``; False returns
            the raw DMP rollout.

        Returns
        -------
        times : (N,) from 0 to ``duration``
        poses : (N, 7) unit, sign-continuous quaternions (hemisphere of ``start``)
        """
        start = self.start if start is None else as_pose(start, f"skill {self.name}: start")
        goal = self.goal if goal is None else as_pose(goal, f"skill {self.name}: goal")
        duration = self.duration if duration is None else _as_float(
            duration, f"skill {self.name}: duration", 0.0)
        dt = _as_float(dt, f"skill {self.name}: dt", 0.0)
        n_steps = max(1, int(math.ceil(duration / dt - 1e-9)))
        step = duration / n_steps
        goal = goal.copy()
        if np.dot(goal[3:], start[3:]) < 0.0:
            goal[3:] = -goal[3:]
        # in the skill's frame (turning both keeps their quaternions' hemisphere)
        yaw = self._frame_yaw(goal)
        dmp = self._make_dmp(duration, step)
        dmp.configure(start_y=_turn(start, -yaw), goal_y=_turn(goal, -yaw))
        _, y = dmp.open_loop(run_t=duration, step_function=_POSITION_STEP)
        y = _turn(y, yaw)
        if len(y) < n_steps + 1:  # np.arange rounding in the library
            raise DataError(f"skill {self.name}: rollout returned {len(y)} samples, expected {n_steps + 1}")
        y = y[:n_steps + 1].copy()
        times = step * np.arange(n_steps + 1)
        times[-1] = duration
        y[:, 3:] = make_continuous(y[:, 3:], reference=start[3:])
        if converge:
            blend = _minimum_jerk(times / duration)[:, None]
            y[:, :3] += blend * (goal[:3] - y[-1, :3])
            residual = quat_log(quat_multiply(goal[3:], quat_conjugate(y[-1, 3:])))
            y[:, 3:] = quat_multiply(quat_exp(blend * residual), y[:, 3:])
            y[:, 3:] = make_continuous(y[:, 3:], reference=start[3:])
        return times, y

    # -------------------------------------------------------------- persistence
    def to_arrays(self):
        """Numeric arrays describing the skill (for an ``.npz``; no pickled objects)."""
        arrays = {
            "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
            "weights": self.weights.copy(),
            "duration": np.array(self.duration),
            "start": self.start.copy(),
            "goal": self.goal.copy(),
            "alpha_y": self.alpha_y.copy(),
            "beta_y": self.beta_y.copy(),
            "goal_phase": np.array(self.goal_phase),
            "int_dt": np.array(self.int_dt),
            "n_samples": np.array(self.n_samples, dtype=np.int64),
        }
        for key, value in self.fit.items():
            arrays["fit_" + key] = np.array(float(value))
        if self.adaptive_goal is not None:
            arrays["adaptive_goal_relative"] = self.adaptive_goal.relative.copy()
        if self.frame != "base":
            arrays["frame"] = np.array(FRAMES.index(self.frame), dtype=np.int64)
        return arrays

    @classmethod
    def from_arrays(cls, name, arrays):
        """Inverse of :meth:`to_arrays`; raises :class:`DataError` naming what is wrong."""
        required = ["format_version", "weights", "duration", "start", "goal",
                    "alpha_y", "beta_y", "goal_phase", "int_dt", "n_samples"]
        missing = [k for k in required if k not in arrays]
        if missing:
            raise DataError(f"skill {name}: missing arrays {missing}")
        version = int(np.asarray(arrays["format_version"]))
        if version != FORMAT_VERSION:
            raise DataError(f"skill {name}: array format_version {version}, this code reads {FORMAT_VERSION}")
        for key in ["duration", "goal_phase", "int_dt", "n_samples"]:
            if np.asarray(arrays[key]).shape != ():
                raise DataError(f"skill {name}: {key} must be a scalar, got shape {np.asarray(arrays[key]).shape}")
        fit = {k[4:]: float(np.asarray(v)) for k, v in arrays.items() if k.startswith("fit_")}
        adaptive = None
        if "adaptive_goal_relative" in arrays:
            adaptive = AdaptiveGoal(arrays["adaptive_goal_relative"])
        frame = "base"
        if "frame" in arrays:                    # absent in files written before frames existed
            code = np.asarray(arrays["frame"])
            if code.shape != () or int(code) not in range(len(FRAMES)):
                raise DataError(f"skill {name}: frame code must be one of {list(range(len(FRAMES)))} "
                                f"({', '.join(FRAMES)}), got {code.tolist()!r}")
            frame = FRAMES[int(code)]
        return cls(name, arrays["weights"], float(arrays["duration"]), arrays["start"], arrays["goal"],
                   alpha_y=arrays["alpha_y"], beta_y=arrays["beta_y"],
                   goal_phase=float(arrays["goal_phase"]), int_dt=float(arrays["int_dt"]),
                   n_samples=int(arrays["n_samples"]), fit=fit, adaptive_goal=adaptive, frame=frame)

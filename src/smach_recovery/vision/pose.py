"""Object poses from the tags seen in one image.

For each object (every tag of one tf frame, :class:`~.tags.TagTable`) seen in the image:

1. **Per tag, both planar solutions.**  A square tag's pose from its four corners has two
   solutions when it is seen nearly face-on (the planar ambiguity: tilted one way or the other
   about the line of sight); ``cv2.solvePnPGeneric`` with ``SOLVEPNP_IPPE_SQUARE`` gives both.
   Each becomes a candidate pose of the object (the tag's pose in the object frame undone).
2. **One candidate for the object.**  Every candidate is scored by the re-projection error of
   *all* the object's detected corners (a second tag settles the ambiguity of the first).  Among
   the candidates within ``ambiguity_px`` (or 1.5x) of the best error -- the ones the image
   cannot tell apart -- the one that leaves the object resting on a face wins (an object axis
   closest to the base frame's vertical: objects stand or lie on the table, in the bin or in the
   box); without the camera's pose in the base frame, the lowest error wins.
3. **Refinement.**  Levenberg-Marquardt (``cv2.solvePnPRefineLM``) on every corner of every tag
   of the object, through the lens model, from that candidate.
4. **Resting prior** (``resting_sigma_deg``, default 2 deg; None: off).  A small tag seen
   face-on pins its tilt poorly: 0.1 px of corner error tilts a 40 px tag by 1-2 deg, and the
   tilt moves a tall object's centre by its half height times the angle (a 3 deg tilt of a
   0.2 m bottle: 5 mm).  An object found resting on a face (an axis within 10 deg of the
   vertical) is refined once more by least squares on the corners' re-projection residuals
   (sigma ``corner_sigma_px``) and the tilt of that axis from the vertical (sigma
   ``resting_sigma_deg``): the maximum a-posteriori pose under "objects stand or lie on a flat
   surface within a few degrees".  The image still wins where it is clear -- a big tag, or two
   tags -- and an object tilted past 10 deg (held, leaning) gets no prior.
5. **Support prior** (``supports``: the surfaces things stand on, first match wins -- the box
   floor over the box's inner rectangle, then the table everywhere -- and the object's size in the
   tag table).  Seen from above, one small tag fixes
   its depth by its apparent size only: 1 % of size is 1 cm at 1 m, the largest error left after
   the tilt prior.  A resting object whose bottom comes out within 2.5 cm of a support plane is
   refined with its bottom on that plane (sigma 2 mm) in the same least squares; one held in the
   air, or stacked, is farther from every plane and keeps the image's depth.

An object whose corners still re-project worse than ``max_error_px`` (rms) after refinement is
not reported (a tag read at the wrong place, or two objects' tags confused): counted in
:attr:`PoseStats.inconsistent`; nor is one whose image fits two poses when neither leaves it
resting on a face (a small tag on a tilted object): :attr:`PoseStats.ambiguous`.  A tag under ``min_tag_pixels`` (20) across -- a side seen edge-on --
is not used.
"""

import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import numpy as np

from ..geometry import matrix_to_pose, rotation_angle

__all__ = ["ObjectObservation", "PoseStats", "estimate_objects"]


@dataclass
class ObjectObservation:
    frame: str
    T_cam: np.ndarray                       # (4, 4) object -> camera optical frame
    tag_ids: Tuple[int, ...]
    error_px: float                          # rms re-projection error of its corners
    pixels: float                            # the smallest detected tag's shortest edge (px)
    ambiguous: bool                          # another candidate re-projected about as well
    T_base: Optional[np.ndarray] = None      # (4, 4) object -> base (with the camera's pose)

    @property
    def pose(self):
        """(7,) in the base frame if known, else in the camera frame."""
        return matrix_to_pose(self.T_base if self.T_base is not None else self.T_cam)


@dataclass
class PoseStats:
    unknown_ids: List[int] = field(default_factory=list)    # detected ids not in the table
    inconsistent: List[str] = field(default_factory=list)   # frames dropped for their error
    ambiguous: List[str] = field(default_factory=list)      # frames dropped: two poses fit, neither resting


def _rt_matrix(cv2, rvec, tvec):
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, dtype=float).reshape(3))[0]
    T[:3, 3] = np.asarray(tvec, dtype=float).reshape(3)
    return T


def _rms(cv2, obj, img, T, camera):
    rvec = cv2.Rodrigues(T[:3, :3])[0]
    proj = cv2.projectPoints(obj, rvec, T[:3, 3], camera.K, camera.D)[0].reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum((proj - img) ** 2, axis=1))))


def _resting(T_base):
    """How close one of the object's axes is to the vertical (1: resting on a face)."""
    return float(np.abs(T_base[2, :3]).max())


#: an object's axis within this of the vertical counts as resting (the prior applies)
RESTING_MAX_TILT_DEG = 10.0
_RESTING_MIN = math.cos(math.radians(RESTING_MAX_TILT_DEG))


def support_under(supports, xy):
    """The height of the first support (a height, or ``(height, polygon)`` with an (n, 2) convex
    polygon in the base xy plane) under point ``xy``; None if none is."""
    for sup in supports:
        if isinstance(sup, (int, float)):
            return float(sup)
        z, poly = sup
        P = np.asarray(poly, dtype=float)
        edges = np.roll(P, -1, axis=0) - P
        rel = np.asarray(xy, dtype=float) - P
        cross = edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0]
        if (cross >= 0).all() or (cross <= 0).all():
            return float(z)
    return None


def _resting_map(cv2, obj, img, T, camera, T_base_cam, sigma_px, sigma_deg, half_height=None, supports=(),
                 support_sigma=0.002, support_capture=0.025):
    """The pose maximising the corners' likelihood times the resting prior (from ``T``); with
    the object's half extent along its resting axis and support planes (base z), also a prior
    that its bottom lies on the nearest plane within ``support_capture``."""
    from scipy.optimize import least_squares

    T_b = T_base_cam @ T
    j = int(np.argmax(np.abs(T_b[2, :3])))
    Rbc, tbc = T_base_cam[:3, :3], T_base_cam[:3, 3]
    s_tilt = math.sin(math.radians(sigma_deg))
    plane = None
    if half_height is not None and supports:
        bottom = T_b[2, 3] - half_height[j]
        near = support_under(supports, T_b[:2, 3])
        if near is not None and abs(bottom - near) <= support_capture:
            plane, hz = float(near), float(half_height[j])

    def residuals(x):
        R = cv2.Rodrigues(x[:3])[0]
        proj = cv2.projectPoints(obj, x[:3], x[3:], camera.K, camera.D)[0].reshape(-1, 2)
        a = Rbc @ R[:, j]
        a = a if a[2] >= 0 else -a
        res = [((proj - img) / sigma_px).ravel(), a[:2] / s_tilt]
        if plane is not None:
            z = float(Rbc[2] @ x[3:] + tbc[2])
            res.append(np.array([(z - hz - plane) / support_sigma]))
        return np.concatenate(res)

    x0 = np.concatenate([cv2.Rodrigues(T[:3, :3])[0].ravel(), T[:3, 3]])
    sol = least_squares(residuals, x0, method="lm", x_scale=np.r_[np.full(3, 1e-2), np.full(3, 1e-3)])
    return _rt_matrix(cv2, sol.x[:3], sol.x[3:])


def estimate_objects(detections, camera, table, T_base_cam=None, ambiguity_px=0.5, max_error_px=3.0,
                     resting_sigma_deg=2.0, corner_sigma_px=0.3, min_tag_pixels=20.0, supports=()):
    """({frame: :class:`ObjectObservation`}, :class:`PoseStats`) of one image's ``detections``
    (:class:`~.detector.Detection` list) with ``camera`` (:class:`~.camera_model.CameraModel`)
    and ``table`` (:class:`~.tags.TagTable`); ``T_base_cam`` (4, 4) the optical frame in the
    base frame (adds ``T_base`` and the resting prior)."""
    import cv2

    stats = PoseStats()
    groups: Dict[str, list] = {}
    for d in detections:
        spec = table.get(d.tag_id)
        if spec is None:
            stats.unknown_ids.append(d.tag_id)
            continue
        groups.setdefault(spec.frame, []).append((spec, d))
    out = {}
    for frame, members in groups.items():
        # a tag seen edge-on (a side at a grazing angle: a few px across, its corners px off)
        # does not count: its pose is centimetres off
        members = [(s, d) for s, d in members if d.pixels >= min_tag_pixels]
        if not members:
            continue
        obj = np.vstack([s.corners() for s, _ in members])
        img = np.vstack([d.corners for _, d in members])
        cands = []
        for spec, d in members:
            try:
                n, rvecs, tvecs, _err = cv2.solvePnPGeneric(spec.square(), d.corners.reshape(-1, 1, 2), camera.K, camera.D,
                                                            flags=cv2.SOLVEPNP_IPPE_SQUARE)
            except cv2.error:
                continue
            T_obj_tag_inv = np.linalg.inv(spec.T)
            for r, t in zip(rvecs[:n], tvecs[:n]):
                T = _rt_matrix(cv2, r, t) @ T_obj_tag_inv
                if T[2, 3] <= 0:
                    continue
                cands.append((_rms(cv2, obj, img, T, camera), T))
        if not cands:
            stats.inconsistent.append(frame)
            continue
        best_err = min(e for e, _ in cands)
        close = [(e, T) for e, T in cands if e <= max(1.5 * best_err, best_err + ambiguity_px)]
        if T_base_cam is not None:
            err, T = max(close, key=lambda c: (_resting(T_base_cam @ c[1]), -c[0]))
        else:
            err, T = min(close, key=lambda c: c[0])
        ambiguous = any(rotation_angle(T[:3, :3], T2[:3, :3]) > math.radians(2.0) for _, T2 in close)
        rvec = cv2.Rodrigues(T[:3, :3])[0]
        tvec = T[:3, 3].reshape(3, 1).copy()
        rvec, tvec = cv2.solvePnPRefineLM(obj.reshape(-1, 1, 3), img.reshape(-1, 1, 2), camera.K, camera.D, rvec, tvec)
        T_ref = _rt_matrix(cv2, rvec, tvec)
        err_ref = _rms(cv2, obj, img, T_ref, camera)
        if err_ref <= err + 1e-9:
            T, err = T_ref, err_ref
        resting = T_base_cam is not None and _resting(T_base_cam @ T) >= _RESTING_MIN
        if resting and resting_sigma_deg is not None:
            T = _resting_map(cv2, obj, img, T, camera, T_base_cam, float(corner_sigma_px), float(resting_sigma_deg),
                             table.half_extent(frame), supports)
            err = _rms(cv2, obj, img, T, camera)
            resting = _resting(T_base_cam @ T) >= _RESTING_MIN
        if err > max_error_px or T[2, 3] <= 0:
            stats.inconsistent.append(frame)
            continue
        if ambiguous and not resting:
            # two poses fit the image and nothing settles which: no pose is better than a wrong one
            stats.ambiguous.append(frame)
            continue
        pixels = min(d.pixels for _, d in members)
        out[frame] = ObjectObservation(frame, T, tuple(sorted(d.tag_id for _, d in members)), err, pixels, ambiguous,
                                       None if T_base_cam is None else T_base_cam @ T)
    return out, stats

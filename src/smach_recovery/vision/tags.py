"""Which AprilTag is printed where: tag id -> the tf frame it is on and its pose in that frame.

A :class:`TagTable` is what a tag-detecting goal node needs to turn a tag's pose into the pose of
the object carrying it.  The mock world's table comes from its catalogue
(:meth:`TagTable.from_sim_config`: ``sim/mj_scene.py`` ``tag_layout``, the very cards the camera
renders); a real cell's is measured and written as YAML (:meth:`TagTable.from_dict`)::

    tags:
      - {id: 1, frame: object_tea_box, face: top, edge: 0.06, pose: [0, 0, 0.0355, 1, 0, 0, 0]}

``sizes`` (optional: ``{object_tea_box: [0.075, 0.062, 0.070]}``) are the objects' extents along
their frame's axes (the support prior of :mod:`.pose`).  ``edge`` is the black square's edge in m
(the AprilTag size convention); ``pose`` [x y z qw qx qy qz] is the tag frame (origin at the printed face's centre, z out of the face, x right and y up of
the upright tag) in the object's frame.
"""

from dataclasses import dataclass
from typing import Dict, Tuple

import numpy as np

from ..errors import ConfigError
from ..geometry import pose_to_matrix

__all__ = ["TagSpec", "TagTable", "support_planes"]


@dataclass(frozen=True)
class TagSpec:
    tag_id: int
    frame: str                        # tf child frame of the thing carrying the tag
    face: str
    edge: float                       # m, black square
    pose: Tuple[float, ...]           # (7,) tag frame in the object frame

    @property
    def T(self):
        """(4, 4) tag frame -> object frame."""
        return pose_to_matrix(np.asarray(self.pose, dtype=float))

    def square(self):
        """(4, 3) the black square's corners in the tag frame (top-left, top-right, bottom-right,
        bottom-left of the upright tag: ``cv2.SOLVEPNP_IPPE_SQUARE`` order)."""
        h = self.edge / 2.0
        return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])

    def corners(self):
        """(4, 3) the black square's corners in the object frame (:meth:`square` order)."""
        T = self.T
        return self.square() @ T[:3, :3].T + T[:3, 3]


class TagTable:
    """Tag id -> :class:`TagSpec`; every id once, every edge > 0."""

    def __init__(self, specs, sizes=None):
        self.sizes = {str(k): tuple(float(v) for v in val) for k, val in (sizes or {}).items()}
        for k, v in self.sizes.items():
            if len(v) != 3 or not all(x > 0 for x in v):
                raise ConfigError(f"tag table: size of {k} must be 3 extents > 0 m, got {list(v)}")
        self._by_id: Dict[int, TagSpec] = {}
        for s in specs:
            if not isinstance(s, TagSpec):
                raise ConfigError(f"TagTable: expected TagSpec entries, got {type(s).__name__}")
            if s.tag_id in self._by_id:
                raise ConfigError(f"tag table: tag id {s.tag_id} is on both {self._by_id[s.tag_id].frame} "
                                  f"({self._by_id[s.tag_id].face}) and {s.frame} ({s.face})")
            if not (s.edge > 0 and np.isfinite(s.edge)):
                raise ConfigError(f"tag table: tag {s.tag_id} has edge {s.edge!r}; expected > 0 m")
            self._by_id[s.tag_id] = s
        if not self._by_id:
            raise ConfigError("tag table: no tags")

    @classmethod
    def from_sim_config(cls, cfg, object_prefix="object_", box_frame="packaging_box"):
        """The mock world's tags (its catalogue and the box markers)."""
        from ..sim.mj_scene import BOX_MARKER_OBJECT, tag_layout

        specs = []
        for t in tag_layout(cfg):
            frame = box_frame if t.object == BOX_MARKER_OBJECT else object_prefix + t.object
            specs.append(TagSpec(int(t.tag_id), frame, t.face, float(t.edge), tuple(t.pos) + tuple(t.quat)))
        return cls(specs, sizes={object_prefix + o.name: tuple(o.size) for o in cfg.objects})

    @classmethod
    def from_dict(cls, data, source="tag table"):
        if not isinstance(data, dict) or not isinstance(data.get("tags"), list):
            raise ConfigError(f"{source}: expected a mapping with a 'tags' list, got {type(data).__name__}")
        specs = []
        for i, t in enumerate(data["tags"]):
            where = f"{source}: tags[{i}]"
            if not isinstance(t, dict):
                raise ConfigError(f"{where}: expected a mapping, got {t!r}")
            missing = [k for k in ("id", "frame", "edge", "pose") if k not in t]
            if missing:
                raise ConfigError(f"{where}: missing {missing}")
            try:
                tid, edge = int(t["id"]), float(t["edge"])
                pose = tuple(float(v) for v in t["pose"])
            except (TypeError, ValueError) as exc:
                raise ConfigError(f"{where}: {exc}") from None
            if len(pose) != 7 or not np.isfinite(pose).all() or np.linalg.norm(pose[3:]) < 1e-6:
                raise ConfigError(f"{where}: pose must be [x y z qw qx qy qz] with a non-zero quaternion, got {list(pose)}")
            q = np.array(pose[3:]) / np.linalg.norm(pose[3:])
            if not isinstance(t["frame"], str) or not t["frame"]:
                raise ConfigError(f"{where}: frame must be a tf frame name, got {t['frame']!r}")
            specs.append(TagSpec(tid, t["frame"], str(t.get("face", "")), edge, pose[:3] + tuple(float(v) for v in q)))
        sizes = data.get("sizes") or {}
        if not isinstance(sizes, dict):
            raise ConfigError(f"{source}: sizes must map a frame to its [x y z] extents (m), got {sizes!r}")
        try:
            return cls(specs, sizes={k: [float(x) for x in v] for k, v in sizes.items()})
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{source}: sizes: {exc}") from None

    def to_dict(self):
        return {"tags": [{"id": s.tag_id, "frame": s.frame, "face": s.face, "edge": s.edge,
                          "pose": [round(float(v), 9) for v in s.pose]} for s in self],
                "sizes": {k: list(v) for k, v in sorted(self.sizes.items())}}

    def half_extent(self, frame):
        """(3,) half the object's extents along its axes (None if its size is not known)."""
        size = self.sizes.get(frame)
        return None if size is None else np.asarray(size, dtype=float) / 2.0

    def get(self, tag_id):
        return self._by_id.get(int(tag_id))

    def __contains__(self, tag_id):
        return int(tag_id) in self._by_id

    def __iter__(self):
        return iter(sorted(self._by_id.values(), key=lambda s: s.tag_id))

    def __len__(self):
        return len(self._by_id)

    def frames(self):
        return sorted({s.frame for s in self._by_id.values()})

    def tags_of(self, frame):
        return [s for s in self if s.frame == frame]


def support_planes(cfg):
    """The mock cell's support surfaces for the pose prior: the box floor over its inner
    rectangle (base xy), then the table."""
    import math as _m

    box = cfg.world.box
    bx, by = (float(v) for v in box.position)
    c, s = _m.cos(float(box.yaw)), _m.sin(float(box.yaw))
    hx, hy = (float(v) / 2 for v in box.inner_size)
    poly = [(bx + c * x - s * y, by + s * x + c * y) for x, y in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))]
    tz = float(cfg.world.table_z)
    return ((tz + float(box.floor_thickness), poly), tz)

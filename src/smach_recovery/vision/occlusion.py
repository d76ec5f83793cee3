"""Whether the robot's own arm hides a place from the camera.

The gripper and the wrist above it are taken as one box in the tool frame (the ``right_gripper``
frame: z out of the fingers; the box reaches ``up`` = 0.25 m back along -z -- the Robotiq gripper,
the FT sensor and the wrist --, ``down`` = 0.03 m past the fingertips, ``half_width`` = 0.06 m
either side).  Near the camera a box projects large: one twice as wide reaching 0.4 m up covered
37-69 % of the image and held objects that were gone (``vision_rescan.test``); this one covers
9-15 %, about the rendered hand's footprint with a margin.  A point is
hidden when its image position falls inside the convex hull of the box's projected corners,
grown by ``margin_px``, and the box is nearer the camera than the point.  The tracker uses it
to tell "hidden by the arm, still where it was" from "not seen where it should be".
"""

import numpy as np

from ..geometry import pose_to_matrix

__all__ = ["ArmOccluder"]


class ArmOccluder:
    def __init__(self, camera, half_width=0.06, up=0.25, down=0.03, margin_px=12.0):
        self.camera = camera
        h = float(half_width)
        self._corners = np.array([[sx * h, sy * h, z, 1.0] for sx in (-1, 1) for sy in (-1, 1)
                                  for z in (-float(up), float(down))])
        self.margin_px = float(margin_px)

    def hull(self, gripper_pose, T_base_cam):
        """(n, 2) image polygon of the arm box and its nearest depth (m), or (None, inf) if it is
        behind the camera."""
        import cv2

        T_cam_base = np.linalg.inv(T_base_cam)
        P = (T_cam_base @ pose_to_matrix(np.asarray(gripper_pose, dtype=float)) @ self._corners.T).T[:, :3]
        if (P[:, 2] <= 0.02).any():
            return None, float("inf")
        uv = cv2.projectPoints(P, np.zeros(3), np.zeros(3), self.camera.K, self.camera.D)[0].reshape(-1, 2)
        return cv2.convexHull(uv.astype(np.float32)).reshape(-1, 2), float(P[:, 2].min())

    def hides(self, point_base, gripper_pose, T_base_cam):
        """True if the arm at ``gripper_pose`` (7,) hides base-frame point ``point_base`` (3,)."""
        import cv2

        hull, near = self.hull(gripper_pose, T_base_cam)
        if hull is None:
            return False
        T_cam_base = np.linalg.inv(T_base_cam)
        p = T_cam_base[:3, :3] @ np.asarray(point_base, dtype=float) + T_cam_base[:3, 3]
        if p[2] <= near:
            return False
        uv = cv2.projectPoints(p.reshape(1, 3), np.zeros(3), np.zeros(3), self.camera.K, self.camera.D)[0].reshape(2)
        d = cv2.pointPolygonTest(hull.reshape(-1, 1, 2), (float(uv[0]), float(uv[1])), True)
        return d >= -self.margin_px

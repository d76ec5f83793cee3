"""AprilTag detection on a grey image: Debian's ``python3-apriltag`` (the AprilTag 3 C library).

:class:`TagDetector` returns each decoded tag's corners in the OpenCV pixel convention (pixel
centres at integers -- the C library puts them at +0.5) in the order of the tag frame's corners
(:meth:`~.tags.TagSpec.corners`: top-left, top-right, bottom-right, bottom-left), with its
Hamming distance (bits corrected) and decision margin.  A decode with more corrected bits than
``max_hamming`` or a margin under ``min_margin`` is dropped: a weak decode is how a false id gets
in, and an object's pose from a wrong tag is worse than no pose.

**Quiet-zone check** (``check_border``).  A tag partly covered by something in front of it can
still decode -- the bits that matter are readable -- with a corner of its quad slid along the
occluder's edge, and a single tag's four corners always fit *some* pose: the pose is then tens
of degrees off with a small re-projection error.  So each decode is warped back to the tag's
10 x 10 cell grid and the printed tag's frame is checked: the one-cell white border around the
black square (outside the quad the detector decodes) must be as bright as the tag's own white
bits (within ``border_tolerance`` of the black-to-white contrast), the black border as dark as
its black bits.  A covered or cropped tag fails and is dropped (counted in
:attr:`TagDetector.rejected_border`).
"""

from dataclasses import dataclass

import numpy as np

from .camera_model import VisionInputError

__all__ = ["Detection", "TagDetector", "APRILTAG_PIXEL_OFFSET"]

#: the C library's pixel centres are at +0.5 (pixel i spans [i, i + 1]), OpenCV's at integers
APRILTAG_PIXEL_OFFSET = 0.5

#: cells across a printed tag36h11 (white border, black border, 6 x 6 bits)
_CELLS = 10
#: the white border's cells, the black border's cells, the cell-grid centres (in cell units)
_WHITE_RING = np.zeros((_CELLS, _CELLS), bool)
_WHITE_RING[0, :] = _WHITE_RING[-1, :] = _WHITE_RING[:, 0] = _WHITE_RING[:, -1] = True
_BLACK_RING = np.zeros((_CELLS, _CELLS), bool)
_BLACK_RING[1, 1:-1] = _BLACK_RING[-2, 1:-1] = _BLACK_RING[1:-1, 1] = _BLACK_RING[1:-1, -2] = True
_CENTRES = np.stack(np.meshgrid(np.arange(_CELLS), np.arange(_CELLS)), axis=-1).reshape(1, -1, 2) + 0.5


@dataclass(frozen=True)
class Detection:
    tag_id: int
    corners: np.ndarray          # (4, 2) px, OpenCV convention, tag-frame corner order
    hamming: int
    margin: float

    @property
    def center(self):
        return self.corners.mean(axis=0)

    @property
    def pixels(self):
        """The shortest edge (px)."""
        return float(np.linalg.norm(np.roll(self.corners, -1, axis=0) - self.corners, axis=1).min())


class TagDetector:
    """Parameters: ``family`` (tag36h11), ``threads``, ``decimate`` (quad detection on a 1/d
    image: faster, less precise), ``blur`` (sigma px), ``max_hamming`` (bits corrected, kept),
    ``min_margin`` (decision margin, kept)."""

    def __init__(self, family="tag36h11", threads=1, decimate=1.0, blur=0.0, max_hamming=1, min_margin=30.0,
                 check_border=True, border_tolerance=0.25):
        from apriltag import apriltag            # Debian python3-apriltag

        self.family = family
        self.check_border = bool(check_border)
        self.border_tolerance = float(border_tolerance)
        self.rejected_border = 0
        self.max_hamming = int(max_hamming)
        self.min_margin = float(min_margin)
        self._det = apriltag(family, threads=int(threads), maxhamming=max(self.max_hamming, 0),
                             decimate=float(decimate), blur=float(blur), refine_edges=True)
        self.rejected_weak = 0

    def detect(self, gray):
        """:class:`Detection` list of a (H, W) uint8 image (one per id: a duplicated id -- two
        prints of one tag in view -- keeps the decode with the larger margin)."""
        if not isinstance(gray, np.ndarray) or gray.dtype != np.uint8 or gray.ndim != 2:
            raise VisionInputError("image", f"the detector needs a (H, W) uint8 grey image, got "
                                   f"{getattr(gray, 'dtype', type(gray).__name__)} {getattr(gray, 'shape', '')}")
        if min(gray.shape) < 16:
            raise VisionInputError("size", f"image {gray.shape[1]}x{gray.shape[0]} is too small for tag detection")
        best = {}
        for d in self._det.detect(np.ascontiguousarray(gray)):
            if int(d["hamming"]) > self.max_hamming or float(d["margin"]) < self.min_margin:
                self.rejected_weak += 1
                continue
            corners = np.asarray(d["lb-rb-rt-lt"], dtype=float)[[3, 2, 1, 0]] - APRILTAG_PIXEL_OFFSET
            det = Detection(int(d["id"]), corners, int(d["hamming"]), float(d["margin"]))
            if self.check_border and not self._frame_intact(gray, corners):
                self.rejected_border += 1
                continue
            if det.tag_id not in best or det.margin > best[det.tag_id].margin:
                best[det.tag_id] = det
        return [best[k] for k in sorted(best)]

    def _frame_intact(self, gray, corners, cell=6):
        """The printed frame of a decoded tag: white border bright, black border dark (cell centres)."""
        import cv2

        n = _CELLS
        dst = np.array([[1, 1], [9, 1], [9, 9], [1, 9]], dtype=np.float32) * cell
        M = cv2.getPerspectiveTransform(corners.astype(np.float32), dst)
        h, w = gray.shape
        warped = cv2.warpPerspective(gray, M, (n * cell, n * cell), flags=cv2.INTER_LINEAR)
        c0, c1 = cell // 4, cell - cell // 4
        cells = warped.reshape(n, cell, n, cell)[:, c0:c1, :, c0:c1].mean(axis=(1, 3))
        # which cells lie inside the image (a tag at the image's edge has part of its white
        # border outside: those cannot be checked, and nothing there covers the tag)
        px = cv2.perspectiveTransform((_CENTRES * cell).astype(np.float32), np.linalg.inv(M))[0]
        inside = ((px[:, 0] >= 1) & (px[:, 0] <= w - 2) & (px[:, 1] >= 1) & (px[:, 1] <= h - 2)).reshape(n, n)
        white_cells = cells[_WHITE_RING & inside]
        black_cells = cells[_BLACK_RING]
        inner = cells[2:8, 2:8].ravel()
        black = float(np.median(black_cells))
        white = float(np.percentile(inner, 90))
        contrast = white - black
        if contrast <= 20 or white_cells.size < 2 * n:
            return False
        tol = self.border_tolerance * contrast
        return bool(white_cells.min() >= white - tol and black_cells.max() <= black + 2 * tol)

"""A camera's intrinsics (``sensor_msgs/CameraInfo``) and an image's pixels, both checked.

:class:`CameraModel` keeps what pose estimation needs -- K, the distortion coefficients, the image
size and the optical frame's name -- from the CameraInfo fields (a dict with the message's field
names, or the message itself).  :func:`image_to_gray` turns a ``sensor_msgs/Image``'s raw bytes
into the grey image the tag detector reads.  Bad input raises :class:`VisionInputError` whose
``reason`` is a short key (for a node's per-reason counters) and whose message says what was
wrong and what was expected.
"""

import numpy as np

from ..errors import DataError

__all__ = ["CameraModel", "VisionInputError", "image_to_gray", "ENCODINGS"]

#: ``sensor_msgs/Image`` encodings read: their channels
ENCODINGS = {"mono8": 1, "rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4}
#: distortion model -> the coefficient counts taken (0: an undistorted camera)
_DISTORTION = {"plumb_bob": (0, 4, 5), "rational_polynomial": (0, 8), "": (0,), "none": (0,)}


class VisionInputError(DataError):
    """A malformed image or camera model; ``reason`` is a short key for counters."""

    def __init__(self, reason, message):
        super().__init__(message)
        self.reason = reason


class CameraModel:
    """Pinhole intrinsics with lens distortion.

    Parameters
    ----------
    K : (3, 3) array-like   camera matrix (fx, fy > 0; the principal point inside the image)
    D : sequence            distortion coefficients of ``distortion_model`` (OpenCV order)
    width, height : int     image size (px)
    frame_id : str          the optical frame (tf)
    """

    def __init__(self, K, D, width, height, frame_id="", distortion_model="plumb_bob"):
        K = np.asarray(K, dtype=float)
        if K.size != 9:
            raise VisionInputError("bad_camera_info", f"CameraInfo K must have 9 values, got {K.size}")
        K = K.reshape(3, 3)
        if not np.isfinite(K).all():
            raise VisionInputError("bad_camera_info", f"CameraInfo K has non-finite values: {K.ravel().tolist()}")
        fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
        if not (fx > 0 and fy > 0):
            raise VisionInputError("bad_camera_info", f"CameraInfo K has a focal length <= 0 (fx {fx:g}, fy {fy:g}): "
                                   "the camera is not calibrated")
        width, height = int(width), int(height)
        if width <= 0 or height <= 0:
            raise VisionInputError("bad_camera_info", f"CameraInfo size {width}x{height} is not a real image size")
        if not (0 <= cx <= width and 0 <= cy <= height):
            raise VisionInputError("bad_camera_info", f"CameraInfo principal point ({cx:g}, {cy:g}) lies outside "
                                   f"the {width}x{height} image")
        model = str(distortion_model or "")
        D = np.asarray(D if D is not None else [], dtype=float).ravel()
        if not np.isfinite(D).all():
            raise VisionInputError("bad_camera_info", f"CameraInfo D has non-finite values: {D.tolist()}")
        if model not in _DISTORTION:
            raise VisionInputError("bad_camera_info", f"CameraInfo distortion_model '{model}' is not one of "
                                   f"{sorted(m for m in _DISTORTION if m)}")
        if len(D) not in _DISTORTION[model]:
            raise VisionInputError("bad_camera_info", f"CameraInfo D has {len(D)} values; '{model}' needs "
                                   f"{_DISTORTION[model][-1]}")
        self.K, self.D = K, D
        self.width, self.height = width, height
        self.frame_id = str(frame_id)
        self.distortion_model = model

    @classmethod
    def from_camera_info(cls, info):
        """From a ``sensor_msgs/CameraInfo`` message or a dict with its field names."""
        get = (lambda k, d=None: info.get(k, d)) if isinstance(info, dict) else (lambda k, d=None: getattr(info, k, d))
        header = get("header")
        frame = ""
        if isinstance(header, dict):
            frame = header.get("frame_id", "")
        elif header is not None:
            frame = getattr(header, "frame_id", "")
        K = get("K", get("k"))
        if K is None:
            raise VisionInputError("bad_camera_info", "CameraInfo has no K")
        return cls(K, get("D", get("d", ())), get("width", 0), get("height", 0), frame,
                   get("distortion_model", "plumb_bob"))

    def same_as(self, other):
        return (isinstance(other, CameraModel) and self.width == other.width and self.height == other.height
                and np.array_equal(self.K, other.K) and np.array_equal(self.D, other.D))

    def __repr__(self):
        return (f"CameraModel({self.width}x{self.height}, fx={self.K[0, 0]:.1f}, fy={self.K[1, 1]:.1f}, "
                f"{self.distortion_model}, frame '{self.frame_id}')")


def image_to_gray(data, encoding, width, height, step=None, camera=None):
    """(height, width) uint8 grey image from a ``sensor_msgs/Image``'s fields.

    ``data`` bytes (or a uint8 array); ``step`` the row length in bytes (default the packed
    size); ``camera`` (a :class:`CameraModel`) if given must have the same size.  Raises
    :class:`VisionInputError` (reason ``encoding``, ``size``, ``short_data``)."""
    enc = str(encoding).lower()
    if enc not in ENCODINGS:
        raise VisionInputError("encoding", f"image encoding '{encoding}' is not read; expected one of "
                               f"{sorted(ENCODINGS)}")
    width, height = int(width), int(height)
    if width <= 0 or height <= 0:
        raise VisionInputError("size", f"image size {width}x{height} is empty")
    if camera is not None and (width, height) != (camera.width, camera.height):
        raise VisionInputError("size", f"image is {width}x{height} but the CameraInfo is for "
                               f"{camera.width}x{camera.height}")
    ch = ENCODINGS[enc]
    step = width * ch if step is None or int(step) == 0 else int(step)
    if step < width * ch:
        raise VisionInputError("size", f"image step {step} B is shorter than a row of {width} {enc} pixels "
                               f"({width * ch} B)")
    buf = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data.reshape(-1)
    if buf.dtype != np.uint8:
        raise VisionInputError("encoding", f"image data must be bytes (uint8), got {buf.dtype}")
    if buf.size < step * height:
        raise VisionInputError("short_data", f"image data has {buf.size} B; {height} rows of {step} B need "
                               f"{step * height}")
    img = buf[:step * height].reshape(height, step)[:, :width * ch].reshape(height, width, ch)
    if ch == 1:
        return np.ascontiguousarray(img[:, :, 0])
    import cv2
    code = {"rgb8": cv2.COLOR_RGB2GRAY, "bgr8": cv2.COLOR_BGR2GRAY, "rgba8": cv2.COLOR_RGBA2GRAY,
            "bgra8": cv2.COLOR_BGRA2GRAY}[enc]
    return cv2.cvtColor(np.ascontiguousarray(img), code)


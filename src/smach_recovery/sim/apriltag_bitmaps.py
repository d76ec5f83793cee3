"""The real AprilTag 36h11 bitmaps, from the AprilTag C library (``libapriltag.so.3``) via ctypes.

The mock world prints these on its objects (:mod:`.mj_scene`, :mod:`.mj_camera`), so a detector
run on the rendered hand-camera image decodes the very codes a printed tag carries -- not a
look-alike pattern.  The library renders a tag as its family's ``total_width`` square (10 x 10
for 36h11): the 6 x 6 data bits inside a one-cell black border, inside a one-cell white border
(the quiet zone a detector needs to find the black square).  The AprilTag convention for a
tag's *size* is the edge of the black square, i.e. ``width_at_border`` (8) cells of the 10.

Why the library and not a copy of the code table: the table is 587 64-bit codes plus the bit
layout; taking both from the same library the detector uses cannot go stale or be mistyped.

The library comes with Debian's ``libapriltag3`` (the detector's Python binding is
``python3-apriltag``).  ``image_u8_destroy`` lives in ``libapriltag-utils.so.3`` on Debian
(split package), in ``libapriltag.so.3`` in upstream builds; both are tried, and as a last
resort the image is released with libc ``free`` (what ``image_u8_destroy`` does).
"""

import ctypes
import ctypes.util
import threading

import numpy as np

__all__ = ["tag_bitmap", "family_info", "AprilTagLibraryError", "FAMILY", "TOTAL_WIDTH", "BORDER_WIDTH",
           "N_CODES"]

FAMILY = "tag36h11"
#: cells across a whole tag image (incl. the white border), across its black square, and codes
TOTAL_WIDTH, BORDER_WIDTH, N_CODES = 10, 8, 587

_LIBRARIES = ("libapriltag.so.3", "libapriltag.so")
_UTILS = ("libapriltag-utils.so.3", "libapriltag-utils.so")


class AprilTagLibraryError(RuntimeError):
    """The AprilTag C library is missing or does not have what this module needs."""


class _Image(ctypes.Structure):                       # image_u8_t (common/image_types.h)
    _fields_ = [("width", ctypes.c_int32), ("height", ctypes.c_int32), ("stride", ctypes.c_int32),
                ("buf", ctypes.POINTER(ctypes.c_uint8))]


class _Family(ctypes.Structure):                      # the head of apriltag_family_t (apriltag.h)
    _fields_ = [("ncodes", ctypes.c_uint32), ("codes", ctypes.POINTER(ctypes.c_uint64)),
                ("width_at_border", ctypes.c_int), ("total_width", ctypes.c_int),
                ("reversed_border", ctypes.c_bool), ("nbits", ctypes.c_uint32)]


_lock = threading.Lock()
_state = {}                                            # 'lib', 'family', 'destroy', 'info'
_cache = {}                                            # id -> read-only (10, 10) uint8


def _load(names):
    errors = []
    for name in names:
        try:
            return ctypes.CDLL(name)
        except OSError as e:
            errors.append(f"{name}: {e}")
    return errors


def _library():
    """(lib, family pointer, destroy function, info dict), loaded once (caller holds ``_lock``)."""
    if "lib" in _state:
        return _state["lib"], _state["family"], _state["destroy"], _state["info"]
    lib = _load(_LIBRARIES)
    if isinstance(lib, list):
        raise AprilTagLibraryError(
            "the AprilTag C library is not installed (needed for the tag36h11 bitmaps of the mock "
            "hand camera; Debian/Ubuntu: apt-get install libapriltag3): " + "; ".join(lib))
    for sym in ("tag36h11_create", "tag36h11_destroy", "apriltag_to_image"):
        if not hasattr(lib, sym):
            raise AprilTagLibraryError(f"{lib._name} has no {sym}: not the AprilTag 3 library")
    lib.tag36h11_create.restype = ctypes.POINTER(_Family)
    lib.tag36h11_create.argtypes = []
    lib.apriltag_to_image.restype = ctypes.POINTER(_Image)
    lib.apriltag_to_image.argtypes = [ctypes.POINTER(_Family), ctypes.c_int]
    destroy = None
    for candidate in (lib, *[x for x in (_load((n,)) for n in _UTILS) if not isinstance(x, list)]):
        if hasattr(candidate, "image_u8_destroy"):
            destroy = candidate.image_u8_destroy
            destroy.argtypes = [ctypes.POINTER(_Image)]
            destroy.restype = None
            break
    if destroy is None:                                # what image_u8_destroy does
        libc = ctypes.CDLL(ctypes.util.find_library("c"))
        libc.free.argtypes = [ctypes.c_void_p]

        def destroy(im):
            libc.free(ctypes.cast(im.contents.buf, ctypes.c_void_p))
            libc.free(ctypes.cast(im, ctypes.c_void_p))
    fam = lib.tag36h11_create()
    if not fam:
        raise AprilTagLibraryError(f"{lib._name}: tag36h11_create returned NULL")
    f = fam.contents
    info = {"ncodes": int(f.ncodes), "total_width": int(f.total_width),
            "width_at_border": int(f.width_at_border), "nbits": int(f.nbits)}
    expected = {"ncodes": N_CODES, "total_width": TOTAL_WIDTH, "width_at_border": BORDER_WIDTH, "nbits": 36}
    if info != expected:
        raise AprilTagLibraryError(f"{lib._name}: tag36h11 family reports {info}, expected {expected} "
                                   "(an incompatible library version?)")
    # the family lives as long as the process (tag36h11_destroy only frees it; nothing to flush)
    _state.update(lib=lib, family=fam, destroy=destroy, info=info)
    return lib, fam, destroy, info


def family_info():
    """The library's tag36h11 numbers: ``{'ncodes', 'total_width', 'width_at_border', 'nbits'}``."""
    with _lock:
        return dict(_library()[3])


def tag_bitmap(tag_id):
    """The tag36h11 tag ``tag_id`` (0..586) as a read-only (10, 10) uint8 array, 0 black, 255
    white, row 0 at the top of the upright tag, the white border included (its black square
    is cells 1..8).  Cached per id.

    Raises :class:`ValueError` for an id outside the family and :class:`AprilTagLibraryError`
    when the C library is missing."""
    if isinstance(tag_id, bool) or not isinstance(tag_id, (int, np.integer)):
        raise ValueError(f"tag36h11 id must be an integer 0..{N_CODES - 1}, got {tag_id!r}")
    tag_id = int(tag_id)
    if not 0 <= tag_id < N_CODES:
        raise ValueError(f"tag36h11 has ids 0..{N_CODES - 1}, got {tag_id}")
    out = _cache.get(tag_id)
    if out is not None:
        return out
    with _lock:
        lib, fam, destroy, _info = _library()
        im = lib.apriltag_to_image(fam, tag_id)
        if not im:
            raise AprilTagLibraryError(f"apriltag_to_image(tag36h11, {tag_id}) returned NULL")
        try:
            c = im.contents
            if (c.width, c.height) != (TOTAL_WIDTH, TOTAL_WIDTH) or c.stride < c.width:
                raise AprilTagLibraryError(f"apriltag_to_image(tag36h11, {tag_id}) gave a {c.width}x{c.height} "
                                           f"image (stride {c.stride}), expected {TOTAL_WIDTH}x{TOTAL_WIDTH}")
            rows = np.ctypeslib.as_array(c.buf, shape=(c.height, c.stride))
            out = np.ascontiguousarray(rows[:, :c.width], dtype=np.uint8)     # a copy: the C image is freed
        finally:
            destroy(im)
    out.setflags(write=False)
    _cache[tag_id] = out
    return out

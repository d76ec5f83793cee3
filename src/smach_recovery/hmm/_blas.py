"""Run the small-matrix numerics with one BLAS thread.

The models work on K x D x D arrays (D ~ 17): OpenBLAS threads give no speed
there, and on a loaded machine their busy-waiting makes ``solve``/``inv``
10-100x slower.  :func:`single_threaded_blas` sets the thread count of an
OpenBLAS already loaded into the process to 1 for the duration of a block and
restores it afterwards (a no-op if no OpenBLAS is loaded), like threadpoolctl.
"""

import contextlib
import ctypes

__all__ = ["single_threaded_blas"]

_LIB = None
_SEARCHED = False


def _openblas():
    global _LIB, _SEARCHED
    if _SEARCHED:
        return _LIB
    _SEARCHED = True
    try:
        with open("/proc/self/maps", "r") as fh:
            paths = {line.split()[-1] for line in fh if "blas" in line.lower() and "/" in line}
    except OSError:
        return None
    for path in sorted(paths, key=lambda p: ("openblas" not in p, p)):
        try:
            lib = ctypes.CDLL(path)
            get, set_ = lib.openblas_get_num_threads, lib.openblas_set_num_threads
        except (OSError, AttributeError):
            continue
        get.restype = ctypes.c_int
        set_.argtypes = [ctypes.c_int]
        _LIB = lib
        break
    return _LIB


@contextlib.contextmanager
def single_threaded_blas():
    """Context manager: one OpenBLAS thread inside the block."""
    lib = _openblas()
    if lib is None:
        yield
        return
    n = lib.openblas_get_num_threads()
    lib.openblas_set_num_threads(1)
    try:
        yield
    finally:
        lib.openblas_set_num_threads(n)

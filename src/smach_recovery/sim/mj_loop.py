"""The physics-step loop of :class:`~.mj_engine.MjEngine` in C (optional, same numbers).

A control period is ``K`` MuJoCo steps; before each one the loop writes the interpolated
actuator set-points (and, when they are on, the arm's vibration forces and per-body external
wrenches) into ``mjData`` and after it copies the step's sensor row out.  In Python that is four
numpy calls around every ``mj_step`` -- at a 2 ms step about a fifth of the physics' own time.
:func:`load` compiles the same loop (:data:`C_SOURCE`, below) against the MuJoCo library the
``mujoco`` package ships (its headers and ``libmujoco.so``) with the system C compiler, once per
source and MuJoCo version, into a per-user cache (``$XDG_CACHE_HOME/smach_recovery`` or
``~/.cache/smach_recovery``; written to a temporary name and renamed into place, so concurrent
first uses never see a partial file), and calls it through ``ctypes`` on the pointers of the
Python objects (``MjModel._address``).

The arithmetic is the Python loop's, operation for operation (``c_from + (j / K) (c_to -
c_from)``, compiled with ``-ffp-contract=off`` so no multiply-add is fused): the sensor rows are
bit-identical (``test/unit/sim/test_mj_loop.py``).  Without a compiler, headers or a writable
cache the engine keeps the Python loop (``SMACH_RECOVERY_NO_C=1`` forces it); :func:`load`
returns None and :func:`status` says why.
"""

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile

__all__ = ["C_SOURCE", "load", "status"]

C_SOURCE = r"""
#include <string.h>
#include <mujoco/mujoco.h>

/* n steps of a control period of K steps, from its step k0.  ctrl ramps from c_from to c_to
   (nu each); qfrc: NULL or (n, na) generalised forces written at dof a0; xfrc: NULL or
   (nb, n, 6) wrenches on the bodies xbody[nb]; rows: (n, nsensordata) out. */
int smr_step_period(const mjModel* m, mjData* d, int n, int k0, int K,
                    const double* c_from, const double* c_to,
                    const double* qfrc, int a0, int na,
                    const int* xbody, int nb, const double* xfrc,
                    double* rows) {
  const int nu = m->nu, ns = m->nsensordata;
  for (int k = 0; k < n; k++) {
    const double f = (double)(k0 + k + 1) / (double)K;
    for (int i = 0; i < nu; i++) {
      const double step = c_to[i] - c_from[i];
      const double ramp = f * step;
      d->ctrl[i] = c_from[i] + ramp;
    }
    if (qfrc) memcpy(d->qfrc_applied + a0, qfrc + (size_t)k * na, sizeof(double) * na);
    for (int b = 0; b < nb; b++)
      memcpy(d->xfrc_applied + 6 * (size_t)xbody[b], xfrc + ((size_t)b * n + k) * 6, sizeof(double) * 6);
    mj_step(m, d);
    memcpy(rows + (size_t)k * ns, d->sensordata, sizeof(double) * ns);
  }
  return 0;
}
"""

_STATE = {"fn": None, "tried": False, "why": "not loaded yet"}


def status():
    """Why the C loop is or is not in use (a sentence)."""
    return _STATE["why"]


def _cache_dir():
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "smach_recovery")


_CFLAGS = ("-O2", "-ffp-contract=off", "-shared", "-fPIC")


def _library_path(mujoco_dir, version):
    # the source, the flags and the MuJoCo install it links to (its path is the library's rpath)
    digest = hashlib.sha256("\0".join((C_SOURCE, version, mujoco_dir) + _CFLAGS).encode()).hexdigest()[:16]
    return os.path.join(_cache_dir(), f"mj_loop-{version}-{digest}.so")


def _build(target, mujoco_dir, libname):
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise OSError("no C compiler (cc / gcc) on PATH")
    os.makedirs(os.path.dirname(target), exist_ok=True)
    with tempfile.TemporaryDirectory(dir=os.path.dirname(target)) as tmp:
        src = os.path.join(tmp, "mj_loop.c")
        with open(src, "w") as f:
            f.write(C_SOURCE)
        out = os.path.join(tmp, "mj_loop.so")
        cmd = [cc, *_CFLAGS, "-I", os.path.join(mujoco_dir, "include"),
               src, "-o", out, "-L", mujoco_dir, f"-l:{libname}", f"-Wl,-rpath,{mujoco_dir}"]
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        if res.returncode != 0:
            raise OSError(f"compiling the C step loop failed: {res.stderr.strip()[:500]}")
        os.replace(out, target)                  # atomic: others see no file or the whole one


def load():
    """The compiled step function, or None (the Python loop is used; :func:`status` says why)."""
    if _STATE["tried"]:
        return _STATE["fn"]
    _STATE["tried"] = True
    if os.environ.get("SMACH_RECOVERY_NO_C"):
        _STATE["why"] = "Python step loop (SMACH_RECOVERY_NO_C is set)"
        return None
    try:
        import mujoco
        mujoco_dir = os.path.dirname(mujoco.__file__)
        version = mujoco.__version__
        libs = [f for f in os.listdir(mujoco_dir) if f.startswith("libmujoco.so")]
        if not libs or not os.path.isfile(os.path.join(mujoco_dir, "include", "mujoco", "mujoco.h")):
            raise OSError(f"the mujoco package in {mujoco_dir} has no libmujoco.so or headers")
        target = _library_path(mujoco_dir, version)
        if not os.path.isfile(target):
            _build(target, mujoco_dir, sorted(libs)[0])
        lib = ctypes.CDLL(target)
        fn = lib.smr_step_period
        p, i = ctypes.c_void_p, ctypes.c_int
        fn.argtypes = [p, p, i, i, i, p, p, p, i, i, p, i, p, p]
        fn.restype = i
    except (OSError, subprocess.SubprocessError, AttributeError) as e:
        _STATE["why"] = f"Python step loop ({e})"
        return None
    _STATE["fn"] = fn
    _STATE["why"] = f"C step loop ({target})"
    return fn

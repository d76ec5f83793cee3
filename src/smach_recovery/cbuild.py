"""Compile a small C source once into a per-user cache and load it with ``ctypes`` (no ROS).

The hot loops that numpy cannot vectorise (the simulator's step loop, :mod:`.sim.mj_loop`; the
HMM's forward-backward recursion, :mod:`.hmm.cfb`) keep their C text in Python and are built on
first use with the system C compiler into ``$XDG_CACHE_HOME/smach_recovery`` (or
``~/.cache/smach_recovery``), under a name that hashes the source, the flags and whatever else
the caller says the binary depends on.  The library is written under a temporary name in the
cache directory and renamed into place, so concurrent first uses never see a partial file.
Every caller keeps its Python version as the fallback: without a compiler or a writable cache
(or with ``SMACH_RECOVERY_NO_C=1``) nothing is built and the caller says why.
"""

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile

__all__ = ["cache_dir", "disabled", "library_path", "compile_shared", "load_functions", "load_once"]


def disabled():
    """True when ``SMACH_RECOVERY_NO_C`` is set (every compiled path falls back to Python)."""
    return bool(os.environ.get("SMACH_RECOVERY_NO_C"))


def cache_dir():
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "smach_recovery")


def library_path(stem, source, *depends):
    """``<cache>/<stem>-<16 hex digits>.so``: the digest covers ``source`` and ``depends`` (flags,
    versions, paths the binary links to)."""
    digest = hashlib.sha256("\0".join((source,) + tuple(str(d) for d in depends)).encode()).hexdigest()[:16]
    return os.path.join(cache_dir(), f"{stem}-{digest}.so")


def compile_shared(target, source, cflags, link_args=(), what="C library"):
    """Build ``source`` into the shared library ``target`` (atomic rename into place).
    ``cflags`` come before the source file, ``link_args`` after it.  OSError naming ``what``."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise OSError("no C compiler (cc / gcc) on PATH")
    os.makedirs(os.path.dirname(target), exist_ok=True)
    with tempfile.TemporaryDirectory(dir=os.path.dirname(target)) as tmp:
        src = os.path.join(tmp, "lib.c")
        with open(src, "w") as f:
            f.write(source)
        out = os.path.join(tmp, "lib.so")
        res = subprocess.run([cc, *cflags, src, "-o", out, *link_args], capture_output=True, text=True,
                             timeout=120)
        if res.returncode != 0:
            raise OSError(f"compiling the {what} failed: {res.stderr.strip()[:500]}")
        os.replace(out, target)                  # atomic: others see no file or the whole one


def load_functions(target, signatures):
    """``{name: ctypes function}`` of the library at ``target``, each with ``argtypes`` from
    ``signatures`` (``{name: [ctypes types]}``) and an ``int`` result.  OSError / AttributeError
    when the library or a function is missing."""
    lib = ctypes.CDLL(target)
    fns = {}
    for name, args in signatures.items():
        fn = fns[name] = getattr(lib, name)
        fn.argtypes = args
        fn.restype = ctypes.c_int
    return fns


def load_once(state, fallback, compiled, make):
    """The compiled functions of one library, built and loaded at the first call only.

    ``state``: the caller's dict (``tried``, ``fns``, ``why``); ``make()`` returns ``(fns,
    target)`` (it builds the library when missing) or raises.  Returns ``fns``, or None when
    ``SMACH_RECOVERY_NO_C`` is set or the build / load failed; ``state["why"]`` then says
    ``"<fallback> (<reason>)"``, else ``"<compiled> (<target>)"``."""
    if state.get("tried"):
        return state.get("fns")
    state["tried"] = True
    if disabled():
        state["why"] = f"{fallback} (SMACH_RECOVERY_NO_C is set)"
        return None
    try:
        fns, target = make()
    except (OSError, AttributeError, subprocess.SubprocessError) as e:
        state["why"] = f"{fallback} ({e})"
        return None
    state["fns"] = fns
    state["why"] = f"{compiled} ({target})"
    return fns

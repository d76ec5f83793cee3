"""Atomic, schema-versioned file I/O (npz + JSON; never pickle).

Everything the package writes to disk goes through :func:`atomic_write_bytes`
so that a crash mid-write leaves either the old file or the new one, never a
half-written file.  An artifact made of several files (a model directory, a
skill library, an introspection bundle) is written with
:func:`atomic_directory`, so that a crash (even SIGKILL) leaves either the
complete old version or the complete new one at the target path.

Directory replacement (:func:`atomic_directory`)
------------------------------------------------
The writer fills a fresh sibling ``.<name>.tmp-<pid>-<random>`` (holding an
``flock`` on it while it is written), fsyncs every file and directory in it,
and swaps it in with one atomic operation: ``renameat2(RENAME_EXCHANGE)`` when
the target exists, ``rename`` when it does not.  The old version, now at the
temporary path, is then deleted.

Where the filesystem has no ``RENAME_EXCHANGE`` (``EINVAL``/``ENOSYS``), the
swap is two renames: target -> ``.<name>.old-<pid>-<random>``, then temporary
-> target.  A kill between the two leaves no target but a complete ``.old``
version; :func:`recover_directory` (called by the next writer, and by the
loaders when the target is missing) renames it back.

Leftovers of a killed writer (``.<name>.tmp-*``, ``.<name>.old-*``) are removed
by the next write to the same target, unless they are locked (being written by
a live process) or younger than :data:`STALE_AGE` seconds with their writer's
pid still alive.
"""

import ctypes
import ctypes.util
import errno
import fcntl
import hashlib
import io as _io
import json
import os
import platform
import re
import secrets
import shutil
import tempfile
import time
from contextlib import contextmanager

import numpy as np

from .errors import ModelFileError

__all__ = [
    "atomic_directory",
    "recover_directory",
    "restore_missing",
    "writer_lock",
    "exchange_paths",
    "STALE_AGE",
    "atomic_write_bytes",
    "atomic_write_text",
    "write_json",
    "read_json",
    "check_schema_version",
    "write_npz",
    "read_npz",
    "sha256_bytes",
]


def atomic_write_bytes(path, data):
    """Write ``data`` to ``path`` atomically (temp file in the same dir, fsync, rename)."""
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=directory)
    try:
        os.fchmod(fd, 0o666 & ~_umask())          # mkstemp makes 0600; files should follow the umask
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    try:  # make the rename durable
        dfd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path, text):
    atomic_write_bytes(path, text.encode("utf-8"))


def sha256_bytes(data):
    return hashlib.sha256(data).hexdigest()


def write_json(path, obj):
    """Atomically write ``obj`` as pretty JSON."""
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


def read_json(path, what="JSON file"):
    """Read JSON, raising :class:`ModelFileError` naming the file on any problem."""
    path = os.fspath(path)
    try:
        with open(path, "r", encoding="utf-8") as handle:
            return json.load(handle)
    except FileNotFoundError:
        raise ModelFileError(f"{what} not found: {path}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"{what} {path} is corrupt (not valid JSON: {exc})") from None
    except RecursionError:
        raise ModelFileError(f"{what} {path} is corrupt (JSON nested too deeply to read, "
                             f"expected at most a few hundred levels)") from None
    except OSError as exc:
        raise ModelFileError(f"{what} {path} cannot be read ({exc.strerror or exc}; expected a readable "
                             f"file)") from None


def check_schema_version(data, expected, source, kind):
    """Raise :class:`ModelFileError` unless ``data`` is a dict with ``schema_version == expected``
    (``kind`` names the file type in the message, e.g. ``"graph"``)."""
    if isinstance(data, dict) and data.get("schema_version") == expected:
        return data
    got = data.get("schema_version") if isinstance(data, dict) else type(data).__name__
    raise ModelFileError(f"{source}: unsupported {kind} schema_version {got!r} (this version reads {expected})")


def write_npz(path, arrays):
    """Atomically write a dict of arrays as an uncompressed .npz; returns its sha256."""
    buf = _io.BytesIO()
    np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    data = buf.getvalue()
    atomic_write_bytes(path, data)
    return sha256_bytes(data)


def read_npz(path, what="array file", expected_sha256=None):
    """Read an .npz with ``allow_pickle=False`` into a plain dict of arrays.

    If ``expected_sha256`` is given the file's digest must match (tamper check).
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as handle:
            data = handle.read()
    except FileNotFoundError:
        raise ModelFileError(f"{what} not found: {path}") from None
    except OSError as exc:       # a directory, no permission, ...
        raise ModelFileError(f"{what} {path} cannot be read ({exc.strerror or exc}; expected a readable "
                             f".npz file)") from None
    if expected_sha256 is not None and sha256_bytes(data) != expected_sha256:
        raise ModelFileError(
            f"{what} {path} does not match its recorded checksum (tampered or truncated)")
    try:
        with np.load(_io.BytesIO(data), allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    except Exception as exc:  # zipfile/ValueError variants: all mean corrupt
        raise ModelFileError(f"{what} {path} is corrupt or not an .npz ({type(exc).__name__}: {exc})") from None


# ----------------------------------------------------------------------------- directories
#: leftovers younger than this (s) whose writer's pid is alive are left alone
STALE_AGE = 60.0
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100
_SYS_RENAMEAT2 = {"x86_64": 316, "aarch64": 276, "armv7l": 382, "i686": 353, "ppc64le": 357, "s390x": 347}
_LIBC = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)


def exchange_paths(a, b):
    """Swap two existing paths atomically (Linux ``renameat2(..., RENAME_EXCHANGE)``).

    Raises ``OSError`` with ``errno.EINVAL`` or ``errno.ENOSYS`` where the kernel or the
    filesystem does not support the exchange.
    """
    a, b = os.fsencode(a), os.fsencode(b)
    fn = getattr(_LIBC, "renameat2", None)
    if fn is not None:
        rc = fn(_AT_FDCWD, a, _AT_FDCWD, b, _RENAME_EXCHANGE)
    elif platform.machine() in _SYS_RENAMEAT2:
        rc = _LIBC.syscall(_SYS_RENAMEAT2[platform.machine()], _AT_FDCWD, a, _AT_FDCWD, b, _RENAME_EXCHANGE)
    else:
        raise OSError(errno.ENOSYS, f"renameat2 is not available on {platform.machine()}")
    if rc != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"renameat2(RENAME_EXCHANGE) of {os.fsdecode(a)} and {os.fsdecode(b)} failed: "
                           f"{os.strerror(err)}")


def _fsync_path(path, directory=False):
    fd = os.open(path, os.O_RDONLY | (os.O_DIRECTORY if directory else 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_tree(root):
    """fsync every file and directory under ``root`` (bottom-up)."""
    for here, _dirs, files in os.walk(root, topdown=False):
        for name in files:
            path = os.path.join(here, name)
            if not os.path.islink(path):
                _fsync_path(path)
        _fsync_path(here, directory=True)


def _split_target(target):
    target = os.path.realpath(os.fspath(target))   # a symlinked target: replace what it points to
    parent, name = os.path.split(target)
    if not name:
        raise ModelFileError(f"cannot replace {target!r}: expected a directory path with a name")
    return target, parent, name


def _leftover_re(name):
    # mkdtemp's random part is [a-z0-9_]; the strict match keeps ".a.tmp-5" (another target's
    # name) from being taken for a leftover of target "a"
    return re.compile(r"^\." + re.escape(name) + r"\.(tmp|old)-(\d+)-[a-z0-9_]+$")


def _locked(path):
    """True if a live process holds the flock of directory ``path``."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)            # closing releases a lock we took
    return False


def _pid_alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _leftovers(parent, name):
    """``[(kind, path, pid, mtime)]`` of this target's temporary/old directories, newest first."""
    pattern = _leftover_re(name)
    out = []
    try:
        entries = os.listdir(parent)
    except FileNotFoundError:
        return out
    for entry in entries:
        m = pattern.match(entry)
        if m is None:
            continue
        path = os.path.join(parent, entry)
        try:
            mtime = os.lstat(path).st_mtime
        except FileNotFoundError:
            continue
        out.append((m.group(1), path, int(m.group(2)), mtime))
    return sorted(out, key=lambda x: -x[3])


def _abandoned(path, pid, mtime, now):
    if _locked(path):
        return False
    return not _pid_alive(pid) or now - mtime > STALE_AGE


def recover_directory(target):
    """Repair ``target`` after a killed :func:`atomic_directory` write.

    If ``target`` is missing and an abandoned ``.<name>.old-*`` version exists (a kill
    between the two renames of the fallback swap), it is renamed back to ``target``.
    Abandoned ``.<name>.tmp-*`` / ``.old-*`` directories are then deleted.  Returns True
    if ``target`` exists afterwards.
    """
    target, parent, name = _split_target(target)
    now = time.time()
    if not os.path.lexists(target):
        for kind, path, pid, mtime in _leftovers(parent, name):
            if kind == "old" and _abandoned(path, pid, mtime, now):
                try:
                    os.rename(path, target)
                    _fsync_path(parent, directory=True)
                except FileNotFoundError:
                    continue                      # another process restored it first
                except OSError:
                    if not os.path.lexists(target):
                        raise
                break
    if os.path.lexists(target):
        for kind, path, pid, mtime in _leftovers(parent, name):
            if _abandoned(path, pid, mtime, now):
                shutil.rmtree(path, ignore_errors=True)
    return os.path.lexists(target)


def restore_missing(path):
    """For readers: if ``path`` is missing, restore it from an interrupted swap if one left it
    at ``.<name>.old-*`` (best effort: a read-only place is left as it is)."""
    if os.path.lexists(os.fspath(path)):
        return
    try:
        recover_directory(path)
    except (OSError, ModelFileError):
        pass


def _check_replaceable(target, marker):
    if not os.path.lexists(target):
        return
    if not os.path.isdir(target):
        raise ModelFileError(f"cannot write a directory at {target}: it exists and is not a directory "
                             f"(expected a directory or nothing at that path)")
    if marker is not None and not os.path.exists(os.path.join(target, marker)) and os.listdir(target):
        raise ModelFileError(f"refusing to replace {target}: it is a non-empty directory without {marker} "
                             f"(expected an earlier version of this artifact, an empty directory or nothing)")


def _swap_in(tmp, target, parent, name):
    """Put ``tmp`` at ``target`` in one step; returns the path now holding the old version (or None)."""
    if not os.path.lexists(target):
        os.rename(tmp, target)
        return None
    try:
        exchange_paths(tmp, target)
        return tmp
    except OSError as exc:
        if exc.errno not in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
            raise
    # no RENAME_EXCHANGE here: two renames, recoverable by recover_directory
    old = os.path.join(parent, f".{name}.old-{os.getpid()}-{secrets.token_hex(4)}")
    fd = os.open(target, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)       # a reader's recover_directory leaves it alone
        os.rename(target, old)
        os.rename(tmp, target)
    finally:
        os.close(fd)
    return old


@contextmanager
def writer_lock(target):
    """Hold an exclusive ``flock`` on ``<parent>/.<name>.lock`` -- for writers that read the
    current version of ``target`` and write the next (read-modify-write), one at a time."""
    target, parent, name = _split_target(target)
    os.makedirs(parent, exist_ok=True)
    fd = os.open(os.path.join(parent, f".{name}.lock"), os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


@contextmanager
def atomic_directory(target, marker=None):
    """Replace the directory ``target`` as one unit.

    ``with atomic_directory(target) as tmpdir:`` -- write every file of the new version
    into ``tmpdir`` (a fresh sibling of ``target``); on a clean exit it is fsynced and
    swapped in atomically, the old version deleted; on an exception it is discarded and
    ``target`` left as it was.  A SIGKILL at any moment leaves the complete old or the
    complete new version at ``target`` (see the module docstring for the scheme).

    ``marker``: a file name every version contains (e.g. ``"model.json"``); an existing,
    non-empty ``target`` without it is not replaced (:class:`ModelFileError`), so a wrong
    path cannot wipe an unrelated directory.  An existing ``target`` that is not a
    directory raises :class:`ModelFileError` too.
    """
    target, parent, name = _split_target(target)
    os.makedirs(parent, exist_ok=True)
    recover_directory(target)
    _check_replaceable(target, marker)
    tmp = tempfile.mkdtemp(prefix=f".{name}.tmp-{os.getpid()}-", dir=parent)
    fd = os.open(tmp, os.O_RDONLY | os.O_DIRECTORY)
    old = None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)       # live: the next writer's cleanup leaves it alone
        os.chmod(tmp, 0o777 & ~_umask())     # mkdtemp makes 0700; follow the umask
        yield tmp
        _check_replaceable(target, marker)
        _fsync_tree(tmp)
        old = _swap_in(tmp, target, parent, name)
        _fsync_path(parent, directory=True)
    except BaseException:
        if old is None:                      # not swapped in: the target is untouched
            shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        os.close(fd)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)

"""Atomic, schema-versioned file I/O (npz + JSON; never pickle).

Everything the package writes to disk goes through :func:`atomic_write_bytes`
so that a crash mid-write leaves either the old file or the new one, never a
half-written file.
"""

import hashlib
import io as _io
import json
import os
import tempfile

import numpy as np

from .errors import ModelFileError

__all__ = [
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
    if expected_sha256 is not None and sha256_bytes(data) != expected_sha256:
        raise ModelFileError(
            f"{what} {path} does not match its recorded checksum (tampered or truncated)")
    try:
        with np.load(_io.BytesIO(data), allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    except Exception as exc:  # zipfile/ValueError variants: all mean corrupt
        raise ModelFileError(f"{what} {path} is corrupt or not an .npz ({type(exc).__name__}: {exc})") from None

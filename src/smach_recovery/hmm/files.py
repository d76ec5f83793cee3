"""Model files: ``model.npz`` (arrays) + ``model.json`` (schema, hyperparameters, checksums).

The file layer is generic: a header (a JSON object) and named float arrays in
and out, with checksums and shape checks.  What the arrays mean is the model's
business (:meth:`~smach_recovery.hmm.model.IntrospectionHMM.to_state` /
``from_state``), so this module does not import the model.

No pickle: the npz is read with ``allow_pickle=False`` and every array's shape
is checked against the header's ``shapes``.  The header carries the npz's
sha256 (``npz_sha256``) and its own (``json_sha256``: the sha256 of the
canonical JSON of the header without that field), so a hand edit of either
file fails with "does not match its checksum".  Files written before the JSON
digest existed (schema version 1 without ``json_sha256``, e.g. the committed
fixtures under ``test/data``) still load; their numbers are range-checked like
every file's.  A missing, tampered, truncated or incompatible (schema version,
kind, shapes) file raises :class:`~smach_recovery.errors.ModelFileError`
naming the file and the problem.

The two files form one artifact: :func:`save_model` replaces the whole
directory atomically (:func:`smach_recovery.io.atomic_directory`).
"""

import json
import os

import numpy as np

from ..errors import ModelFileError
from ..io import atomic_directory, read_json, read_npz, restore_missing, sha256_bytes, write_json, write_npz

__all__ = ["SCHEMA_VERSION", "FORMAT", "NPZ_NAME", "JSON_NAME", "save_model", "write_model_files",
           "read_model_files", "header_digest"]

SCHEMA_VERSION = 1
FORMAT = "smach_recovery.hmm.IntrospectionHMM"
NPZ_NAME = "model.npz"
JSON_NAME = "model.json"
DIGEST_KEY = "json_sha256"


def header_digest(header):
    """sha256 of the canonical JSON of ``header`` without its ``json_sha256`` field."""
    body = {k: v for k, v in header.items() if k != DIGEST_KEY}
    return sha256_bytes(json.dumps(body, sort_keys=True, separators=(",", ":")).encode("utf-8"))


def write_model_files(directory, header, arrays):
    """Write ``arrays`` to ``model.npz`` and ``header`` (plus file name, checksums and shapes)
    to ``model.json`` in ``directory`` -- a fresh directory (e.g. inside an
    :func:`~smach_recovery.io.atomic_directory`); no swap.  Returns the header written."""
    os.makedirs(directory, exist_ok=True)
    digest = write_npz(os.path.join(directory, NPZ_NAME), arrays)
    header = dict(header, schema_version=SCHEMA_VERSION, format=FORMAT, npz=NPZ_NAME, npz_sha256=digest,
                  shapes={k: list(np.shape(v)) for k, v in arrays.items()})
    header[DIGEST_KEY] = header_digest(header)
    write_json(os.path.join(directory, JSON_NAME), header)
    return header


def save_model(model, directory, atomic=True):
    """Write a fitted model (anything with ``to_state() -> (header, arrays)``) to ``directory``.

    ``atomic`` (default): replace ``directory`` as one unit, so a crash leaves the old model
    or the new one.  ``atomic=False``: write into ``directory`` as it is -- for a model nested
    in an artifact that is itself being written atomically (an introspection bundle).
    """
    header, arrays = model.to_state()
    if not atomic:
        return write_model_files(directory, header, arrays)
    with atomic_directory(directory, marker=JSON_NAME) as tmp:
        return write_model_files(tmp, header, arrays)


def _read_header(jpath):
    h = read_json(jpath, what="HMM model header")
    if not isinstance(h, dict):
        raise ModelFileError(f"HMM model header {jpath}: expected a JSON object, got {type(h).__name__}")
    if h.get("format") != FORMAT:
        raise ModelFileError(f"{jpath}: format is {h.get('format')!r}, expected {FORMAT!r}")
    if h.get("schema_version") != SCHEMA_VERSION:
        raise ModelFileError(
            f"{jpath}: schema_version {h.get('schema_version')!r} is not supported (expected {SCHEMA_VERSION})")
    if DIGEST_KEY in h and h[DIGEST_KEY] != header_digest(h):
        raise ModelFileError(f"HMM model header {jpath} does not match its checksum {DIGEST_KEY} "
                             f"(edited by hand or corrupt)")
    # no json_sha256: a schema-1 file written before the header digest; its values are
    # still range-checked by the model
    return h


def read_model_files(directory):
    """``(header, arrays)`` of a model directory, checked: format, schema version, both
    checksums, and every array of the header's ``shapes`` present, of that shape, finite float."""
    directory = os.fspath(directory)
    restore_missing(directory)
    jpath = os.path.join(directory, JSON_NAME)
    h = _read_header(jpath)
    try:
        npz_name, digest, shapes = h["npz"], h["npz_sha256"], h["shapes"]
        if not isinstance(shapes, dict) or not isinstance(npz_name, str):
            raise TypeError(f"'shapes' must be an object and 'npz' a string, got {shapes!r}, {npz_name!r}")
    except (KeyError, TypeError) as exc:
        raise ModelFileError(f"{jpath}: missing or invalid entry ({type(exc).__name__}: {exc})") from None
    npath = os.path.join(directory, os.path.basename(npz_name))
    arrays = read_npz(npath, what="HMM model arrays", expected_sha256=digest)
    for name, shp in shapes.items():
        if name not in arrays:
            raise ModelFileError(f"{npath}: array {name!r} is missing")
        if list(arrays[name].shape) != shp:
            raise ModelFileError(f"{npath}: array {name!r} has shape {list(arrays[name].shape)}, "
                                 f"expected {shp} ({jpath})")
        if arrays[name].dtype.kind != "f" or not np.all(np.isfinite(arrays[name])):
            raise ModelFileError(f"{npath}: array {name!r} is not a finite float array")
    return h, arrays

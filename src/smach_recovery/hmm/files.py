"""Model files: ``model.npz`` (arrays) + ``model.json`` (schema, hyperparameters, checksum).

No pickle: the npz is read with ``allow_pickle=False`` and every array's shape
is checked against the JSON header.  A missing, tampered (checksum mismatch),
truncated or incompatible (schema version, kind, shapes) file raises
:class:`~smach_recovery.errors.ModelFileError` naming the file and the problem.
"""

import os

import numpy as np

from ..errors import ModelFileError
from ..io import read_json, read_npz, write_json, write_npz
from .alloc import AllocGlobal
from .obs import MNIW
from .vb import Globals

__all__ = ["SCHEMA_VERSION", "FORMAT", "save_model", "load_model"]

SCHEMA_VERSION = 1
FORMAT = "smach_recovery.hmm.IntrospectionHMM"
NPZ_NAME = "model.npz"
JSON_NAME = "model.json"


def _jsonable(v):
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    return v


def save_model(model, directory):
    """Write a fitted :class:`~smach_recovery.hmm.model.IntrospectionHMM` to ``directory``."""
    model._check_fitted()
    g = model.globals_
    arrays = {
        "obs_nu": g.obs.nu, "obs_B": g.obs.B, "obs_M": g.obs.M, "obs_V": g.obs.V,
        "prior_nu": model.obs_prior_.nu, "prior_B": model.obs_prior_.B,
        "prior_M": model.obs_prior_.M, "prior_V": model.obs_prior_.V,
        "alloc_prior_rows": g.alloc.prior_rows, "alloc_prior_start": g.alloc.prior_start,
        "alloc_theta_rows": g.alloc.theta_rows, "alloc_theta_start": g.alloc.theta_start,
        "init_cov": model.init_cov_, "shift": model.shift_, "scale": model.scale_,
        "state_counts": model.state_counts_,
        "known_dims": np.asarray(getattr(model, "known_", np.ones(model.n_features_in_, bool)), float),
        "stuck_run": np.asarray(getattr(model, "stuck_run_", np.full(model.n_features_in_, 2)), float),
    }
    if g.alloc.beta is not None:
        arrays["alloc_beta"] = g.alloc.beta
    os.makedirs(directory, exist_ok=True)
    digest = write_npz(os.path.join(directory, NPZ_NAME), arrays)
    params = {k: _jsonable(v) for k, v in model.get_params().items()
              if k not in ("alloc", "obs", "random_state")}
    header = {
        "schema_version": SCHEMA_VERSION,
        "format": FORMAT,
        "alloc": model.allocation_.name,
        "alloc_params": model.allocation_.get_params(),
        "obs": model.observation_.name,
        "obs_params": model.observation_.get_params(),
        "params": params,
        "n_features": int(model.n_features_in_),
        "n_states": int(g.K),
        "n_active_states": int(model.n_states_),
        "elbo": float(model.elbo_),
        "n_iter": int(model.n_iter_),
        "npz": NPZ_NAME,
        "npz_sha256": digest,
        "shapes": {k: list(np.shape(v)) for k, v in arrays.items()},
    }
    write_json(os.path.join(directory, JSON_NAME), header)


def load_model(directory):
    """Read a model written by :func:`save_model`."""
    from .model import ALLOCATIONS, OBSERVATIONS, IntrospectionHMM

    jpath = os.path.join(directory, JSON_NAME)
    h = read_json(jpath, what="HMM model header")
    if not isinstance(h, dict):
        raise ModelFileError(f"HMM model header {jpath}: expected a JSON object, got {type(h).__name__}")
    if h.get("format") != FORMAT:
        raise ModelFileError(f"{jpath}: format is {h.get('format')!r}, expected {FORMAT!r}")
    if h.get("schema_version") != SCHEMA_VERSION:
        raise ModelFileError(
            f"{jpath}: schema_version {h.get('schema_version')!r} is not supported (expected {SCHEMA_VERSION})")
    try:
        alloc_cls = ALLOCATIONS[h["alloc"]]
        obs_cls = OBSERVATIONS[h["obs"]]
        npz_name, digest = h["npz"], h["npz_sha256"]
        shapes, D, K = h["shapes"], int(h["n_features"]), int(h["n_states"])
        allocation = alloc_cls(**h["alloc_params"])
        observation = obs_cls(**h["obs_params"])
        params = dict(h["params"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelFileError(f"{jpath}: missing or invalid entry ({type(exc).__name__}: {exc})") from None
    npath = os.path.join(directory, os.path.basename(npz_name))
    a = read_npz(npath, what="HMM model arrays", expected_sha256=digest)
    P = observation.n_regressors(D)
    Kp = K + 1 if "alloc_beta" in shapes else K
    expected = {
        "obs_nu": [K], "obs_B": [K, D, D], "obs_M": [K, D, P], "obs_V": [K, P, P],
        "prior_nu": [1], "prior_B": [1, D, D], "prior_M": [1, D, P], "prior_V": [1, P, P],
        "alloc_prior_rows": [K, Kp], "alloc_prior_start": [Kp],
        "alloc_theta_rows": [K, Kp], "alloc_theta_start": [Kp],
        "init_cov": [D, D], "shift": [D], "scale": [D], "state_counts": [K],
    }
    if "alloc_beta" in shapes:
        expected["alloc_beta"] = [K + 1]
    if "known_dims" in shapes:               # optional: files written before dead-sensor handling
        expected["known_dims"] = [D]
    if "stuck_run" in shapes:                # optional: files written before the run-length rule
        expected["stuck_run"] = [D]
    for name, shp in expected.items():
        if name not in a:
            raise ModelFileError(f"{npath}: array {name!r} is missing")
        if list(a[name].shape) != shp:
            raise ModelFileError(f"{npath}: array {name!r} has shape {list(a[name].shape)}, expected {shp}")
        if a[name].dtype.kind != "f" or not np.all(np.isfinite(a[name])):
            raise ModelFileError(f"{npath}: array {name!r} is not a finite float array")
    if not isinstance(allocation.name, str) or allocation.name != h["alloc"] or observation.name != h["obs"]:
        raise ModelFileError(f"{jpath}: inconsistent model kind")
    for k in ("moves",):
        if k in params and isinstance(params[k], list):
            params[k] = tuple(params[k])
    try:
        model = IntrospectionHMM(alloc=h["alloc"], obs=h["obs"], **params)
        obs_post = MNIW(a["obs_nu"], a["obs_B"], a["obs_M"], a["obs_V"])
        prior = MNIW(a["prior_nu"], a["prior_B"], a["prior_M"], a["prior_V"])
    except (TypeError, ValueError, np.linalg.LinAlgError) as exc:
        raise ModelFileError(f"{directory}: model parameters are invalid ({exc})") from None
    ag = AllocGlobal(a["alloc_prior_rows"], a["alloc_prior_start"], a["alloc_theta_rows"],
                     a["alloc_theta_start"], a.get("alloc_beta"))
    model.allocation_ = allocation
    model.observation_ = observation
    model.obs_prior_ = prior
    model.init_cov_ = a["init_cov"]
    model.shift_ = a["shift"]
    model.scale_ = a["scale"]
    model.state_counts_ = a["state_counts"]
    model.known_ = a["known_dims"] > 0.5 if "known_dims" in a else np.ones(D, dtype=bool)
    model.stuck_run_ = (np.rint(a["stuck_run"]).astype(np.int64) if "stuck_run" in a
                        else np.full(D, 2, dtype=np.int64))
    model.globals_ = Globals(ag, obs_post)
    model.elbo_ = float(h.get("elbo", float("nan")))
    model.elbo_history_ = []
    model.n_iter_ = int(h.get("n_iter", 0))
    model.n_features_in_ = D
    model.fit_time_ = float("nan")
    try:
        model._set_point()
    except np.linalg.LinAlgError as exc:
        raise ModelFileError(f"{directory}: model parameters are invalid ({exc})") from None
    if np.any(model.scale_ <= 0):
        raise ModelFileError(f"{npath}: scale must be positive")
    return model

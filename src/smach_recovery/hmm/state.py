"""The saved state of an IntrospectionHMM: JSON conversion and the header / array checks of
:meth:`~smach_recovery.hmm.model.IntrospectionHMM.from_state` (pure helpers, no model import)."""

import numpy as np

from ..errors import ModelFileError

__all__ = ["jsonable", "parse_state_header", "check_state_arrays"]


def jsonable(v):
    if isinstance(v, dict):
        return {k: jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return float(v)
    return v


def parse_state_header(h, source, allocations, observations):
    """``(alloc, obs, params, D, K)`` of a state header, checked for kind and type."""
    try:
        alloc, obs = h["alloc"], h["obs"]
        if alloc not in allocations or obs not in observations:
            raise ValueError(f"alloc {alloc!r} / obs {obs!r}: expected one of {sorted(allocations)} / "
                             f"{sorted(observations)}")
        params = dict(h["params"])
        for k in ("alloc_params", "obs_params"):
            if not isinstance(h[k], dict):
                raise TypeError(f"{k} must be an object, got {type(h[k]).__name__}")
        D, K = h["n_features"], h["n_states"]
        for k, v in (("n_features", D), ("n_states", K)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{k} must be an integer >= 1, got {v!r}")
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelFileError(f"{source}: missing or invalid entry ({type(exc).__name__}: {exc})") from None
    if isinstance(params.get("moves"), list):
        params["moves"] = tuple(params["moves"])
    return alloc, obs, params, D, K


def check_state_arrays(a, P, D, K, source):
    """The arrays of a state, with the shapes a (D features, K states, P regressors) model needs."""
    Kp = K + 1 if "alloc_beta" in a else K
    expected = {
        "obs_nu": [K], "obs_B": [K, D, D], "obs_M": [K, D, P], "obs_V": [K, P, P],
        "prior_nu": [1], "prior_B": [1, D, D], "prior_M": [1, D, P], "prior_V": [1, P, P],
        "alloc_prior_rows": [K, Kp], "alloc_prior_start": [Kp],
        "alloc_theta_rows": [K, Kp], "alloc_theta_start": [Kp],
        "init_cov": [D, D], "shift": [D], "scale": [D], "state_counts": [K],
    }
    if "alloc_beta" in a:
        expected["alloc_beta"] = [K + 1]
    for name in ("known_dims", "stuck_run"):       # optional: files written before dead-sensor handling
        if name in a:
            expected[name] = [D]
    for name, shp in expected.items():
        if name not in a:
            raise ModelFileError(f"{source}: array {name!r} is missing")
        arr = np.asarray(a[name])
        if list(arr.shape) != shp:
            raise ModelFileError(f"{source}: array {name!r} has shape {list(arr.shape)}, expected {shp} "
                                 f"(n_features {D}, n_states {K})")
        if arr.dtype.kind != "f" or not np.all(np.isfinite(arr)):
            raise ModelFileError(f"{source}: array {name!r} is not a finite float array")
    return a

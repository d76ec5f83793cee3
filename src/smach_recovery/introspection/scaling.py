"""Scaling of feature rows into [-1, 1] by the training max-abs of each dimension.

The paper: "signals were modified to lie in a range of -1 <= y_i <= 1 by computing
the absolute value of the maximum signals during training".  A dimension that is
constant zero in the training data keeps scale 1 (its values pass through), so
nothing divides by zero.  Online values beyond the training range exceed 1 in
magnitude unless ``clip=True``.
"""

import numpy as np

from ..errors import DataError, ModelFileError
from ..io import read_json, write_json

__all__ = ["FeatureScaler", "SCALER_SCHEMA_VERSION"]

SCALER_SCHEMA_VERSION = 1


class FeatureScaler:
    """Per-dimension max-abs scaling (scikit-learn style: ``fit`` returns self,
    learned attributes end in ``_``).

    Parameters
    ----------
    feature_names : list of str or None, recorded and checked on load
    clip : bool, clip transformed values to [-1, 1]
    min_scale : float, a dimension with max-abs below this keeps scale 1
    """

    def __init__(self, feature_names=None, clip=False, min_scale=1e-12):
        self.feature_names = None if feature_names is None else list(feature_names)
        self.clip = bool(clip)
        self.min_scale = float(min_scale)

    def fit(self, X, lengths=None):
        """Fit on ``X (N, D)`` or a list of ``(T_i, D)`` arrays (``lengths`` is accepted for the
        hmmlearn-style signature and only checked)."""
        X = self._stack(X)
        if lengths is not None and int(np.sum(lengths)) != len(X):
            raise DataError(f"FeatureScaler.fit: lengths sum to {int(np.sum(lengths))}, X has {len(X)} rows")
        if len(X) == 0:
            raise DataError("FeatureScaler.fit: no rows to fit on")
        if not np.isfinite(X).all():
            raise DataError("FeatureScaler.fit: X contains NaN or inf")
        if self.feature_names is not None and len(self.feature_names) != X.shape[1]:
            raise DataError(f"FeatureScaler.fit: {len(self.feature_names)} feature names but X has "
                            f"{X.shape[1]} columns")
        self.max_abs_ = np.abs(X).max(axis=0)
        self.scale_ = np.where(self.max_abs_ > self.min_scale, self.max_abs_, 1.0)
        return self

    def transform(self, X):
        self._check_fitted()
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != len(self.scale_):
            raise DataError(f"FeatureScaler.transform: expected (T, {len(self.scale_)}), got {X.shape}")
        Y = X / self.scale_
        return np.clip(Y, -1.0, 1.0) if self.clip else Y

    def fit_transform(self, X):
        return self.fit(X).transform(self._stack(X))

    def inverse_transform(self, Y):
        self._check_fitted()
        return np.asarray(Y, dtype=np.float64) * self.scale_

    # ---------------------------------------------------------------- files
    def to_dict(self):
        self._check_fitted()
        return {"schema_version": SCALER_SCHEMA_VERSION, "kind": "max_abs",
                "feature_names": self.feature_names, "clip": self.clip, "min_scale": self.min_scale,
                "max_abs": [float(v) for v in self.max_abs_], "scale": [float(v) for v in self.scale_]}

    def save(self, path):
        write_json(path, self.to_dict())

    @classmethod
    def from_dict(cls, d, source="scaler"):
        if not isinstance(d, dict) or d.get("schema_version") != SCALER_SCHEMA_VERSION or d.get("kind") != "max_abs":
            raise ModelFileError(f"{source}: expected a max_abs scaler with schema_version "
                                 f"{SCALER_SCHEMA_VERSION}, got {str(d)[:200]}")
        try:
            max_abs = np.asarray(d["max_abs"], dtype=np.float64)
            scale = np.asarray(d["scale"], dtype=np.float64)
            obj = cls(d.get("feature_names"), clip=d["clip"], min_scale=d["min_scale"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelFileError(f"{source}: malformed scaler ({type(exc).__name__}: {exc})") from None
        names_ok = obj.feature_names is None or len(obj.feature_names) == len(max_abs)
        if (max_abs.ndim != 1 or scale.shape != max_abs.shape or not names_ok
                or not np.isfinite(scale).all() or (scale <= 0).any()):
            raise ModelFileError(f"{source}: inconsistent scaler (max_abs {max_abs.shape}, scale {scale.shape}, "
                                 f"{None if obj.feature_names is None else len(obj.feature_names)} names, "
                                 "scales must be finite and > 0)")
        obj.max_abs_, obj.scale_ = max_abs, scale
        return obj

    @classmethod
    def load(cls, path, feature_names=None):
        """Load; if ``feature_names`` is given the file's names must match exactly."""
        obj = cls.from_dict(read_json(path, what="feature scaler"), source=str(path))
        if feature_names is not None and obj.feature_names != list(feature_names):
            raise ModelFileError(f"feature scaler {path} was fitted on features {obj.feature_names}, "
                                 f"expected {list(feature_names)}")
        return obj

    # --------------------------------------------------------------- helpers
    def _check_fitted(self):
        if not hasattr(self, "scale_"):
            raise DataError("FeatureScaler is not fitted: call fit() or load() first")

    @staticmethod
    def _stack(X):
        if isinstance(X, (list, tuple)):
            if not X:
                raise DataError("FeatureScaler: got an empty list of sequences")
            X = np.concatenate([np.asarray(x, dtype=np.float64) for x in X], axis=0)
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2:
            raise DataError(f"FeatureScaler: expected a 2-D array (N, D), got shape {X.shape}")
        return X

"""Online introspection building blocks (pure Python, no rospy).

* :mod:`.features` — resampled, aligned feature rows (batch and streaming, one code path)
* :mod:`.scaling`  — max-abs scaling into [-1, 1], saved as JSON
* :mod:`.buffer`   — rolling Redis Stream of feature rows with reconnection
* :mod:`.dataset`  — kitting-anomaly dataset extraction (Appendix B) and npz writers

See ``docs/introspection.md``.
"""

from .buffer import BUFFER_SCHEMA_VERSION, RedisFeatureBuffer, Window, stream_id
from .dataset import (KNOWN_LABELS, MANIFEST_SCHEMA_VERSION, AnomalyWindow, DatasetWriter, PairingResult,
                      align_tags, cut_anomaly_windows, dedupe_anomaly_stamps, nominal_segments,
                      normalize_label, pair_labels, parse_anomaly_labels, read_anomaly_labels)
from .features import (SOURCES, STREAMS, Components, FeatureRows, FeatureSpec, FeatureStream, Norm,
                       TactileStd, compute_features, default_blocks, default_spec, features_from_batch)
from .scaling import SCALER_SCHEMA_VERSION, FeatureScaler

__all__ = [
    "STREAMS", "SOURCES", "Components", "Norm", "TactileStd", "FeatureSpec", "FeatureRows",
    "FeatureStream", "compute_features", "features_from_batch", "default_spec", "default_blocks",
    "FeatureScaler", "SCALER_SCHEMA_VERSION",
    "RedisFeatureBuffer", "Window", "stream_id", "BUFFER_SCHEMA_VERSION",
    "KNOWN_LABELS", "normalize_label", "parse_anomaly_labels", "read_anomaly_labels",
    "dedupe_anomaly_stamps", "pair_labels", "PairingResult", "AnomalyWindow", "cut_anomaly_windows",
    "align_tags", "nominal_segments", "DatasetWriter", "MANIFEST_SCHEMA_VERSION",
]

"""The naive baseline of the evaluation: a force-norm threshold per node and a nearest-centroid classifier."""

import numpy as np

__all__ = ["NaiveModel", "window_stats"]


def window_stats(X):
    X = np.asarray(X, float)
    return np.concatenate([X.mean(0), X.std(0), X.max(0)])


class NaiveModel:
    """Force-norm threshold per node (max over nominal training runs + 10 % of the nominal
    range) and a nearest-centroid classifier on standardised (mean, std, max) window stats."""

    MARGIN = 0.1

    def __init__(self, feature_names, warmup=5):
        self.col = list(feature_names).index("force_norm")
        self.warmup = warmup
        self.thresholds, self.centroids, self.mu, self.sd = {}, {}, None, None

    def fit_node(self, node, sequences):
        f = np.concatenate([np.asarray(s, float)[self.warmup:, self.col] for s in sequences])
        self.thresholds[int(node)] = float(f.max() + self.MARGIN * (f.max() - f.min()))

    def fit_classes(self, windows):
        """``windows``: label -> list of (T, D)."""
        feats = {k: np.array([window_stats(w) for w in v]) for k, v in windows.items() if v}
        if not feats:
            return
        allf = np.concatenate(list(feats.values()))
        self.mu, self.sd = allf.mean(0), allf.std(0)
        self.sd[self.sd < 1e-12] = 1.0
        self.centroids = {k: ((v - self.mu) / self.sd).mean(0) for k, v in feats.items()}

    def run(self, node, X):
        f = np.asarray(X, float)[:, self.col]
        hit = np.flatnonzero(f[self.warmup:] > self.thresholds[int(node)])
        return f, (int(hit[0]) + self.warmup if len(hit) else None)

    def classify(self, X):
        z = (window_stats(X) - self.mu) / self.sd
        labels = sorted(self.centroids)
        d = [float(np.linalg.norm(z - self.centroids[k])) for k in labels]
        return labels[int(np.argmin(d))]

    def to_dict(self):
        return {"kind": "naive", "margin": self.MARGIN, "thresholds": {str(k): v for k, v in self.thresholds.items()},
                "classes": sorted(self.centroids)}

"""Sufficient statistics with named state dimensions.

A :class:`SuffStats` is a bag of arrays.  Each field declares how many of its
leading axes index states (0 for scalars such as the entropy, 1 for per-state
counts ``N[k]``, 2 for transition counts ``trans[j, k]``).  That declaration is
all that memoized inference and the birth/merge/delete moves need:

* ``a + b`` / ``a - b``: add or replace one batch's statistics;
* :meth:`SuffStats.merge_states`: sum states ``k`` and ``l`` along every state axis;
* :meth:`SuffStats.remove_states` / :meth:`SuffStats.append_states`: shrink or grow K.

Fields whose value is not additive under a merge (the entropy of ``q(z)``) are
carried along but must be recomputed by a local step; the moves always do.
"""

import numpy as np

__all__ = ["SuffStats"]


def _take_states(a, keep, n):
    """``a`` restricted to the states ``keep`` along each of its first ``n`` (state) axes."""
    for ax in range(n):
        a = np.take(a, keep, axis=ax)
    return a


class SuffStats:
    """Named sufficient statistics.

    Parameters
    ----------
    K : int
        Number of states.
    fields : dict of str -> (ndarray, int)
        ``name -> (array, n_state_axes)``; the first ``n_state_axes`` axes of
        ``array`` must have length ``K``.
    """

    def __init__(self, K, fields=None):
        self.K = int(K)
        self._arrays = {}
        self._naxes = {}
        for name, (arr, naxes) in (fields or {}).items():
            self.set(name, arr, naxes)

    # ------------------------------------------------------------------ access
    def set(self, name, arr, n_state_axes):
        arr = np.array(arr, dtype=float)
        if arr.shape[:n_state_axes] != (self.K,) * n_state_axes:
            raise ValueError(
                f"field {name!r}: expected {n_state_axes} leading axes of length K={self.K}, "
                f"got shape {arr.shape}")
        self._arrays[name] = arr
        self._naxes[name] = int(n_state_axes)

    def __getitem__(self, name):
        return self._arrays[name]

    def __contains__(self, name):
        return name in self._arrays

    @property
    def names(self):
        return tuple(self._arrays)

    def copy(self):
        out = SuffStats(self.K)
        for name in self._arrays:
            out.set(name, self._arrays[name].copy(), self._naxes[name])
        return out

    # -------------------------------------------------------------- arithmetic
    def _check_compatible(self, other):
        if self.K != other.K or set(self._arrays) != set(other._arrays):
            raise ValueError(
                f"incompatible statistics: K={self.K} fields={sorted(self._arrays)} vs "
                f"K={other.K} fields={sorted(other._arrays)}")

    def __add__(self, other):
        self._check_compatible(other)
        out = SuffStats(self.K)
        for name, arr in self._arrays.items():
            out.set(name, arr + other._arrays[name], self._naxes[name])
        return out

    def __sub__(self, other):
        self._check_compatible(other)
        out = SuffStats(self.K)
        for name, arr in self._arrays.items():
            out.set(name, arr - other._arrays[name], self._naxes[name])
        return out

    # ------------------------------------------------------------ state edits
    def merge_states(self, k, l):
        """Statistics of the model where state ``l`` is folded into ``k`` (K-1 states).

        Additive fields are exact; the entropy is left unchanged (recompute it)."""
        if k == l or not (0 <= k < self.K and 0 <= l < self.K):
            raise ValueError(f"merge_states needs two distinct states in [0, {self.K}), got {k}, {l}")
        keep = [i for i in range(self.K) if i != l]
        out = SuffStats(self.K - 1)
        for name, arr in self._arrays.items():
            n = self._naxes[name]
            a = arr.copy()
            for ax in range(n):
                a = np.moveaxis(a, ax, 0)
                a[k] = a[k] + a[l]
                a = np.moveaxis(a, 0, ax)
            out.set(name, _take_states(a, keep, n), n)
        return out

    def remove_states(self, idx):
        """Drop the states in ``idx`` (their mass simply disappears)."""
        idx = set(int(i) for i in np.atleast_1d(idx))
        keep = [i for i in range(self.K) if i not in idx]
        out = SuffStats(len(keep))
        for name, arr in self._arrays.items():
            n = self._naxes[name]
            out.set(name, _take_states(arr, keep, n), n)
        return out

    def reorder(self, perm):
        perm = np.asarray(perm, dtype=int)
        out = SuffStats(self.K)
        for name, arr in self._arrays.items():
            a = arr
            for ax in range(self._naxes[name]):
                a = np.take(a, perm, axis=ax)
            out.set(name, a, self._naxes[name])
        return out

    def append_states(self, J):
        """The same statistics with ``J`` empty states appended (zero counts)."""
        out = SuffStats(self.K + J)
        for name, arr in self._arrays.items():
            n = self._naxes[name]
            if n == 0:
                out.set(name, arr.copy(), 0)
                continue
            pad = [(0, int(J))] * n + [(0, 0)] * (arr.ndim - n)
            out.set(name, np.pad(arr, pad), n)
        return out

    def __repr__(self):
        parts = ", ".join(f"{n}{tuple(a.shape)}" for n, a in self._arrays.items())
        return f"SuffStats(K={self.K}: {parts})"

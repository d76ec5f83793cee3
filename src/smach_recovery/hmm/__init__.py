"""Introspection models: sticky HDP-HMM / finite HMM with VAR(1) or Gaussian emissions.

Pure numpy/scipy.  The model is an allocation model (:mod:`.alloc`) × an
observation model (:mod:`.obs`) over additive sufficient statistics
(:mod:`.suffstats`), learnt by plain VB (:mod:`.vb`) or memoized VB with
birth/merge/delete moves (:mod:`.memovb`), scored by log-space forward
recursions and an online filter (:mod:`.forward`).  See docs/hmm.md.
"""

from .alloc import FiniteHMM, StickyHDPHMM
from .forward import OnlineFilter, forward_backward, log_forward, viterbi
from .model import IntrospectionHMM, check_sequences
from .obs import AR1Obs, GaussObs
from .suffstats import SuffStats
from .train import fit_algorithm1

__all__ = [
    "IntrospectionHMM", "check_sequences", "fit_algorithm1",
    "FiniteHMM", "StickyHDPHMM", "GaussObs", "AR1Obs", "SuffStats",
    "OnlineFilter", "forward_backward", "log_forward", "viterbi",
]

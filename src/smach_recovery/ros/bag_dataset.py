"""Datasets from rosbags -- the former single module, now three (this name re-exports them):

* :mod:`.bag_reading` — :func:`open_bag` (reindexing an interrupted recording on a
  temporary copy), :func:`read_trial_streams`;
* :mod:`.trial_extract` — our kitting trials (Appendix B): :func:`extract_trials`,
  :func:`features_from_streams`, :func:`find_trials`;
* :mod:`.tag_multimodal` — the original stack's ``/tag_multimodal`` recordings:
  :func:`import_tag_multimodal`.
"""

from . import bag_reading, tag_multimodal, trial_extract
from .bag_reading import *  # noqa: F401,F403
from .tag_multimodal import *  # noqa: F401,F403
from .trial_extract import *  # noqa: F401,F403

__all__ = bag_reading.__all__ + trial_extract.__all__ + tag_multimodal.__all__

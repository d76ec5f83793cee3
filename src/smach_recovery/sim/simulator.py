"""The mock Baxter's entry point: ``Simulator(cfg)`` builds the world of a :class:`SimConfig`.

The world is MuJoCo (``sim/mj_simulator.py``: :class:`~.mj_simulator.MjSimulator`); its
commands, queries and sensor read-outs are :class:`~.api.SimulatorAPI`.  MuJoCo is imported on
the first ``Simulator(...)``, so code that only plans or reads trials does not load it.
Randomness: one ``SeedSequence(seed)`` spawns a child stream per component in the fixed order
of :data:`RNG_STREAMS`; the same seed and the same sequence of calls give the same batches.
"""

from ..errors import ConfigError
from .api import RNG_STREAMS
from .config import SimConfig

__all__ = ["Simulator", "RNG_STREAMS"]


class Simulator:
    """``Simulator(config)`` -> the MuJoCo world for ``config`` (a :class:`SimConfig`)."""

    def __new__(cls, config=None):
        if not isinstance(config, SimConfig):
            raise ConfigError(f"Simulator needs a SimConfig, got {type(config).__name__}")
        from .mj_simulator import MjSimulator
        return MjSimulator(config)

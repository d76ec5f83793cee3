"""Exceptions shared by the libraries.  Every message names what it got and
what it expected."""

__all__ = [
    "SmachRecoveryError",
    "ConfigError",
    "ModelFileError",
    "DataError",
]


class SmachRecoveryError(Exception):
    """Base class of every error raised on purpose by smach_recovery."""


class ConfigError(SmachRecoveryError, ValueError):
    """A configuration value is missing, of the wrong type or out of range."""


class ModelFileError(SmachRecoveryError, IOError):
    """A model/skill/graph file is missing, corrupt, tampered or incompatible."""


class DataError(SmachRecoveryError, ValueError):
    """Input data has the wrong shape, contains NaN/inf, or is inconsistent."""

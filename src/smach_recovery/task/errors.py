"""Task-graph exceptions."""

from ..errors import ConfigError, SmachRecoveryError

__all__ = ["GraphError", "GoalError", "GoalUnavailable", "WorkspaceViolation", "UnknownNodeError"]


class GraphError(SmachRecoveryError, ValueError):
    """The task graph is inconsistent (unknown successor, missing skill, duplicate id, ...)."""


class UnknownNodeError(GraphError, KeyError):
    """A node id or name that the graph does not contain."""

    def __str__(self):  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class GoalError(SmachRecoveryError, RuntimeError):
    """A goal cannot be computed (no object in view, unknown frame, ...)."""


class GoalUnavailable(GoalError):
    """No goal: a frame the rule needs is not served now (not in view, hidden, stale).
    ``frame`` names it; the message has the reason and the age of its last sighting."""

    def __init__(self, frame, message):
        super().__init__(message)
        self.frame = frame


class WorkspaceViolation(GoalError, ConfigError):
    """A goal pose lies outside the arm's workspace."""

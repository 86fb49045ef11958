"""Exception hierarchy: every user-facing error names the bad value and the fix."""

from __future__ import annotations


class AcodwaError(Exception):
    """Base class of every error raised on purpose by acodwa_env."""


class ConfigError(AcodwaError, ValueError):
    """An invalid configuration value or an unknown configuration key."""


class LayoutError(AcodwaError, ValueError):
    """A map file or layout that cannot be used (damaged header, not rectangular, ...)."""


class TaskError(AcodwaError, ValueError):
    """A start or goal that is blocked, unreachable, or that does not fit the layout."""


class ActionError(AcodwaError, ValueError):
    """An action that is NaN/inf, of the wrong shape or dtype, or for an unknown agent."""


class PlanningError(AcodwaError, RuntimeError):
    """A planner could not produce a plan (no path, start or goal blocked, ...)."""


class CheckpointError(AcodwaError, ValueError):
    """A missing, corrupted or incompatible checkpoint."""

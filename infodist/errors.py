"""User-facing errors: printed as one paragraph, without a traceback."""

from __future__ import annotations


class InfodistError(Exception):
    """Base class of mistakes a user can fix (bad config value, missing checkpoint, ...)."""


class ConfigError(InfodistError, ValueError):
    """A config value outside what is allowed; the message names the key, value and range."""


class CheckpointError(InfodistError):
    """A checkpoint that is missing, corrupt, or belongs to an incompatible run."""

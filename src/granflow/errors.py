"""Exceptions raised by granflow.

Every error granflow raises on purpose derives from :class:`GranflowError`, so a caller (the
command line, a sweep) can catch them all and print the one-line message without a traceback.
"""

from __future__ import annotations

__all__ = ["ConfigError", "GranflowError", "StateError"]


class GranflowError(Exception):
    """Base class of granflow's own errors."""


class ConfigError(GranflowError, ValueError):
    """An invalid setting.

    The message is one line naming the dotted setting and what it allows, e.g.
    ``material.restitution = 1.5 is out of range: must be in (0, 1]``. ``key`` holds the dotted
    name of the (first) offending setting, or None when no single setting is at fault.
    """

    def __init__(self, message: str, key: str | None = None) -> None:
        super().__init__(message)
        self.key = key


class StateError(GranflowError, ValueError):
    """A particle state that cannot be simulated (overlapping disks, disks outside the cell...)."""

"""Exceptions raised by granflow.

Every error granflow raises on purpose derives from :class:`GranflowError`, so a caller (the
command line, a sweep) can catch them all and print the one-line message without a traceback.
"""

from __future__ import annotations

__all__ = [
    "CheckpointError",
    "ConfigError",
    "GranflowError",
    "Interrupted",
    "RunError",
    "StateError",
]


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


class CheckpointError(GranflowError, ValueError):
    """A checkpoint that cannot be read: cut short, corrupt, foreign or of another version.

    The message is one line naming the file and the reason."""


class Interrupted(GranflowError):
    """A run stopped by SIGINT or SIGTERM.

    ``signum`` is the signal, ``checkpoint`` the checkpoint written at the stop (None when a
    second signal stopped the run at once, without one), ``collisions_per_particle`` where the
    run stood; ``exit_code`` is the shell's convention, 128 + the signal number."""

    def __init__(self, message: str, signum: int, checkpoint=None, collisions_per_particle=None):
        super().__init__(message)
        self.signum = signum
        self.checkpoint = checkpoint
        self.collisions_per_particle = collisions_per_particle

    @property
    def exit_code(self) -> int:
        return 128 + int(self.signum)


class RunError(GranflowError, RuntimeError):
    """A run that cannot go on or give results (a gap grown past what the cell grid can cover,
    an averaging phase that spans no time)."""

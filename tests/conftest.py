"""Shared fixtures."""

from __future__ import annotations

import contextlib
import signal

import pytest


@pytest.fixture(scope="session")
def time_limit():
    """``with time_limit(seconds): ...`` raises TimeoutError in a block that runs too long, so
    a run that stops advancing fails its test instead of stalling the whole session (POSIX:
    SIGALRM, main thread only)."""

    @contextlib.contextmanager
    def limit(seconds):
        def expire(signum, frame):
            raise TimeoutError(f"still running after {seconds} s")

        previous = signal.signal(signal.SIGALRM, expire)
        signal.setitimer(signal.ITIMER_REAL, seconds)
        try:
            yield
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)

    return limit

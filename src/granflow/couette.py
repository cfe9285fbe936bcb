"""Deprecated: moved to :mod:`granflow.flows.couette` (one module per flow); this alias will go."""

import warnings

from granflow.flows.couette import *  # noqa: F403
from granflow.flows.couette import __all__  # noqa: F401

warnings.warn(
    "granflow.couette moved to granflow.flows.couette; import it from there",
    DeprecationWarning,
    stacklevel=2,
)

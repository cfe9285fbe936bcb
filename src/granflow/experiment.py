"""Deprecated: moved to :mod:`granflow.flows.base` (one module per flow); this alias will go."""

import warnings

from granflow.flows.base import *  # noqa: F403
from granflow.flows.base import __all__  # noqa: F401

warnings.warn(
    "granflow.experiment moved to granflow.flows.base; import it from there",
    DeprecationWarning,
    stacklevel=2,
)

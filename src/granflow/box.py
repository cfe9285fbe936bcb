"""Deprecated: moved to :mod:`granflow.flows.box` (one module per flow); this alias will go."""

import warnings

from granflow.flows.box import *  # noqa: F403
from granflow.flows.box import __all__  # noqa: F401

warnings.warn(
    "granflow.box moved to granflow.flows.box; import it from there",
    DeprecationWarning,
    stacklevel=2,
)

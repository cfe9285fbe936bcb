"""granflow: event-driven simulation of rapid granular flows."""

__version__ = "0.1.0"

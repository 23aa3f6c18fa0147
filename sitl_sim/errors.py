"""The simulator's exception hierarchy: every error sitl_sim raises derives from SimError."""

from __future__ import annotations


class SimError(Exception):
    """Base of every error raised by the simulator."""


class RateMismatchError(SimError):
    """Plant, controller and loop rates do not divide each other exactly."""


class SolverBuildError(SimError):
    """The generated NMPC solver could not be built or loaded."""


class ConfigError(SimError):
    """Bad command-line or configuration value."""

"""The public path of sitl_sim's pytest plugin (entry point ``pytest11``); the code lives in
:mod:`sitl_sim.testing.pytest_plugin`. ``pytest_plugins = ["sitl_sim.pytest_plugin"]`` keeps
working for projects that load it by name."""

from sitl_sim.testing.pytest_plugin import *  # noqa: F403
from sitl_sim.testing.pytest_plugin import __all__ as __all__

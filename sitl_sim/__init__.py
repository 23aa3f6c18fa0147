"""PX4-like software-in-the-loop UAV simulator that speaks MAVLink and flies the paper NMPC.

``sitl_sim.Fleet`` (see ``sitl_sim.testing.fleet``) starts simulated vehicles for your own
tests; the
pytest plugin ``sitl_sim.pytest_plugin`` gives the fixtures ``sitl_fleet`` and
``sitl_vehicle``. Both are imported lazily: ``import sitl_sim`` stays light.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sitl_sim.process.truth import VehicleTruth
    from sitl_sim.testing.fleet import Fleet
    from sitl_sim.testing.fleet_vehicle import FleetVehicle

__all__ = ["Fleet", "FleetVehicle", "VehicleTruth"]

_LAZY = {
    "Fleet": "sitl_sim.testing.fleet",
    "FleetVehicle": "sitl_sim.testing.fleet_vehicle",
    "VehicleTruth": "sitl_sim.process.truth",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'sitl_sim' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(module), name)

"""The ground station's link layer: the only package of gcs that imports pymavlink."""

from __future__ import annotations

from gcs.link.connection import EndpointUrl, Link, Subscription
from gcs.link.tlog import TlogWriter
from gcs.link.vehicle_state import VehicleSnapshot, VehicleState, px4_mode_name
from gcs.track import TrackSample

__all__ = [
    "EndpointUrl",
    "Link",
    "Subscription",
    "TlogWriter",
    "TrackSample",
    "VehicleSnapshot",
    "VehicleState",
    "px4_mode_name",
]

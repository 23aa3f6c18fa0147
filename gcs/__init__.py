"""Fleet ground station: plan, assign, upload and watch UAV fleets over MAVLink."""

__version__ = "0.1.0"

"""What a vehicle speaks: its MAVLink endpoint and services (commands, mission, telemetry).

Also the link-side faults: signing, impairment and failure injection.
"""

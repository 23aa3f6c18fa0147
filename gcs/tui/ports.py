"""Free UDP port ranges for the embedded simulator (PX4 SITL's layout shifted by an offset)."""

from __future__ import annotations

import socket

from gcs.errors import LinkError

SIM_PORTS = (14540, 14580)
"""PX4 SITL's per-vehicle ports (API link out, vehicle in), shifted by the port offset."""


def _udp_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_port_offset(n_vehicles: int, start: int = 0, step: int = 100) -> int:
    """The first port offset whose simulator and ground-station ports are all free."""
    for offset in range(start, start + 40 * step, step):
        ports = [base + offset + i for base in SIM_PORTS for i in range(n_vehicles)]
        if all(_udp_free(p) for p in [*ports, 14550 + offset]):
            return offset
    raise LinkError("no free UDP port range for the simulator")

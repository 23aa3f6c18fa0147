"""The largest fleet ``gcs fly`` flies, from what the machine and the protocol allow; checked
when the mission is read, before anything starts (exit 2 naming the limit).

- System ids: each vehicle is one MAVLink system id in 1..255, and 255 is the ground
  station's own (:data:`gcs.link.connection.GCS_SYSTEM_ID`): at most 254 vehicles.
- Ports (embedded simulator): PX4 SITL's layout shifted by K (:mod:`sitl_sim.process.ports`). The
  ground station listens on vehicle i's API port 14540 + K + i; from vehicle 40 on that is
  the simulator's own listening port 14580 + K (:data:`gcs.run.sim_launcher.MAX_VEHICLES`).
- Threads: one receive thread per endpoint (an embedded fleet: one per vehicle, so at most
  40; with ``--connect``: one per URL), and the fleet-wide command and upload pools use at
  most 16 threads whatever the fleet's size.
"""

from __future__ import annotations

from gcs.errors import MissionError
from gcs.mission.spec import Mission
from gcs.run.sim_launcher import MAX_VEHICLES

MAVLINK_SYSTEM_IDS = 255
"""MAVLink system ids are 1..255."""
MAX_FLEET = MAVLINK_SYSTEM_IDS - 1
"""The most vehicles of one ``gcs fly``: system id 255 is the ground station's own."""


def max_fleet(*, embedded: bool) -> int:
    """The largest fleet ``gcs fly`` flies (``embedded``: on its own simulator)."""
    if not embedded:
        return MAX_FLEET
    return min(MAX_FLEET, MAX_VEHICLES)


def check_fleet_size(mission: Mission, *, embedded: bool) -> None:
    """MissionError (exit 2) naming the limit if the mission has more agents than
    :func:`max_fleet`."""
    n, most = len(mission.agents), max_fleet(embedded=embedded)
    if n <= most:
        return
    if embedded and most < MAX_FLEET:
        why = (
            f"the embedded simulator flies at most {most} vehicles (the ground station's UDP "
            f"ports 14540 + K + i would reach the simulator's 14580 + K); fly a larger fleet "
            "with --connect"
        )
    else:
        why = (
            f"gcs fly flies at most {most} vehicles (MAVLink system ids 1..{MAX_FLEET}; "
            f"{MAVLINK_SYSTEM_IDS} is the ground station's own)"
        )
    raise MissionError(str(mission.path), "agents", f"{n} agents: {why}")

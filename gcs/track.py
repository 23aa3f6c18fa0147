"""Recorded vehicle tracks as plain data (no pymavlink): what reports and plots read."""

from __future__ import annotations

from dataclasses import dataclass

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class TrackSample:
    """One recorded position of a vehicle."""

    t_wall_s: float
    """Ground-station monotonic time of reception, seconds."""
    t_boot_s: float
    """Vehicle's time since boot (simulated time for sitl_sim), seconds."""
    p_world_m: Vec3
    """Position, world frame, metres."""
    mission_seq: int
    """Mission item the vehicle was flying to (MISSION_CURRENT), -1 before any."""

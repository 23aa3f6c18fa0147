"""Mission files other ground stations read: QGroundControl ``.plan`` and ``QGC WPL 110``.

``.plan`` (JSON): items are SimpleItems whose ``params`` hold param1..4 then latitude,
longitude (degrees) and altitude; we write frame MAV_FRAME_GLOBAL (0, altitude AMSL), as
the JSON holds floats, and read 0/3 back as the _INT frames 5/6. PX4 keeps no home item,
so the file's items are the vehicle's items one to one (home goes in plannedHomePosition).
WPL 110: tab-separated ``seq current frame command p1 p2 p3 p4 lat lon alt autocontinue``;
row 0 is the home position (Mission Planner / ArduPilot convention), the items follow as
rows 1..n, and reading drops row 0 again.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gcs.errors import GcsError, OutputError
from gcs.frames import degE7, from_degE7
from gcs.mission.items import (
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MissionItem,
)

MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_QUADROTOR = 2
_TO_FLOAT_FRAME = {
    MAV_FRAME_GLOBAL_INT: MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: MAV_FRAME_GLOBAL_RELATIVE_ALT,
}
_TO_INT_FRAME = {v: k for k, v in _TO_FLOAT_FRAME.items()}
Lla = tuple[float, float, float]


class InterchangeError(GcsError):
    """A mission file that cannot be read."""


def qgc_plan(
    items: Sequence[MissionItem], home_lla: Lla, cruise_speed_mps: float = 1.0
) -> dict[str, Any]:
    """The QGroundControl .plan object of a mission."""
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "gcs",
        "mission": {
            "version": 2,
            "firmwareType": MAV_AUTOPILOT_PX4,
            "vehicleType": MAV_TYPE_QUADROTOR,
            "cruiseSpeed": cruise_speed_mps,
            "hoverSpeed": cruise_speed_mps,
            "globalPlanAltitudeMode": 2,
            "plannedHomePosition": list(home_lla),
            "items": [_plan_item(it) for it in items],
        },
        "geoFence": {"version": 2, "polygons": [], "circles": []},
        "rallyPoints": {"version": 2, "points": []},
    }


def _plan_item(it: MissionItem) -> dict[str, Any]:
    lat, lon = from_degE7(it.lat_e7), from_degE7(it.lon_e7)
    return {
        "type": "SimpleItem",
        "command": it.command,
        "frame": _TO_FLOAT_FRAME.get(it.frame, it.frame),
        "params": [*it.params, lat, lon, it.alt_m],
        "autoContinue": it.autocontinue,
        "doJumpId": it.seq + 1,
        "AMSLAltAboveTerrain": None,
        "Altitude": it.alt_m,
        "AltitudeMode": 2,
    }


def write_qgc_plan(
    path: Path, items: Sequence[MissionItem], home_lla: Lla, cruise_speed_mps: float = 1.0
) -> Path:
    """Write a .plan file."""
    text = json.dumps(qgc_plan(items, home_lla, cruise_speed_mps), indent=2)
    path.write_text(text + "\n", encoding="utf-8")
    return path


def read_qgc_plan(path: Path) -> list[MissionItem]:
    """Read the SimpleItems of a .plan file as mission items."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        if data.get("fileType") != "Plan":
            raise InterchangeError(f"{path}: not a QGroundControl plan (fileType is not 'Plan')")
        raw_items = data["mission"]["items"]
        items = [_from_plan_item(seq, raw) for seq, raw in enumerate(raw_items)]
    except InterchangeError:
        raise
    except (OSError, UnicodeDecodeError) as exc:
        raise InterchangeError(f"{path}: cannot read: {exc}") from None
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise InterchangeError(f"{path}: malformed .plan file: {exc!r}") from None
    if not items:
        raise InterchangeError(f"{path}: the plan holds no mission items")
    return items


def _from_plan_item(seq: int, raw: dict[str, Any]) -> MissionItem:
    if raw.get("type") != "SimpleItem":
        raise InterchangeError(f"item {seq}: only SimpleItem is supported, got {raw.get('type')}")
    p = [0.0 if v is None else float(v) for v in raw["params"]]
    if len(p) != 7:
        raise InterchangeError(f"item {seq}: params must hold 7 values, got {len(p)}")
    frame = int(raw["frame"])
    return MissionItem(
        seq=seq,
        command=int(raw["command"]),
        frame=_TO_INT_FRAME.get(frame, frame),
        params=(p[0], p[1], p[2], p[3]),
        lat_e7=degE7(p[4]),
        lon_e7=degE7(p[5]),
        alt_m=p[6],
        current=seq == 0,
        autocontinue=bool(raw.get("autoContinue", True)),
    )


def waypoints_text(items: Sequence[MissionItem], home_lla: Lla) -> str:
    """The ``QGC WPL 110`` text of a mission (row 0: home)."""
    home = MissionItem(0, MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL_INT, alt_m=home_lla[2])
    rows = ["QGC WPL 110", _wpl_row(0, home, home_lla[0], home_lla[1], current=True)]
    for it in items:
        lat, lon = from_degE7(it.lat_e7), from_degE7(it.lon_e7)
        rows.append(_wpl_row(it.seq + 1, it, lat, lon, current=False))
    return "\n".join(rows) + "\n"


def _wpl_row(seq: int, it: MissionItem, lat: float, lon: float, *, current: bool) -> str:
    frame = _TO_FLOAT_FRAME.get(it.frame, it.frame)
    fields = [str(seq), str(int(current)), str(frame), str(it.command)]
    fields += [f"{v:.8f}" for v in it.params]
    fields += [f"{lat:.8f}", f"{lon:.8f}", f"{it.alt_m:.6f}", str(int(it.autocontinue))]
    return "\t".join(fields)


def write_waypoints(path: Path, items: Sequence[MissionItem], home_lla: Lla) -> Path:
    """Write a WPL 110 file."""
    path.write_text(waypoints_text(items, home_lla), encoding="utf-8")
    return path


def read_waypoints(path: Path) -> list[MissionItem]:
    """Read a WPL 110 file; row 0 (home) is dropped, the rest renumbered from 0."""
    try:
        lines = [ln for ln in path.read_text(encoding="utf-8").splitlines() if ln.strip()]
    except (OSError, UnicodeDecodeError) as exc:
        raise InterchangeError(f"{path}: cannot read: {exc}") from None
    if not lines or not lines[0].startswith("QGC WPL 110"):
        raise InterchangeError(f"{path}: first line must be 'QGC WPL 110'")
    items: list[MissionItem] = []
    for n, line in enumerate(lines[2:], start=3):
        f = line.split("\t") if "\t" in line else line.split()
        if len(f) != 12:
            raise InterchangeError(f"{path}:{n}: expected 12 fields, got {len(f)}")
        try:
            frame = int(f[2])
            items.append(
                MissionItem(
                    seq=len(items),
                    command=int(f[3]),
                    frame=_TO_INT_FRAME.get(frame, frame),
                    params=(float(f[4]), float(f[5]), float(f[6]), float(f[7])),
                    lat_e7=degE7(float(f[8])),
                    lon_e7=degE7(float(f[9])),
                    alt_m=float(f[10]),
                    current=not items,
                    autocontinue=f[11].strip() != "0",
                )
            )
        except ValueError as exc:
            raise InterchangeError(f"{path}:{n}: {exc}") from None
    if not items:
        raise InterchangeError(f"{path}: no mission items after the home row")
    return items


def read_mission_file(path: Path) -> list[MissionItem]:
    """Read a .plan (JSON) or a WPL 110 file, chosen by content."""
    try:
        head = path.read_text(encoding="utf-8")[:64].lstrip()
    except (OSError, UnicodeDecodeError) as exc:
        raise InterchangeError(f"{path}: cannot read: {exc}") from None
    if head.startswith("QGC WPL"):
        return read_waypoints(path)
    return read_qgc_plan(path)


def write_mission_files(
    folder: Path,
    name: str,
    items: Sequence[MissionItem],
    home_lla: Lla,
    cruise_speed_mps: float,
    formats: Sequence[str] = ("plan", "waypoints"),
) -> list[Path]:
    """Write ``name.plan`` and/or ``name.waypoints`` into a folder (created if needed)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise OutputError(f"{folder}: not a folder (a file of that name is in the way)") from None
    except OSError as exc:
        raise OutputError(f"{folder}: cannot create the folder ({exc.strerror})") from None
    written = []
    if "plan" in formats:
        written.append(write_qgc_plan(folder / f"{name}.plan", items, home_lla, cruise_speed_mps))
    if "waypoints" in formats:
        written.append(write_waypoints(folder / f"{name}.waypoints", items, home_lla))
    return written

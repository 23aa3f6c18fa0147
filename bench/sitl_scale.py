"""Real-time factor that sitl-sim holds with N vehicles (hovering and flying missions).

For N = 1, 4, 16, 64 vehicles (NMPC at 20 Hz each, telemetry at the default PX4-like rates)
and two scenarios (hover at 2 m; a long back-and-forth mission), the simulator runs twice:
at --speed 1 (does it hold real time?) and free-running (--speed 1000: how much faster than
real time can it go?). The real-time factor is measured from the vehicles' own ATTITUDE
time_boot_ms as received on the ground-station port, over a wall-clock window after every
vehicle is airborne. Last: the paper's 4 vehicles at --speed 20. Prints a table and, last,
one JSON line. Usage: python bench/sitl_scale.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from pymavlink import mavutil

from gcs.frames import GeoOrigin, degE7
from gcs.mission.spec import DEFAULT_ORIGIN_LLA, load_mission

ROOT = Path(__file__).resolve().parent.parent
ORIGIN = GeoOrigin(*DEFAULT_ORIGIN_LLA)
OFFSET = 7000
ATTITUDE_ID = b"\x1e\x00\x00"
HEARTBEAT_ID = b"\x00\x00\x00"
MAV_STATE_EMERGENCY = 6


def start(args: list[str], n: int) -> subprocess.Popen[bytes]:
    cmd = [sys.executable, "-m", "sitl_sim", *args, "--port-offset", str(OFFSET)]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL)
    return proc


def stop(proc: subprocess.Popen[bytes]) -> None:
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(5)


def listen_gcs() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    sock.bind(("127.0.0.1", 14550 + OFFSET))
    sock.settimeout(0.2)
    return sock


def sim_times(
    sock: socket.socket, duration_s: float, crashed: set[int]
) -> dict[int, tuple[float, int]]:
    """Latest (wall time of receipt, ATTITUDE time_boot_ms) per system id; notes crashes."""
    latest: dict[int, tuple[float, int]] = {}
    end = time.monotonic() + duration_s
    while time.monotonic() < end:
        try:
            data = sock.recv(2048)
        except TimeoutError:
            continue
        if len(data) < 14 or data[0] != 0xFD:
            continue
        if data[7:10] == ATTITUDE_ID:
            latest[data[5]] = (time.monotonic(), struct.unpack_from("<I", data, 10)[0])
        elif data[7:10] == HEARTBEAT_ID and len(data) > 17 and data[17] == MAV_STATE_EMERGENCY:
            crashed.add(data[5])
    return latest


def connect(i: int) -> Any:
    """udpout to the vehicle's own port (its API port 14540 + i meets 14550 at i = 10)."""
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{14580 + OFFSET + i}", source_system=255)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        conn.mav.heartbeat_send(6, 8, 0, 0, 0)
        if conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5) is not None:
            return conn
    raise RuntimeError(f"vehicle {i} silent")


def command(conn: Any, sysid: int, cmd: int, *params: float) -> int:
    p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
    for _ in range(20):
        conn.mav.command_long_send(sysid, 1, cmd, 0, *p)
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.0)
        if ack is not None and ack.command == cmd and ack.result == 0:
            return 0
        time.sleep(0.3)
    raise RuntimeError(f"command {cmd} refused by {sysid}")


def upload(conn: Any, sysid: int, points: list[tuple[float, float, float]]) -> None:
    conn.mav.mission_count_send(sysid, 1, len(points), 0)
    while True:
        msg = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_ACK"], blocking=True, timeout=5)
        if msg is None:
            raise RuntimeError("mission upload stalled")
        if msg.get_type() == "MISSION_ACK":
            if msg.type != 0:
                raise RuntimeError(f"mission refused: {msg.type}")
            return
        lat, lon, _ = ORIGIN.world_to_global(points[msg.seq])
        cmd = 22 if msg.seq == 0 else 16
        conn.mav.mission_item_int_send(
            sysid,
            1,
            msg.seq,
            6,
            cmd,
            0,
            1,
            0,
            0,
            0,
            0,
            degE7(lat),
            degE7(lon),
            points[msg.seq][2],
            0,
        )


def back_and_forth(
    start_m: tuple[float, float, float], amplitude_m: float
) -> list[tuple[float, float, float]]:
    """Take-off to 1 m, then 40 legs between the start and a point amplitude_m north."""
    x, y, z = start_m
    pts = [(x, y, z + 1.0)]
    for k in range(40):
        pts.append((x, y + (amplitude_m if k % 2 == 0 else 0.0), z + 1.0))
    return pts


def fly(
    n: int, starts: list[tuple[float, float, float]], scenario: str, amplitude_m: float
) -> list[Any]:
    conns = [connect(i) for i in range(n)]
    for i, conn in enumerate(conns):
        if scenario == "mission":
            upload(conn, i + 1, back_and_forth(starts[i], amplitude_m))
        command(conn, i + 1, 400, 1.0)
        if scenario == "mission":
            command(conn, i + 1, 300, 0.0)
        else:
            command(conn, i + 1, 22, *[0.0] * 6, ORIGIN.alt_m + starts[i][2] + 1.0)
    return conns


def measure(
    args: list[str],
    n: int,
    starts: list[tuple[float, float, float]],
    scenario: str,
    window_s: float,
    amplitude_m: float = 8.0,
) -> tuple[float, int]:
    """(real-time factor of the slowest vehicle, crashed vehicles) over window_s."""
    sock = listen_gcs()
    proc = start(args, n)
    crashed: set[int] = set()
    try:
        conns = fly(n, starts, scenario, amplitude_m)
        time.sleep(1.0)
        first = sim_times(sock, 0.5, crashed)
        last = sim_times(sock, window_s, crashed)
        for c in conns:
            c.close()
        common = [s for s in first if s in last]
        if len(common) < n:
            raise RuntimeError(f"only {len(common)} of {n} vehicles reported attitude")
        rtf = min((last[s][1] - first[s][1]) / 1000.0 / (last[s][0] - first[s][0]) for s in common)
        return rtf, len(crashed)
    finally:
        stop(proc)
        sock.close()


GRID_SPACING_M = 10.0
"""Start grid spacing: wider than the mission legs, so that no two vehicles' legs cross
(the simulator crashes vehicles whose bodies touch)."""


def grid_starts(n: int) -> list[tuple[float, float, float]]:
    side = max(1, int(n**0.5 + 0.999))
    d = GRID_SPACING_M
    return [(d * (i % side), d * (i // side), 0.0) for i in range(n)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="N = 1, 4, 16 only, short windows")
    opts = ap.parse_args()
    counts = [1, 4, 16] if opts.quick else [1, 4, 16, 64]
    window = 4.0 if opts.quick else 8.0
    rows: list[dict[str, Any]] = []
    print(f"{'N':>4} {'scenario':>8} {'RTF @speed 1':>13} {'max RTF':>8} {'crashed':>8}")
    for n in counts:
        starts = grid_starts(n)
        base = ["--vehicles", str(n)]
        for s in starts:
            base += ["--start-m", ",".join(f"{v:g}" for v in s)]
        for scenario in ("hover", "mission"):
            rt, c1 = measure([*base, "--speed", "1"], n, starts, scenario, window)
            mx, c2 = measure([*base, "--speed", "1000"], n, starts, scenario, window)
            row = {"n": n, "scenario": scenario, "rtf_speed_1": rt, "max_rtf": mx}
            row["crashed"] = max(c1, c2)
            rows.append(row)
            print(f"{n:>4} {scenario:>8} {rt:>13.2f} {mx:>8.2f} {row['crashed']:>8}", flush=True)
    mission_path = ROOT / "missions" / "paper_4uav.toml"
    paper: dict[str, Any] = {}
    if mission_path.is_file():
        mission = load_mission(mission_path)
        starts = [a.start_m for a in mission.agents]
        args = ["--mission", str(mission_path), "--speed", "20"]
        rtf, crashed = measure(args, len(starts), starts, "mission", window, amplitude_m=0.6)
        paper = {"mission": mission_path.name, "speed": 20, "rtf": rtf, "crashed": crashed}
        print(f"paper 4 vehicles at --speed 20: RTF {rtf:.2f} (target 20), crashed {crashed}")
    else:
        print(f"paper mission {mission_path} missing: skipped")
    n64 = [r for r in rows if r["n"] == 64]
    result = {
        "cores": os.cpu_count(),
        "rows": rows,
        "paper_speed_20": paper,
        "target_64_real_time": bool(n64) and all(r["rtf_speed_1"] >= 0.98 for r in n64),
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())

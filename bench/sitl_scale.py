"""Real-time factor that sitl-sim holds with N vehicles (hovering and flying missions).

For N = 1, 4, 16, 64 vehicles (NMPC at 20 Hz each, telemetry at the default PX4-like rates)
and two scenarios (hover at 2 m; a long back-and-forth mission), the simulator runs twice:
at --speed 1 (does it hold real time?) and free-running (--speed 1000: how much faster than
real time can it go?). The real-time factor is measured from the vehicles' own ATTITUDE
time_boot_ms as received on the ground-station port, over a wall-clock window after every
vehicle is airborne. Then the avoidance scenario (issue 13): the same missions with
``CA_ENABLE = 1`` at N = 16 and 64 (the grid's neighbours come within 2 m of each other, so
every vehicle flies the avoiding NMPC with neighbours over the radio, also between the
worker processes), repeated and reported as medians. That friendly case never needs an
avoiding solve (the plain paths keep their distance); next to it the conflict case
(``ca-cross``): neighbouring columns fly east-west head-on towards points 1 m apart, so every
pair must avoid on every leg. Last: the paper's 4 vehicles at --speed 20. Prints a table and,
last, one JSON line. Usage: python bench/sitl_scale.py [--quick] [--avoid-only]
[--avoid-counts 16,64] [--repeat R] [--window S]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import statistics
import struct
import subprocess
import sys
import tempfile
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


def item_int(conn: Any, sysid: int, seq: int, point: tuple[float, float, float]) -> None:
    lat, lon, _ = ORIGIN.world_to_global(point)
    cmd = 22 if seq == 0 else 16
    conn.mav.mission_item_int_send(
        sysid, 1, seq, 6, cmd, 0, 1, 0, 0, 0, 0, degE7(lat), degE7(lon), point[2], 0
    )


def upload_all(conns: list[Any], missions: list[list[tuple[float, float, float]]]) -> None:
    """Upload every vehicle's mission at once, answering whichever vehicle asks next (one
    after the other, a worker stepping many vehicles answers one request per vehicle per
    tick: 64 missions of 41 items took minutes when free-running)."""
    for i, (conn, points) in enumerate(zip(conns, missions, strict=True)):
        conn.mav.mission_count_send(i + 1, 1, len(points), 0)
    pending = set(range(len(conns)))
    last = time.monotonic()
    while pending:
        heard = False
        for i in sorted(pending):
            msg = conns[i].recv_match(type=["MISSION_REQUEST_INT", "MISSION_ACK"], blocking=False)
            if msg is None:
                continue
            heard = True
            if msg.get_type() == "MISSION_ACK":
                if msg.type != 0:
                    raise RuntimeError(f"mission of vehicle {i + 1} refused: {msg.type}")
                pending.discard(i)
            else:
                item_int(conns[i], i + 1, msg.seq, missions[i][msg.seq])
        now = time.monotonic()
        if heard:
            last = now
        elif now - last > 10.0:
            raise RuntimeError(f"mission upload stalled ({len(pending)} vehicles)")
        else:
            time.sleep(0.0005)


def back_and_forth(
    start_m: tuple[float, float, float], amplitude_m: float
) -> list[tuple[float, float, float]]:
    """Take-off to 1 m, then 40 legs between the start and a point amplitude_m north."""
    x, y, z = start_m
    pts = [(x, y, z + 1.0)]
    for k in range(40):
        pts.append((x, y + (amplitude_m if k % 2 == 0 else 0.0), z + 1.0))
    return pts


def crossing(
    start_m: tuple[float, float, float], column: int, reach_m: float
) -> list[tuple[float, float, float]]:
    """Take-off to 1 m, then 40 legs east-west: even columns go reach_m east and back, odd
    ones reach_m west, so two neighbouring columns meet head-on on every outbound leg."""
    x, y, z = start_m
    sign = 1.0 if column % 2 == 0 else -1.0
    pts = [(x, y, z + 1.0)]
    for k in range(40):
        pts.append((x + (sign * reach_m if k % 2 == 0 else 0.0), y, z + 1.0))
    return pts


def fly(
    n: int, starts: list[tuple[float, float, float]], scenario: str, amplitude_m: float
) -> list[Any]:
    conns = [connect(i) for i in range(n)]
    side = max(1, int(n**0.5 + 0.999))
    if scenario == "mission":
        upload_all(conns, [back_and_forth(s, amplitude_m) for s in starts])
    elif scenario == "cross":
        upload_all(conns, [crossing(s, i % side, amplitude_m) for i, s in enumerate(starts)])
    for i, conn in enumerate(conns):
        command(conn, i + 1, 400, 1.0)
        if scenario in ("mission", "cross"):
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


CA_GRID_SPACING_M = 4.0
"""Start grid spacing of the avoidance scenario: every vehicle's grid neighbours (diagonals
too) are within CA_RADIUS_M (5 m) + CA_DIST_M of it, so interior vehicles fill all six
neighbour slots of the avoiding NMPC on every tick."""
CA_AMPLITUDE_M = 2.0
"""Leg length of the avoidance scenario: vehicles of one column stay CA_GRID_SPACING_M -
CA_AMPLITUDE_M = 2 m apart whatever their phase (separation CA_DIST_M = 1 m)."""


def grid_starts(n: int, spacing_m: float = GRID_SPACING_M) -> list[tuple[float, float, float]]:
    side = max(1, int(n**0.5 + 0.999))
    d = spacing_m
    return [(d * (i % side), d * (i // side), 0.0) for i in range(n)]


def worker_stats(log_dir: Path) -> dict[str, Any]:
    """Avoiding solves, brakes and the closest approach over the workers' stats files."""
    files = sorted(log_dir.glob("worker-*.json"))
    stats = [json.loads(f.read_text()) for f in files]
    return {
        "ca_avoiding_solves": sum(int(s.get("ca_avoiding_solves", 0)) for s in stats),
        "ca_plain_kept": sum(int(s.get("ca_plain_kept", 0)) for s in stats),
        "ca_brakes": sum(int(s.get("ca_brakes", 0)) for s in stats),
        "closest_approach_m": min((float(s["closest_approach_m"]) for s in stats), default=None),
        "tick_ms_median": [s.get("tick_ms_median") for s in stats],
    }


CROSS_REACH_M = 1.5
"""Leg of the conflict case: columns CA_GRID_SPACING_M apart head for points 1 m apart."""


def measure_avoid(n: int, speed: float, window_s: float, cross: bool = False) -> dict[str, Any]:
    """One run of the avoidance scenario: missions with CA_ENABLE = 1 on the dense grid
    (``cross``: the conflict case)."""
    starts = grid_starts(n, CA_GRID_SPACING_M)
    args = ["--vehicles", str(n), "--speed", f"{speed:g}", "--param", "CA_ENABLE=1"]
    for s in starts:
        args += ["--start-m", ",".join(f"{v:g}" for v in s)]
    with tempfile.TemporaryDirectory(prefix="sitl-scale-") as tmp:
        scenario, leg_m = ("cross", CROSS_REACH_M) if cross else ("mission", CA_AMPLITUDE_M)
        rtf, crashed = measure([*args, "--log-dir", tmp], n, starts, scenario, window_s, leg_m)
        out = {"rtf": rtf, "crashed": crashed, **worker_stats(Path(tmp))}
    return out


def avoid_rows(
    counts: list[int], repeat: int, window_s: float, cross: bool = False
) -> list[dict[str, Any]]:
    """The avoidance scenario (``cross``: its conflict case) at each N: medians over
    ``repeat`` runs at --speed 1 and 1000."""
    rows: list[dict[str, Any]] = []
    for n in counts:
        rt = [measure_avoid(n, 1.0, window_s, cross) for _ in range(repeat)]
        mx = [measure_avoid(n, 1000.0, window_s, cross) for _ in range(repeat)]
        runs = rt + mx
        row = {
            "n": n,
            "scenario": "ca-cross" if cross else "mission+ca",
            "rtf_speed_1": statistics.median(r["rtf"] for r in rt),
            "max_rtf": statistics.median(r["rtf"] for r in mx),
            "rtf_speed_1_runs": [round(r["rtf"], 3) for r in rt],
            "max_rtf_runs": [round(r["rtf"], 3) for r in mx],
            "crashed": max(r["crashed"] for r in runs),
            "ca_avoiding_solves": min(r["ca_avoiding_solves"] for r in runs),
            "ca_with_neighbours": min(r["ca_avoiding_solves"] + r["ca_plain_kept"] for r in runs),
            "ca_brakes": max(r["ca_brakes"] for r in runs),
            "closest_approach_m": min(
                (r["closest_approach_m"] for r in runs if r["closest_approach_m"] is not None),
                default=None,
            ),
        }
        rows.append(row)
        print(
            f"{n:>4} {'ca-cross' if cross else 'ca':>8} {row['rtf_speed_1']:>13.2f} "
            f"{row['max_rtf']:>8.2f} "
            f"{row['crashed']:>8}   solves with neighbours >= {row['ca_with_neighbours']} "
            f"(avoiding >= {row['ca_avoiding_solves']}), "
            f"brakes <= {row['ca_brakes']}, closest {row['closest_approach_m']}",
            flush=True,
        )
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="N = 1, 4, 16 only, short windows")
    ap.add_argument(
        "--avoid-only", action="store_true", help="only the avoidance scenario (CA_ENABLE=1)"
    )
    ap.add_argument(
        "--avoid-counts", default="16,64", help="vehicle counts of the avoidance scenario"
    )
    ap.add_argument("--repeat", type=int, default=3, help="runs per avoidance row (median)")
    ap.add_argument("--window", type=float, default=None, help="measuring window, s")
    opts = ap.parse_args()
    counts = [1, 4, 16] if opts.quick else [1, 4, 16, 64]
    window = opts.window or (4.0 if opts.quick else 8.0)
    avoid_counts = [int(c) for c in opts.avoid_counts.split(",") if c.strip()]
    rows: list[dict[str, Any]] = []
    print(f"{'N':>4} {'scenario':>8} {'RTF @speed 1':>13} {'max RTF':>8} {'crashed':>8}")
    for n in [] if opts.avoid_only else counts:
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
    avoidance = avoid_rows(avoid_counts, max(1, opts.repeat), window)
    crossing_rows = avoid_rows(avoid_counts, max(1, opts.repeat), window, cross=True)
    mission_path = ROOT / "missions" / "paper_4uav.toml"
    paper: dict[str, Any] = {}
    if opts.avoid_only:
        pass
    elif mission_path.is_file():
        mission = load_mission(mission_path)
        starts = [a.start_m for a in mission.agents]
        args = ["--mission", str(mission_path), "--speed", "20"]
        rtf, crashed = measure(args, len(starts), starts, "mission", window, amplitude_m=0.6)
        paper = {"mission": mission_path.name, "speed": 20, "rtf": rtf, "crashed": crashed}
        print(f"paper 4 vehicles at --speed 20: RTF {rtf:.2f} (target 20), crashed {crashed}")
    else:
        print(f"paper mission {mission_path} missing: skipped")
    n64 = [r for r in rows if r["n"] == 64]
    ca64 = [r for r in avoidance if r["n"] == 64]
    result = {
        "cores": os.cpu_count(),
        "load_avg_1m": os.getloadavg()[0],
        "rows": rows,
        "avoidance": avoidance,
        "avoidance_conflict": crossing_rows,
        "paper_speed_20": paper,
        "target_64_real_time": bool(n64) and all(r["rtf_speed_1"] >= 0.98 for r in n64),
        "target_64_avoidance_real_time": bool(ca64) and all(r["rtf_speed_1"] >= 0.98 for r in ca64),
        "target_64_avoidance_conflict_real_time": any(r["n"] == 64 for r in crossing_rows)
        and all(r["rtf_speed_1"] >= 0.98 for r in crossing_rows if r["n"] == 64),
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())

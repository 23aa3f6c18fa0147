"""``gcs fly``: plan, assign, upload and fly a mission on simulated or real vehicles.

Exit codes: 0 every assigned vehicle reached its goal and landed (after a re-assignment:
every goal was reached by some vehicle; a routes mission: every goal was served), none
crashed or stayed lost; 3 every goal was
served, but some vehicle crashed or was lost (report.json's outcome "served_with_losses");
1 the flight failed (goals not served, a vehicle missing, refused a mission or command, a
timeout, a resumed run whose vehicles hold other missions: the run is left as it was, to be
resumed again); 2 bad input
(mission file, mission-file to fly, unreachable goal without --allow-partial, a missing, empty
or malformed signing key file, a run folder whose state.json cannot be resumed, options given
with --resume that contradict the run's recorded settings).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from gcs.errors import AssignmentError, LinkError, MissionError, PlanningError


def add_parser(subparsers: Any) -> None:
    """Register ``gcs fly``."""
    p = subparsers.add_parser(
        "fly",
        help="plan, upload and fly a mission on simulated or real vehicles",
        description=(
            "Plan and assign the mission (D*+ and Hungarian; or, with [planner] assignment = "
            "\"routes\", each vehicle's sequence of goals), upload each vehicle's path, fly "
            "them and write a run folder (plan.json, .tlog per vehicle, events.jsonl, "
            "report.json, report.png, .plan/.waypoints). Without --connect it starts sitl-sim."
        ),
    )
    p.add_argument("mission", type=Path, nargs="?", help="mission file (TOML)")
    p.add_argument(
        "--connect", metavar="URL", help="fly running vehicles, e.g. udpin:0.0.0.0:14550"
    )
    p.add_argument(
        "--speed", type=float, default=None, help="simulation speed-up (embedded sim; default 1)"
    )
    p.add_argument(
        "--port-offset", type=_port_offset, default="auto", metavar="K|auto",
        help="UDP port offset K of the embedded sim (PX4 SITL's ports + K). auto (default): a "
        "free block, locked while the sim runs, never 0 (PX4 SITL's own); K: exactly that "
        "block (0 = PX4 SITL's ports), an error if it is taken",
    )  # fmt: skip
    p.add_argument("--out", type=Path, help="run folder (default runs/<timestamp>/)")
    p.add_argument("--json", action="store_true", help="print the report object as JSON")
    p.add_argument("--allow-partial", action="store_true", help="fly the goals that can be reached")
    p.add_argument("--timeout", type=float, metavar="S", help="wall-clock limit of the flight")
    p.add_argument("--connect-timeout", type=float, metavar="S", help="wait this long for vehicles")
    p.add_argument("--mission-file", type=Path, help="fly this .plan/.waypoints on one vehicle")
    p.add_argument(
        "--go-on", action="store_true", help="with --no-reassign: keep flying when one is lost"
    )
    p.add_argument(
        "--no-reassign",
        action="store_true",
        help="do not re-assign open goals when a vehicle is lost or crashes (land the others; "
        "routes: the others finish their routes, the lost vehicle's goals stay unserved)",
    )
    p.add_argument(
        "--no-deconflict",
        action="store_true",
        help="fly the bare D*+ plan without its schedule (no start delays, no re-planned "
        "paths; for tests of the onboard layer and comparisons)",
    )
    p.add_argument(
        "--lost-after", type=float, default=None, metavar="S",
        help="declare a vehicle lost after S wall-clock seconds in which nothing was heard "
        "from it (any message counts, not only heartbeats; default 3)",
    )  # fmt: skip
    p.add_argument(
        "--signing-key-file", type=Path, metavar="FILE",
        help="sign MAVLink 2 with this key: 32 raw bytes, or a passphrase (SHA-256, as MAVProxy)",
    )  # fmt: skip
    p.add_argument(
        "--resume", type=Path, metavar="RUN_DIR",
        help="go on with the flight of a run folder whose ground station stopped, with the "
        "run's recorded settings (options that contradict them are refused; "
        "--signing-key-file, --timeout and --connect-timeout are used)",
    )  # fmt: skip


DEFAULT_SPEED = 1.0
DEFAULT_LOST_AFTER_S = 3.0
MAX_PORT_OFFSET = 65535 - 14580 - 255
"""Largest --port-offset that keeps every vehicle port (14580 + K + i) a valid UDP port."""


def _port_offset(text: str) -> int | None:
    """``--port-offset``: ``auto`` (None: a free block) or a whole number K."""
    if text.strip().lower() == "auto":
        return None
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not auto or a whole number: {text!r}") from None


def _bad_numbers(args: argparse.Namespace) -> str | None:
    """The first numeric option that is not a finite positive number (or a valid offset)."""
    for flag, value in (
        ("--speed", args.speed),
        ("--timeout", args.timeout),
        ("--lost-after", args.lost_after),
        ("--connect-timeout", args.connect_timeout),
    ):
        if value is not None and not (math.isfinite(value) and value > 0):
            return f"{flag} must be a finite number > 0, got {value}"
    offset = args.port_offset
    if offset is not None and not 0 <= offset <= MAX_PORT_OFFSET:
        return f"--port-offset must be in 0..{MAX_PORT_OFFSET}, got {offset}"
    return None


def _honour_ctrl_c() -> None:
    """Ctrl-C (SIGINT) always means hold, then land: also when gcs fly was started with
    SIGINT ignored, as a shell without job control starts ``gcs fly ... &`` (a script, a
    service); the interrupt was then lost and every wait ran to its timeout."""
    import signal

    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def run(args: argparse.Namespace) -> int:
    """Fly; returns the exit code."""
    _honour_ctrl_c()
    from gcs.core.flight import Flight, FlyOptions
    from gcs.link.connection import EndpointUrl
    from gcs.mission.interchange import read_mission_file
    from gcs.mission.spec import load_mission
    from gcs.run.fly_limits import check_fleet_size
    from gcs.signing.key import load_signing_key

    problem = _bad_numbers(args)
    if problem:
        print(f"gcs: error: {problem}", file=sys.stderr)
        return 2
    if (args.mission is None) == (args.resume is None):
        print("gcs: error: give a MISSION file or --resume RUN_DIR (one of them)", file=sys.stderr)
        return 2
    key = load_signing_key(args.signing_key_file) if args.signing_key_file else None
    if args.resume is not None:
        return _resume(args, key)
    mission = load_mission(args.mission)
    check_fleet_size(mission, embedded=args.connect is None)  # too large: exit 2, at once
    if args.mission_file is not None:
        read_mission_file(args.mission_file)  # bad input fails here, before anything starts
    try:
        for url in (args.connect or "").split(","):
            if url.strip():
                EndpointUrl.parse(url)
    except LinkError as exc:
        print(f"gcs: error: {exc}", file=sys.stderr)
        return 2
    ports = None
    if args.connect is None:  # the embedded simulator's ports, before anything starts
        from gcs.run.sim_launcher import reserve_ports

        ports = reserve_ports(len(mission.agents), args.port_offset)  # taken: exit 2
    options = FlyOptions(
        connect=args.connect,
        speed=args.speed if args.speed is not None else DEFAULT_SPEED,
        out=args.out,
        allow_partial=args.allow_partial,
        timeout_s=args.timeout,
        connect_timeout_s=args.connect_timeout,
        port_offset=args.port_offset,
        mission_file=args.mission_file,
        go_on_after_fault=args.go_on,
        reassign=not args.no_reassign,
        lost_after_s=args.lost_after if args.lost_after is not None else DEFAULT_LOST_AFTER_S,
        signing_key=key,
        deconflict=not args.no_deconflict,
    )
    return _fly(args, lambda bus: Flight(mission, options, bus, ports=ports))


def _resume(args: argparse.Namespace, key: Any) -> int:
    """``--resume``: the recorded settings; the ones given must agree (exit 2 otherwise)."""
    from gcs.core.flight import FlyOptions
    from gcs.core.resume import GivenSettings, resumed_flight

    options = FlyOptions(timeout_s=args.timeout, connect_timeout_s=args.connect_timeout)
    given = GivenSettings(
        speed=args.speed,
        lost_after_s=args.lost_after,
        reassign=False if args.no_reassign else None,
        go_on_after_fault=True if args.go_on else None,
        allow_partial=True if args.allow_partial else None,
        connect=args.connect,
        port_offset=args.port_offset,
        mission_file=args.mission_file,
        out=args.out,
    )
    return _fly(args, lambda bus: resumed_flight(args.resume, bus, options, given, key))


def _fly(args: argparse.Namespace, make: Any) -> int:
    from gcs.cli.fly_view import make_view
    from gcs.core.events import EventBus
    from gcs.link.heartbeat import gcs_heartbeats
    from gcs.run.folder import json_safe
    from gcs.run.signals import survive_hangup, terminate_as_interrupt

    bus = EventBus()
    view = make_view(sys.stderr if args.json else sys.stdout)
    bus.subscribe(survive_hangup(view))  # a closed terminal must not fail the landing
    try:
        with terminate_as_interrupt():  # SIGTERM, SIGHUP: what Ctrl-C does
            flight = make(bus)
            with gcs_heartbeats(lambda: flight.core.link):
                outcome = flight.run()
    finally:
        survive_hangup(lambda _: view.close())(None)
    if args.json and outcome.report is not None:
        print(json.dumps(json_safe(outcome.report), indent=2))
    out = sys.stderr if args.json else sys.stdout
    if outcome.report is not None:
        print(f"report: {outcome.run_dir / 'report.json'}", file=out)
    print(f"run folder: {outcome.run_dir}", file=out)
    if outcome.error is not None:
        print(f"gcs: error: {outcome.error}", file=sys.stderr)
        if outcome.retry is not None:
            print(f"gcs: the run is left as it was (no report); retry: {outcome.retry}",
                  file=sys.stderr)  # fmt: skip
        bad_input = (MissionError, PlanningError, AssignmentError)
        return 2 if isinstance(outcome.error, bad_input) else 1
    return int(outcome.exit_code)  # 0 success, 3 goals served with losses, 1 failed

"""``gcs tui MISSION.toml [--connect URL] [--speed K]``: the operator console.

Like ``gcs fly`` it starts the simulator for the mission's agents itself when no ``--connect``
is given, and stops it on exit: on quit, on SIGTERM or SIGHUP (a closed terminal: the console
quits, exit code 128 + the signal), and after a crash of the console; a console killed
outright leaves a simulator that notices its parent is gone (``--exit-with-parent``).
Textual is imported only here and in :mod:`gcs.tui`.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
from typing import Any

from gcs.mission.spec import load_mission


def add_parser(subparsers: Any) -> None:
    """Register ``gcs tui``."""
    p = subparsers.add_parser(
        "tui",
        help="the operator console (Textual)",
        description=(
            "Operator console: map, fleet table, cost matrix and event log; plan, assign, "
            "upload, go, hold, land, return to launch and abort by key or command palette "
            '(ctrl+p). A routes mission ([planner] assignment = "routes") shows each '
            "vehicle's route and the goals served; R re-routes the goals left after a loss. "
            "Without --connect it starts sitl-sim for the mission's agents."
        ),
    )
    p.add_argument("mission", help="mission file (TOML)")
    p.add_argument(
        "--connect",
        metavar="URL",
        help="fly vehicles that are already running, e.g. udpin:0.0.0.0:14550 (comma-separated)",
    )
    p.add_argument(
        "--speed",
        type=float,
        default=1.0,
        metavar="K",
        help="simulation speed factor of the embedded simulator (default 1)",
    )
    p.add_argument("--no-link", action="store_true", help="plan only: no simulator, no vehicles")
    p.add_argument(
        "--signing-key-file", metavar="FILE",
        help="sign MAVLink 2 with this key (32 raw bytes, or a passphrase hashed with SHA-256 "
        "as MAVProxy does); the embedded simulator gets the same key; never printed",
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    """Load the mission (bad input fails before the screen opens), then run the console."""
    from gcs.errors import GcsError
    from gcs.run.signals import call_on_terminate
    from gcs.tui.app import GcsApp

    mission = load_mission(args.mission)
    if not (math.isfinite(args.speed) and args.speed > 0):
        raise GcsError(f"--speed must be a finite number > 0, got {args.speed:g}")
    if args.connect is not None:
        from gcs.link.connection import EndpointUrl

        for url in args.connect.split(","):
            EndpointUrl.parse(url)
    key = None
    if args.signing_key_file is not None:
        from gcs.signing.key import load_signing_key

        key = load_signing_key(args.signing_key_file)  # a bad file: one line, exit 2
    backend = None
    if not args.no_link:
        from gcs.tui.core_adapter import CoreBackend

        backend = CoreBackend(mission, connect=args.connect, speed=args.speed, signing_key=key)
    app = GcsApp(mission.path, backend)
    received: list[int] = []
    try:
        with call_on_terminate(app.exit_on_signal) as received:  # SIGTERM, SIGHUP: quit
            app.run()
    finally:  # the simulator ends with the console, whatever ended it (also a crash)
        if backend is not None:
            backend.close()
        if signal.SIGHUP in received:
            # the terminal is gone: Textual's input thread can spin on the dead tty and keep
            # the process alive after the console quit; nothing is left to write, so leave
            os._exit(128 + signal.SIGHUP)
    return 128 + received[0] if received else 0

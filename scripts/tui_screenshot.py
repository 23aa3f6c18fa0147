"""Regenerate docs/tui.svg: the operator console flying the paper's mission (real simulator).

    /work/venv/bin/python scripts/tui_screenshot.py [--out docs/tui.svg] [--size 160x48]

Starts the embedded simulator at --speed 4, plans, uploads, goes, waits until every vehicle
has flown a few metres, and saves Textual's SVG screenshot.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs.mission.spec import load_mission  # noqa: E402
from gcs.tui.app import GcsApp  # noqa: E402
from gcs.tui.core_adapter import CoreBackend  # noqa: E402


async def _until(pilot: object, cond: object, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():  # type: ignore[operator]
        if time.monotonic() > deadline:
            raise SystemExit(f"timed out waiting for {what}")
        await pilot.pause(0.2)  # type: ignore[attr-defined]


def _done(app: GcsApp, action: str) -> bool:
    return any(h[0] == action and h[1] for h in app.history)


async def shoot(out: Path, size: tuple[int, int]) -> None:
    mission = load_mission(ROOT / "missions" / "paper_4uav.toml")
    app = GcsApp(mission.path, CoreBackend(mission, connect=None, speed=4.0))
    starts = {a.id: a.start_m for a in mission.agents}
    async with app.run_test(size=size) as pilot:
        await _until(pilot, lambda: _done(app, "connect"), 180, "the vehicles")
        for key, action in (("p", "plan"), ("u", "upload"), ("g", "go")):
            await pilot.press(key)
            await _until(pilot, lambda a=action: _done(app, a), 120, action)  # type: ignore[misc]

        def flown() -> bool:
            vs = app.controller.latest
            return all(v.p_world_m and math.dist(v.p_world_m, starts[v.agent]) > 3.0 for v in vs)

        await _until(pilot, flown, 60, "the vehicles to fly 3 m")
        await pilot.pause(1.5)
        svg = app.export_screenshot(title="gcs tui missions/paper_4uav.toml")
        out.write_text(svg, encoding="utf-8")
        await pilot.press("x")  # abort: land them before the simulator stops
        await pilot.pause(0.5)
        await pilot.press("y")
        await pilot.pause(1.0)
    print(f"wrote {out}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "tui.svg")
    ap.add_argument("--size", default="160x48", help="columns x rows")
    args = ap.parse_args()
    cols, rows = (int(v) for v in args.size.split("x"))
    asyncio.run(shoot(args.out, (cols, rows)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Pilot tests of ``gcs tui`` driving real sitl-sim processes over loopback, accelerated.

Plan shows the cost matrix and the assignment; go makes the vehicles move on the map and in
the fleet table; abort asks first and then lands them (at 80 x 24). A vehicle that stops
sending (its simulator worker process is stopped with SIGSTOP) turns its row red, and back
when it talks again (at 200 x 60, flying vehicles that run with ``--connect``).
"""

from __future__ import annotations

import asyncio
import contextlib
import fcntl
import math
import os
import pty
import re
import select
import signal
import struct
import subprocess
import sys
import termios
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from rich.console import Group
from rich.table import Table
from rich.text import Text

from gcs.mission.spec import load_mission
from gcs.tui.app import GcsApp
from gcs.tui.confirm import ConfirmAbort, ConfirmAbortVehicle, ConfirmQuit
from gcs.tui.core_adapter import CoreBackend
from gcs.tui.palette import QUIET_STYLE
from gcs.tui.widgets.cost_matrix import CHOSEN_STYLE, CostMatrix
from gcs.tui.widgets.event_log import EventLog
from gcs.tui.widgets.fleet_table import FleetTable
from gcs.tui.widgets.map_view import MapView
from sitl_sim import Fleet

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "missions" / "paper_4uav.toml"
CONNECT_S = 150.0  # the very first sitl-sim start may build the NMPC solver


async def wait_until(pilot: Any, cond: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            log = "\n".join(pilot.app.query_one(EventLog).plain_lines[-25:])
            raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what}\n{log}")
        await pilot.pause(0.1)


def finished(app: GcsApp, action: str) -> tuple[str, bool, str] | None:
    return next((h for h in app.history if h[0] == action), None)


async def run_action(pilot: Any, key: str, action: str, timeout_s: float) -> None:
    """Press a key and wait for the action to succeed."""
    app: GcsApp = pilot.app
    app.history.clear()
    await pilot.press(key)
    await wait_until(pilot, lambda: finished(app, action) is not None, timeout_s, action)
    result = finished(app, action)
    assert result is not None and result[1], f"{action} failed: {result}"


def map_labels(map_view: MapView) -> dict[str, tuple[int, int]]:
    """Cell of every vehicle label (digits) on the rendered map."""
    found: dict[str, tuple[int, int]] = {}
    for y in range(map_view.size.height):
        text = map_view.render_line(y).text
        for x, ch in enumerate(text):
            if ch.isdigit():
                found[ch] = (x, y)
    return found


async def assert_panels_fit(pilot: Any, n_vehicles: int) -> None:
    """Every panel is on screen with room for its content; all fleet rows are visible."""
    app: GcsApp = pilot.app
    fleet = app.query_one(FleetTable)
    rows_shown = n_vehicles + 3  # header, rows, border
    await wait_until(pilot, lambda: fleet.region.height >= rows_shown, 10, "the fleet layout")
    screen = app.screen.region
    for widget_id in ("map", "costs", "log", "fleet"):
        region = app.query_one(f"#{widget_id}").region
        assert region.width >= 10 and region.height >= 3, (widget_id, region)
        assert screen.contains_region(region), (widget_id, region, screen)
    assert fleet.virtual_size.width <= fleet.region.width  # no hidden column


def chosen_cells(costs: CostMatrix) -> set[tuple[int, int]]:
    """(agent, goal) of every highlighted entry of the shown matrix."""
    content = costs.query_one("#cost-body").content  # type: ignore[attr-defined]
    assert isinstance(content, Group)
    table = content.renderables[0]
    assert isinstance(table, Table)
    out = set()
    for j, column in enumerate(table.columns[1:]):
        for i, cell in enumerate(column._cells):
            if isinstance(cell, Text) and cell.style == CHOSEN_STYLE:
                out.add((i, j))
    return out


def test_plan_go_abort_at_80x24() -> None:
    asyncio.run(_plan_go_abort())


async def _plan_go_abort() -> None:
    mission = load_mission(PAPER)
    # speed 1: the flight (about 23 s) outlasts the quit and abort dialogs on a loaded machine
    backend = CoreBackend(mission, connect=None, speed=1.0)  # a free, locked port block
    app = GcsApp(mission.path, backend)
    async with app.run_test(size=(80, 24)) as pilot:
        await wait_until(pilot, lambda: finished(app, "connect") is not None, CONNECT_S, "connect")
        assert finished(app, "connect") == ("connect", True, "4 vehicles")
        await wait_until(pilot, lambda: len(app.controller.latest) == 4, 10, "telemetry")
        await assert_panels_fit(pilot, 4)

        # plan: the cost matrix with the assignment highlighted and the total
        await run_action(pilot, "p", "plan", 120)
        plan = app.controller.plan
        assert plan is not None
        costs = app.query_one(CostMatrix)
        assert costs.plan is plan
        assert chosen_cells(costs) == set(plan.assignment.pairs)
        assert len(plan.assignment.pairs) == 4
        body = costs.query_one("#cost-body").content  # type: ignore[attr-defined]
        assert f"{plan.assignment.total_cost:.4f}" in str(body.renderables[1])
        assert costs.virtual_size.width <= costs.region.width  # 4 x 4 fits at 80 columns

        # upload and go: vehicles move on the map and in the table
        table = app.query_one(FleetTable)
        map_view = app.query_one(MapView)
        before_cells = map_labels(map_view)
        assert sorted(before_cells) == ["1", "2", "3", "4"]
        before_pos = {k: str(table.get_row(k)[5]) for k in ("1", "2", "3", "4")}
        await run_action(pilot, "u", "upload", 30)
        await run_action(pilot, "g", "go", 30)
        starts = {a.id: a.start_m for a in mission.agents}

        def all_moved() -> bool:
            vs = app.controller.latest
            return all(v.p_world_m and math.dist(v.p_world_m, starts[v.agent]) > 1.0 for v in vs)

        await wait_until(pilot, all_moved, 30, "every vehicle 1 m from its start")
        await pilot.pause(0.5)
        after_cells = map_labels(map_view)
        assert all(after_cells[k] != before_cells[k] for k in before_cells), after_cells
        assert all(str(table.get_row(k)[5]) != before_pos[k] for k in before_pos)
        assert {str(table.get_row(k)[6]) for k in before_pos} == {g.id for g in mission.goals}

        # quitting with armed vehicles asks first; "n" stays
        await pilot.press("q")
        assert isinstance(app.screen, ConfirmQuit)
        await pilot.press("n")
        assert app.is_running and not isinstance(app.screen, ConfirmQuit)

        # abort asks first; "n" cancels and nothing is sent
        await pilot.press("x")
        assert isinstance(app.screen, ConfirmAbort)
        await pilot.press("n")
        assert not isinstance(app.screen, ConfirmAbort)
        assert finished(app, "abort all") is None
        assert any("abort all: cancelled" in line for line in app.query_one(EventLog).plain_lines)
        assert any(v.armed for v in app.controller.latest)

        # "y" aborts: hold, then land, every vehicle
        await pilot.press("x")
        assert isinstance(app.screen, ConfirmAbort)
        app.history.clear()
        await pilot.press("y")
        await wait_until(pilot, lambda: finished(app, "abort all") is not None, 30, "abort")
        assert finished(app, "abort all") == (
            "abort all",
            True,
            "every vehicle told to hold and land",
        )

        def all_down() -> bool:
            return all(v.landed and not v.armed for v in app.controller.latest)

        await wait_until(pilot, all_down, 60, "every vehicle landed and disarmed")
        lines = app.query_one(EventLog).plain_lines
        for a in mission.agents:
            assert any(f"{a.id}: land ok" in line for line in lines), (a.id, lines[-40:])


TWO_AGENTS = """
name = "two"
[world]
bounds_min_m = [-4.0, -4.0, 0.0]
bounds_max_m = [4.0, 4.0, 2.4]
resolution_m = 0.4
[[world.obstacles]]
kind = "box"
min_m = [-0.8, -0.8, 0.0]
max_m = [0.8, 0.8, 2.4]
[[agents]]
id = "A1"
start_m = [-3.0, -3.0, 0.2]
[[agents]]
id = "A2"
start_m = [3.0, -3.0, 0.2]
[[goals]]
id = "T1"
position_m = [-3.0, 3.0, 1.0]
[[goals]]
id = "T2"
position_m = [3.0, 3.0, 1.0]
"""


def child_pids(pid: int) -> list[int]:
    """Direct children of a process (from /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid:
            out.append(int(entry.name))
    return out


def worker_pids(sim: Fleet) -> list[int]:
    """The simulator's vehicle worker processes (not multiprocessing's resource tracker)."""
    assert sim.pid is not None
    pids = []
    for pid in child_pids(sim.pid):
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ")
        if b"resource_tracker" not in cmdline:
            pids.append(pid)
    return sorted(pids)


@pytest.fixture
def two_vehicle_sim(tmp_path: Path) -> Iterator[tuple[Path, Fleet]]:
    """Two vehicles in two worker processes (one each), started outside the TUI."""
    mission_path = tmp_path / "two.toml"
    mission_path.write_text(TWO_AGENTS)
    with Fleet(
        mission_path, speed=2.0, extra_args=["--workers", "2"], log_dir=tmp_path / "sim"
    ) as fleet:
        yield mission_path, fleet


def test_quiet_link_turns_row_red_at_200x60(two_vehicle_sim: tuple[Path, Fleet]) -> None:
    asyncio.run(_quiet_link(*two_vehicle_sim))


async def _quiet_link(mission_path: Path, sim: Fleet) -> None:
    mission = load_mission(mission_path)
    backend = CoreBackend(mission, connect=sim.vehicles[0].gcs_pymavlink_url)
    app = GcsApp(mission.path, backend)
    async with app.run_test(size=(200, 60)) as pilot:
        await wait_until(pilot, lambda: finished(app, "connect") is not None, CONNECT_S, "connect")
        assert finished(app, "connect") == ("connect", True, "2 vehicles")
        table = app.query_one(FleetTable)
        await wait_until(pilot, lambda: table.row_count == 2, 10, "two rows")
        await assert_panels_fit(pilot, 2)
        assert app.query_one(MapView).region.width >= 100
        assert table.quiet_sysids == set()

        workers = worker_pids(sim)
        assert len(workers) == 2, workers
        os.kill(workers[0], signal.SIGSTOP)
        try:
            await wait_until(pilot, lambda: bool(table.quiet_sysids), 15, "a quiet row")
            await pilot.pause(0.5)
            assert len(table.quiet_sysids) == 1  # one worker, one vehicle
            (quiet,) = table.quiet_sysids
            talking = ({1, 2} - {quiet}).pop()
            red = Text("x", style=QUIET_STYLE).style
            assert all(cell.spans[0].style == red for cell in table.get_row(str(quiet)))
            assert not any(
                cell.spans and cell.spans[0].style == red for cell in table.get_row(str(talking))
            )
            log = app.query_one(EventLog)

            def lost_lines() -> list[str]:
                return [x for x in log.plain_lines if "link lost" in x]

            await wait_until(pilot, lambda: bool(lost_lines()), 10, "a link-lost log line")
            assert [f"[{quiet}]" in x for x in lost_lines()] == [True]

            # on the ground nothing flies to a goal: the in-flight re-plan says so
            app.history.clear()
            await pilot.press("R")
            await wait_until(pilot, lambda: finished(app, "re-plan") is not None, 30, "re-plan")
            assert finished(app, "re-plan") == (
                "re-plan", False, "no vehicle is flying to a goal: nothing to re-plan in flight"
            )  # fmt: skip

            # one-vehicle commands: the silent vehicle does not answer, the landed one denies
            await pilot.press("f")
            assert table.selected_sysid() == 1
            if quiet == 2:
                await pilot.press("down")
            assert table.selected_sysid() == quiet
            app.history.clear()
            await pilot.press("H")
            name = f"hold A{quiet}"
            await wait_until(pilot, lambda: finished(app, name) is not None, 30, name)
            result = finished(app, name)
            assert result is not None and not result[1]
            assert f"system id {quiet} did not answer MAV_CMD_DO_SET_MODE" in result[2]
            await pilot.press("up" if quiet == 2 else "down")
            assert table.selected_sysid() == talking
            app.history.clear()
            await pilot.press("L")
            name = f"land A{talking}"
            await wait_until(pilot, lambda: finished(app, name) is not None, 30, name)
            assert finished(app, name) == (
                name, False, f"system id {talking} denied MAV_CMD_NAV_LAND: MAV_RESULT_DENIED"
            )  # fmt: skip
            lines = log.plain_lines
            assert any(f"A{talking}: MAV_CMD_NAV_LAND sent" in x for x in lines), lines[-20:]
            assert any(f"{name} failed: system id {talking} denied" in x for x in lines)
        finally:
            os.kill(workers[0], signal.SIGCONT)
        await wait_until(pilot, lambda: not table.quiet_sysids, 15, "the row back to normal")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["/nonexistent/m.toml"], "no such file"),
        ([str(PAPER), "--speed", "0"], "--speed must be a finite number > 0"),
        ([str(PAPER), "--connect", "tcp:1"], "bad connection URL"),
        ([str(PAPER), "--signing-key-file", "/nonexistent/key"], "does not exist"),
    ],
)
def test_cli_bad_input_exits_2_without_traceback(args: list[str], message: str) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "gcs", "tui", *args],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_signed_console_uploads_to_a_signed_simulator(tmp_path: Path) -> None:
    """With --signing-key-file the embedded simulator takes the key and the console signs:
    the vehicles (which drop anything unsigned) accept its mission uploads."""
    key_file = tmp_path / "fleet.key"
    key_file.write_text("tui-signing-passphrase\n")
    asyncio.run(_signed_upload(key_file))


async def _signed_upload(key_file: Path) -> None:
    from gcs.signing.key import load_signing_key

    mission = load_mission(ROOT / "tests" / "data" / "fly_2v2g.toml")
    backend = CoreBackend(mission, connect=None, speed=2.0, signing_key=load_signing_key(key_file))
    app = GcsApp(mission.path, backend)
    async with app.run_test(size=(120, 40)) as pilot:
        await wait_until(pilot, lambda: finished(app, "connect") is not None, CONNECT_S, "connect")
        assert finished(app, "connect") == ("connect", True, "2 vehicles")
        assert backend.sim is not None and "--signing-key-file" in backend.sim.args
        await run_action(pilot, "p", "plan", 120)
        await run_action(pilot, "u", "upload", 60)  # refused by the vehicles if unsigned


def test_cli_starts_the_simulator_and_stops_it_on_quit() -> None:
    """``gcs tui MISSION`` in a real terminal (a pty): vehicles appear, q quits, sim is gone."""
    pid, fd = pty.fork()
    if pid == 0:  # the child: the real console script
        os.environ.update(COLUMNS="100", LINES="30", TERM="xterm-256color")
        os.execv(
            sys.executable,
            [sys.executable, "-m", "gcs", "tui", str(PAPER), "--speed", "4"],
        )
    fcntl.ioctl(fd, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 100, 0, 0))
    try:
        deadline = time.monotonic() + CONNECT_S
        screen = _PtyReader(fd)
        sims: list[int] = []
        while time.monotonic() < deadline:
            sims = [
                p for p in child_pids(pid) if b"sitl" in Path(f"/proc/{p}/cmdline").read_bytes()
            ]
            rows = screen.read()
            if sims and "connect: 4 vehicles" in rows:
                break
        else:
            raise AssertionError(f"gcs tui did not connect; simulators {sims}")
        os.write(fd, b"q")
        _, status = _wait_exit(pid, 30)
        assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0
        assert not any(Path(f"/proc/{p}").exists() for p in sims)  # the simulator is stopped
    finally:  # never left running: SIGTERM, then SIGKILL if it does not exit
        with contextlib.suppress(ProcessLookupError, ChildProcessError):
            os.kill(pid, signal.SIGTERM)
            try:
                _wait_exit(pid, 30)
            except AssertionError:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
        os.close(fd)


class _PtyReader:
    """Everything the console wrote to its terminal, ANSI codes stripped."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.raw = ""

    def read(self) -> str:
        ready, _, _ = select.select([self.fd], [], [], 0.2)
        if ready:
            with contextlib.suppress(OSError):
                self.raw += os.read(self.fd, 65536).decode("utf-8", "replace")
        return re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", self.raw)


def _wait_exit(pid: int, timeout_s: float) -> tuple[int, int]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return done, status
        time.sleep(0.1)
    raise AssertionError("gcs tui did not exit after q")


FIG5 = ROOT / "missions" / "fig5_nearest_not_assigned.toml"


def test_palette_plan_bottleneck_and_link_actions_without_vehicles() -> None:
    """Planning only (no link): the palette plans, b re-assigns, link actions say why not."""

    async def body() -> None:
        app = GcsApp(PAPER, None)
        async with app.run_test(size=(80, 24)) as pilot:
            await wait_until(pilot, lambda: finished(app, "open") is not None, 30, "open")
            await pilot.press("ctrl+p")
            await pilot.press(*"Plan")
            await pilot.pause(0.3)
            await pilot.press("enter")
            await wait_until(pilot, lambda: finished(app, "plan") is not None, 120, "plan")
            plan_sum = app.controller.plan
            assert plan_sum is not None and finished(app, "plan") is not None
            await run_action(pilot, "b", "assign", 60)
            plan_b = app.controller.plan
            assert plan_b is not None and plan_b is not plan_sum
            # on the paper mission the two objectives really differ (max 63.66 vs 68.48)
            assert plan_b.assignment.pairs != plan_sum.assignment.pairs
            assert plan_b.assignment.max_cost < plan_sum.assignment.max_cost - 1.0
            assert plan_b.assignment.total_cost >= plan_sum.assignment.total_cost - 1e-9
            body_text = str(app.query_one("#cost-body").content.renderables[1])  # type: ignore[attr-defined]
            assert "(bottleneck)" in body_text
            assert chosen_cells(app.query_one(CostMatrix)) == set(plan_b.assignment.pairs)
            for key, action in (("u", "upload"), ("g", "go"), ("l", "land")):
                app.history.clear()
                await pilot.press(key)
                await wait_until(pilot, lambda a=action: finished(app, a) is not None, 10, action)
                assert finished(app, action) == (action, False, "no vehicles connected")
            lines = app.query_one(EventLog).plain_lines
            assert any("go failed: no vehicles connected" in line for line in lines)

    asyncio.run(body())


def test_open_another_mission_and_a_bad_one() -> None:
    async def body() -> None:
        app = GcsApp(PAPER, None)
        async with app.run_test(size=(80, 24)) as pilot:
            await wait_until(pilot, lambda: finished(app, "open") is not None, 30, "open")
            assert "paper_4uav" in app.sub_title
            app.history.clear()
            await pilot.press("o")
            field = app.screen.query_one("#path")
            field.value = "/nonexistent.toml"  # type: ignore[attr-defined]
            await pilot.press("enter")
            await wait_until(pilot, lambda: finished(app, "open") is not None, 30, "open")
            assert finished(app, "open") == (
                "open",
                False,
                "/nonexistent.toml: <file>: no such file",
            )
            assert "paper_4uav" in app.sub_title  # the old mission stays
            app.history.clear()
            await pilot.press("o")
            app.screen.query_one("#path").value = str(FIG5)  # type: ignore[attr-defined]
            await pilot.press("enter")
            await wait_until(pilot, lambda: finished(app, "open") is not None, 30, "open")
            assert finished(app, "open")[1]  # type: ignore[index]
            fig5 = load_mission(FIG5)
            assert fig5.name in app.sub_title
            assert app.controller.mission == fig5
            assert app.query_one(MapView).model.starts_m == {a.id: a.start_m for a in fig5.agents}  # type: ignore[union-attr]

    asyncio.run(body())


def test_map_keys_change_slice_zoom_and_pan() -> None:
    async def body() -> None:
        app = GcsApp(PAPER, None)
        async with app.run_test(size=(80, 24)) as pilot:
            await wait_until(pilot, lambda: finished(app, "open") is not None, 30, "open")
            await pilot.pause(0.2)
            map_view = app.query_one(MapView)
            assert app.focused is map_view
            k0 = map_view.slice_k

            def strips() -> list[Any]:
                return [map_view.render_line(y) for y in range(map_view.size.height)]

            first = strips()
            await pilot.press("left_square_bracket")
            assert map_view.slice_k == k0 - 1
            assert strips() != first  # the cubes standing on the floor (top at z = 0) appear
            assert f"[{k0}/12]" in str(map_view.border_title)
            await pilot.press("right_square_bracket", "right_square_bracket")
            assert map_view.slice_k == k0 + 1
            unzoomed = strips()
            await pilot.press("plus")
            assert map_view.view is not None
            zoomed = map_view.view.vox_per_px
            assert strips() != unzoomed
            await pilot.press("right")
            assert map_view.view.center_vox[0] > 24.0  # panned east of the grid centre
            assert map_view.view.vox_per_px == zoomed
            await pilot.press("0")
            assert map_view.view is None
            await pilot.press("left_square_bracket")
            assert map_view.slice_k == k0
            assert strips() == first

    asyncio.run(body())


SEALED_GOAL = """
name = "sealed"
[world]
bounds_min_m = [-2.0, -2.0, 0.0]
bounds_max_m = [2.0, 2.0, 2.0]
resolution_m = 0.4
[[world.obstacles]]   # a closed shell of voxels around T2 (T2 free inside it)
kind = "box"
min_m = [0.5, 0.5, 0.5]
max_m = [1.5, 1.5, 0.7]
[[world.obstacles]]
kind = "box"
min_m = [0.5, 0.5, 1.3]
max_m = [1.5, 1.5, 1.5]
[[world.obstacles]]
kind = "box"
min_m = [0.5, 0.5, 0.5]
max_m = [0.7, 1.5, 1.5]
[[world.obstacles]]
kind = "box"
min_m = [1.3, 0.5, 0.5]
max_m = [1.5, 1.5, 1.5]
[[world.obstacles]]
kind = "box"
min_m = [0.5, 0.5, 0.5]
max_m = [1.5, 0.7, 1.5]
[[world.obstacles]]
kind = "box"
min_m = [0.5, 1.3, 0.5]
max_m = [1.5, 1.5, 1.5]
[planner]
risk_radius_vox = 0
[[agents]]
id = "A1"
start_m = [-1.4, -1.4, 0.2]
[[agents]]
id = "A2"
start_m = [-0.2, -1.4, 0.2]
[[goals]]
id = "T1"
position_m = [-1.4, 1.4, 1.0]
[[goals]]
id = "T2"
position_m = [1.0, 1.0, 1.0]
"""


def test_unreachable_goal_is_shown_unserved(tmp_path: Path) -> None:
    path = tmp_path / "sealed.toml"
    path.write_text(SEALED_GOAL)

    async def body() -> None:
        app = GcsApp(path, None)
        async with app.run_test(size=(80, 24)) as pilot:
            await wait_until(pilot, lambda: finished(app, "open") is not None, 30, "open")
            await run_action(pilot, "p", "plan", 120)
            plan = app.controller.plan
            assert plan is not None and plan.assignment.unserved_goals == (1,)
            content = app.query_one("#cost-body").content  # type: ignore[attr-defined]
            table = content.renderables[0]
            assert [str(c) for c in table.columns[2]._cells] == ["∞", "∞"]
            assert "unserved: T2" in str(content.renderables[-1])
            lines = app.query_one(EventLog).plain_lines
            assert any("plan: nobody serves T2" in line for line in lines)
            # the schedule and the predicted separation are shown with the plan
            assert any("plan: schedule:" in line and "predicted minimum separation" in line
                       for line in lines), lines  # fmt: skip

    asyncio.run(body())


def test_core_refuses_an_operator_replan_before_take_off() -> None:
    """No vehicle flies to a goal yet: nothing for the in-flight re-assignment (no link)."""
    from gcs.core.fleet import FleetCore
    from gcs.errors import GcsError

    core = FleetCore(load_mission(PAPER))
    with pytest.raises(GcsError, match="no vehicle is flying to a goal"):
        core.operator_replan()
    with pytest.raises(GcsError, match="no command 'spin' for agent 'A1'"):
        core.command_vehicle("A1", "spin")
    assert core.reassignments == []


SLOW_TWO = TWO_AGENTS + "\n[flight]\ncruise_speed_mps = 0.15\n"
"""The two-vehicle room flown slowly: about 45 s of simulated flight to each goal, time
to act on one vehicle while the other still flies its mission."""


def test_replan_in_flight_and_one_vehicle_commands(tmp_path: Path) -> None:
    path = tmp_path / "slow_two.toml"
    path.write_text(SLOW_TWO)
    asyncio.run(_replan_and_one_vehicle(path))


def modes(app: GcsApp) -> dict[int, str]:
    """Every vehicle's mode as its last HEARTBEAT reported it."""
    return {v.sysid: v.mode for v in app.controller.latest}


async def _replan_and_one_vehicle(path: Path) -> None:
    mission = load_mission(path)
    # real time: about 45 s of wall time to A2's goal, for the steps below on a loaded machine
    backend = CoreBackend(mission, connect=None, speed=1.0)
    app = GcsApp(mission.path, backend)
    async with app.run_test(size=(100, 30)) as pilot:
        await wait_until(pilot, lambda: finished(app, "connect") is not None, CONNECT_S, "connect")
        await run_action(pilot, "p", "plan", 120)
        plan = app.controller.plan
        assert plan is not None
        before = {aid: p.goal for aid, p in plan.paths.items()}
        await run_action(pilot, "u", "upload", 30)
        await run_action(pilot, "g", "go", 30)
        starts = {a.id: a.start_m for a in mission.agents}

        def climbed() -> bool:
            vs = app.controller.latest
            return len(vs) == 2 and all(
                v.p_world_m and v.p_world_m[2] > starts[v.agent][2] + 0.5  # type: ignore[index]
                for v in vs
            )

        await wait_until(pilot, climbed, 30, "both vehicles 0.5 m up")

        def predicted() -> bool:  # the vehicles' own predictions, from where they are
            vs = app.controller.latest
            return len(vs) == 2 and all(
                v.predicted_m and v.p_world_m and math.dist(v.predicted_m[0], v.p_world_m) < 1.0
                for v in vs
            )

        await wait_until(pilot, predicted, 10, "both vehicles' predicted trajectories")

        # R: the core's re-assignment from where they are, recorded as the operator's
        await run_action(pilot, "R", "re-plan", 60)
        core = backend.core
        assert len(core.reassignments) == 1
        re = core.reassignments[0]
        assert re.reason == "operator re-plan"
        assert re.old_assignment == before
        assert set(re.new_assignment) == {"A1", "A2"}
        assert set(re.new_assignment.values()) == {"T1", "T2"}
        assert set(re.costs) == {"A1", "A2"} and all(c > 0 for c in re.costs.values())
        assert re.total_cost == pytest.approx(sum(re.costs.values()))
        assert app.controller.plan is re.plan and app.query_one(CostMatrix).plan is re.plan
        here = {v.agent: v.p_world_m for v in app.controller.latest}
        for aid, p in re.plan.paths.items():  # type: ignore[union-attr]
            assert math.dist(p.waypoints_m[0], here[aid]) < 1.0  # type: ignore[arg-type]
        log = app.query_one(EventLog)

        def replan_logged() -> bool:
            return any("re-assigned (operator re-plan): " in x for x in log.plain_lines)

        await wait_until(pilot, replan_logged, 10, "the re-assignment in the event log")
        assert {core.runs[a].goal.id for a in core.runs} == set(re.new_assignment.values())  # type: ignore[union-attr]
        app.history.clear()
        await pilot.press("u")  # the re-plan is flying already: no second upload
        await wait_until(pilot, lambda: finished(app, "upload") is not None, 10, "upload")
        assert finished(app, "upload") == (
            "upload", False, "the re-plan is flown already: plan (p) for a new flight"
        )  # fmt: skip

        # one vehicle holds (from the palette); the other flies its mission on
        table = app.query_one(FleetTable)
        assert table.selected_sysid() is None  # nothing selected before f
        await pilot.press("f")
        assert app.focused is table and table.selected_sysid() == 1
        app.history.clear()
        await pilot.press("ctrl+p")
        await pilot.press(*"Hold selected")
        await pilot.pause(0.3)
        await pilot.press("enter")
        await wait_until(pilot, lambda: finished(app, "hold A1") is not None, 30, "hold A1")
        assert finished(app, "hold A1") == ("hold A1", True, "accepted by system id 1")
        await wait_until(pilot, lambda: modes(app)[1] == "AUTO.LOITER", 10, "A1 holding")
        assert modes(app)[2] == "AUTO.MISSION"

        # abort one vehicle: asks; n cancels, y lands only that one
        await pilot.press("down")
        assert table.selected_sysid() == 2
        await pilot.press("X")
        assert isinstance(app.screen, ConfirmAbortVehicle)
        await pilot.press("n")
        assert not isinstance(app.screen, ConfirmAbortVehicle)
        assert any("abort A2: cancelled" in x for x in app.query_one(EventLog).plain_lines)
        assert modes(app)[2] == "AUTO.MISSION"
        await pilot.press("X")
        assert isinstance(app.screen, ConfirmAbortVehicle)
        app.history.clear()
        await pilot.press("y")
        await wait_until(pilot, lambda: finished(app, "abort A2") is not None, 30, "abort A2")
        aborted = finished(app, "abort A2")
        assert aborted == ("abort A2", True, "accepted by system id 2"), log.plain_lines[-30:]
        await wait_until(pilot, lambda: modes(app)[2] == "AUTO.LAND", 10, "A2 landing")
        assert modes(app)[1] == "AUTO.LOITER"

        # L lands the selected one
        await pilot.press("up")
        await run_action(pilot, "L", "land A1", 30)
        await wait_until(pilot, lambda: modes(app)[1] == "AUTO.LAND", 10, "A1 landing")

        def both_down() -> bool:
            return all(v.landed and not v.armed for v in app.controller.latest)

        await wait_until(pilot, both_down, 60, "both vehicles landed and disarmed")

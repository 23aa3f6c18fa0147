"""One whole flight, as ``gcs fly`` runs it: run folder, simulator, connect, plan, upload,
go, monitor, and (whatever happens) the report. Ctrl-C holds then lands every vehicle."""

from __future__ import annotations

import threading
from collections.abc import Callable, Collection
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs.core import events as ev
from gcs.core.fleet import FleetCore
from gcs.core.mission_build import mission_from_items
from gcs.core.outcome import FlightResult, Outcome, losses_of
from gcs.core.route_flight import fly_routes, plan_routes_stage, routes_time_s
from gcs.errors import GcsError, PlanningError
from gcs.link.fleet_link import FleetLink
from gcs.mission.spec import Goal, Mission
from gcs.run.disk_fault import DiskFullError
from gcs.run.folder import RunFolder
from gcs.signing.key import SigningKey

if TYPE_CHECKING:
    from sitl_sim.process.ports import PortBlock


@dataclass(frozen=True)
class FlyOptions:
    """Options of ``gcs fly``."""

    connect: str | None = None
    """Connection URL(s), comma-separated; None starts sitl-sim (the embedded default)."""
    speed: float = 1.0
    """Simulation speed-up of the embedded simulator."""
    out: Path | None = None
    """Run folder (None: runs/<timestamp>/)."""
    allow_partial: bool = False
    """Fly the reachable goals when some cannot be reached."""
    timeout_s: float | None = None
    """Wall-clock limit of the flight phase (None: the mission's timeout / speed)."""
    connect_timeout_s: float | None = None
    """How long to wait for every vehicle (None: 180 s embedded, 30 s with --connect)."""
    port_offset: int | None = None
    """Port offset K of the embedded simulator (None: a free, locked block, never 0)."""
    mission_file: Path | None = None
    """Fly this .plan / .waypoints on the first agent's vehicle instead of planning."""
    go_on_after_fault: bool = False
    """Without re-assignment: keep flying the others when a vehicle crashes or is lost."""
    reassign: bool = True
    """Re-assign the open goals when a vehicle is lost or crashes (not for --mission-file)."""
    lost_after_s: float = 3.0
    """Wall-clock seconds without any message from a vehicle after which it is lost."""
    signing_key: SigningKey | None = None
    """Sign everything sent with this MAVLink 2 key (and start the embedded sim with it)."""
    deconflict: bool = True
    """Fly the plan's schedule (start delays, re-planned paths); False: the bare D*+ plan."""


@dataclass
class FlightOutcome:
    """What a flight ended with."""

    outcome: Outcome
    reason: str
    run_dir: Path
    report: dict[str, Any] | None = None
    error: GcsError | None = None
    stage: str = ""
    """Stage an error happened in: connect, plan, upload, go, fly ("" if none)."""
    retry: str | None = None
    """A resumed flight that failed before monitoring: the run is left as it was (stage,
    no report, simulator running) and this command tries again."""
    result: FlightResult | None = None
    """The fleet core's verdict when the flight got as far as monitoring."""

    @property
    def success(self) -> bool:
        """Every vehicle accounted for, every goal served."""
        return self.outcome is Outcome.SUCCESS

    @property
    def exit_code(self) -> int:
        """``gcs fly``'s exit code of this outcome (bad input, 2, is decided by the CLI)."""
        return self.outcome.exit_code


class Flight:
    """Runs one flight; call :meth:`run` once."""

    def __init__(
        self,
        mission: Mission,
        options: FlyOptions,
        bus: ev.EventBus,
        folder: RunFolder | None = None,
        ports: PortBlock | None = None,
    ) -> None:
        """``ports``: the embedded simulator's port block, reserved already (None: reserved
        when it starts, at ``options.port_offset``)."""
        self.mission = mission
        self.ports = ports
        self.options = options
        self.bus = bus
        self.core = FleetCore(mission, bus, lost_after_s=options.lost_after_s)
        self.folder = folder if folder is not None else RunFolder.create(options.out)
        self._sim: Any = None
        self.stage = "plan"
        self.urls: list[str] = []
        self._state_lock = threading.Lock()
        self.resume_hint: str | None = None
        """Set by a resumed flight: a failure before monitoring leaves the run for a retry
        with this command."""
        self.core.on_change.append(self.checkpoint)
        self.core.poll_checks.append(self.folder.fault.raise_pending)  # a full disk ends it

    def stages(self) -> list[tuple[str, Callable[[], object]]]:
        """The stages of the flight, in order (a resumed flight has its own)."""
        return [
            ("plan", self._plan),
            ("connect", self._connect),
            ("upload", lambda: self.core.upload(self._file_items())),
            ("go", self.core.go),
        ]

    def recorded_stage(self, step: str) -> str:
        """The stage state.json records while ``step`` runs (a resumed flight keeps its own
        while it reconnects)."""
        return step

    def checkpoint(self) -> None:
        """Rewrite state.json (atomically) from the core's records."""
        from gcs.core.checkpoint import state_json

        with self._state_lock:
            self.folder.write_state(state_json(self.core, self.stage, self.context()))

    def context(self) -> dict[str, Any]:
        """What --resume needs to reach the vehicles again (never the signing key itself)."""
        opts, sim = self.options, self._sim
        pid = getattr(sim, "pid", None)
        key = opts.signing_key
        return {
            "mission_path": str(self.mission.path.resolve()),
            "urls": list(self.urls),
            "sim": None if sim is None else {"pid": pid, "log": "sim/sitl-sim.log"},
            "options": {
                "connect": opts.connect, "speed": opts.speed,
                "port_offset": getattr(sim, "port_offset", opts.port_offset),
                "allow_partial": opts.allow_partial, "go_on_after_fault": opts.go_on_after_fault,
                "reassign": opts.reassign, "lost_after_s": opts.lost_after_s,
                "mission_file": str(opts.mission_file.resolve()) if opts.mission_file else None,
                "signing_key_file": str(Path(key.source).resolve()) if key else None,
            },
        }  # fmt: skip

    def run(self) -> FlightOutcome:
        """Fly; every output is written whatever happens (errors are in the outcome)."""
        self.folder.open_journal()
        self.bus.subscribe(self.folder.journal)
        outcome = FlightOutcome(Outcome.FAILED, "not started", self.folder.path)
        stage, monitoring = "plan", False
        try:
            for stage, step in self.stages():
                self.stage = self.recorded_stage(stage)
                self.checkpoint()
                self.folder.fault.raise_pending()
                step()
            stage = self.stage = "fly"
            self.checkpoint()
            monitoring = True
            outcome.result = self._monitor()
            outcome.outcome, outcome.reason = outcome.result.outcome, outcome.result.reason
            stage = ""
        except KeyboardInterrupt:
            outcome.reason = "interrupted by the operator"
            self._interrupted()
        except GcsError as exc:
            outcome.reason, outcome.error, outcome.stage = str(exc), exc, stage
            if self.resume_hint is not None and not monitoring:
                outcome.retry = self.resume_hint
            elif stage in ("go", "fly"):
                self._safe_abort()
        finally:
            if outcome.retry is not None:
                self._leave_for_retry(outcome)
            else:
                self._end(outcome)
        return outcome

    def _end(self, outcome: FlightOutcome) -> None:
        """The flight is over: report, stage "ended", link closed, simulator stopped. A full
        disk is the reason of the outcome; what cannot be written is said (an Alert)."""
        from gcs.core.reporting import end_on_disk_fault

        end_on_disk_fault(outcome, self.folder.fault)
        self.bus.emit(
            ev.FlightEnded(success=outcome.success, reason=outcome.reason, outcome=outcome.outcome)
        )
        try:
            outcome.report = self._write_outputs(outcome)
        except DiskFullError as exc:
            self.bus.emit(ev.Alert(message=f"report not written: {exc}"))
        end_on_disk_fault(outcome, self.folder.fault)
        self.stage = "ended"
        self.checkpoint()
        self.core.close()
        self._stop_sim()
        self.folder.close()

    def _leave_for_retry(self, outcome: FlightOutcome) -> None:
        """A resumed flight failed before monitoring: the run stays as it was recorded (its
        stage, no report, the simulator left running) to be resumed again."""
        sim = ", its simulator left running" if self._sim is not None else ""
        self.bus.emit(
            ev.Alert(
                message=f"resume failed before monitoring ({outcome.reason}): run left at stage "
                f"{self.stage}, no report written{sim}; retry: {outcome.retry}"
            )
        )
        self.checkpoint()
        self.core.close()
        self.folder.close()

    # --- stages ---------------------------------------------------------------------------
    def _connect(self) -> None:
        opts, n = self.options, len(self.mission.agents)
        if opts.connect is None:
            from gcs.run.sim_launcher import reserve_ports, start_simulator

            if self.ports is None:
                self.ports = reserve_ports(n, opts.port_offset)
            ports = self.ports
            self.bus.emit(
                ev.Info(message=f"starting sitl-sim for {n} vehicle(s), port offset {ports.offset}")
            )
            sim_dir = self.folder.path / "sim"
            sim_dir.mkdir(exist_ok=True)
            key = opts.signing_key
            self._sim = start_simulator(
                self.mission,
                speed=opts.speed,
                ports=ports,
                log_dir=sim_dir,
                on_line=lambda line: self.bus.emit(ev.Info(message=_sim_line(line))),
                extra_args=["--signing-key-file", key.source] if key is not None else None,
            )
            urls, timeout_s = self._sim.urls, opts.connect_timeout_s or 180.0
        else:
            urls = [u for u in opts.connect.split(",") if u.strip()]
            timeout_s = opts.connect_timeout_s or 30.0
        self.urls = list(urls)
        self.checkpoint()
        self._open_link(urls, timeout_s)

    def _open_link(
        self,
        urls: list[str],
        timeout_s: float,
        *,
        append: bool = False,
        optional_sysids: Collection[int] = (),
    ) -> None:
        agent_of = {run.sysid: aid for aid, run in self.core.runs.items()}
        name_of = lambda sysid: f"{agent_of.get(sysid, 'vehicle')}_sys{sysid}"  # noqa: E731
        link = FleetLink(
            urls, self.mission.world.geo_origin,
            tlog_factory=self.folder.tlog_factory(name_of, append=append),
            signing_key=self.options.signing_key, on_warning=self.core.link_warning,
            vehicle_addresses=self._sim_addresses(),
        )  # fmt: skip
        poll = self._sim.check_alive if self._sim else None
        self.core.attach(link, timeout_s, poll=poll, optional_sysids=optional_sysids)

    def _sim_addresses(self) -> dict[int, tuple[str, int]] | None:
        """Where the embedded simulator's vehicles send from (their listen ports): each
        vehicle's route is pinned there before its first packet (None with --connect)."""
        if self.options.connect is not None or self.ports is None:
            return None
        sysids = [run.sysid for run in self.core.runs.values()]
        return {sysid: ("127.0.0.1", self.ports.listen_port(i)) for i, sysid in enumerate(sysids)}

    def _plan(self) -> None:
        if self.options.mission_file is not None:
            self._adopt_file()
            return
        if self.mission.planner.assignment == "routes":
            routes, dec_r = plan_routes_stage(self.core, self.options)
            self.folder.write_json(
                "plan.json", {**routes.to_json(), "deconfliction": dec_r.to_json()}
            )
            self._export_missions()
            return
        plan = self.core.plan(
            allow_partial=self.options.allow_partial, deconflict=self.options.deconflict
        )
        dec = plan.deconfliction
        if dec is not None and self.options.deconflict and dec.unresolved:
            pairs = ", ".join(f"{c.a}-{c.b} {c.distance_m:.2f} m" for c in dec.unresolved[:4])
            raise PlanningError(
                f"the schedule cannot keep every pair {dec.separation_m:g} m apart ({pairs}); "
                "gcs plan shows the conflicts, --no-deconflict flies the bare plan"
            )
        if dec is not None and not self.options.deconflict:
            self.bus.emit(
                ev.Info(
                    message="--no-deconflict: flying the plan without its schedule "
                    f"({len(dec.unresolved)} predicted conflicts, predicted minimum separation "
                    f"{dec.predicted_min_separation_m:.2f} m)"
                )
            )
        self.folder.write_json("plan.json", plan.to_json())
        self._export_missions()

    def _adopt_file(self) -> None:
        from gcs.mission.interchange import read_mission_file

        path = self.options.mission_file
        assert path is not None
        items = tuple(read_mission_file(path))
        run = next(iter(self.core.runs.values()))
        geo = self.mission.world.geo_origin
        run.mission = mission_from_items(run.agent.id, path.stem, items, geo, run.agent.start_m[2])
        run.goal = Goal(path.stem, run.mission.goal_m)
        self.bus.emit(ev.Info(message=f"flying {path} ({len(items)} items) on {run.agent.id}"))

    def _file_items(self) -> dict[str, Any] | None:
        if self.options.mission_file is None:
            return None
        return {a: m.items for a, m in self.core.missions().items()}

    def _export_missions(self) -> None:
        home = self.mission.world.geo_origin
        for aid, m in self.core.missions().items():
            start = self.core.runs[aid].agent.start_m
            self.folder.write_missions(
                aid, m.items, home.world_to_global(start), self.mission.flight.cruise_speed_mps  # type: ignore[arg-type]
            )  # fmt: skip

    def _monitor(self) -> FlightResult:
        opts = self.options
        scale = 1.0 / max(opts.speed, 1e-6)
        if self.core.route_service is not None:
            end_s = self.core.routes_end_s
            limit_s = opts.timeout_s or routes_time_s(self.mission.flight.timeout_s, end_s) * scale
            result = fly_routes(self.core, opts, limit_s)
        else:
            limit_s = opts.timeout_s or self.mission.flight.timeout_s * scale
            result = self.core.fly_until_done(
                limit_s,
                land_others_on_fault=not opts.go_on_after_fault,
                reassign=opts.reassign and opts.mission_file is None,
            )
        if result.timed_out:
            self._safe_abort()
        return result

    def _interrupted(self) -> None:
        self.bus.emit(ev.Alert(message="interrupted: every vehicle holds, then lands"))
        try:
            self._safe_abort()
        except KeyboardInterrupt:
            self.bus.emit(ev.Alert(message="second interrupt: not waiting for the landing"))

    def _safe_abort(self) -> None:
        if self.core.link is None:
            return
        self.core.abort()
        wait_s = max(20.0, 60.0 / max(self.options.speed, 1.0))
        try:
            landed = self.core.wait(self.core.all_landed, wait_s)
        except DiskFullError:  # the disk filled while they land: wait all the same (once)
            landed = self.core.wait(self.core.all_landed, wait_s)
        if not landed:
            self.bus.emit(ev.Alert(message=f"not every vehicle landed within {wait_s:g} s"))

    def _stop_sim(self) -> None:
        if self._sim is not None:
            self._sim.stop()
        if self.ports is not None:
            self.ports.release()  # a block reserved for a simulator that never started

    # --- outputs --------------------------------------------------------------------------
    def _write_outputs(self, outcome: FlightOutcome) -> dict[str, Any] | None:
        if self.core.link is None:
            return None
        from gcs.core.reporting import write_report

        result = outcome.result  # None: an error or an interrupt ended the flight
        if result is None:
            losses = losses_of(list(self.core.runs.values()))
            result = FlightResult(Outcome.FAILED, outcome.reason, losses)
        return write_report(self.core, self.folder, result)


def _sim_line(line: str) -> str:
    return line if line.startswith("sitl-sim") else f"sitl-sim: {line}"

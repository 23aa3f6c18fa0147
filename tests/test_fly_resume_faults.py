"""``gcs fly --resume`` when things are not as simple as a kill in mid-flight: a checkpoint
that is truncated or old, options that contradict the run, a resume that fails before
monitoring (the run stays resumable), a kill in the "go" stage (only the vehicles not started
are started), and a vehicle lost before the kill (resume does not wait for it)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from contextlib import ExitStack
from pathlib import Path

import pytest
from fly_support import DATA, ROOT, assert_no_traceback, gcs, read_state, relay_fleet, wait_for

from gcs.core.events import EventBus
from gcs.core.fleet import FleetCore
from gcs.core.flight import Flight, FlyOptions
from gcs.mission.spec import load_mission
from gcs.planning.plan import plan_mission
from gcs.signing.key import load_signing_key
from sitl_sim import Fleet
from sitl_sim.process.procgroup import pid_alive

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes


def _planned_checkpoint(out: Path, stage: str = "fly") -> Path:
    """A real checkpoint of a planned 2-vehicle flight (no vehicles behind its URL)."""
    mission = load_mission(DATA / "fly_2v2g.toml")
    flight = Flight(mission, FlyOptions(out=out, connect="udpin:127.0.0.1:9"), EventBus())
    flight.core.set_plan(plan_mission(mission))
    flight.urls, flight.stage = ["udpin:127.0.0.1:9"], stage
    flight.checkpoint()
    return out / "state.json"


def test_truncated_or_old_checkpoint_is_one_line_naming_file_and_key(tmp_path: Path) -> None:
    path = _planned_checkpoint(tmp_path / "run")
    good = json.loads(path.read_text())
    no_items = json.loads(path.read_text())
    del no_items["runs"]["A2"]["items"]
    cases = [
        ({"stage": "fly"}, "missing key 'version'"),
        ({"version": 1, "stage": "fly"}, "missing key 'mission_path'"),
        ({**good, "version": 7}, "key 'version' is 7, not 1"),
        ({k: v for k, v in good.items() if k != "runs"}, "missing key 'runs'"),
        (no_items, "missing key 'runs.A2.items'"),
        ({**good, "stage": "flying"}, "key 'stage' is 'flying'"),
    ]
    for state, want in cases:
        path.write_text(json.dumps(state))
        proc = gcs("fly", "--resume", str(path.parent))
        assert_no_traceback(proc)
        assert proc.returncode == 2, (want, proc.stderr)
        (line,) = proc.stderr.strip().splitlines()
        assert str(path) in line and want in line, line


def test_options_that_contradict_the_run_are_refused(tmp_path: Path) -> None:
    path = _planned_checkpoint(tmp_path / "run")
    before = path.read_bytes()
    for args, want in (
        (["--speed", "5"], "--speed 5.0 contradicts the run's recorded setting speed = 1.0"),
        (["--lost-after", "1"], "--lost-after 1.0 contradicts"),
        (["--no-reassign"], "--no-reassign contradicts the run's recorded setting reassign"),
        (["--connect", "udpin:127.0.0.1:11"], "--connect udpin:127.0.0.1:11 contradicts"),
        (["--out", str(path.parent.parent / "elsewhere")], f"writes into {path.parent};"),
    ):
        proc = gcs("fly", "--resume", str(path.parent), *args)
        assert_no_traceback(proc)
        assert proc.returncode == 2, (args, proc.stderr)
        (line,) = proc.stderr.strip().splitlines()
        assert want in line and str(path.parent) in line, line
    assert path.read_bytes() == before
    assert not (path.parent / "events.jsonl").exists()


def test_checkpoint_records_resolved_paths(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Typed relative, recorded absolute: a resume from another directory finds them."""
    monkeypatch.chdir(tmp_path)
    Path("fleet.key").write_text("a passphrase\n")
    mission = load_mission(DATA / "fly_2v2g.toml")
    opts = FlyOptions(out=Path("run"), signing_key=load_signing_key("fleet.key"),
                      mission_file=Path("m.plan"))  # fmt: skip
    rec = Flight(mission, opts, EventBus()).context()["options"]
    assert rec["signing_key_file"] == str(tmp_path / "fleet.key")
    assert rec["mission_file"] == str(tmp_path / "m.plan")


def test_kill_in_go_stage_failed_resume_then_resume_starts_only_the_unstarted(
    tmp_path: Path,
) -> None:
    """Killed in "go" after A1 started, before the start times were recorded. A first resume
    fails before monitoring (a vehicle's mission differs from the record): stage, no report
    and the adopted simulator are left as they were; the retry starts A2 only and completes."""
    mission = load_mission(DATA / "fly_2v2g.toml")
    out = tmp_path / "run"
    with Fleet(mission.path, speed=1, log_dir=tmp_path / "sim") as fleet:
        urls = [v.pymavlink_url for v in fleet.vehicles]
        flight = Flight(mission, FlyOptions(out=out, connect=",".join(urls)), EventBus())
        flight.urls = urls
        flight._open_link(urls, 60.0)
        flight.core.set_plan(plan_mission(mission))
        flight.core.upload()
        flight._sim = fleet  # recorded as the run's simulator: resume adopts it by its pid
        flight.stage = "go"
        flight.checkpoint()
        flight.core.close()
        good = (out / "state.json").read_text()
        tampered = json.loads(good)
        tampered["runs"]["A2"]["items"][1]["lat_e7"] += 50
        (out / "state.json").write_text(json.dumps(tampered))
        first = gcs("fly", "--resume", str(out), "--connect-timeout", "60", timeout_s=120.0)
        assert_no_traceback(first)
        assert first.returncode == 1, first.stderr
        assert "A2 (system id 2) holds another mission than this run recorded" in first.stderr
        assert f"retry: gcs fly --resume {out}" in first.stderr
        assert read_state(out)["stage"] == "go" and not (out / "report.json").exists()
        assert fleet.pid is not None and pid_alive(fleet.pid), "the simulator is left running"
        (out / "state.json").write_text(good)
        core = FleetCore(mission)  # the killed ground station had started A1 only
        core.connect(urls, 30.0)
        core.go(["A1"])
        core.close()
        proc = gcs("fly", "--resume", str(out), "--json", "--connect-timeout", "60")
        assert_no_traceback(proc)
        assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout)
    assert all(v["goal_reached"] and v["landed"] for v in report["vehicles"]), report
    assert "starting A2: not started before" in proc.stderr
    events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
    second = events[max(i for i, e in enumerate(events) if "resuming" in e.get("message", "")) :]
    armed = [e["agent"] for e in second if e.get("action") == "arm"]
    assert armed == ["A2"], armed
    state = read_state(out)
    assert state["stage"] == "ended"
    assert all(r["started_unix_s"] is not None for r in state["runs"].values())


def test_resume_after_a_vehicle_was_lost_waits_only_for_the_others(tmp_path: Path) -> None:
    """3 vehicles, 2 goals: the first assigned vehicle's link is cut in flight, it is lost
    and its goal re-assigned, then gcs is killed; --resume does not wait for the lost vehicle,
    holds it when it answers again, and the flight completes with every goal reached."""
    mission = load_mission(DATA / "fly_3v2g.toml")
    out = tmp_path / "run"
    with ExitStack() as stack:
        fleet = stack.enter_context(Fleet(mission.path, speed=0.5, log_dir=tmp_path / "sim"))
        relays, udpin = relay_fleet(stack, fleet)  # vehicle <-> relay <-> gcs
        urls = ",".join(udpin)
        args = [sys.executable, "-m", "gcs", "fly", str(mission.path), "--connect", urls,
                "--lost-after", "1", "--out", str(out)]  # fmt: skip
        first = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)  # fmt: skip
        try:
            wait_for(lambda: read_state(out).get("stage") == "fly", 120.0, "stage fly")
            runs = read_state(out)["runs"]
            victim = sorted(a for a, r in runs.items() if r["goal"] is not None)[0]
            wait_for(lambda: read_state(out)["runs"][victim]["airborne"], 60.0, "take-off")
            relays[runs[victim]["sysid"] - 1].loss = 1.0
            wait_for(lambda: len(read_state(out)["reassignments"]) == 1, 60.0, "re-assignment")
        finally:
            first.send_signal(signal.SIGKILL)
            first.wait()
        state = read_state(out)
        assert state["runs"][victim]["lost"]
        checked = (out / "events.jsonl").read_text().count("matches the run")
        with (tmp_path / "out.json").open("w") as fo, (tmp_path / "err.txt").open("w") as fe:
            cmd = [sys.executable, "-m", "gcs", "fly", "--resume", str(out), "--json"]
            resume = subprocess.Popen(cmd, cwd=ROOT, stdout=fo, stderr=fe)
            try:  # once the others' missions are checked, the lost vehicle answers again
                wait_for(lambda: (out / "events.jsonl").read_text().count("matches the run")
                          > checked, 60.0, "the missions checked")  # fmt: skip
                relays[state["runs"][victim]["sysid"] - 1].loss = 0.0
                code = resume.wait(timeout=180.0)
            finally:
                if resume.poll() is None:
                    resume.kill()
    stderr = (tmp_path / "err.txt").read_text()
    assert "Traceback" not in stderr
    assert code == 0, stderr[-3000:]
    sysid = state["runs"][victim]["sysid"]
    assert f"{victim} (system id {sysid}) was lost: not waiting for it" in stderr
    assert f"{victim} (system id {sysid}) is back: holding it, not re-using it" in stderr
    report = json.loads((tmp_path / "out.json").read_text())
    assert sorted(report["reached_goals"]) == ["T1", "T2"]
    entry = next(v for v in report["vehicles"] if v["agent"] == victim)
    assert entry["lost"]  # held when back (it may have reached its old goal unattended)
    assert len(report["reassignments"]) == 1

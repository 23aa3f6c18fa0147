"""``gcs fly --resume`` with a bad simulator pid in state.json (issue 16, section 3): one line
naming the file and the key, exit 2; never an "internal error" (a pid past pid_t once raised
OverflowError from os.kill)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from fly_support import DATA, assert_no_traceback, gcs

from gcs.core.events import EventBus
from gcs.core.flight import Flight, FlyOptions
from gcs.mission.spec import load_mission
from gcs.planning.plan import plan_mission

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes


@pytest.mark.parametrize("pid", ["abc", -5, 0, True, 2**31, 2**63, 1.5])
def test_a_bad_sim_pid_is_one_line_naming_file_and_key(tmp_path: Path, pid: object) -> None:
    mission = load_mission(DATA / "fly_2v2g.toml")
    out = tmp_path / "run"
    flight = Flight(mission, FlyOptions(out=out, connect="udpin:127.0.0.1:9"), EventBus())
    flight.core.set_plan(plan_mission(mission))
    flight.urls, flight.stage = ["udpin:127.0.0.1:9"], "fly"
    flight.checkpoint()
    path = out / "state.json"
    state = json.loads(path.read_text())
    state["sim"] = {"pid": pid, "log": "sim/sitl-sim.log"}
    path.write_text(json.dumps(state))
    proc = gcs("fly", "--resume", str(out))
    assert_no_traceback(proc)
    assert proc.returncode == 2, proc.stderr
    (line,) = proc.stderr.strip().splitlines()
    assert str(path) in line and "'sim.pid'" in line and "internal error" not in line, line

"""The paper's mission flown with ``gcs fly --connect`` on a sitl-sim whose links drop 20 %
of the packets each way, duplicate 5 % and delay (reorder) them: it completes, every
vehicle at its goal, none declared lost."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from fly_support import PAPER, assert_no_traceback, gcs

from sitl_sim import Fleet

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

IMPAIRED = ["--link-loss", "0.2", "--link-dup", "0.05", "--link-delay-ms", "0:40"]


def test_paper_mission_completes_at_20_percent_loss(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with Fleet(PAPER, speed=20, seed=3, log_dir=tmp_path / "sim", extra_args=IMPAIRED) as fleet:
        urls = ",".join(v.pymavlink_url for v in fleet.vehicles)
        proc = gcs("fly", str(PAPER), "--connect", urls, "--connect-timeout", "120",
                   "--timeout", "150", "--out", str(out), "--json")  # fmt: skip
    assert_no_traceback(proc)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout)
    assert all(v["goal_reached"] and v["landed"] and not v["lost"] for v in report["vehicles"])
    assert report["reassignments"] == []
    events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
    retries = sum(e["retries"] for e in events if e["event"] == "mission_uploaded")
    assert retries > 0  # the loss was real

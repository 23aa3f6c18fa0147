"""The paper's mission flown with ``gcs fly --connect`` through four relays that drop 20 % of
the packets each way (and duplicate 5 %): it completes, every vehicle at its goal."""

from __future__ import annotations

import json
from contextlib import ExitStack
from pathlib import Path

from fly_support import PAPER, assert_no_traceback, gcs, offset
from lossy_relay import LossyRelay

from gcs.sim_launcher import SimProcess


def test_paper_mission_completes_at_20_percent_loss(tmp_path: Path) -> None:
    k = offset(32)
    out = tmp_path / "run"
    with ExitStack() as stack:
        stack.enter_context(SimProcess(PAPER, speed=20, port_offset=k, log_dir=tmp_path))
        relays = [
            stack.enter_context(LossyRelay(14540 + k + i, 14580 + k + i, 14540 + k + 50 + i,
                                           loss=0.2, dup=0.05, seed=21 + i))
            for i in range(4)
        ]  # fmt: skip
        urls = ",".join(f"udpin:127.0.0.1:{14540 + k + 50 + i}" for i in range(4))
        proc = gcs("fly", str(PAPER), "--connect", urls, "--connect-timeout", "120",
                   "--timeout", "150", "--out", str(out), "--json")  # fmt: skip
    assert_no_traceback(proc)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout)
    assert all(v["goal_reached"] and v["landed"] and not v["lost"] for v in report["vehicles"])
    assert report["reassignments"] == []
    assert all(r.dropped > 100 for r in relays)

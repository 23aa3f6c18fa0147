"""Ctrl-C (SIGINT) while ``gcs fly --connect URL`` waits for vehicles that never come is
honoured at once (issue 16), also when gcs fly was started with SIGINT ignored, as a shell
without job control starts ``gcs fly ... &``: before, it ran on to the connect timeout."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fly_support import DATA, ROOT, free_udp_port, read_state, wait_for

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

CONNECT_TIMEOUT_S = 90.0
INTERRUPT_NOTICED_S = 2.0
"""The flight says it was interrupted within this long after SIGINT, s."""
EXIT_S = 20.0
"""And exits within this long (it still writes the report of the run), s."""


def _alert_written(journal: Path) -> bool:
    if not journal.exists():
        return False
    for line in journal.read_text().splitlines():
        try:
            event = json.loads(line)
        except ValueError:  # a line being written
            continue
        if event.get("event") == "warning" and "interrupted" in event.get("message", ""):
            return True
    return False


@pytest.mark.parametrize("sigint_ignored", [True, False], ids=["started-ignoring", "default"])
def test_sigint_while_waiting_for_vehicles_ends_the_wait(
    tmp_path: Path, sigint_ignored: bool
) -> None:
    out = tmp_path / "run"

    def ignore_sigint() -> None:  # what `gcs fly ... &` gets from a non-interactive shell
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    with free_udp_port() as port:
        proc = subprocess.Popen(
            [sys.executable, "-m", "gcs", "fly", str(DATA / "fly_2v2g.toml"),
             "--connect", f"udpin:127.0.0.1:{port}", "--connect-timeout",
             str(CONNECT_TIMEOUT_S), "--out", str(out)],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            preexec_fn=ignore_sigint if sigint_ignored else None,
        )  # fmt: skip
        try:
            wait_for(lambda: read_state(out).get("stage") == "connect", 60.0, "the connect")
            time.sleep(0.2)  # well inside the wait for vehicles
            sent = time.monotonic()
            proc.send_signal(signal.SIGINT)
            wait_for(lambda: _alert_written(out / "events.jsonl"), INTERRUPT_NOTICED_S,
                     "the interrupt to be noticed")  # fmt: skip
            _, stderr = proc.communicate(timeout=EXIT_S)
            elapsed_s = time.monotonic() - sent
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert "Traceback" not in stderr, stderr
    assert proc.returncode == 1 and elapsed_s < EXIT_S
    report = json.loads((out / "report.json").read_text())
    assert report["reason"] == "interrupted by the operator"
    print(f"SIGINT to exit: {elapsed_s:.2f} s")

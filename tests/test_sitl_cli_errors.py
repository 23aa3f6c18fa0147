"""sitl-sim port arguments out of range: one line naming the wrong option, exit 2, no traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

SITL_SIM = Path(sys.executable).with_name("sitl-sim")
"""The real console script, installed next to the interpreter running the tests."""


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    assert SITL_SIM.is_file(), f"console script not installed: {SITL_SIM}"
    return subprocess.run(
        [str(SITL_SIM), "--vehicles", "2", *args], capture_output=True, text=True, timeout=60
    )


@pytest.mark.parametrize("gcs_port", ["0", "70000"])
def test_bad_gcs_port_is_blamed_on_gcs_port(gcs_port: str) -> None:
    r = _run("--gcs-port", gcs_port)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert lines == [f"sitl-sim: error: --gcs-port must be in 1..65535, got {gcs_port}"]
    assert "--port-offset" not in r.stderr and "Traceback" not in r.stderr


def test_bad_port_offset_is_still_blamed_on_port_offset() -> None:
    r = _run("--port-offset", "60000", "--gcs-port", "14550")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert lines == ["sitl-sim: error: --port-offset 60000 puts ports outside 1024..65535"]
    assert "--gcs-port" not in r.stderr and "Traceback" not in r.stderr


def test_a_usage_error_is_one_line_pointing_to_help() -> None:
    r = _run("--link-loss", "abc")
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "sitl-sim: error: argument --link-loss: invalid float value: 'abc' (see sitl-sim --help)"
    ]

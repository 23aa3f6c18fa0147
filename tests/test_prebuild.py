"""``python -m sitl_sim.process.prebuild``, which the test command runs beside the linters:
with the solvers cached it exits 0 at once; on a machine without cargo it says the simulator
will fall back to IPOPT and still succeeds (the test command must not fail where the
simulator itself would fly)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.sitl  # starts processes

ROOT = Path(__file__).resolve().parents[1]


def _prebuild(env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "sitl_sim.process.prebuild"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip


def test_with_the_solvers_built_it_succeeds_quietly() -> None:
    proc = _prebuild(dict(os.environ))
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and "unavailable" not in proc.stderr, proc.stderr


def test_without_cargo_it_says_so_and_succeeds(tmp_path: Path) -> None:
    env = {**os.environ, "HOME": str(tmp_path), "XDG_CACHE_HOME": str(tmp_path / "cache")}
    env["PATH"] = os.pathsep.join(p for p in ("/usr/bin", "/bin") if Path(p).is_dir())
    if any((Path(p) / "cargo").exists() for p in env["PATH"].split(os.pathsep)):
        pytest.skip("cargo is installed system-wide")
    proc = _prebuild(env)
    assert proc.returncode == 0, proc.stderr
    assert "cargo not found" in proc.stderr and "fall back to the IPOPT backend" in proc.stderr
    assert "Traceback" not in proc.stderr

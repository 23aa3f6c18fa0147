"""The pure core never imports the UI (textual) or the MAVLink layer (pymavlink)."""

from __future__ import annotations

import subprocess
import sys

CORE = [
    "gcs.mission",
    "gcs.world",
    "gcs.costmodel",
    "gcs.search",
    "gcs.costmatrix",
    "gcs.assign",
    "gcs.simplify",
    "gcs.plan",
    "gcs.frames",
    "gcs.octomap_io",
    "gcs.clearance",
    "gcs.citymap",
]
OPTIONAL = ["sitl_sim.plant", "sitl_sim.nmpc", "sitl_sim.reference"]

SCRIPT = """
import importlib, importlib.util, sys
for name in sys.argv[1].split(","):
    importlib.import_module(name)
for name in sys.argv[2].split(","):
    try:
        found = importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:
        found = False
    if found:
        importlib.import_module(name)
        print("imported", name)
bad = sorted(m for m in sys.modules if m.split(".")[0] in ("textual", "pymavlink"))
print("BAD", ",".join(bad))
"""


def test_core_imports_neither_textual_nor_pymavlink() -> None:
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, ",".join(CORE), ",".join(OPTIONAL)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    last = out.strip().splitlines()[-1]
    assert last.startswith("BAD"), out
    assert last.removeprefix("BAD").strip() == "", f"UI or MAVLink modules imported: {last}"

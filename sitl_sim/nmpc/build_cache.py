"""A process-safe cache of built solvers: one folder per problem hash, built once.

Layout: ``$XDG_CACHE_HOME/fleet-gcs/nmpc/<key>/`` (default ``~/.cache/fleet-gcs/nmpc``),
with a ``READY`` marker written last. Builds run under an exclusive ``fcntl.flock`` on
``<key>.lock`` into a temporary sibling folder, renamed atomically onto ``<key>`` when done,
so concurrent processes (pytest-xdist, simulator workers) build once and never see a half
built folder. A shared ``cargo-target`` folder keeps compiled crates between problem hashes.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from sitl_sim.errors import SolverBuildError

READY_MARKER = "READY"
BUILD_MESSAGE = "building NMPC solver (first use, about a minute)..."


def cache_root() -> Path:
    """``$XDG_CACHE_HOME/fleet-gcs/nmpc`` or ``~/.cache/fleet-gcs/nmpc``."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "fleet-gcs" / "nmpc"


def cargo_target_dir() -> Path:
    """Cargo target folder shared by every build (cargo locks it itself)."""
    return cache_root() / "cargo-target"


def ensure_built(key: str, build: Callable[[Path], None]) -> Path:
    """Folder of the build ``key``, running ``build(tmp_dir)`` first if it is not cached."""
    root = cache_root()
    final = root / key
    if (final / READY_MARKER).is_file():
        return final
    root.mkdir(parents=True, exist_ok=True)
    with open(root / f"{key}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if not (final / READY_MARKER).is_file():
                _build_into(root, final, key, build)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return final


def _build_into(root: Path, final: Path, key: str, build: Callable[[Path], None]) -> None:
    print(BUILD_MESSAGE, file=sys.stderr, flush=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{key}.tmp-", dir=root))
    try:
        build(tmp)
        (tmp / READY_MARKER).write_text(key + "\n")
        if final.exists():  # a stale folder without READY from an older crash
            shutil.rmtree(final)
        os.rename(tmp, final)
    except SolverBuildError:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    except Exception as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise SolverBuildError(f"NMPC solver build failed: {exc}") from exc
    print(f"NMPC solver built in {final}", file=sys.stderr, flush=True)

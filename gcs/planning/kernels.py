"""The planner's compiled kernels: the ahead-of-time built extension when there is one, else
numba's JIT functions.

Why: a fresh ``gcs plan`` process that goes through numba pays for importing numba, setting
up its LLVM target and loading every cached kernel before the first voxel is searched, far
more than a small mission's whole planning. :mod:`gcs.planning.aot_build` compiles the same
kernel functions once into a plain extension module (GIL released, like the JIT ones), kept
in ``$XDG_CACHE_HOME/fleet-gcs/kernels`` under a tag of the kernel sources, numpy and
Python. A process that finds the extension of its exact sources uses it and never imports
numba; one that does not (sources changed, never built) falls back to the JIT kernels,
imported on first use, so results never depend on the build.

``GCS_KERNELS=jit`` forces the JIT kernels, ``GCS_KERNELS=aot`` refuses to run without the
extension (:class:`gcs.errors.PlanningError`); the default is ``auto``.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.machinery
import importlib.util
import os
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from gcs.errors import PlanningError

_HERE = Path(__file__).resolve().parent
KERNEL_SOURCES = (
    "search_kernel.py",
    "bound_kernel.py",
    "costmodel_kernel.py",
    "clearance_kernel.py",
    "simplify_kernel.py",
)
"""Files whose functions the extension holds: any change makes a build stale."""

_BALLS = "Tuple((i8[::1], i8[::1], f8[::1], f8[::1], i8[:, ::1]))"
_WS = "f8[::1], i2[::1], i4[::1]"  # g, stamp, pos of a search workspace
_HEAP = "f8[::1], f8[::1], i4[::1]"  # hf, hg, hn of its heap
EXPORTS: dict[str, tuple[str, str, str]] = {
    "balls": (
        "search_kernel",
        "_balls",
        f"Tuple(({_BALLS}, {_HEAP}))(f8[::1], i8[::1], i8[::1], i8, {_WS}, i8, {_HEAP})",
    ),
    "search": (
        "search_kernel",
        "_search",
        f"Tuple(({_HEAP}, i8, i8))"
        f"(f8[::1], i8[::1], i8, i8[::1], b1, {_BALLS}, {_WS}, i8, {_HEAP})",
    ),
    "settled": ("search_kernel", "_settled", f"f8[::1]({_WS}, i8, i8[::1])"),
    "trace": ("search_kernel", "_trace", f"i8[::1](f8[::1], i8[::1], {_WS}, i8, i8, i8)"),
    "frontier_bounds": (
        "bound_kernel",
        "_frontier_bounds",
        "f8[::1](f8[::1], i4[::1], i8, i8[::1], i8[::1], f8[::1])",
    ),
    "cell_costs": ("costmodel_kernel", "_cell_kernel", "f8[:, :, ::1](i1[:, :, ::1], i8, f8, f8)"),
    "risk_layer": ("costmodel_kernel", "_risk_kernel", "f8[:, :, ::1](b1[:, :, ::1], i8, f8)"),
    "edt": ("clearance_kernel", "_edt", "f4[:, :, ::1](b1[:, :, ::1], f8)"),
    "segment_ok": (
        "simplify_kernel",
        "_segment_ok",
        "b1(f8[:, :, ::1], f4[:, :, ::1], i8[::1], i8[::1], f8, i8[::1])",
    ),
}
"""Kernel name -> (module in gcs.planning, function, the one signature the extension has).

Callers pass exactly these types (C-contiguous arrays, int64 scalars): the extension does
not convert, and the JIT kernels then compile this one specialisation only."""

_lock = threading.Lock()
_resolved: dict[str, Callable[..., Any]] = {}
_backend: list[str] = []


def source_tag() -> str:
    """Tag of the kernel sources, numpy's version and the Python version (12 hex digits)."""
    h = hashlib.sha256()
    for name in KERNEL_SOURCES:
        h.update((_HERE / name).read_bytes())
    for sig in EXPORTS.values():
        h.update(repr(sig).encode())
    h.update(np.__version__.encode())
    h.update(repr(sys.version_info[:3]).encode())
    return h.hexdigest()[:12]


def module_name() -> str:
    """Name of the extension module built for the current sources."""
    return f"_gcs_kernels_{source_tag()}"


def cache_dir() -> Path:
    """``$XDG_CACHE_HOME/fleet-gcs/kernels`` or ``~/.cache/fleet-gcs/kernels``."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "fleet-gcs" / "kernels"


def extension_path() -> Path:
    """Where the extension of the current sources is (or would be) kept."""
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    return cache_dir() / f"{module_name()}{suffix}"


def _load_aot() -> ModuleType | None:
    path = extension_path()
    if not path.is_file():
        return None
    spec = importlib.util.spec_from_file_location(module_name(), path)
    if spec is None or spec.loader is None:
        return None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _choose() -> None:
    """Pick the backend once per process (under the lock)."""
    mode = os.environ.get("GCS_KERNELS", "auto")
    if mode not in ("auto", "aot", "jit"):
        raise PlanningError(f"GCS_KERNELS must be auto, aot or jit, not {mode!r}")
    aot = None if mode == "jit" else _load_aot()
    if aot is None and mode == "aot":
        raise PlanningError(
            f"GCS_KERNELS=aot but {extension_path()} is not built: "
            "run python -m gcs.planning.aot_build"
        )
    _backend.append("aot" if aot is not None else "jit")
    for name, (mod, fn, _) in EXPORTS.items():
        if aot is not None:
            _resolved[name] = getattr(aot, name)
        else:
            _resolved[name] = getattr(importlib.import_module(f"gcs.planning.{mod}"), fn)


def kernel(name: str) -> Callable[..., Any]:
    """The compiled kernel ``name`` (a key of EXPORTS) of this process's backend."""
    found = _resolved.get(name)
    if found is None:
        with _lock:
            if not _backend:
                _choose()
        found = _resolved[name]
    return found


def backend() -> str:
    """``"aot"`` or ``"jit"``: what this process's kernels are (choosing it if not yet)."""
    kernel("settled")
    return _backend[0]

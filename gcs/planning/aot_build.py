"""Build the planner's kernels ahead of time: ``python -m gcs.planning.aot_build``.

Compiles every kernel of :data:`gcs.planning.kernels.EXPORTS` (the same numba functions the
JIT path runs, one signature each) into one extension module with numba's ``pycc``, with the
GIL released as the JIT kernels do (``nogil``), so batches still run on every core. The
module goes to :func:`gcs.planning.kernels.extension_path`, written to a temporary file under
an exclusive lock and renamed into place, so concurrent builds and readers never see half a
file. It is tagged by the kernel sources: after an edit the old one is simply not used.
Takes about a minute; needs numba and a C compiler, only here.
"""

from __future__ import annotations

import argparse
import fcntl
import importlib
import os
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

from gcs.errors import PlanningError
from gcs.planning import kernels


def _gil_free_flags() -> None:
    """Make pycc compile its exports with ``release_gil`` (what ``nogil=True`` sets)."""
    pycc_compiler: Any = importlib.import_module("numba.pycc.compiler")
    base: Any = importlib.import_module("numba.core.compiler").Flags

    class GilFreeFlags(base):  # type: ignore[misc,valid-type]
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            self.release_gil = True

    pycc_compiler.Flags = GilFreeFlags


def _compile(out_dir: Path) -> Path:
    """Compile the extension into out_dir; its path."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pycc's pending-deprecation notice
        cc_class: Any = importlib.import_module("numba.pycc").CC
    _gil_free_flags()
    cc = cc_class(kernels.module_name())
    cc.output_dir = str(out_dir)
    cc.verbose = False
    for name, (mod, fn, sig) in kernels.EXPORTS.items():
        dispatcher = getattr(importlib.import_module(f"gcs.planning.{mod}"), fn)
        cc.export(name, sig)(dispatcher)
    cc.compile()
    built = sorted(out_dir.glob(f"{kernels.module_name()}*"))
    if not built:
        raise PlanningError(f"pycc wrote no module into {out_dir}")
    return built[0]


def build(force: bool = False) -> Path:
    """The extension of the current kernel sources, compiled first if it is not there."""
    target = kernels.extension_path()
    if target.is_file() and not force:
        return target
    root = target.parent
    root.mkdir(parents=True, exist_ok=True)
    with open(root / f"{kernels.module_name()}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if force or not target.is_file():
                tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=root))
                try:
                    os.replace(_compile(tmp), target)
                finally:
                    shutil.rmtree(tmp, ignore_errors=True)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return target


def main(argv: list[str] | None = None) -> int:
    """Build (or find) the extension and print its path."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--force", action="store_true", help="rebuild even if it exists")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    path = build(force=args.force)
    print(f"{path} ({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

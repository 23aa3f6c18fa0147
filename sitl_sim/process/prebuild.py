"""Compile ahead what the simulator otherwise compiles on its first start, and exit.

A simulator's first start on a clean machine builds the OpEn NMPC solvers (opengen and cargo,
about a minute) and its vehicles refuse to arm until they are built; its workers compile the
plant's numba kernels too. Both are cached (``~/.cache/fleet-gcs/nmpc``, numba's cache next
to the sources), so this is a no-op once done. The test command runs it beside the linters,
so that no test waits on a build. Usage: ``python -m sitl_sim.process.prebuild``.
"""

from __future__ import annotations

import sys

from sitl_sim.dynamics.plant import Plant
from sitl_sim.errors import SimError
from sitl_sim.nmpc import make_solver
from sitl_sim.nmpc.avoid_backend import AvoidOpenSolver


def prebuild() -> None:
    """Build the plain and the avoiding OpEn solvers and compile the plant kernels."""
    make_solver(backend="open")
    AvoidOpenSolver()
    Plant().warm()


def main() -> int:
    try:
        prebuild()
    except SimError as exc:
        print(f"sitl-sim prebuild: error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

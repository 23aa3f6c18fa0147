"""Compile ahead what the simulator otherwise compiles on its first start, and exit.

A simulator's first start on a clean machine builds the OpEn NMPC solvers (opengen and cargo,
about a minute) and its vehicles refuse to arm until they are built; its workers compile the
plant's numba kernels too. Both are cached (``~/.cache/fleet-gcs/nmpc``, numba's cache next
to the sources), so this is a no-op once done. The test command runs it beside the linters,
so that no test waits on a build. Without cargo it says so and succeeds: the simulator then
falls back to the IPOPT backend, as it does at run time. Usage:
``python -m sitl_sim.process.prebuild``.
"""

from __future__ import annotations

import sys

from sitl_sim.dynamics.plant import Plant
from sitl_sim.errors import SimError, SolverBuildError
from sitl_sim.nmpc import make_solver
from sitl_sim.nmpc.avoid_backend import AvoidOpenSolver


def prebuild() -> str | None:
    """Compile the plant kernels and build the plain and the avoiding OpEn solvers; the
    reason when the solvers cannot be built (the simulator will use IPOPT), else None."""
    Plant().warm()
    try:
        make_solver(backend="open")
        AvoidOpenSolver()
    except SolverBuildError as exc:
        return str(exc)
    return None


def main() -> int:
    try:
        why = prebuild()
    except SimError as exc:
        print(f"sitl-sim prebuild: error: {exc}", file=sys.stderr)
        return 1
    if why is not None:
        print(
            f"sitl-sim prebuild: OpEn solver unavailable ({why}); the simulator will fall "
            "back to the IPOPT backend (slower)",
            file=sys.stderr,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Agent-goal assignment on a cost matrix (inf = unreachable), via scipy's Hungarian solver.

- ``sum``: minimum total cost (the paper's Hungarian method, ``linear_sum_assignment``).
- ``bottleneck``: minimum largest single cost first (the makespan), then minimum total, by a
  binary search over the sorted distinct costs with a bipartite-matching feasibility test.

Ties (``capt_ties``, what the planner asks for): among assignments of equal total cost
(within ``TIE_REL``, relative to the largest cost) the one with the smallest sum of squared
costs is chosen (CAPT's rule, Turpin et al.: in open space its straight paths do not cross),
by adding a squared-cost term too small to change any other choice. Off for a cost matrix
given as a file (``gcs assign --costs``): costs printed to a few decimals tie by rounding
(the paper's Table I has such a tie, and its Table II keeps the plain Hungarian choice).

Rectangular matrices assign min(agents, goals) pairs and list the surplus. An unreachable
pair is never chosen. When no complete assignment exists, :class:`AssignmentError` names
the goals that cannot be served, or, with ``allow_partial``, the largest possible partial
assignment is returned with those goals in ``unserved_goals``.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import scipy
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching

from gcs.errors import AssignmentError
from gcs.mission.spec import Objective
from gcs.planning.plan_types import Assignment

TIE_REL = 1e-7
"""Totals closer than this (relative to the largest finite cost) count as equal."""

_LSAP: list[Callable[..., Any]] = []


def _linear_sum_assignment(costs: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """scipy's Hungarian solver, without importing all of scipy.optimize first.

    ``scipy.optimize.linear_sum_assignment`` is the compiled ``scipy.optimize._lsap``
    extension, which needs only numpy; the package's ``__init__`` imports every optimiser,
    a large part of a fresh ``gcs plan`` process. So the extension is loaded from its file
    (registered under its own name, where scipy.optimize finds it later) unless
    scipy.optimize is already imported or the file is not where scipy keeps it.
    """
    if not _LSAP:
        name = "scipy.optimize._lsap"
        found = sys.modules.get(name)
        if found is None and "scipy.optimize" not in sys.modules:
            folder = Path(scipy.__file__).parent / "optimize"
            files = [folder / f"_lsap{sfx}" for sfx in importlib.machinery.EXTENSION_SUFFIXES]
            spec = next(
                (importlib.util.spec_from_file_location(name, p) for p in files if p.is_file()),
                None,
            )
            if spec is not None and spec.loader is not None:
                found = importlib.util.module_from_spec(spec)
                spec.loader.exec_module(found)
                sys.modules[name] = found
        if found is None:
            from scipy.optimize import linear_sum_assignment

            _LSAP.append(linear_sum_assignment)
        else:
            _LSAP.append(found.linear_sum_assignment)
    rows, cols = _LSAP[0](costs)
    return rows, cols


def max_matching_size(reachable: NDArray[np.bool_]) -> int:
    """Size of a maximum matching of the agent-goal graph of reachable pairs."""
    match = maximum_bipartite_matching(csr_matrix(reachable.astype(np.int8)), perm_type="column")
    return int(np.count_nonzero(match >= 0))


def _min_sum(
    costs: NDArray[np.float64], reachable: NDArray[np.bool_], k: int, capt_ties: bool = False
) -> list[tuple[int, int]]:
    """Minimum-cost matching of size k (the maximum) among reachable pairs."""
    if k == 0:
        return []
    finite = np.where(reachable, costs, 0.0)
    top = float(np.abs(finite).max())
    # CAPT tie-break: + lam * c^2, summed over k pairs at most TIE_REL * top / 2 in all
    lam = 0.5 * TIE_REL * top / (k * top * top) if top > 0 and capt_ties else 0.0
    tied = finite + lam * finite * finite
    if k == min(costs.shape):
        rows, cols = _linear_sum_assignment(np.where(reachable, tied, np.inf))
    else:
        # every forbidden pair costs more than any full set of allowed ones: fewest forbidden first
        big = (top * (1.0 + TIE_REL) + 1.0) * (min(costs.shape) + 1)
        rows, cols = _linear_sum_assignment(np.where(reachable, tied, big))
    return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if reachable[r, c]]


def _bottleneck_threshold(
    costs: NDArray[np.float64], reachable: NDArray[np.bool_], k: int
) -> float:
    """Smallest t such that the pairs with cost <= t still admit a matching of size k."""
    values = np.unique(costs[reachable])
    lo, hi = 0, len(values) - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if max_matching_size(reachable & (costs <= values[mid])) >= k:
            hi = mid
        else:
            lo = mid + 1
    return float(values[lo])


def _unservable(reachable: NDArray[np.bool_], goal_names: Sequence[str]) -> str:
    dead = [goal_names[j] for j in range(reachable.shape[1]) if not reachable[:, j].any()]
    if dead:
        return f"goal(s) {', '.join(dead)} cannot be reached by any agent"
    match = maximum_bipartite_matching(csr_matrix(reachable.astype(np.int8).T), perm_type="column")
    left = [goal_names[j] for j in range(reachable.shape[1]) if match[j] < 0]
    return (
        f"only {int(np.count_nonzero(match >= 0))} goals can be served at once; "
        f"e.g. {', '.join(left)} would be left without an agent"
    )


def solve_assignment(
    costs: NDArray[np.float64],
    objective: Objective = "sum",
    *,
    allow_partial: bool = False,
    goal_names: Sequence[str] | None = None,
    capt_ties: bool = False,
) -> Assignment:
    """Optimal assignment of agents (rows) to goals (columns); inf entries are unreachable."""
    c = np.asarray(costs, dtype=np.float64)
    if c.ndim != 2 or 0 in c.shape:
        raise AssignmentError(f"cost matrix must be 2-D and non-empty, got shape {c.shape}")
    if np.isnan(c).any() or (c < 0).any():
        raise AssignmentError("cost matrix entries must be >= 0 (inf for unreachable), not NaN")
    names = list(goal_names) if goal_names is not None else [str(j) for j in range(c.shape[1])]
    reachable = np.isfinite(c)
    k = max_matching_size(reachable)
    if k < min(c.shape) and not allow_partial:
        raise AssignmentError(f"no complete assignment exists: {_unservable(reachable, names)}")
    allowed = reachable
    if objective == "bottleneck" and k > 0:
        allowed = reachable & (c <= _bottleneck_threshold(c, reachable, k))
    elif objective not in ("sum", "bottleneck"):
        raise AssignmentError(f'objective must be "sum" or "bottleneck", got {objective!r}')
    pairs = sorted(_min_sum(c, allowed, k, capt_ties))
    chosen = [c[i, j] for i, j in pairs]
    agents_used = {i for i, _ in pairs}
    goals_used = {j for _, j in pairs}
    return Assignment(
        pairs=tuple(pairs),
        total_cost=float(sum(chosen)),
        max_cost=float(max(chosen)) if chosen else 0.0,
        unassigned_agents=tuple(i for i in range(c.shape[0]) if i not in agents_used),
        unserved_goals=tuple(j for j in range(c.shape[1]) if j not in goals_used),
    )

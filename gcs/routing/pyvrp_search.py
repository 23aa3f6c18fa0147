"""PyVRP's iterated local search set for a large problem, from a given feasible start.

PyVRP's defaults suit a search that has time for many thousands of iterations. On a large
problem within a few seconds it gets far fewer, and their time goes to wide perturbations and
to an exhaustive local search of the whole solution on every new best. Here the start (already
feasible, see :mod:`gcs.routing.insertion`) gets one exhaustive local search, then the
iterations are kept small: neighbours per goal by distance only, few perturbed goals, no
exhaustive search on each new best.
A last exhaustive search of the best solution puts back goals a cheap iteration may have left
out, kept only if feasible and better.
"""

from __future__ import annotations

import time

import numpy as np
import pyvrp
from pyvrp.IteratedLocalSearch import IteratedLocalSearch, IteratedLocalSearchParams
from pyvrp.PenaltyManager import PenaltyManager, PenaltyParams
from pyvrp.search import (
    OPERATORS,
    LocalSearch,
    PerturbationManager,
    PerturbationParams,
)
from pyvrp.stop import StoppingCriterion

NEIGHBOURS = 50
"""Goals near each goal the local search tries moves with (PyVRP's default: 50)."""
MAX_PERTURBED = 10
"""Goals an iteration perturbs at most (PyVRP's default: 25)."""
START_SEARCH_SHARE = 0.4
"""The start's exhaustive search runs only if this share of the time limit is left."""


def neighbours(
    data: pyvrp.ProblemData, count: int = NEIGHBOURS
) -> dict[pyvrp.Activity, list[pyvrp.Activity]]:
    """The ``count`` goals nearest each goal, nearest first (the shorter way between them, on
    the matrix of any profile). PyVRP's own neighbourhood also weighs waits and lateness, and
    takes several times as long to build; its search is no better for it within seconds."""
    locs = np.array([c.location for c in data.clients()], dtype=np.int64)
    n = len(locs)
    near = np.full((n, n), np.iinfo(np.int64).max)
    block = n > 0 and bool((locs == np.arange(locs[0], locs[0] + n)).all())
    for profile in range(data.num_profiles):
        full = data.distance_matrix(profile)
        m = (
            full[locs[0] : locs[0] + n, locs[0] : locs[0] + n]
            if block
            else full[np.ix_(locs, locs)]
        )
        near = np.minimum(near, np.minimum(m, m.T))
    np.fill_diagonal(near, np.iinfo(np.int64).max)
    k = min(count, n - 1)
    acts = [pyvrp.Activity(pyvrp.ActivityType.CLIENT, i) for i in range(n)]
    if k <= 0:
        return {a: [] for a in acts}
    idx = np.argpartition(near, k - 1, axis=1)[:, :k]
    idx = np.take_along_axis(idx, np.argsort(np.take_along_axis(near, idx, axis=1)), axis=1)
    return {acts[i]: [acts[int(j)] for j in row] for i, row in enumerate(idx)}


def search_large(
    data: pyvrp.ProblemData,
    start: pyvrp.Solution,
    stop: StoppingCriterion,
    seed: int,
    deadline: float,
    time_limit_s: float,
) -> pyvrp.Solution:
    """The best solution found from ``start`` until ``stop`` says so, plus one last local
    search of it. Exhaustive searches are not bounded in time: the first one is skipped when
    less than START_SEARCH_SHARE of the limit is left, the last one after ``deadline``
    (``time.perf_counter``)."""
    rng = pyvrp.RandomNumberGenerator(seed=seed)
    perturb = PerturbationManager(PerturbationParams(1, MAX_PERTURBED))
    ls = LocalSearch(data, rng, neighbours(data), perturb)
    for op in OPERATORS:
        if op.supports(data):
            ls.add_operator(op(data))
    params = PenaltyParams()
    penalties = PenaltyManager(params.midpoint_penalties(data), params)
    init = start
    if deadline - time.perf_counter() > START_SEARCH_SHARE * time_limit_s:
        init = ls(start, penalties.max_cost_evaluator(), exhaustive=True)
        if not init.is_feasible():
            init = start
    ils = IteratedLocalSearchParams(exhaustive_on_best=False)
    best = IteratedLocalSearch(data, penalties, ls, init, ils).run(stop, collect_stats=False).best
    cost = penalties.cost_evaluator()
    if time.perf_counter() > deadline:
        return best
    polished = ls(best, cost, exhaustive=True)
    if polished.is_feasible() and cost.cost(polished) < cost.cost(best):
        return polished
    return best

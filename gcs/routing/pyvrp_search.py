"""PyVRP's iterated local search set for a large problem, from a given feasible start.

PyVRP's defaults suit a search that has time for many thousands of iterations. On a large
problem within a few seconds it gets far fewer, and their time goes to wide perturbations and
to an exhaustive local search of the whole solution on every new best. Here the start (already
feasible, see :mod:`gcs.routing.insertion`) gets one exhaustive local search, then the
iterations are made small and cheap: fewer neighbours per goal, few perturbed goals, no
exhaustive search on each new best. A last exhaustive search of the best solution puts back
goals a cheap iteration may have left out, and is kept only if it is feasible and better.
"""

from __future__ import annotations

import time

import pyvrp
from pyvrp.IteratedLocalSearch import IteratedLocalSearch, IteratedLocalSearchParams
from pyvrp.PenaltyManager import PenaltyManager, PenaltyParams
from pyvrp.search import (
    OPERATORS,
    LocalSearch,
    NeighbourhoodParams,
    PerturbationManager,
    PerturbationParams,
    compute_neighbours,
)
from pyvrp.stop import StoppingCriterion

NEIGHBOURS = 30
"""Goals near each goal the local search tries moves with (PyVRP's default: 50)."""
MAX_PERTURBED = 5
"""Goals an iteration perturbs at most (PyVRP's default: 25)."""
START_SEARCH_SHARE = 0.4
"""The start's exhaustive search runs only if this share of the time limit is left."""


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
    neighbours = compute_neighbours(data, NeighbourhoodParams(num_neighbours=NEIGHBOURS))
    perturb = PerturbationManager(PerturbationParams(1, MAX_PERTURBED))
    ls = LocalSearch(data, rng, neighbours, perturb)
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

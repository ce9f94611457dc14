"""The expert path the online learner aims for: the demonstration, kept where ErrPs agree.

A demonstration may contain detours the person did not intend (suboptimal demonstrations),
or cross itself, which no stationary policy can reproduce (a cell would need two actions).
The learner therefore aims at the **most plausible error-free path**: among all paths from
the start to the goal (then ``final``), the one that maximises Π P(correct) over its pairs.
P(correct) combines a prior — what the demonstration says: a demonstrated pair is probably
intended (``demo_prior`` P(error), default 0.1), any other pair almost surely not
(``other_prior``, default 0.99: of a cell's five actions at most one is on the intended
path, and the agent should leave what the person showed only on strong evidence) — with
the decoded evidence of the pair. These priors only steer which path the learner aims for;
the ErrP feature the IRL plans on keeps the memory's own priors (uniform, or the pooled
share of demonstrated pairs seen as errors, :mod:`agent.evidence`), and the search uses only
the decoded evidence of each pair (:meth:`agent.evidence.EvidenceMemory.decoded_log_odds`).

With no evidence the result is the demonstration itself (or, for a self-crossing one, the
demonstration with its loop cut out: the cheapest path made of demonstrated pairs). A
detour whose moves are decoded as errors becomes more expensive than the one-move bridge
around it and drops out; a correct demonstrated move with a few false alarms stays, because
any way around it needs at least three never-decoded moves.

Cost of a pair = −log P(correct) = log(1 + exp(L)) with L its log-odds of error; the search is
Dijkstra's on the grid (all costs are positive, so the path never visits a cell twice).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable

import numpy as np

from agent.gridworld import FINAL, GridWorld


def pair_costs(
    log_odds: np.ndarray,
    prior: float,
    demonstrated: Iterable[tuple[int, int]],
    demo_prior: float,
    other_prior: float,
) -> np.ndarray:
    """−log P(correct) per pair: the decoded evidence with the path-search priors.

    ``log_odds`` is a table of log-odds computed with the uniform ``prior`` (the online
    learner passes the decoded evidence alone, with ``prior`` 0.5); the search swaps that
    prior for ``demo_prior`` on demonstrated pairs and ``other_prior`` elsewhere.
    """
    base = math.log(prior / (1 - prior))
    lo = np.asarray(log_odds, dtype=float) - base + math.log(other_prior / (1 - other_prior))
    shift = math.log(demo_prior / (1 - demo_prior)) - math.log(other_prior / (1 - other_prior))
    for s, a in demonstrated:
        lo[s, a] += shift
    return np.logaddexp(0.0, lo)


def most_plausible_path(world: GridWorld, costs: np.ndarray) -> list[tuple[int, int]]:
    """Cheapest (state, action) path start → goal under ``costs``, ending with ``final``.

    Moves into a wall (no change of cell) are never used. Ties are broken by state index.
    """
    start, goal = world.start_state, world.goal_state
    nxt = world.next_state
    dist = {start: 0.0}
    back: dict[int, tuple[int, int]] = {}
    heap = [(0.0, start)]
    done: set[int] = set()
    while heap:
        d, s = heapq.heappop(heap)
        if s in done:
            continue
        done.add(s)
        if s == goal:
            break
        for a in range(world.n_actions):
            if a == FINAL:
                continue
            s2 = int(nxt[s, a])
            if s2 == s or s2 in done:
                continue
            d2 = d + float(costs[s, a])
            if d2 < dist.get(s2, math.inf):
                dist[s2] = d2
                back[s2] = (s, a)
                heapq.heappush(heap, (d2, s2))
    path: list[tuple[int, int]] = [(goal, FINAL)]
    s = goal
    while s != start:
        prev = back[s]
        path.append(prev)
        s = prev[0]
    path.reverse()
    return path

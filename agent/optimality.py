"""Can any weight vector make a demonstration *exactly* optimal? A linear program decides.

A deterministic path s_0 a_0 … s_T ``final`` is the unique greedy choice along its way for
the reward R_w(s, a) = w · φ(s, a) exactly when some value function V satisfies

* V(s) ≥ R_w(s, a) + γ V(s′(s, a)) for every pair (``final``: V(s) ≥ R_w(s, final)) —
  then V ≥ V* everywhere (V is an upper solution of the Bellman equation);
* V(s_t) = R_w(s_t, a_t) + γ V(s_{t+1}) along the path, so V(s_t) is the path's own
  return ≤ V*(s_t): V = V* on the path and the demonstrated actions are optimal;
* V(s_t) ≥ R_w(s_t, a) + γ V(s′) + 1 for every other action a at s_t: the optimum is
  unique, so the greedy rollout *is* the demonstration. The margin 1 loses nothing:
  the constraints are homogeneous in (w, V), any positive margin scales to 1.

All of it is linear in (w, V), so :func:`demonstration_weights` is an LP feasibility problem
(scipy's HiGHS). Infeasible means: no w — of any norm — makes the greedy policy reproduce the
demonstration. A path that visits a cell twice is infeasible by construction (one cell,
two optimal actions).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

from agent.demonstrations import Demonstration
from agent.features import FeatureMap
from agent.gridworld import FINAL, GridWorld


def feature_table(fmap: FeatureMap, errp_table: np.ndarray | None = None) -> np.ndarray:
    """φ(s, a) for every pair, shape (n_states, n_actions, n_features).

    ``errp_table`` gives the ErrP entry per pair (required when ``fmap`` uses ErrP).
    """
    if not fmap.use_errp:
        return np.asarray(fmap.base, dtype=float)
    if errp_table is None:
        raise ValueError("an ErrP feature map needs errp_table")
    errp = np.asarray(errp_table, dtype=float)[:, :, None]
    return np.concatenate([fmap.base, errp], axis=2)


def demonstration_weights(
    world: GridWorld, demo: Demonstration, phi: np.ndarray, gamma: float = 0.9
) -> np.ndarray | None:
    """Weights that make ``demo`` the unique greedy optimum, or ``None`` when none exist.

    Parameters
    ----------
    world : GridWorld
    demo : Demonstration
    phi : ndarray of shape (n_states, n_actions, n_features)
        Features of every pair (:func:`feature_table`).
    gamma : float

    Returns
    -------
    ndarray of shape (n_features,) or None
    """
    n_s, n_a, n_f = phi.shape
    nxt = world.next_state
    on_path = dict(demo.pairs)
    if len(on_path) < len(demo.pairs):
        return None  # a cell visited twice would need two optimal actions
    n_var = n_f + n_s
    rows_ub, b_ub, rows_eq = [], [], []
    for s in range(n_s):
        for a in range(n_a):
            # Row of  φ(s,a)·w + γ V(s') − V(s)  (≤ 0, = 0 or ≤ −1).
            row = np.zeros(n_var)
            row[:n_f] = phi[s, a]
            row[n_f + s] -= 1.0
            if a != FINAL:
                row[n_f + int(nxt[s, a])] += gamma
            if s in on_path and on_path[s] == a:
                rows_eq.append(row)
            else:
                rows_ub.append(row)
                b_ub.append(-1.0 if s in on_path else 0.0)
    res = linprog(
        np.zeros(n_var),
        A_ub=np.array(rows_ub),
        b_ub=np.array(b_ub),
        A_eq=np.array(rows_eq),
        b_eq=np.zeros(len(rows_eq)),
        bounds=[(None, None)] * n_var,
        method="highs",
    )
    if res.status == 2:  # infeasible
        return None
    if res.status != 0:
        raise RuntimeError(f"the LP solver did not finish: {res.message}")
    return np.asarray(res.x[:n_f])

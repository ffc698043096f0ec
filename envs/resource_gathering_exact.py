"""The exact optimum of MO-Gymnasium's `resource-gathering-v0`, by dynamic programming over its tabular MDP.

MO-Gymnasium's `pareto_front(gamma)` for this env is the expected returns of six hand-picked policies; a policy
can beat it (MORL-Baselines' Envelope does: docs/results.md). The env is small enough to solve instead: 25 cells x
(gold carried) x (gem carried), four moves, a 100-step time limit. Its rules, as MO-Gymnasium 1.3 writes them
(`mo_gymnasium/envs/resource_gathering/resource_gathering.py`, the map below):

* a move off the grid leaves the agent where it is; the cell it ends the step on then acts, even if unchanged;
* gold (`R1`) and gem (`R2`) are picked up by entering (or staying on) their cell;
* an enemy cell (`E1`, `E2`) kills with probability 0.1: reward (-1, 0, 0) and the episode ends;
* the home cell (`H`) ends the episode with reward (0, gold carried, gem carried) (at the very first step too);
* `max_episode_steps=100` (its registration) truncates.

For a linear utility `w . r`, a deterministic policy is optimal, so backward induction over the 100 remaining steps
gives the best expected discounted utility from the start, `sum_t gamma^t w . r_t` (MORL-Baselines' convention,
the one `experiments.mo_metrics` scores), for each weight exactly, and the discounted vector return of the policy
it picks: a reachable point, so the points over many weights are an inner approximation of the front whose
utility at each of those weights is the optimum. tests/test_resource_gathering_exact.py checks it against
hand-worked routes, MO-Gymnasium's six candidates and the env itself.
"""

from __future__ import annotations

import numpy as np

ENV_ID = "resource-gathering-v0"
MAP = (
    ("", "", "R1", "E2", ""),
    ("", "", "E1", "", "R2"),
    ("", "", "", "", ""),
    ("", "", "", "", ""),
    ("", "", "H", "", ""),
)
START = (4, 2)
MOVES = ((-1, 0), (1, 0), (0, -1), (0, 1))  # the env's actions 0..3: up, down, left, right
KILL_PROBABILITY = 0.1
HORIZON = 100  # the registration's max_episode_steps


def check_env(env: str) -> None:
    """Refuse a sweep env name other than this env's (`mo:resource-gathering-v0`): nothing else is solved here."""
    if env != "mo:" + ENV_ID:
        raise ValueError(f"{env} is not mo:{ENV_ID}: no exact optimum is computed for it")


def _landing(row: int, col: int, action: int) -> tuple[int, int]:
    r, c = row + MOVES[action][0], col + MOVES[action][1]
    return (r, c) if 0 <= r < len(MAP) and 0 <= c < len(MAP[0]) else (row, col)


def _transitions() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per state (row, col, gold, gem) and action: the state after the move, whether it ends the episode at home,
    whether its cell holds an enemy, and the return paid at home, (0, gold, gem)."""
    shape = (len(MAP), len(MAP[0]), 2, 2, 4)
    after, home, enemy = np.zeros(shape + (4,), np.int64), np.zeros(shape, bool), np.zeros(shape, bool)
    paid = np.zeros(shape + (3,))
    for row, col, gold, gem, a in np.ndindex(*shape):
        r, c = _landing(row, col, a)
        cell = MAP[r][c]
        g, m = int(gold or cell == "R1"), int(gem or cell == "R2")
        after[row, col, gold, gem, a] = (r, c, g, m)
        home[row, col, gold, gem, a], enemy[row, col, gold, gem, a] = cell == "H", cell in ("E1", "E2")
        paid[row, col, gold, gem, a] = (0.0, g, m)
    return after, home, enemy, paid


def backward_induction(weights: np.ndarray, gamma: float, horizon: int = HORIZON) -> tuple[np.ndarray, np.ndarray]:
    """For each row of `weights` [W, 3], the optimal policy with `horizon` steps to go: the discounted vector
    return of every state under it [W, row, col, gold, gem, 3], and its actions `[horizon, W, row, col, gold, gem]`
    (`actions[k]`: with k + 1 steps left; ties between actions go to the lowest)."""
    w = np.asarray(weights, np.float64)
    if w.ndim != 2 or w.shape[1] != 3:
        raise ValueError(f"weights must be [W, 3] (one weight per objective of {ENV_ID}), got shape {w.shape}")
    after, home, enemy, paid = _transitions()
    death = np.array([-1.0, 0.0, 0.0])
    vector = np.zeros((len(w),) + home.shape[:4] + (3,))  # zero steps left: truncated, nothing more
    actions = []
    for _ in range(horizon):
        # [W, row, col, gold, gem, action, 3]: the vector return of each action, then the policy's from there.
        onward = gamma * vector[:, after[..., 0], after[..., 1], after[..., 2], after[..., 3]]
        onward = np.where(enemy[..., None], KILL_PROBABILITY * death + (1 - KILL_PROBABILITY) * onward, onward)
        q_vec = np.where(home[..., None], paid, onward)
        q = np.einsum("wk,wrcgmak->wrcgma", w, q_vec)  # the utility is linear: w . (vector return)
        best = np.argmax(q, axis=-1)  # the first maximum: the lowest action on ties
        vector = np.take_along_axis(q_vec, best[..., None, None], axis=-2)[..., 0, :]
        actions.append(best)
    return vector, np.stack(actions)


def solve(weights: np.ndarray, gamma: float, horizon: int = HORIZON) -> tuple[np.ndarray, np.ndarray]:
    """For each row of `weights` [W, 3]: the optimal expected discounted utility from the start [W], and the
    discounted vector return of the optimal policy found [W, 3]."""
    vector, _ = backward_induction(weights, gamma, horizon)
    start = vector[(slice(None),) + START + (0, 0)]
    return np.einsum("wk,wk->w", np.asarray(weights, np.float64), start), start

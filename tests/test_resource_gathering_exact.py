"""The exact optimum of resource-gathering-v0 (envs/resource_gathering_exact.py): hand-worked routes, never below
MO-Gymnasium's six candidate policies, and the optimal policy's vector return equal to what it earns in the env."""

from __future__ import annotations

import numpy as np
import pytest

from envs import resource_gathering_exact as exact
from tests.optional import require

mo = require("mo_gymnasium", 'pip install -e ".[mo]"')

G = 0.99


def test_hand_worked_routes():
    # Both resources, around both enemies: home (4,2) -> gold (0,2) by (0,1) in 6 steps, to the gem (1,4) by
    # (2,2)..(2,4) in 7, home in 5: paid on step 18. The gem alone: 5 steps there, 5 back; gold alone: 6 and 6.
    utility, vector = exact.solve(np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]), G)
    np.testing.assert_allclose(vector[0], [0.0, G**17, G**17])
    np.testing.assert_allclose(vector[1], [0.0, 0.0, G**9])
    np.testing.assert_allclose(vector[2], [0.0, G**11, 0.0])
    np.testing.assert_allclose(utility, [2 * G**17, G**9, G**11, 0.0])  # death only: never die, e.g. stay home


def test_never_below_mo_gymnasiums_candidates_and_above_them_on_the_sum():
    grid = [[a, b, 1.0 - a - b] for a in np.linspace(0, 1, 6) for b in np.linspace(0, 1, 6) if a + b <= 1 + 1e-9]
    weights = np.array(grid + [[1 / 3, 1 / 3, 1 / 3]])
    candidates = np.asarray(mo.make(exact.ENV_ID).unwrapped.pareto_front(gamma=G))
    utility, vector = exact.solve(weights, G)
    reference = (weights @ candidates.T).max(axis=1)
    assert np.all(utility >= reference - 1e-12)
    np.testing.assert_allclose(utility, np.einsum("wk,wk->w", weights, vector))
    assert utility[-1] > reference[-1] + 0.05  # the safe trip to both, (0, G^17, G^17), is not among them


@pytest.mark.parametrize("gamma, weight", [(G, (1.0, 1.0, 1.0)), (0.9, (0.05, 0.9, 0.05))])
def test_the_optimal_policy_earns_its_vector_return_in_the_env(gamma, weight):
    # At gamma 0.9 the detour to the gold costs more than the risk: the optimal route crosses E1 twice, so the
    # env's random kill is part of what is compared (its rewards are float32: the tolerance's 1e-6).
    vector, actions = exact.backward_induction(np.array([weight]), gamma)
    expected = vector[(0,) + exact.START + (0, 0)]
    env = mo.make(exact.ENV_ID)
    returns = []
    for episode in range(400):
        obs, _ = env.reset(seed=episode)
        ret, t, done = np.zeros(3), 0, False
        while not done:
            row, col, gold, gem = (int(x) for x in obs)
            obs, r, terminated, truncated, _ = env.step(int(actions[exact.HORIZON - 1 - t][0, row, col, gold, gem]))
            ret, t, done = ret + gamma**t * np.asarray(r), t + 1, terminated or truncated
        returns.append(ret)
    returns = np.asarray(returns)
    se = returns.std(axis=0, ddof=1) / np.sqrt(len(returns))
    assert np.all(np.abs(returns.mean(axis=0) - expected) <= 4 * se + 1e-6), (returns.mean(axis=0), expected, se)
    if gamma == 0.9:
        assert expected[0] < 0 and returns[:, 0].min() < 0

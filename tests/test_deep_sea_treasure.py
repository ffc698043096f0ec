"""The pure-JAX Deep Sea Treasure (`envs.deep_sea_treasure`) steps as MO-Gymnasium's own envs do, on both maps, and
its optimum (and the mo: adapter's) is the best return of the env's own Pareto front."""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs import deep_sea_treasure as dst
from tests.optional import require

GAMES, STEPS = 8, 400  # per map: 8 games x 400 steps, dozens of episodes each


def random_actions(rng: np.random.Generator) -> np.ndarray:
    """[STEPS, GAMES] actions: games 0-1 uniform, 2-6 mostly down and right (they reach the deep treasures),
    game 7 only up and left (it never leaves the corner: truncated at the limit)."""
    probs = [(0.25,) * 4] * 2 + [(0.1, 0.45, 0.05, 0.4)] * 5 + [(0.5, 0.0, 0.5, 0.0)]
    return np.stack([rng.choice(4, STEPS, p=p) for p in probs], axis=1).astype(np.int32)


def reference(env_id: str, actions: np.ndarray) -> dict[str, np.ndarray]:
    """MO-Gymnasium's games stepped directly, observations flattened and scaled as the mo: adapter does
    (`scaling` of the registered observation space), each game reset after its episode ends."""
    mo = require("mo_gymnasium", 'pip install -e ".[mo]"')
    from envs.mo_gymnasium import scaling

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        games = [mo.make(env_id) for _ in range(actions.shape[1])]
    space = games[0].observation_space
    offset, factor = scaling(np.asarray(space.low, np.float64), np.asarray(space.high, np.float64), 2)
    flat = lambda o: (np.asarray(o, np.float32) - offset) * factor  # noqa: E731 as HostGames.flat
    [g.reset(seed=0) for g in games]
    out = {k: [] for k in ("obs", "final", "vector", "terminated", "truncated")}
    for row in actions:
        step = [g.step(int(a)) for g, a in zip(games, row)]
        out["final"].append([flat(s[0]) for s in step])
        out["vector"].append([s[1] for s in step])
        out["terminated"].append([s[2] for s in step])
        out["truncated"].append([s[3] for s in step])
        out["obs"].append([flat(g.reset()[0]) if s[2] or s[3] else flat(s[0]) for g, s in zip(games, step)])
    return {k: np.asarray(v) for k, v in out.items()}


@jax.jit
def port_run(params: dst.EnvParams, actions: jax.Array, key: jax.Array) -> tuple:
    """The port's games (params batched over games), auto-resetting, along the actions [T, G]."""
    env = dst.DeepSeaTreasure()
    obs, state = jax.vmap(env.reset, (None, 0))(key, params)

    def step(state, xs):
        a, k = xs
        obs, state, r, term, trunc, info = jax.vmap(env.step, (0, 0, 0, 0))(
            jax.random.split(k, a.shape[0]), state, a, params
        )
        return state, (
            obs.full,
            info["final_observation"].full,
            info["reward_vector"],
            r,
            info["module_rewards"],
            term,
            trunc,
        )

    return jax.lax.scan(step, state, (actions, jax.random.split(key, actions.shape[0])))[1]


def test_port_steps_as_mo_gymnasium_on_both_maps():
    rng = np.random.default_rng(5)
    ids = ("deep-sea-treasure-v0", "deep-sea-treasure-concave-v0")
    actions = {i: random_actions(rng) for i in ids}
    weights, scales = (0.5, 2.0), (10.0, 1.0)
    base = dst.EnvParams(weights=weights, module_scales=scales)
    params = jax.tree.map(lambda *x: jnp.asarray(np.array(x)), *([base] * GAMES + [base.replace(concave=True)] * GAMES))
    got = jax.device_get(
        port_run(params, jnp.asarray(np.concatenate([actions[i] for i in ids], axis=1)), jax.random.PRNGKey(0))
    )
    obs, final, vector, reward, module, term, trunc = got
    for m, env_id in enumerate(ids):
        ref, g = reference(env_id, actions[env_id]), slice(m * GAMES, (m + 1) * GAMES)
        np.testing.assert_array_equal(obs[:, g], ref["obs"], err_msg=f"{env_id}: observations")
        np.testing.assert_array_equal(final[:, g], ref["final"], err_msg=f"{env_id}: final observations")
        np.testing.assert_array_equal(vector[:, g], ref["vector"], err_msg=f"{env_id}: vector rewards")
        np.testing.assert_array_equal(term[:, g], ref["terminated"], err_msg=f"{env_id}: terminated")
        np.testing.assert_array_equal(trunc[:, g], ref["truncated"], err_msg=f"{env_id}: truncated")
        np.testing.assert_allclose(reward[:, g], ref["vector"] @ np.asarray(weights, np.float32), rtol=1e-6)
        np.testing.assert_array_equal(module[:, g], ref["vector"] * np.asarray(scales, np.float32))
        # the actions covered what matters: most treasures, episodes ended both ways, many of them
        found = set(np.round(ref["vector"][..., 0][ref["terminated"]], 3))
        assert len(found) >= 6 and ref["truncated"].sum() >= 3 and ref["terminated"].sum() >= 100, (env_id, found)


def test_port_is_a_registered_domain_with_the_adapters_settings():
    env, params = envs.make("deep_sea_treasure", concave=True)
    assert isinstance(env, dst.DeepSeaTreasure) and params.concave and env.num_modules == 2
    assert [row["module_scales"] for row in envs.domain("deep_sea_treasure").REWARD_SETTINGS] == [
        (1.0, 1.0),
        (10.0, 1.0),
        (1.0, 10.0),
    ]
    envs.check_env(env, params)


@pytest.mark.parametrize(
    "concave, weights, best",
    [
        (False, (1, 1), 7.1),
        (True, (1, 1), 105.0),
        (False, (1, 0), 23.7),
        (False, (0, 1), -1.0),
        (True, (0.1, 1), 0.1 - 1),
        (False, (1, -1), None),
    ],
)
def test_optimum_is_the_best_point_of_the_true_front(concave, weights, best):
    params = dst.EnvParams(concave=concave, weights=tuple(map(float, weights)))
    assert dst.optimum(params) == (None if best is None else pytest.approx(best))
    mo = require("mo_gymnasium", 'pip install -e ".[mo]"')
    env_id = "deep-sea-treasure-concave-v0" if concave else "deep-sea-treasure-v0"
    adapter = envs.domain(f"mo:{env_id}")
    assert adapter.optimum(envs.mo_gymnasium.MOParams(weights=params.weights, module_scales=(1.0, 1.0))) == (
        None if best is None else pytest.approx(best)
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        true = sorted(tuple(map(float, p)) for p in mo.make(env_id).unwrapped.pareto_front(gamma=1.0))
    np.testing.assert_allclose(dst.front(concave), true)  # the port's shortest paths are the env's own front


def test_optimum_is_unknown_for_ids_without_a_checked_front():
    require("mo_gymnasium", 'pip install -e ".[mo]"')
    assert envs.domain("mo:resource-gathering-v0").optimum(envs.make("mo:resource-gathering-v0")[1]) is None

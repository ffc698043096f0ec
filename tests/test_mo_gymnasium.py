"""MO-Gymnasium domains (`envs.mo_gymnasium`): step-by-step equality with MO-Gymnasium's own envs, the
reward settings, and the one-line refusals of the ids the adapter cannot run."""

from __future__ import annotations

import importlib.util
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.optional import require

mo = require("mo_gymnasium", 'pip install -e ".[mo]"')

import envs  # noqa: E402
from envs.mo_gymnasium import UnsupportedEnv, reward_settings  # noqa: E402

STEPS = 150  # past the 100-step time limit of both ids, so auto-resets on truncation are covered too


def reference_run(env_id: str, seeds: np.ndarray, actions: np.ndarray, weights: np.ndarray, scales: np.ndarray):
    """MO-Gymnasium's own games stepped directly, reset with the adapter's seeds, again after each done."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        games = [mo.make(env_id) for _ in seeds]
    space = games[0].observation_space
    scale = lambda o: (np.asarray(o, np.float64) - space.low) / (space.high - space.low)  # noqa: E731 bounds finite
    obs = [scale(g.reset(seed=int(s))[0]) for g, s in zip(games, seeds)]
    out = dict(first=np.stack(obs), obs=[], final=[], reward=[], module=[], terminated=[], truncated=[])
    for a in actions:
        final, vectors, terms, truncs = [], [], [], []
        for i, g in enumerate(games):
            o, r, term, trunc, _ = g.step(int(a[i]))
            final.append(scale(o))
            vectors.append(np.asarray(r, np.float64))
            terms.append(term)
            truncs.append(trunc)
            obs[i] = scale(g.reset()[0]) if term or trunc else scale(o)
        vectors = np.stack(vectors)
        for name, value in (
            ("obs", np.stack(obs)),
            ("final", np.stack(final)),
            ("reward", vectors @ weights),
            ("module", vectors * scales),
            ("terminated", terms),
            ("truncated", truncs),
        ):
            out[name].append(np.asarray(value))
    return {k: np.asarray(v) for k, v in out.items()}


@pytest.mark.parametrize(
    "env_id, weights", [("deep-sea-treasure-v0", (0.5, 2.0)), ("resource-gathering-v0", (1.0, 0.25, 3.0))]
)
def test_adapter_steps_as_mo_gymnasium_itself(env_id, weights):
    name = f"mo:{env_id}"
    env, _ = envs.make(name, num_envs=3)
    params = envs.reward_settings(name, 2, weights=weights)  # objective 0's module reward x10
    assert params.module_scales == (10.0,) + (1.0,) * (len(weights) - 1)
    key = jax.random.PRNGKey(7)
    actions = np.random.default_rng(3).integers(0, env.num_actions, (STEPS, 3)).astype(np.int32)
    # a mostly-downward walk so that deep-sea-treasure's episodes end on treasures as well as on the limit
    actions[::3] = 1
    actions[:, 2] = 0  # game 2 only moves up: it never reaches an end state, so it is truncated at the limit

    def run(key, actions):
        obs, state = env.reset(key, params)

        def step(state, a):
            obs, state, r, term, trunc, info = env.step(key, state, a, params)
            return state, (obs.full, info["final_observation"].full, r, info["module_rewards"], term, trunc)

        return obs.full, jax.lax.scan(step, state, actions)[1]

    first, (obs, final, reward, module, term, trunc) = jax.jit(run)(key, jnp.asarray(actions))
    ref = reference_run(
        env_id, np.asarray(env.reset_seeds(key)), actions, np.asarray(weights), np.asarray(params.module_scales)
    )
    np.testing.assert_allclose(first, ref["first"], rtol=1e-6)
    np.testing.assert_allclose(obs, ref["obs"], rtol=1e-6)
    np.testing.assert_allclose(final, ref["final"], rtol=1e-6)
    np.testing.assert_allclose(reward, ref["reward"], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(module, ref["module"], rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(term, ref["terminated"])
    np.testing.assert_array_equal(trunc, ref["truncated"])
    assert ref["terminated"].any() and ref["truncated"].any(), "the sequence must cover both kinds of episode end"
    assert np.abs(ref["reward"]).max() > 0
    env.close()


def test_observations_flatten_as_gymnasium_and_scale_by_finite_bounds():
    import gymnasium as gym

    from envs.mo_gymnasium import MOGames

    info = lambda space, low, high: dict(
        env_id="none",
        observation=space,
        low=low,
        high=high,  # noqa: E731
        obs_dim=gym.spaces.flatdim(space),
        num_objectives=2,
        num_actions=2,
        time_limit=None,
        episode_cap=10,
    )
    discrete = gym.spaces.Discrete(5, start=2)
    games = MOGames(info(discrete, None, None), 0)  # no games: only the observation transform
    np.testing.assert_array_equal(games.flat(4), gym.spaces.flatten(discrete, 4))  # one-hot at 4 - start
    low, high = np.array([0.0, -np.inf, 2.0, -1.0], np.float32), np.array([10.0, 1.0, 2.0, 1.0], np.float32)
    box = gym.spaces.Box(low, high)
    games = MOGames(info(box, low, high), 0)
    # finite and distinct bounds: (x - low) / (high - low); an infinite bound or high == low: x itself
    np.testing.assert_allclose(games.flat(np.array([5.0, -7.0, 2.0, 0.5])), [0.5, -7.0, 2.0, 0.75])


def test_reward_settings_scale_one_objective_at_a_time():
    assert reward_settings(3) == (
        dict(module_scales=(1.0, 1.0, 1.0)),
        dict(module_scales=(10.0, 1.0, 1.0)),
        dict(module_scales=(1.0, 10.0, 1.0)),
        dict(module_scales=(1.0, 1.0, 10.0)),
    )
    with pytest.raises(ValueError, match=r"weights has 3 entries; deep-sea-treasure-v0 has 2 objectives"):
        envs.make("mo:deep-sea-treasure-v0", weights=(1.0, 1.0, 1.0))
    assert envs.parse_overrides("mo:deep-sea-treasure-v0", {"weights": "(1, 0.5)"}) == {"weights": (1, 0.5)}


def test_no_own_time_limit_gets_the_episode_cap():
    env, params = envs.make("mo:fruit-tree-v0", max_episode_steps=4)  # registered without a time limit
    assert env.episode_cap == 4
    obs, state = env.reset(jax.random.PRNGKey(0), params)
    ends = []
    for _ in range(5):  # fruit-tree (depth 6) terminates at a leaf after 6 steps: the cap of 4 comes first
        _, state, _, terminated, truncated, _ = env.step(None, state, jnp.zeros((1,), jnp.int32), params)
        ends.append((bool(terminated[0]), bool(truncated[0])))
    assert ends == [(False, False)] * 3 + [(False, True), (False, False)]
    from envs.mo_gymnasium import DEFAULT_EPISODE_CAP, domain

    assert domain("fruit-tree-v0").EPISODE_CAP == DEFAULT_EPISODE_CAP and not domain("fruit-tree-v0").HAS_TIME_LIMIT
    assert domain("deep-sea-treasure-v0").EPISODE_CAP == 100 and domain("deep-sea-treasure-v0").HAS_TIME_LIMIT
    env.close()


@pytest.mark.parametrize(
    "env_id, why",
    [
        ("mo-mountaincarcontinuous-v0", r"has continuous \(Box\) actions"),
        ("minecart-rgb-v0", r"has image observations"),
        ("breakable-bottles-v0", r"has non-flat observations \(Dict\)"),
        ("MountainCar-v0", r"is not a multi-objective environment"),
        ("no-such-env-v0", r"no such registered environment"),
    ],
)
def test_unsupported_ids_are_refused_in_one_line(env_id, why):
    with pytest.raises(UnsupportedEnv, match=why) as error:
        envs.make(f"mo:{env_id}")
    assert "\n" not in str(error.value)


def test_every_registered_id_runs_or_is_refused_in_one_line():
    import gymnasium as gym

    ran = []
    for env_id in sorted(k for k, s in gym.registry.items() if "mo_gymnasium" in str(s.entry_point)):
        try:
            env, params = envs.make(f"mo:{env_id}", num_envs=2)
        except UnsupportedEnv as error:
            assert "\n" not in str(error) and str(error).startswith(f"mo:{env_id} "), str(error)
            continue
        obs, state = env.reset(jax.random.PRNGKey(0), params)  # eager: the host call runs at once
        obs, state, r, term, trunc, info = env.step(None, state, jnp.ones((2,), jnp.int32), params)
        assert obs.full.shape == (2, env.observation_space().shape[0]) and r.shape == (2,)
        assert info["module_rewards"].shape == (2, env.num_modules) and np.all(np.isfinite(obs.full))
        ran.append(env_id)
        env.close()
    assert {"deep-sea-treasure-v0", "resource-gathering-v0", "minecart-v0", "four-room-v0", "fruit-tree-v0"} <= set(ran)


def test_missing_extra_package_is_named():
    if importlib.util.find_spec("Box2D") is not None:
        pytest.skip("Box2D is installed here, so mo-lunar-lander builds")
    with pytest.raises(UnsupportedEnv, match=r"mo:mo-lunar-lander-v3 needs a package that is not installed \(Box2D"):
        envs.make("mo:mo-lunar-lander-v3")


def test_vmap_is_refused():
    env, params = envs.make("mo:deep-sea-treasure-v0")
    with pytest.raises(ValueError, match="cannot be jax.vmap-ped"):
        jax.vmap(env.reset, (0, None))(jax.random.split(jax.random.PRNGKey(0), 2), params)
    env.close()


def test_bad_actions_are_named():
    env, params = envs.make("mo:deep-sea-treasure-v0", num_envs=2)
    _, state = env.reset(jax.random.PRNGKey(0), params)
    with pytest.raises(ValueError, match=r"one action per game, shape \(2,\)"):
        env.step(jax.random.PRNGKey(0), state, jnp.array(1), params)
    with pytest.raises(ValueError, match="integers"):
        env.step(jax.random.PRNGKey(0), state, jnp.array([0.0, 1.0]), params)
    with pytest.raises(ValueError, match=r"actions must be in 0\.\.3, got \[0, 4\]"):
        env.step(jax.random.PRNGKey(0), state, jnp.array([0, 4]), params)
    env.close()

"""`envs.core.ModularEnvironment`: what every pure-JAX domain inherits (its input checks, default params
and action space), checked on each built-in one."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnax.environments import environment as gymnax_env

import envs

KEY = jax.random.PRNGKey(0)


@pytest.mark.parametrize("name", ["bunny_world", "racetrack"])
def test_bad_actions_and_params_are_refused_in_words(name):
    env, params = envs.make(name)
    _, state = env.reset(KEY, params)
    with pytest.raises(ValueError, match="integer"):
        env.step(KEY, state, 1.0, params)
    with pytest.raises(ValueError, match="integer"):
        env.step(KEY, state, jnp.float32(1.0), params)
    with pytest.raises(ValueError, match="out of range"):
        env.step(KEY, state, env.num_actions, params)
    with jax.disable_jit(), pytest.raises(ValueError, match="out of range"):
        env.step(KEY, state, jnp.int32(-1), params)
    with pytest.raises(ValueError, match="scalar action"):
        env.step(KEY, state, jnp.zeros(3, jnp.int32), params)
    with pytest.raises(ValueError, match="vmap"):
        env.step(KEY, state, jnp.int32(0), envs.reward_settings(name))
    with pytest.raises(ValueError, match="EnvParams"):
        env.step(KEY, state, 0, gymnax_env.EnvParams())
    with pytest.raises(ValueError, match="foo"):
        envs.make(name, foo=1)


@pytest.mark.parametrize("name", ["bunny_world", "racetrack"])
def test_default_params_and_action_space(name):
    env, params = envs.make(name)
    for a, b, c in zip(
        *(jax.tree.leaves(p) for p in (env.default_params, type(env).params_class(), params)), strict=True
    ):
        assert np.array_equal(a, b) and np.array_equal(b, c)
    assert env.action_space(params).n == env.num_actions == {"bunny_world": 5, "racetrack": 9}[name]

"""Learning that measurably beats a random policy, on a budget that fits CI."""

from __future__ import annotations

import jax
import jax.numpy as jnp

import envs
import gracias_jax as gj


def random_policy_return(env, params, episodes: int = 200) -> float:
    def episode(key):
        k_reset, key = jax.random.split(key)
        _, state = env.reset(k_reset, params)

        def body(carry, k):
            state, alive, ret = carry
            k_action, k_step = jax.random.split(k)
            action = jax.random.randint(k_action, (), 0, env.num_actions)
            _, state, r, terminated, truncated, _ = env.step(k_step, state, action, params)
            return (state, alive & ~(terminated | truncated), ret + r * alive), None

        (_, _, ret), _ = jax.lax.scan(body, (state, True, 0.0), jax.random.split(key, params.max_steps_in_episode))
        return ret

    return float(jax.jit(jax.vmap(episode))(jax.random.split(jax.random.PRNGKey(7), episodes)).mean())


def test_gracias_beats_random_policy_on_racetrack():
    env, params = envs.make("racetrack")
    baseline = random_policy_return(env, params)
    config = gj.make_config(agent="gracias", num_epochs=4, train_steps_per_epoch=1000, learning_starts=500,
                            epsilon_decay_steps=3000)
    _, metrics = jax.jit(gj.make_train(config, env))(jax.random.PRNGKey(0), params)
    test_return = metrics["test_return"]
    assert bool(jnp.all(jnp.isfinite(test_return)))
    # A random policy crashes into walls all episode (about -510 here); 4000 steps of learning
    # must at least stop that. The margin is far outside the seed-to-seed spread (~ +-20).
    assert float(test_return[-2:].mean()) > baseline + 150, (baseline, test_return)

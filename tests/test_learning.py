"""Learning that measurably beats a car that never moves, on a budget that fits CI."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
import gracias_jax as gj
from gracias_jax.grids.layout import run_keys

NO_ACCELERATION = 4  # (ax, ay) = (0, 0): a car at rest stays at rest under every noise outcome


def fixed_action_return(env, params, action: int, episodes: int = 16) -> np.ndarray:
    """Returns of `episodes` full episodes that take `action` every step, with the env's own dynamics."""

    def episode(key):
        k_reset, key = jax.random.split(key)
        _, state = env.reset(k_reset, params)

        def body(carry, k):
            state, alive, ret = carry
            _, state, r, terminated, truncated, _ = env.step(k, state, jnp.int32(action), params)
            return (state, alive & ~(terminated | truncated), ret + r * alive), None

        (_, _, ret), _ = jax.lax.scan(body, (state, True, 0.0), jax.random.split(key, params.max_steps_in_episode))
        return ret

    return np.asarray(jax.jit(jax.vmap(episode))(jax.random.split(jax.random.PRNGKey(7), episodes)))


@pytest.mark.slow
def test_gracias_beats_a_car_that_never_moves_on_racetrack():
    env, params = envs.make("racetrack")
    # An easier reward setting than the paper's, so that 8000 steps suffice: three times the lap
    # shaping and gentler collisions (global -1, AvoidCollision module -2). Staying at rest still
    # earns exactly the time penalty, -200 over the 200-step cap; with the paper's rewards GRACIAS
    # sits at -200 after these 8000 steps (measured) and needs 10k-30k or more to leave that
    # plateau (docs/results.md, sensitivity).
    shaping = 3 * 20.0 / (2 * math.pi)
    params = params.replace(
        shaping_scale=shaping,
        finish_module_shaping_scale=shaping,
        collision_penalty=-1.0,
        collision_module_collision_penalty=-2.0,
    )
    parked = fixed_action_return(env, params, NO_ACCELERATION)
    np.testing.assert_allclose(parked, params.max_steps_in_episode * params.time_penalty)

    config = gj.make_config(
        agent="gracias", num_epochs=8, train_steps_per_epoch=1000, learning_starts=500, epsilon_decay_steps=5000
    )
    _, metrics = jax.jit(jax.vmap(gj.make_trainer(config, env).train, in_axes=(0, None)))(run_keys(0, 2), params)
    test_return = np.asarray(metrics["test_return"])  # [seed, epoch]
    assert np.all(np.isfinite(test_return))
    final = test_return[:, -4:].mean(1)  # the second half of the run: one bad epoch must not decide it
    # Measured: the seeds' last four epochs average -60 to +10 (single epochs at -1 to +12, with an
    # occasional relapse to about -220) against -200 at rest; a learner that stays parked, or
    # crashes about, stays at or below -200.
    assert np.all(final > parked.mean() + 50), (parked.mean(), test_return.round())

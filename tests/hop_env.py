"""Hop: a one-step, one-action environment whose every transition is the same, for checking what the
trainer's step stores, when it learns and what its targets bootstrap (tests/test_learners.py) and what
an arbitrator receives (tests/test_arbitrator_seam.py)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from envs.core import ModularEnvironment, Observation


@struct.dataclass
class HopState:
    time: jax.Array


@struct.dataclass
class HopParams:
    terminal: float = 1.0  # 1: the step terminates; 0: it is cut by the time limit (truncation)
    max_steps_in_episode: int = 1


class Hop(ModularEnvironment):
    """One step per episode, one action: from x0 = (1, 0) to the final x1 = (1, 1), reward 1
    (module rewards 1 and -2). Every transition is identical, so a minibatch's loss is one number."""

    module_names = ("a", "b")
    params_class = HopParams
    num_actions = 1

    def _obs(self, state: HopState) -> Observation:
        x = jnp.stack([1.0, state.time]).astype(jnp.float32)
        return Observation(full=x, arbitrator=x, modules=(x, x[::-1]))

    def reset_env(self, key, params):
        state = HopState(jnp.zeros((), jnp.float32))
        return self._obs(state), state

    def step_env(self, key, state, action, params):
        state = HopState(state.time + 1.0)
        rewards = {"module_rewards": jnp.array([1.0, -2.0], jnp.float32)}
        return self._obs(state), state, jnp.float32(1.0), params.terminal > 0.5, rewards

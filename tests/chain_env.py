"""A tiny two-module environment for fast trainer tests (compiles in seconds).

An agent on the integer line 0..10 starts at 5 and moves left, right or stays.
Reaching 10 pays +10 and ends the episode; every step costs 1. Module "goal"
gets the finish reward and the time penalty; module "edge" gets -5 for
touching 0 and +0.1 otherwise. The optimal global policy runs right: 5 steps,
return 10 - 5 = 5.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from envs.core import ModularEnvironment, Observation, check_params


@struct.dataclass
class ChainState:
    position: jax.Array
    time: jax.Array


@struct.dataclass
class ChainParams:
    finish_reward: float = 10.0
    time_penalty: float = -1.0
    max_steps_in_episode: int = 30


class Chain(ModularEnvironment):
    module_names = ("goal", "edge")
    params_class = ChainParams
    num_actions = 3

    def _obs(self, state: ChainState) -> Observation:
        x = jnp.stack([state.position / 10.0, state.time / 30.0]).astype(jnp.float32)
        return Observation(full=x, arbitrator=x, modules=(x[:1], x[:1]))

    def reset_env(self, key, params):
        check_params(self, params)
        state = ChainState(jnp.asarray(5, jnp.int32), jnp.asarray(0, jnp.int32))
        return self._obs(state), state

    def step_env(self, key, state, action, params):
        self.check_inputs(action, params)
        position = jnp.clip(state.position + jnp.asarray([-1, 1, 0])[action], 0, 10)
        state = ChainState(position, state.time + 1)
        finished = position == 10
        reward = params.time_penalty + params.finish_reward * finished
        module_rewards = jnp.stack(
            [params.time_penalty + params.finish_reward * finished, jnp.where(position == 0, -5.0, 0.1)]
        ).astype(jnp.float32)
        return self._obs(state), state, reward.astype(jnp.float32), finished, {"module_rewards": module_rewards}

    def agent_position(self, state):
        return jnp.stack([state.position, 0]).astype(jnp.float32)

"""Treasure grid: a complete modular domain in one file (docs/own_domain.md walks through it).

A 6x6 grid. The agent starts somewhere in the left column; the treasure lies in the bottom-right
corner, behind a block of traps that the short way crosses. Two modules with conflicting rewards:
`find_treasure` wants the treasure soon (a reward for it, a cost per step), `avoid_traps` wants no
trap underfoot (the detour round the traps takes 8 more steps). The global reward is the game's:
treasure +10, each step -0.5, each trap -5.

    python -m experiments.sweep --env examples.treasure_grid --episodes 200 --seeds 3
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct
from gymnax.environments import environment

from envs.core import ModularEnvironment, Observation, module_reward
from envs.protocol import Protocol

SIZE = 6
TREASURE = (5, 0)
TRAPS = tuple((x, y) for x in (2, 3) for y in range(4))  # the short way from the left column crosses them
MOVES = ((0, 1), (0, -1), (-1, 0), (1, 0))  # up, down, left, right


@struct.dataclass
class EnvParams(environment.EnvParams):
    # Plain fields: their types are checked against these defaults (`--env-set trap_penalty=-2`).
    max_steps_in_episode: int = 40
    treasure_reward: float = 10.0  # the global reward, which the arbitrator and DDQN learn from
    step_cost: float = -0.5
    trap_penalty: float = -5.0
    treasure_module_reward: float = module_reward(10.0)  # the module rewards, which the reward settings change
    treasure_module_step_cost: float = module_reward(-0.5)
    trap_module_penalty: float = module_reward(-5.0)


@struct.dataclass
class EnvState(environment.EnvState):
    position: jax.Array  # int32 [2]: (x, y)


def _is_trap(cell: jax.Array) -> jax.Array:
    return jnp.any(jnp.all(jnp.asarray(TRAPS, jnp.int32) == cell, axis=-1))


class TreasureGrid(ModularEnvironment):
    module_names = ("find_treasure", "avoid_traps")
    params_class = EnvParams
    num_actions = len(MOVES)

    def reset_env(self, key: jax.Array, params: EnvParams) -> tuple[Observation, EnvState]:
        start = jnp.stack([jnp.int32(0), jax.random.randint(key, (), 0, SIZE, jnp.int32)])
        state = EnvState(time=jnp.zeros((), jnp.int32), position=start)
        return self.get_obs(state), state

    def step_env(self, key: jax.Array, state: EnvState, action: Any, params: EnvParams):
        position = jnp.clip(state.position + jnp.asarray(MOVES, jnp.int32)[action], 0, SIZE - 1)
        found = jnp.all(position == jnp.asarray(TREASURE, jnp.int32))
        trapped = _is_trap(position)
        reward = (
            params.step_cost
            + jnp.where(found, params.treasure_reward, 0.0)
            + jnp.where(trapped, params.trap_penalty, 0.0)
        )
        module_rewards = jnp.stack(
            [
                params.treasure_module_step_cost + jnp.where(found, params.treasure_module_reward, 0.0),
                jnp.where(trapped, params.trap_module_penalty, 0.0),
            ]
        )
        state = EnvState(time=state.time + 1, position=position)
        info = {"module_rewards": module_rewards.astype(jnp.float32)}
        return self.get_obs(state), state, reward.astype(jnp.float32), found, info

    def get_obs(self, state: EnvState, params: EnvParams | None = None, key: Any = None) -> Observation:
        scale = 1.0 / (SIZE - 1)
        me = state.position * scale
        to_treasure = (jnp.asarray(TREASURE, jnp.int32) - state.position) * scale
        cells = jnp.clip(state.position + jnp.asarray(MOVES, jnp.int32), 0, SIZE - 1)
        traps_around = jax.vmap(_is_trap)(cells).astype(jnp.float32)  # what one step in each direction meets
        full = jnp.concatenate([me, to_treasure, traps_around]).astype(jnp.float32)
        return Observation(
            full=full,
            arbitrator=full,
            modules=(
                jnp.concatenate([me, to_treasure]).astype(jnp.float32),
                jnp.concatenate([me, traps_around]).astype(jnp.float32),
            ),
        )

    def agent_position(self, state: EnvState) -> jax.Array:
        return state.position.astype(jnp.float32)  # for the sweep's arbitrator weight maps


ENV_CLASS = TreasureGrid

# Module-reward settings, setting 1 first: 1 has every module on the game's own scale (comparable);
# 2 shrinks the traps module's penalty tenfold, so an equal-weight sum (GM-Q) walks over the traps;
# 3 scales the treasure module up tenfold.
REWARD_SETTINGS = (
    dict(treasure_module_reward=10.0, treasure_module_step_cost=-0.5, trap_module_penalty=-5.0),
    dict(treasure_module_reward=10.0, treasure_module_step_cost=-0.5, trap_module_penalty=-0.5),
    dict(treasure_module_reward=100.0, treasure_module_step_cost=-5.0, trap_module_penalty=-5.0),
)

# How the sweep runs it (every field optional, envs/protocol.py): episodes last about 20 steps.
PROTOCOL = Protocol(episodes=500, typical_episode_length=20, incomparable=2, pretrain_module=1)

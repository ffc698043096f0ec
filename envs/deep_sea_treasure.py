"""Deep Sea Treasure in pure JAX: MO-Gymnasium's `deep-sea-treasure-v0` (and `-concave-v0`) as a vector domain.

    env, params = envs.make("deep_sea_treasure")                    # the convex map (Yang et al. 2019)
    env, params = envs.make("deep_sea_treasure", concave=True)      # the concave map (Vamplew et al. 2018)
    python -m experiments.sweep --env deep_sea_treasure --env-set concave=True

A port of MO-Gymnasium 1.3's `DeepSeaTreasure` (tests/test_deep_sea_treasure.py checks it step for step
against `mo:deep-sea-treasure-v0` and `mo:deep-sea-treasure-concave-v0`), with what the `mo:` adapter
(envs/mo_gymnasium.py) makes of it, so the two train the same agents on the same data:

* an 11x11 sea; the submarine starts at (row 0, col 0); actions up, down, left, right; a move off the
  grid or onto rock (-10 on the map) leaves it where it was; landing on a treasure ends the episode;
* the vector reward is [treasure value (0 elsewhere), -1 per step]; module i learns objective i
  (times `module_scales[i]`), the global reward is `weights @ r` (MO-Gymnasium's `LinearReward`);
* the observation is the (row, col) position scaled as the adapter scales MO-Gymnasium's
  `Box(0, 11, (2,), int32)`: (x - 0) * float32(1 / 11) (`envs.mo_gymnasium.scaling`), seen by every module,
  the arbitrator and DDQN alike;
* 100 steps per episode at most (MO-Gymnasium's registered time limit), truncation bootstrapped through.

It runs vmapped inside the training scan like Bunny World, without the adapter's host call per step.
`optimum(params, gamma)` is the best global return discounted at gamma (1: undiscounted) any policy reaches,
from the map's shortest paths (`front(concave, gamma)`, equal to MO-Gymnasium's own `pareto_front(gamma)`).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from gymnax.environments import environment, spaces

from envs.core import ModularEnvironment, Observation
from envs.mo_gymnasium import MO_CONFIG, MO_EXPLORATION_FRACTION, reward_settings, scaling
from envs.protocol import Protocol
from gracias_jax.fields import FLOATS, bounded

ROCK = -10.0
# As in MO-Gymnasium 1.3 (mo_gymnasium/envs/deep_sea_treasure/deep_sea_treasure.py): DEFAULT_MAP, CONCAVE_MAP.
_ROCKS = [
    [],
    [],
    [0],
    [0, 1],
    [0, 1, 2],
    list(range(6)),
    list(range(6)),
    list(range(6)),
    list(range(8)),
    list(range(8)),
    list(range(9)),
]
_CONVEX = {
    (1, 0): 0.7,
    (2, 1): 8.2,
    (3, 2): 11.5,
    (4, 3): 14.0,
    (4, 4): 15.1,
    (4, 5): 16.1,
    (7, 6): 19.6,
    (7, 7): 20.3,
    (9, 8): 22.4,
    (10, 9): 23.7,
}
_CONCAVE = {
    (1, 0): 1.0,
    (2, 1): 2.0,
    (3, 2): 3.0,
    (4, 3): 5.0,
    (4, 4): 8.0,
    (4, 5): 16.0,
    (7, 6): 24.0,
    (7, 7): 50.0,
    (9, 8): 74.0,
    (10, 9): 124.0,
}


def _sea(treasures: dict[tuple[int, int], float]) -> np.ndarray:
    sea = np.zeros((11, 11))
    for row, cols in enumerate(_ROCKS):
        sea[row, cols] = ROCK
    for cell, value in treasures.items():
        sea[cell] = value
    return sea


CONVEX_MAP, CONCAVE_MAP = _sea(_CONVEX), _sea(_CONCAVE)
SIZE = CONVEX_MAP.shape[0]
MOVES = ((-1, 0), (1, 0), (0, -1), (0, 1))  # up, down, left, right: (row, col), as MO-Gymnasium's `dir`
TIME_LIMIT = 100  # MO-Gymnasium's registered max_episode_steps for both ids
# The adapter's scaling of MO-Gymnasium's observation space Box(0, 11, (2,), int32).
OFFSET, FACTOR = scaling(np.zeros(2), np.full(2, float(SIZE)), 2)


@struct.dataclass
class EnvParams(environment.EnvParams):
    max_steps_in_episode: int = bounded(TIME_LIMIT, kind=int, lo=1)
    concave: bool = False  # the concave map (deep-sea-treasure-concave-v0) instead of the convex one
    weights: tuple = bounded((1.0, 1.0), kind=FLOATS)  # global reward = weights @ [treasure, time]
    # Not `envs.core.module_reward`, though only the modules read it: DDQN trains on every setting, as the
    # recorded runs did.
    module_scales: tuple = bounded((1.0, 1.0), kind=FLOATS, lo=0, lo_open=True)  # module i learns scale_i * r_i


@struct.dataclass
class EnvState(environment.EnvState):
    position: jax.Array  # int32 [2]: (row, col)


class DeepSeaTreasure(ModularEnvironment):
    module_names = ("treasure", "time")
    params_class = EnvParams
    num_actions = len(MOVES)

    def reset_env(self, key: jax.Array, params: EnvParams) -> tuple[Observation, EnvState]:
        state = EnvState(time=jnp.zeros((), jnp.int32), position=jnp.zeros(2, jnp.int32))
        return self.get_obs(state), state

    def step_env(self, key: jax.Array, state: EnvState, action: Any, params: EnvParams):
        sea = jnp.where(params.concave, jnp.asarray(CONCAVE_MAP, jnp.float32), jnp.asarray(CONVEX_MAP, jnp.float32))
        target = state.position + jnp.asarray(MOVES, jnp.int32)[action]
        inside = jnp.all((target >= 0) & (target < SIZE))
        clipped = jnp.clip(target, 0, SIZE - 1)
        valid = inside & (sea[clipped[0], clipped[1]] != ROCK)
        position = jnp.where(valid, target, state.position)
        value = sea[position[0], position[1]]
        found = value != 0.0  # never rock: a move onto rock is refused above
        vector = jnp.stack([jnp.where(found, value, 0.0), jnp.float32(-1.0)])
        reward = vector @ jnp.stack([jnp.asarray(w, jnp.float32) for w in params.weights])
        module_rewards = vector * jnp.stack([jnp.asarray(s, jnp.float32) for s in params.module_scales])
        state = EnvState(time=state.time + 1, position=position)
        info = {"module_rewards": module_rewards, "reward_vector": vector}
        return self.get_obs(state), state, reward, found, info

    def get_obs(self, state: EnvState, params: EnvParams | None = None, key: Any = None) -> Observation:
        flat = (state.position.astype(jnp.float32) - jnp.asarray(OFFSET)) * jnp.asarray(FACTOR)
        return Observation(full=flat, arbitrator=flat, modules=(flat, flat))

    def observation_space(self, params: Any = None) -> spaces.Box:
        return spaces.Box(0.0, 1.0, (2,), jnp.float32)

    def preference(self, params: Any) -> jax.Array:
        """The global reward's weights: GM-Q's w with `equal.weights="preference"` (`envs.core`)."""
        return jnp.stack([jnp.asarray(w, jnp.float32) for w in params.weights])

    def agent_position(self, state: EnvState) -> jax.Array:
        """(x, y) = (col, -row): the sea drawn with the surface on top, for the arbitrator weight maps."""
        return jnp.stack([state.position[1], -state.position[0]]).astype(jnp.float32)


def shortest_paths(concave: bool = False) -> list[tuple[float, int]]:
    """(treasure value, steps of the shortest path to it) for every treasure of the map, by breadth-first search."""
    sea = CONCAVE_MAP if concave else CONVEX_MAP
    steps, todo = {(0, 0): 0}, deque([(0, 0)])
    while todo:
        cell = todo.popleft()
        if sea[cell] != 0.0 and cell != (0, 0):
            continue  # a treasure ends the episode: no path goes through it
        for dr, dc in MOVES:
            nxt = (cell[0] + dr, cell[1] + dc)
            if 0 <= nxt[0] < SIZE and 0 <= nxt[1] < SIZE and sea[nxt] != ROCK and nxt not in steps:
                steps[nxt] = steps[cell] + 1
                todo.append(nxt)
    return sorted((float(sea[c]), n) for c, n in steps.items() if sea[c] > 0)


def discounted_point(value: float, n: int, gamma: float = 1.0) -> tuple[float, float]:
    """The vector return of the episode that lands on a treasure of `value` on its step n, discounted at `gamma`:
    (value * gamma^(n - 1), -sum_{t<n} gamma^t), as MO-Gymnasium's `pareto_front(gamma)` sums them; (value, -n)
    undiscounted."""
    if gamma == 1.0:
        return value, -n
    return value * gamma ** (n - 1), -discounted_steps(n, gamma)


def discounted_steps(n: int, gamma: float) -> float:
    """sum_{t<n} gamma^t: n rewards of 1 discounted at `gamma` (summed as MO-Gymnasium's `discount_time`)."""
    return float(np.sum(np.array([gamma**t for t in range(int(n))])))


def front(concave: bool = False, gamma: float = 1.0) -> list[tuple[float, float]]:
    """Every treasure's shortest-path vector return at discount `gamma` (1: undiscounted): MO-Gymnasium's
    `pareto_front(gamma)` (every treasure is on DST's front at any discount: a longer path to a treasure is worse
    in both objectives, and a deeper treasure is worth more and takes longer)."""
    return [discounted_point(value, n, gamma) for value, n in shortest_paths(concave)]


FRONT_IS_OPTIMAL = True  # `true_front` is every treasure at its shortest path: no policy's return lies beyond it


def true_front(params: EnvParams, gamma: float = 1.0) -> list[tuple[float, float]]:
    """The Pareto front of `params`'s map at discount `gamma` (the front preset draws the agents' returns
    against it)."""
    return front(bool(params.concave), gamma)


def optimum(params: EnvParams, gamma: float = 1.0) -> float | None:
    """The best global return (`weights @ [treasure, time]`) discounted at `gamma` (1: undiscounted) any policy
    reaches within the time limit; None for a weight below 0 (then a dominated, longer episode can score more:
    the front does not say)."""
    w = np.asarray(params.weights, np.float64)
    if np.any(w < 0):
        return None
    limit = int(params.max_steps_in_episode)
    reachable = [discounted_point(v, n, gamma) for v, n in shortest_paths(bool(params.concave)) if n <= limit]
    # A policy that never lands on a treasure scores -w_time per step for the limit's steps, below every treasure
    # reached in time.
    return max([float(w @ np.asarray(p)) for p in reachable] + [-discounted_steps(limit, gamma) * w[1]])


ENV_CLASS = DeepSeaTreasure
# As the mo: adapter's: setting 1 every module at its own scale, setting k + 1 objective k's module reward x10.
REWARD_SETTINGS = reward_settings(2)
# The MO domains' discount (0.99, MORL-Baselines' default) and exploration (a tenth of the run), as the adapter's.
PROTOCOL = Protocol(
    episodes=200,
    typical_episode_length=TIME_LIMIT,
    comparable=1,
    incomparable=2,
    pretrain_module=0,
    config=dict(MO_CONFIG),
    exploration_fraction=MO_EXPLORATION_FRACTION,
)

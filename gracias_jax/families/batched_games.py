"""Batched games: the env-batching seam of envs that step E games per call (ALE's, host-stepped ones).

    BatchedGames(env, test_env, max_test_steps)   # a `loop.BatchingSeam`; its runner is a `GamesRunner`

One env steps its `E = env.num_envs` games at once; one *vector step* is one action in each of
the E games, and each learner takes **one gradient step per vector step** (so E env steps per
update: E = 4 is Nature DQN's "update every 4 steps"). Counts in `config`
(`train_steps_per_epoch`, `learning_starts`, `epsilon_decay_steps`, `buffer_size`) are env steps
summed over the E games; `train_steps_per_epoch` must be a multiple of E (`check_vector_steps`).
Runs cannot be vmapped (the games live outside JAX, in C++ or on the host): run seeds one after
another (the compiled `train` is reused; `reset(key)` reseeds the games).

**Test games.** A second env with `num_envs = test_episodes` plays greedy games (epsilon 0, no
noise on w, no learning) after each epoch until every game has finished once, or
`max_test_steps` steps; `test_return` is the mean score of those first games (an unfinished game
counts with its score so far; `test_finished` is the fraction that finished).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Self

import jax
import jax.numpy as jnp
from flax import struct

from gracias_jax.agent import Agent, Learners
from gracias_jax.config import TrainConfig
from gracias_jax.replay import Step


@struct.dataclass
class GamesRunner:
    """What a run of batched games carries from one vector step to the next."""

    learners: Learners
    memory: Any  # the replay seam's memory
    env_state: Any  # the env's state, which holds the current observations (`env.get_obs`)
    key: jax.Array

    if TYPE_CHECKING:  # struct.dataclass adds it at run time, out of a type checker's sight

        def replace(self, **changes: Any) -> Self: ...


@dataclass(frozen=True)
class BatchedGames:
    """The env-batching seam of batched games (`loop.BatchingSeam`): one env steps its E games at
    once (one vector step; one update of every learner per vector step), test games on `test_env`
    (built with `num_envs = test_episodes`) until each has finished once or `max_test_steps` steps."""

    env: Any
    test_env: Any = None
    max_test_steps: int | None = None  # None: every test game runs to its end
    test_episodes: int = 0  # the games a test env built here plays (when `test_env` is None)

    @property
    def num_games(self) -> int:
        return self.env.num_envs

    @functools.cached_property
    def test_games(self) -> Any:
        """`test_env`, or one built on first use (a train_step alone never starts the test games)."""
        if self.test_env is not None:
            return self.test_env
        return type(self.env)(num_envs=self.test_episodes, sticky_actions=getattr(self.env, "sticky_actions", 0.0))

    def reset(self, key: jax.Array, env_params: Any) -> tuple[Any, Any]:
        return self.env.reset(key, env_params)

    def runner(self, learners: Learners, memory: Any, obs: Any, env_state: Any, key: jax.Array) -> GamesRunner:
        return GamesRunner(learners, memory, env_state, key)

    def act_and_step(
        self, agent: Agent, runner: GamesRunner, k_act: jax.Array, k_env: jax.Array, epsilon: jax.Array, env_params: Any
    ) -> tuple[GamesRunner, Step, dict[str, jax.Array]]:
        obs = self.env.get_obs(runner.env_state)  # the env's own views of its current observations
        w, action = jax.vmap(agent.act, (None, 0, 0, None, None))(
            runner.learners, obs, jax.random.split(k_act, self.num_games), epsilon, agent.preference(env_params)
        )
        next_obs, env_state, r, terminated, truncated, info = self.env.step(k_env, runner.env_state, action, env_params)
        step = self.transition(obs, w, action, r, terminated, next_obs, info)
        done = terminated | truncated
        stats = dict(
            done=done.sum().astype(jnp.float32),
            episode_return=jnp.where(done, info["episode_return"], 0.0).sum(),
            episode_length=jnp.where(done, info["episode_length"], 0).sum().astype(jnp.float32),
        )
        return runner.replace(env_state=env_state), step, stats

    def transition(
        self,
        obs: Any,
        w: jax.Array,
        action: jax.Array,
        r: jax.Array,
        terminated: jax.Array,
        next_obs: Any,
        info: dict[str, jax.Array],
    ) -> Step:
        """What the replay stores of a vector step, for games that auto-reset on the next step (ALE's):
        the next observation is the new game's first after an auto-reset, so the reset step is marked
        (the frame ring never samples it)."""
        return Step(obs, w, action, r, info["module_rewards"], terminated, next_obs, info["is_reset_step"])

    def test_reset(self, key: jax.Array, env_params: Any) -> tuple[Any, Any]:
        return self.test_games.reset(key, env_params)

    def test_step(
        self, key: jax.Array, state: Any, action: jax.Array, env_params: Any
    ) -> tuple[Any, Any, jax.Array, jax.Array, jax.Array, jax.Array | None]:
        obs, state, r, terminated, truncated, info = self.test_games.step(key, state, action, env_params)
        return obs, state, r, terminated, truncated, info.get("reward_vector")  # the MO games' vector reward


def check_vector_steps(config: TrainConfig, num_games: int) -> None:
    """An epoch must be whole vector steps of `num_games` env steps (ALE and host games alike)."""
    if config.train_steps_per_epoch % num_games:
        raise ValueError(
            f"train_steps_per_epoch {config.train_steps_per_epoch} must be a multiple of the env's "
            f"num_envs {num_games} (one vector step = {num_games} env steps)."
        )

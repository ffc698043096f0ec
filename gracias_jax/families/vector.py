"""The vector domains' side of the one trainer (`gracias_jax.make_trainer`): `VmapRuns` over a `FlatReplay`.

    trainer = gj.make_trainer(config, env)
    learners, metrics = jax.jit(trainer.train)(key, env_params)
    grid = jax.jit(jax.vmap(jax.vmap(trainer.train, in_axes=(0, None)), in_axes=(None, 0)))

A pure-JAX env (no `trainer_family`) trains on this family's seams (`gracias_jax.loop` says what a
seam is): the replay seam `FlatReplay` (`gracias_jax.replay.flat`) and the batching seam `VmapRuns`, one
game per run (runs are vmapped from outside); its test games are `test_episodes` vmapped copies of the env.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Self

import jax
import jax.numpy as jnp
from flax import struct

from gracias_jax import replay
from gracias_jax.agent import Agent, Learners, make_agent
from gracias_jax.config import TrainConfig
from gracias_jax.loop import TrainerFamily
from gracias_jax.replay import Step
from gracias_jax.replay.flat import FlatReplay


@struct.dataclass
class Runner:
    """Everything that changes during a run: the carry of the outer scan."""

    learners: Learners
    memory: replay.Replay
    env_state: Any
    obs: Any
    episode_return: jax.Array
    episode_length: jax.Array
    key: jax.Array

    if TYPE_CHECKING:  # struct.dataclass adds it at run time, out of a type checker's sight

        def replace(self, **changes: Any) -> Self: ...


@dataclass(frozen=True)
class VmapRuns:
    """Vector domains: one env per run, one game per env; a grid vmaps whole runs from outside.
    Test episodes are `test_episodes` copies of the env (or of `test_env`: a conditioned agent's tests at a fixed
    preference, `gracias_jax.preference`), vmapped, each run to its end."""

    env: Any
    test_episodes: int
    num_games: int = 1
    max_test_steps: int | None = None
    test_env: Any = None  # None: the env itself

    @property
    def test_games(self) -> Any:
        return self.env if self.test_env is None else self.test_env

    def reset(self, key: jax.Array, env_params: Any) -> tuple[Any, Any]:
        return self.env.reset(key, env_params)

    def runner(self, learners: Learners, memory: Any, obs: Any, env_state: Any, key: jax.Array) -> Runner:
        zero = jnp.zeros((), jnp.float32)
        return Runner(learners, memory, env_state, obs, zero, zero, key)

    def act_and_step(
        self, agent: Agent, runner: Runner, k_act: jax.Array, k_env: jax.Array, epsilon: jax.Array, env_params: Any
    ) -> tuple[Runner, Step, dict[str, jax.Array]]:
        with jax.named_scope("act"):
            w, action = agent.act(runner.learners, runner.obs, k_act, epsilon, agent.preference(env_params))
        with jax.named_scope("env_step"):
            obs, env_state, r, terminated, truncated, info = self.env.step(k_env, runner.env_state, action, env_params)
        step = Step(
            runner.obs,
            w,
            action,
            r,
            info["module_rewards"],
            terminated,
            info["final_observation"],
            reward_vector=info.get("reward_vector"),
        )
        episode_return = runner.episode_return + r
        episode_length = runner.episode_length + 1
        done = jnp.logical_or(terminated, truncated)
        stats = dict(
            done=done.astype(jnp.float32),
            episode_return=jnp.where(done, episode_return, 0.0),
            episode_length=jnp.where(done, episode_length, 0.0),
        )
        runner = runner.replace(
            env_state=env_state,
            obs=obs,
            episode_return=jnp.where(done, 0.0, episode_return),
            episode_length=jnp.where(done, 0.0, episode_length),
        )
        return runner, step, stats

    def test_reset(self, key: jax.Array, env_params: Any) -> tuple[Any, Any]:
        return jax.vmap(self.test_games.reset, (0, None))(jax.random.split(key, self.test_episodes), env_params)

    def test_step(
        self, key: jax.Array, state: Any, action: jax.Array, env_params: Any
    ) -> tuple[Any, Any, jax.Array, jax.Array, jax.Array, jax.Array | None]:
        env = self.test_games

        def step_without_reset(key, state, action, params):
            """gymnax's `step` (the same `step_env` call and key) without its auto-reset: a test episode
            ends at its first done, and a reset computed on every step was most of a test step on a
            Bunny World with 150 food (its reset checks 632 candidate points against every wall)."""
            env.check_inputs(action, params)
            key_step, _ = jax.random.split(key)
            obs, state, r, terminated, info = env.step_env(key_step, state, action, params)
            return obs, state, r, terminated, env.is_truncated(state, params), info.get("reward_vector")

        return jax.vmap(step_without_reset, (0, 0, 0, None))(
            jax.random.split(key, self.test_episodes), state, action, env_params
        )


def vector_seams(config: TrainConfig, env: Any, test_env: Any = None) -> tuple[Agent, FlatReplay, VmapRuns]:
    """The "vector" family's seams: MLP learners, `FlatReplay`, `VmapRuns`; test games on vmapped copies of the
    env, or of `test_env` (the same game: a conditioned agent's at a fixed preference)."""
    example_obs, _ = env.reset(jax.random.PRNGKey(0), env.default_params)
    agent = make_agent(config, env, example_obs)
    return agent, FlatReplay(agent, config.buffer_size), VmapRuns(env, config.test_episodes, test_env=test_env)


FAMILY = TrainerFamily("vector", vector_seams)  # pure-JAX games: a grid's runs are vmapped

"""Host-stepped vector domains (a plain-Python simulator, `envs.host_env.HostEnv`: MO-Gymnasium, Qbert on
RAM, examples.forage) on the one trainer.

    env, params = envs.make("mo:resource-gathering-v0", num_envs=4)
    test_env, _ = envs.make("mo:resource-gathering-v0", num_envs=config.test_episodes)
    trainer = gj.make_trainer(config, env, test_env=test_env)

Such an env steps E games per call on the host (one `io_callback` per vector step, `envs.host_env`), like
the ALE games, but its observations are small flat vectors and it auto-resets in the same step (the
true last observation in `info["final_observation"]`), like the pure-JAX domains. So the trainer
(`gracias_jax.make_trainer`, on an env whose `trainer_family` is "host") gets:

* `FlatReplay` (the replay seam, `gracias_jax.replay.flat`) with `batched=True`: the vector domains'
  store, written E transitions per vector step;
* `HostBatchedGames` (the env-batching seam): `families.batched_games.BatchedGames` (E games per run, one
  update of every learner per vector step, test games on a second env), acting on the flat
  observation held in the env state and storing the final observation as each transition's next one;

and the MLP learners of the vector domains (`agent.make_agent`). Runs go one after another (the
games are Python objects), as the ALE games' do.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from gracias_jax.agent import Agent, make_agent
from gracias_jax.config import TrainConfig
from gracias_jax.families.batched_games import BatchedGames, GamesRunner, check_vector_steps
from gracias_jax.loop import TrainerFamily
from gracias_jax.replay import Step
from gracias_jax.replay.flat import FlatReplay


@dataclass(frozen=True)
class HostBatchedGames(BatchedGames):
    """`BatchedGames` on a host env with flat observations (`env.get_obs`) and same-step auto-reset."""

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
        """The game's true last observation is each transition's next one (`next_obs` is after the auto-reset)."""
        return Step(
            obs,
            w,
            action,
            r,
            info["module_rewards"],
            terminated,
            info["final_observation"],
            reward_vector=info.get("reward_vector"),
        )


def host_seams(config: TrainConfig, env: Any, test_env: Any) -> tuple[Agent, FlatReplay, HostBatchedGames]:
    """The "host" family's seams: MLP learners, a batched `FlatReplay`, `HostBatchedGames`; test
    games on `test_env` (its `num_envs` games, each run to the episode cap)."""
    c, e = config, env.num_envs
    if test_env is None:
        raise ValueError(f"{env.name} plays its test games on a test_env of its own (num_envs = test_episodes).")
    check_vector_steps(c, e)
    if c.buffer_size < e:
        raise ValueError(f"buffer_size {c.buffer_size} must be at least num_envs {e} (one vector step's transitions).")
    example_obs, _ = jax.eval_shape(env.reset, jax.random.PRNGKey(0), env.default_params)
    example_obs = jax.tree.map(lambda x: jnp.zeros(x.shape[1:], x.dtype), example_obs)
    agent = make_agent(config, env, example_obs)
    return agent, FlatReplay(agent, c.buffer_size, batched=True), HostBatchedGames(env, test_env, env.episode_cap)


def restart_games(runner: GamesRunner, env: Any, env_params: Any, key: jax.Array) -> GamesRunner:
    """`runner` (e.g. restored from a checkpoint) with new games: the games live on the host and are not in the
    checkpoint (a simulator that saves them, `gracias_jax.grids.one_by_one.resumable`, is restored instead, and this
    is not called). The replay needs no mending: each transition stores its own next observation."""
    _, env_state = env.reset(key, env_params)
    return runner.replace(env_state=env_state)


FAMILY = TrainerFamily("host", host_seams, restart_games)

"""Trainer families by name: the one table, `register` to add your own, and `make_trainer`.

    from gracias_jax import families
    families.register(TrainerFamily("mine", mine_seams))   # mine_seams(config, env, test_env, **options)
    class MyEnv(...): trainer_family = "mine"               # or the TrainerFamily itself
    gj.make_trainer(config, MyEnv())

A family (`gracias_jax.loop.TrainerFamily`) is the agent and the two seams its envs train on, and
whether its games live outside JAX (then a resumed run needs new games, and a grid's runs go one after
another). An env names its family in its `trainer_family` class attribute (absent: "vector").

| name   | envs                              | replay                          | env batching       | a grid's runs |
|--------|-----------------------------------|---------------------------------|--------------------|---------------|
| vector | pure-JAX gymnax envs              | `FlatReplay`                    | `VmapRuns`         | vmapped       |
| ale    | one batched ALE env (Qbert)       | `FrameReplay`                   | `BatchedGames`     | in turn       |
| host   | host-stepped games (MO-Gymnasium) | `FlatReplay`, E per vector step | `HostBatchedGames` | in turn       |
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp

from gracias_jax import preference
from gracias_jax.agents import AGENTS
from gracias_jax.config import TrainConfig
from gracias_jax.families import ale, host, vector
from gracias_jax.families.batched_games import BatchedGames
from gracias_jax.loop import Trainer, TrainerFamily, make_loop
from gracias_jax.replay.prioritized import Prioritized, rows_of

_TABLE: dict[str, TrainerFamily] = {family.name: family for family in (vector.FAMILY, ale.FAMILY, host.FAMILY)}


def register(family: TrainerFamily) -> None:
    """Add a family: an env whose `trainer_family` is `family.name` then trains on its seams."""
    if not isinstance(family, TrainerFamily) or not family.name or not isinstance(family.name, str):
        raise ValueError(f"a trainer family is a TrainerFamily with a non-empty name, got {family!r}.")
    _TABLE[family.name] = family


def of(env: Any) -> TrainerFamily:
    """The family of `env` (an env or its class): its `trainer_family`, a `TrainerFamily` or a name in the table."""
    family = getattr(env, "trainer_family", "vector")
    if isinstance(family, TrainerFamily):
        return family
    if family not in _TABLE:
        name = env.__name__ if isinstance(env, type) else type(env).__name__
        raise ValueError(
            f"{name}.trainer_family is {family!r}; known: {', '.join(sorted(_TABLE))} "
            "(add one with gracias_jax.families.register)."
        )
    return _TABLE[family]


def make_trainer(
    config: TrainConfig, env: Any, *, test_env: Any = None, pretrained: dict[int, Any] | None = None, **options: Any
) -> Trainer:
    """The `Trainer` of `config.agent` on `env`, for every domain: the seams of the env's family.

    `test_env`: the env of the test games (ALE and host families; ALE builds one with
    `num_envs = test_episodes` when it is first needed and none was given; vector envs test on
    vmapped copies of `env`). `pretrained` maps module index -> one module's parameters (as saved
    by `gracias_jax.checkpoint.save_module`); they replace the random initialisation. `options` are
    the family's own (ALE: `max_test_steps`, `global_reward_scale`, `conv`, `dense`, `lax_conv`, `verbose`).
    With `config.replay == "prioritized"` the family's replay is wrapped here, for every family alike
    (`gracias_jax.replay.prioritized.Prioritized`: beta reaches 1 at the run's last vector step).
    A preference-conditioned agent (`gracias_jax.preference`) trains on `env` wrapped in `Conditioned` (omega
    drawn per episode) and tests with omega = the params' `weights`.
    """
    family = of(env)
    if AGENTS[config.agent].conditioned:  # omega drawn per training episode; the test games' at params.weights
        env, test_env = preference.conditioned(env, test_env)
    agent, memory, batching = family.seams(config, env, test_env, **options)
    if config.replay == "prioritized":  # the one place a family's replay is wrapped, whatever the family
        vector_steps = config.num_epochs * (config.train_steps_per_epoch // batching.num_games)
        memory = Prioritized.of(memory, config, rows_of(agent), vector_steps)
    trainer = make_loop(agent, memory, batching, pretrained)
    columns = tuple(getattr(env, "event_columns", ()))
    return counting_events(trainer, columns) if columns and isinstance(batching, BatchedGames) else trainer


def counting_events(trainer: Trainer, columns: tuple[str, ...]) -> Trainer:
    """`trainer` whose every epoch also reports the events its training games' env counted (Qbert's,
    `envs.qbert_rewards.EVENT_COLUMNS`). Such an env of batched games (`BatchedGames`: the runner holds the
    env's state) names them in `event_columns`, and its state sums them over its games as they step, in
    `event_totals` (float32 [len(columns)]). The totals are cleared at each epoch's start and reported, one
    metric per column, at its end; the test games' events are not counted."""
    epoch = trainer.epoch

    def counted(runner: Any, env_params: Any, epoch_index: jax.Array) -> tuple[Any, dict[str, jax.Array]]:
        state = runner.env_state
        runner = runner.replace(env_state=state.replace(event_totals=jnp.zeros_like(state.event_totals)))
        runner, metrics = epoch(runner, env_params, epoch_index)
        totals = runner.env_state.event_totals
        return runner, {**metrics, **{column: totals[i] for i, column in enumerate(columns)}}

    return dataclasses.replace(trainer, epoch=counted)

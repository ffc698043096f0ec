"""Trainer families by name: the one table, `register` to add your own, and `make_trainer`.

    from gracias_jax import families
    families.register(TrainerFamily("mine", mine_seams))   # mine_seams(config, env, test_env, **options)
    class MyEnv(...): trainer_family = "mine"               # or the TrainerFamily itself
    gj.make_trainer(config, MyEnv())

A family (`gracias_jax.loop.TrainerFamily`) is the agent and the two seams its envs train on, and
whether its games live outside JAX (then a resumed run needs new games, and a grid's runs go one after
another). An env names its family in its `trainer_family` class attribute (absent: "vector").

| name   | envs                                       | replay                          | env batching       | a grid's runs     |
|--------|--------------------------------------------|---------------------------------|--------------------|-------------------|
| vector | pure-JAX gymnax envs                       | `FlatReplay`                    | `VmapRuns`         | vmapped           |
| ale    | one batched ALE env (Qbert)                | `FrameReplay`                   | `BatchedGames`     | one after another |
| host   | host-stepped flat games (MO-Gymnasium)     | `FlatReplay`, E per vector step | `HostBatchedGames` | one after another |
"""

from __future__ import annotations

from typing import Any

from gracias_jax import ale, host_games, train
from gracias_jax.agent import check_pretrained
from gracias_jax.config import TrainConfig
from gracias_jax.loop import Trainer, TrainerFamily, make_loop

_TABLE: dict[str, TrainerFamily] = {family.name: family for family in (train.FAMILY, ale.FAMILY, host_games.FAMILY)}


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
        raise ValueError(f"{name}.trainer_family is {family!r}; known: {', '.join(sorted(_TABLE))} "
                         "(add one with gracias_jax.families.register).")
    return _TABLE[family]


def make_trainer(config: TrainConfig, env: Any, *, test_env: Any = None, pretrained: dict[int, Any] | None = None,
                 **options: Any) -> Trainer:
    """The `Trainer` of `config.agent` on `env`, for every domain: the seams of the env's family.

    `test_env`: the env of the test games (ALE and host families; ALE builds one with
    `num_envs = test_episodes` when it is first needed and none was given; vector envs test on
    vmapped copies of `env`). `pretrained` maps module index -> one module's parameters (as saved
    by `gracias_jax.checkpoint.save_module`); they replace the random initialisation. `options` are
    the family's own (ALE: `max_test_steps`, `global_reward_scale`, `conv`, `dense`, `lax_conv`, `verbose`).
    """
    family = of(env)
    pretrained = check_pretrained(config, pretrained)
    agent, memory, batching = family.seams(config, env, test_env, **options)
    return make_loop(agent, memory, batching, pretrained)

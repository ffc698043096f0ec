"""A trainer family is one object and one table entry: a test-only family (the vector seams with a
replay that learns from the newest transition only, as a prioritised replay would be one class) trains
through `make_trainer`, by its name or as the env's `trainer_family` itself."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gracias_jax as gj
from gracias_jax import families, replay
from gracias_jax.families import vector as train
from gracias_jax.loop import TrainerFamily
from gracias_jax.replay.flat import FlatReplay
from tests.chain_env import Chain

TINY = dict(
    num_epochs=1,
    train_steps_per_epoch=40,
    learning_starts=8,
    batch_size=8,
    buffer_size=64,
    test_episodes=2,
    epsilon_decay_steps=50,
    target_update_period=10,
)


@dataclasses.dataclass(frozen=True)
class NewestReplay(FlatReplay):
    """Every minibatch row is the newest transition: another sampling rule is one method."""

    def draw(self, memory: replay.Replay, key: jax.Array, shape: tuple[int, ...]) -> jax.Array:
        return jnp.full(shape, (memory.position - 1) % self.capacity, jnp.int32)


def newest_seams(config: Any, env: Any, test_env: Any = None) -> tuple[Any, NewestReplay, Any]:
    agent, memory, batching = train.vector_seams(config, env, test_env)
    return agent, NewestReplay(agent, memory.capacity), batching


NEWEST = TrainerFamily("newest", newest_seams)
families.register(NEWEST)


class NewestChain(Chain):
    trainer_family = "newest"


class InstanceChain(Chain):
    trainer_family = NEWEST


def _epoch(env: Any) -> dict[str, np.ndarray]:
    trainer = gj.make_trainer(gj.make_config(agent="gracias", **TINY), env)
    params = env.default_params
    runner = jax.jit(trainer.init)(jax.random.PRNGKey(0), params)
    return jax.tree.map(np.asarray, jax.jit(trainer.epoch)(runner, params, 0)[1])


def test_a_registered_family_trains_by_name_or_instance_and_is_not_the_vector_one():
    newest, by_instance, vector = _epoch(NewestChain()), _epoch(InstanceChain()), _epoch(Chain())
    assert families.of(NewestChain) is NEWEST and families.of(InstanceChain()) is NEWEST
    assert families.of(Chain()).name == "vector" and families.of(Chain()).vmapped
    jax.tree.map(np.testing.assert_array_equal, newest, by_instance)
    assert np.isfinite(newest["module_loss"]).all() and newest["updates"] == vector["updates"]
    assert not np.array_equal(newest["module_loss"], vector["module_loss"])  # other minibatches, other losses


def test_an_unknown_family_is_refused_naming_the_known_ones():
    class Odd(Chain):
        trainer_family = "odd"

    with pytest.raises(ValueError, match="Odd.trainer_family is 'odd'; known: ale, host, newest, vector"):
        gj.make_trainer(gj.make_config(agent="gracias", **TINY), Odd())
    with pytest.raises(ValueError, match="non-empty name"):
        families.register(TrainerFamily("", newest_seams))

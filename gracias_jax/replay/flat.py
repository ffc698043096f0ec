"""`FlatReplay`: the replay of the vector and host families (`gracias_jax.replay.ReplaySeam`).

One flat ring (`gracias_jax.replay`) of every transition's module inputs and rewards (already per
module) and, for arbitrated agents, the arbitrator's fields. A vector run writes one transition per
step; batched games (`batched=True`, the host family) write their E transitions per vector step, and
sampling is uniform over all of them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from gracias_jax import replay
from gracias_jax.agent import Agent
from gracias_jax.replay import ArbitratorMinibatch, Minibatch, Step


@dataclass(frozen=True)
class FlatReplay:
    """A flat store of `capacity` transitions; `batched`: every `Step` holds E games' (leading [E] axis)."""

    agent: Agent
    capacity: int
    batched: bool = False

    def item(self, step: Step) -> dict[str, jax.Array]:
        """What one transition stores."""
        agent = self.agent
        item = dict(
            module_obs=agent.module_obs(step.obs),
            next_module_obs=agent.module_obs(step.next_obs),
            action=step.action.astype(jnp.int32),
            module_rewards=agent.module_rewards(step.reward, step.module_rewards),
            terminated=step.terminated.astype(jnp.float32),
        )
        if agent.conditioned:  # relabelling rescalarises it (`gracias_jax.preference.relabel`)
            item["reward_vector"] = step.reward_vector
        if agent.arbitrator.learns:
            item.update(
                arb_obs=step.obs.arbitrator,
                next_arb_obs=step.next_obs.arbitrator,
                reward=step.reward,
                weights=step.weights,
            )
        return item

    def init(self, first_obs: Any) -> replay.Replay:
        if self.batched:  # the store is shaped by one game's observation
            first_obs = jax.tree.map(lambda x: x[0], first_obs)
        example = Step(
            obs=first_obs,
            weights=jnp.zeros((self.agent.num_modules,)),
            action=jnp.zeros((), jnp.int32),
            reward=jnp.zeros((), jnp.float32),
            module_rewards=jnp.zeros((self.agent.env.num_modules,)),
            terminated=jnp.zeros((), bool),
            next_obs=first_obs,
            reward_vector=jnp.zeros((self.agent.env.num_modules,)) if self.agent.conditioned else None,
        )
        return replay.init(self.item(example), self.capacity)

    def add(self, memory: replay.Replay, step: Step) -> replay.Replay:
        if self.batched:
            return replay.add_many(memory, jax.vmap(self.item)(step))
        return replay.add(memory, self.item(step))

    def sample(self, memory: replay.Replay, key: jax.Array, batch_size: int) -> Minibatch:
        return self.minibatch(memory, self.draw(memory, key, (self.agent.num_modules + 1, batch_size)))

    def draw(self, memory: replay.Replay, key: jax.Array, shape: tuple[int, ...]) -> jax.Array:
        """Slots [K + 1, B], uniform: one row per module, the last the arbitrator's (one draw for every learner)."""
        return replay.sample_indices(memory, key, shape)

    # The slot view prioritised replay samples through (`gracias_jax.replay.prioritized`): a slot is a ring index.

    def num_slots(self, memory: replay.Replay) -> int:
        return self.capacity

    def valid(self, memory: replay.Replay) -> jax.Array:
        """bool [capacity]: the slots that hold a transition."""
        return jnp.arange(self.capacity) < memory.size

    def added_slots(self, memory: replay.Replay, step: Step) -> jax.Array:
        """The slots `add(memory, step)` writes (1, or E for batched games)."""
        e = step.action.shape[0] if self.batched else 1
        return (memory.position + jnp.arange(e)) % self.capacity

    def index_of(self, memory: replay.Replay, slots: jax.Array) -> jax.Array:
        """What `minibatch` takes for `slots`: the ring indices themselves."""
        return slots

    def minibatch(self, memory: replay.Replay, index: jax.Array) -> Minibatch:
        """Row i of `index` is module i's minibatch, row K the arbitrator's."""
        k = self.agent.num_modules
        data, rows, module = memory.data, index[:k], jnp.arange(k)[:, None]
        arbitrator = None
        if self.agent.arbitrator.learns:
            b = replay.gather(memory, index[k])
            arbitrator = ArbitratorMinibatch(
                b["arb_obs"],
                b["weights"],
                b["reward"],
                b["terminated"],
                b["next_arb_obs"],
                reward_vector=b.get("reward_vector"),
            )
        return Minibatch(  # module i reads its own phi_i and r_i from its own minibatch
            obs=data["module_obs"][rows, module],
            action=data["action"][rows],
            reward=data["module_rewards"][rows, module],
            terminated=data["terminated"][rows],
            next_obs=data["next_module_obs"][rows, module],
            arbitrator=arbitrator,
            reward_vector=data["reward_vector"][rows] if self.agent.conditioned else None,
        )

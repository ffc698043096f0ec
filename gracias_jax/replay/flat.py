"""`FlatReplay`: the replay of the vector and host families (`gracias_jax.replay.ReplaySeam`).

One flat ring (`gracias_jax.replay`) of every transition's module inputs and rewards (already per
module) and, for arbitrated agents, the arbitrator's fields. A vector run writes one transition per
step; batched games (`batched=True`, the host family) write their E transitions per vector step, and
sampling is uniform over all of them.

**Compact observations.** An env whose views are all built from a small array (Qbert's 128 RAM bytes) may
offer it (`offers_compact`): `compact_obs(obs) -> uint8 [C]` (one game's `Observation` -> the array behind
it) and `expand_obs(compact [..., C]) -> Observation` (the views again, bit for bit, in JAX). The ring then
keeps each transition's observation and next observation once, compact (`obs`, `next_obs`), instead of K
module inputs and the arbitrator's (ten float32 copies of a GRACIAS transition's observation), and builds
every learner's view from them at sample time: the same minibatches, at a twentieth of the observations'
memory (docs/qbert.md). Every other env stores what it always did.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from gracias_jax import replay
from gracias_jax.agent import Agent
from gracias_jax.replay import ArbitratorMinibatch, Minibatch, Step

# The float32 layout's fields of the module inputs and the arbitrator's, for "obs" and "next_obs".
FLOAT_VIEWS = {"obs": ("module_obs", "arb_obs"), "next_obs": ("next_module_obs", "next_arb_obs")}


def offers_compact(env: Any) -> bool:
    """Whether `env` offers a compact observation (module docstring): both `compact_obs` and `expand_obs`."""
    return callable(getattr(env, "compact_obs", None)) and callable(getattr(env, "expand_obs", None))


@dataclass(frozen=True)
class FlatReplay:
    """A flat store of `capacity` transitions; `batched`: every `Step` holds E games' (leading [E] axis);
    `keep_compact`: the env's compact observations where it offers them (the float32 layout otherwise, which
    the tests and benchmarks/replay_memory.py compare them with)."""

    agent: Agent
    capacity: int
    batched: bool = False
    keep_compact: bool = True  # False: the learners' float views even where the env offers compact ones

    @property
    def compact(self) -> bool:
        """Whether the ring keeps the env's compact observations rather than the learners' views."""
        return self.keep_compact and offers_compact(self.agent.env)

    def item(self, step: Step) -> dict[str, jax.Array]:
        """What one transition stores."""
        agent = self.agent
        if self.compact:  # once per transition: every view is built from it at sample time (`module_view`)
            obs = dict(obs=agent.env.compact_obs(step.obs), next_obs=agent.env.compact_obs(step.next_obs))
        else:
            obs = dict(module_obs=agent.module_obs(step.obs), next_module_obs=agent.module_obs(step.next_obs))
        item = dict(
            **obs,
            action=step.action.astype(jnp.int32),
            module_rewards=agent.module_rewards(step.reward, step.module_rewards),
            terminated=step.terminated.astype(jnp.float32),
        )
        if agent.conditioned:  # relabelling rescalarises it (`gracias_jax.preference.relabel`)
            item["reward_vector"] = step.reward_vector
        if agent.arbitrator.learns:
            if not self.compact:
                item.update(arb_obs=step.obs.arbitrator, next_arb_obs=step.next_obs.arbitrator)
            item.update(reward=step.reward, weights=step.weights)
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
                self.arbitrator_view(b, "obs"),
                b["weights"],
                b["reward"],
                b["terminated"],
                self.arbitrator_view(b, "next_obs"),
                reward_vector=b.get("reward_vector"),
            )
        return Minibatch(  # module i reads its own phi_i and r_i from its own minibatch
            obs=self.module_view(data, rows, "obs"),
            action=data["action"][rows],
            reward=data["module_rewards"][rows, module],
            terminated=data["terminated"][rows],
            next_obs=self.module_view(data, rows, "next_obs"),
            arbitrator=arbitrator,
            reward_vector=data["reward_vector"][rows] if self.agent.conditioned else None,
        )

    # A learner's view of a transition's "obs" or "next_obs": stored (the float32 layout), or built from the
    # compact observation at sample time (module docstring).

    def module_view(self, data: dict[str, jax.Array], rows: jax.Array, which: str) -> jax.Array:
        """Module i's inputs phi_i [K, B, D] in row i of `rows` [K, B]."""
        k = jnp.arange(self.agent.num_modules)
        if not self.compact:
            return data[FLOAT_VIEWS[which][0]][rows, k[:, None]]
        every = jax.vmap(jax.vmap(self.agent.module_obs))(self.views(data[which][rows]))  # [K rows, B, K, D]
        return every[k, :, k]

    def arbitrator_view(self, b: dict[str, jax.Array], which: str) -> jax.Array:
        """The arbitrator's phi_AR [B, D_AR] of its minibatch `b`."""
        return self.views(b[which]).arbitrator if self.compact else b[FLOAT_VIEWS[which][1]]

    def views(self, compact: jax.Array) -> Any:
        """The `Observation` of compact observations [..., C] (every leaf [..., D]). The barrier keeps XLA from
        folding the decode into the learners' first layer (a dot of scaled bytes rewritten as a scaled dot rounds
        otherwise): each learner reads the very floats the float32 layout held."""
        return jax.lax.optimization_barrier(self.agent.env.expand_obs(compact))

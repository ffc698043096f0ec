"""The replay interface every trainer family uses, and the ring buffer its flat stores are built on.

`ReplaySeam` is what the trainer (`gracias_jax.loop`) asks of a memory: `init(first_obs)`, `add(memory,
Step)` (one vector step's ring write) and `sample(memory, key, batch_size) -> Minibatch` (one
independent minibatch per learner). Two implement it: `gracias_jax.replay.flat.FlatReplay` (the vector
and host families: every transition's module inputs on this file's ring) and
`gracias_jax.replay.frames.FrameReplay` (pixels: a ring of single frames). Another sampling rule wraps them:
`gracias_jax.replay.prioritized.Prioritized` (proportional prioritised replay) samples their slots by
priority through their slot view (`num_slots`, `valid`, `added_slots`, `index_of`, `minibatch`), hands the
learners a `Minibatch` that also carries the slots drawn, their probabilities and importance weights, and
takes the learners' TD errors back (`set_priorities`). A seam without `set_priorities` takes none.

The ring: one store per run holds each transition once, with every module's reward beside it; each
learner draws its own independent minibatch indices from it. That is the same distribution as N + 1
separate buffers with identical contents (every learner stores every transition, paper Alg. 1), at
1/(N + 1) of the memory. Written here rather than taken from flashbax because the whole thing is a ring
index and a gather, and the trainer needs independent index draws per learner from one store.
"""

from __future__ import annotations

from typing import Any, Protocol

import jax
import jax.numpy as jnp
from flax import struct

from gracias_jax.arbitrators.base import ArbitratorMinibatch


@struct.dataclass
class Step:
    """One env step as the replay stores it (a leading [E] axis on every field for batched games)."""

    obs: Any  # the observation acted on
    weights: jax.Array  # the executed w [K]
    action: jax.Array
    reward: jax.Array  # the global reward
    module_rewards: jax.Array  # the env's module rewards [M]
    terminated: jax.Array
    next_obs: Any  # the observation the step led to, before any auto-reset
    is_reset_step: Any = None  # batched ALE games: the step only reset a finished game (no transition)
    reward_vector: Any = None  # an MO env's vector reward [M] (info["reward_vector"]); stored for conditioned agents


@struct.dataclass
class Minibatch:
    """One independent minibatch per learner: row i of every module field [K, B, ...] is module i's."""

    obs: jax.Array  # module i's input phi_i(s)
    action: jax.Array
    reward: jax.Array  # module i's reward
    terminated: jax.Array  # float 0/1
    next_obs: jax.Array
    arbitrator: ArbitratorMinibatch | None  # None for agents without an arbitrator
    # Prioritised replay only (`gracias_jax.replay.prioritized`); None on a uniform seam, whose minibatch is
    # then exactly what it was. Each [L, B], one row per learner that samples (the K modules, then the
    # arbitrator if it learns): the slots drawn, their sampling probabilities P(i), and the importance
    # weights (N P(i))^-beta / max (the arbitrator's row is also `arbitrator.importance_weights`).
    indices: Any = None
    probabilities: Any = None
    importance_weights: Any = None
    # A preference-conditioned agent's (`gracias_jax.preference`): each row's vector rewards [K, B, M], which
    # relabelling scalarises under other preferences; None for every other agent.
    reward_vector: Any = None


class ReplaySeam(Protocol):
    """Where transitions live: `replay.flat.FlatReplay` (vector and host games), `replay.frames.FrameReplay`
    (pixels)."""

    def init(self, first_obs: Any) -> Any: ...  # an empty memory; `first_obs` is the observation after reset
    def add(self, memory: Any, step: Step) -> Any: ...
    def sample(self, memory: Any, key: jax.Array, batch_size: int) -> Minibatch: ...


@struct.dataclass
class Replay:
    data: Any  # pytree, every leaf [capacity, ...]
    position: jax.Array  # next slot to write
    size: jax.Array  # number of valid slots


def init(example: Any, capacity: int) -> Replay:
    """An empty memory for items shaped like `example` (one transition)."""
    data = jax.tree.map(lambda x: jnp.zeros((capacity,) + jnp.shape(x), jnp.asarray(x).dtype), example)
    return Replay(data=data, position=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32))


def add(memory: Replay, item: Any) -> Replay:
    """Write one transition, overwriting the oldest when full."""
    capacity = jax.tree.leaves(memory.data)[0].shape[0]
    data = jax.tree.map(lambda buf, x: buf.at[memory.position].set(x), memory.data, item)
    return Replay(
        data=data,
        position=(memory.position + 1) % capacity,
        size=jnp.minimum(memory.size + 1, capacity),
    )


def add_many(memory: Replay, items: Any) -> Replay:
    """Write E transitions (every leaf [E, ...]: one vector step of E games) in E consecutive slots."""
    capacity = jax.tree.leaves(memory.data)[0].shape[0]
    e = jax.tree.leaves(items)[0].shape[0]
    slots = (memory.position + jnp.arange(e)) % capacity
    data = jax.tree.map(lambda buf, x: buf.at[slots].set(x), memory.data, items)
    return Replay(data, (memory.position + e) % capacity, jnp.minimum(memory.size + e, capacity))


def sample_indices(memory: Replay, key: jax.Array, shape: tuple[int, ...]) -> jax.Array:
    """Uniform indices of stored transitions (with replacement), one draw for all learners.

    32 random bits modulo the size: one Threefry call, where `jax.random.randint` makes three (a
    split and two draws, for exactness). The modulo favours the lowest indices by at most
    size / 2^32 of a slot's probability (1.2e-5 at 50k slots).
    """
    bits = jax.random.bits(key, shape, jnp.uint32)
    return (bits % jnp.maximum(memory.size, 1).astype(jnp.uint32)).astype(jnp.int32)


def gather(memory: Replay, indices: jax.Array) -> Any:
    return jax.tree.map(lambda buf: buf[indices], memory.data)

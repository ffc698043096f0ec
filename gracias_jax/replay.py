"""A uniform replay memory that lives inside jit: a ring buffer of pytrees.

One store per run holds each transition once, with every module's reward
beside it; each learner draws its own independent minibatch indices from it.
That is the same distribution as N + 1 separate buffers with identical
contents (every learner stores every transition, paper Alg. 1), at 1/(N + 1)
of the memory. Written here rather than taken from flashbax because the whole
thing is a ring index and a gather, and the trainer needs independent index
draws per learner from one store.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct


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

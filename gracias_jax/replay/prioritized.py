"""Proportional prioritised replay (Schaul et al. 2016, "Prioritized Experience Replay", ICLR) as a wrapper seam.

    memory = Prioritized.of(inner, config, rows, vector_steps)     # `TrainConfig.replay = "prioritized"`
    batch = memory.sample(state, key, batch_size)                  # + batch.indices, probabilities, importance_weights
    state = memory.set_priorities(state, batch, td)                # td [rows, B]: each learner's TD errors

Not in the paper (docs/deviations.md): the paper samples uniformly. `Prioritized` wraps any replay seam
that offers a slot view: `num_slots`, `valid` (bool per slot), `added_slots` (the slots an `add` writes),
`index_of` (slots -> what its `minibatch` takes) and `minibatch` (`replay.flat.FlatReplay`: a slot is a ring
index; `replay.frames.FrameReplay`: a (ring step, game) cell). The inner seam stores the transitions; this
one keeps their priorities beside them and picks which slots each learner learns from.

**Whose TD error sets a priority: each learner its own.** The paper's Alg. 1 gives every learner (the K
modules and the arbitrator) its own buffer, all with identical contents; one store sampled independently per
learner is the same distribution (`gracias_jax.replay`). Prioritised, K + 1 buffers would each hold their
own learner's priorities, so the store keeps one row of priorities per learner that samples ([rows,
slots]: the K modules, then the arbitrator if it learns): row i is exactly the prioritised buffer module i
would have had, driven by module i's TD error on its own reward r_i. One rule for all (e.g. the max or the
mean of the K + 1 errors) would make a module replay what another module, or the arbitrator, finds
surprising: a module's surprise on r_i says nothing of the collision module's, and the arbitrator's
(global-reward) critic errors would steer what the modules learn. The per-learner rule costs one float per
slot and learner, and the sampling is per row anyway.

The rule, per row (Schaul et al., proportional variant):

* p_i = |td_i| + epsilon; P(i) = p_i^alpha / sum_k p_k^alpha over the valid slots;
* a new transition gets the largest p^alpha given so far (1 before any), so it is replayed at least once
  soon; `set_priorities` writes (|td| + epsilon)^alpha for the slots a learner just learnt from (a slot
  drawn twice in one minibatch keeps one of its two values);
* importance weights w_i = (N P(i))^-beta / max_j w_j, N the valid slots, the max over the learner's
  minibatch (as Schaul et al.'s Alg. 1 and Dopamine: the largest weight is 1, so weights only scale
  updates down); beta goes linearly from `priority_beta_start` to 1 over the run's vector steps.

Sampling is an inverse-CDF draw in two levels (`draw`): a block of `BLOCK` slots by its sum, then a slot in
it, each by a cumulative sum made exactly flat over entries without mass and a binary search
(`jnp.searchsorted`). One reduction over the store per step where a sum-tree is O(B log slots), but no tree
to keep consistent; what it costs is measured in docs/results.md ("Prioritised replay against uniform").

A learner's update must return its TD errors: the modules' `QLearner.update_weighted` does; an arbitrator
given `batch.importance_weights` returns (state, loss, td [B]) (`arbitrators.base`). One that returns only
(state, loss) is refused with its name (`check_update`) rather than silently learning unweighted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Self

import jax
import jax.numpy as jnp
from flax import struct

from gracias_jax.replay import Minibatch, Step


@struct.dataclass
class PrioritizedMemory:
    """The inner seam's memory and, per learner row, every slot's p^alpha."""

    inner: Any
    priorities: jax.Array  # float32 [rows, slots]: p^alpha (0 in a slot never written)
    max_priority: jax.Array  # float32 [rows]: the largest p^alpha given so far (1 at first)
    adds: jax.Array  # int32: `add` calls so far (one per vector step): beta's clock

    if TYPE_CHECKING:  # struct.dataclass adds it at run time, out of a type checker's sight

        def replace(self, **changes: Any) -> Self: ...


@dataclass(frozen=True)
class Prioritized:
    """`inner` (a seam with the slot view above) sampled by priority, one row of priorities per learner."""

    inner: Any
    rows: int  # learners that sample: the K modules, then the arbitrator if it learns
    alpha: float = 0.6
    beta_start: float = 0.4
    beta_steps: int = 1  # vector steps over which beta reaches 1 (the run's)
    epsilon: float = 1e-6

    @classmethod
    def of(cls, inner: Any, config: Any, rows: int, vector_steps: int) -> Prioritized:
        """`inner` prioritised by `config`'s priority_* fields, beta annealed over `vector_steps`."""
        for name in ("num_slots", "valid", "added_slots", "index_of", "minibatch"):
            if not hasattr(inner, name):
                raise ValueError(
                    f"replay='prioritized' needs a replay seam with a slot view (num_slots, valid, "
                    f"added_slots, index_of, minibatch); {type(inner).__name__} has no {name}."
                )
        return cls(
            inner,
            rows,
            config.priority_alpha,
            config.priority_beta_start,
            max(int(vector_steps), 1),
            config.priority_epsilon,
        )

    def init(self, first_obs: Any) -> PrioritizedMemory:
        inner = self.inner.init(first_obs)
        slots = self.inner.num_slots(inner)
        return PrioritizedMemory(
            inner,
            jnp.zeros((self.rows, slots), jnp.float32),
            jnp.ones((self.rows,), jnp.float32),
            jnp.zeros((), jnp.int32),
        )

    def add(self, memory: PrioritizedMemory, step: Step) -> PrioritizedMemory:
        """The inner add; the slots it wrote take every row's largest priority so far."""
        slots = self.inner.added_slots(memory.inner, step)
        priorities = memory.priorities.at[:, slots].set(memory.max_priority[:, None])
        return memory.replace(inner=self.inner.add(memory.inner, step), priorities=priorities, adds=memory.adds + 1)

    def beta(self, adds: jax.Array) -> jax.Array:
        """beta_start + (1 - beta_start) * min(adds / beta_steps, 1)."""
        progress = jnp.minimum(adds.astype(jnp.float32) / self.beta_steps, 1.0)
        return self.beta_start + (1.0 - self.beta_start) * progress

    def draw(
        self, memory: PrioritizedMemory, key: jax.Array, shape: tuple[int, int]
    ) -> tuple[jax.Array, jax.Array, jax.Array]:
        """(slots [rows, B], P(slot) [rows, B], N): row r drawn proportionally to row r's p^alpha over the valid
        slots (with replacement), N the number of valid slots.

        Two levels: the slots in blocks of `BLOCK`, a block drawn by its sum, then a slot inside it by its own
        mass. A cumulative sum over every slot each step was most of a prioritised step (measured: 1.6 ms of a
        2 ms Racetrack step at 50k slots); block sums are one reduction, and the two cumulative sums are over
        S / BLOCK blocks and B x BLOCK slots. Either sum is a parallel scan in XLA, whose rounding differs from
        entry to entry, so it can rise by a few ulps over an entry without mass; `_flat_cdf` makes it exactly
        flat there, so the draw never picks a slot without mass (one that did had P = 0, an infinite weight)."""
        rows, b = shape
        valid = self.inner.valid(memory.inner)
        mass = memory.priorities[:rows] * valid[None]  # [rows, S]
        slots_total = mass.shape[1]
        blocks = -(-slots_total // BLOCK)
        padded = jnp.pad(mass, ((0, 0), (0, blocks * BLOCK - slots_total))).reshape(rows, blocks, BLOCK)
        block_cdf = _flat_cdf(padded.sum(-1))  # [rows, blocks]
        total = block_cdf[:, -1:]
        u = _below(jax.random.uniform(key, shape) * total, total)  # [rows, B], in [0, total)
        block = jax.vmap(lambda c, x: jnp.searchsorted(c, x, side="right"))(block_cdf, u).astype(jnp.int32)
        block = jnp.minimum(block, blocks - 1)
        before = jnp.where(block > 0, jnp.take_along_axis(block_cdf, jnp.maximum(block - 1, 0), axis=1), 0.0)
        inner = jnp.take_along_axis(padded, block[..., None], axis=1)  # [rows, B, BLOCK]: the drawn blocks' masses
        inner_cdf = _flat_cdf(inner)
        v = _below(jnp.maximum(u - before, 0.0), inner_cdf[..., -1])
        offset = jax.vmap(jax.vmap(lambda c, x: jnp.searchsorted(c, x, side="right")))(inner_cdf, v)
        slots = jnp.minimum(block * BLOCK + jnp.minimum(offset.astype(jnp.int32), BLOCK - 1), slots_total - 1)
        probabilities = jnp.take_along_axis(mass, slots, axis=1) / jnp.maximum(total, jnp.finfo(jnp.float32).tiny)
        return slots, probabilities, valid.sum()

    def importance_weights(self, probabilities: jax.Array, n: jax.Array, adds: jax.Array) -> jax.Array:
        """(N P(i))^-beta / max over each row's minibatch [rows, B]."""
        w = (n.astype(jnp.float32) * probabilities) ** -self.beta(adds)
        return w / jnp.max(w, axis=1, keepdims=True)

    def sample(self, memory: PrioritizedMemory, key: jax.Array, batch_size: int) -> Minibatch:
        slots, probabilities, n = self.draw(memory, key, (self.rows, batch_size))
        weights = self.importance_weights(probabilities, n, memory.adds)
        batch = self.inner.minibatch(memory.inner, self.inner.index_of(memory.inner, slots))
        arbitrator = batch.arbitrator
        if arbitrator is not None:  # the arbitrator's row is the last
            arbitrator = arbitrator.replace(importance_weights=weights[-1])
        return batch.replace(
            arbitrator=arbitrator, indices=slots, probabilities=probabilities, importance_weights=weights
        )

    def set_priorities(self, memory: PrioritizedMemory, batch: Minibatch, td: jax.Array) -> PrioritizedMemory:
        """Row r's slots `batch.indices[r]` take (|td[r]| + epsilon)^alpha; td [rows, B], each learner's own."""
        p = (jnp.abs(td) + self.epsilon) ** self.alpha
        rows = jnp.arange(self.rows)[:, None]
        return memory.replace(
            priorities=memory.priorities.at[rows, batch.indices].set(p),
            max_priority=jnp.maximum(memory.max_priority, jnp.max(p, axis=1)),
        )


BLOCK = 256  # slots per block of the two-level draw (about the square root of a 50k-slot store)


def _flat_cdf(mass: jax.Array) -> jax.Array:
    """The cumulative sum over the last axis, exactly flat over every entry without mass and never decreasing: the
    running max of the sums at the entries with mass."""
    return jax.lax.cummax(jnp.where(mass > 0, jnp.cumsum(mass, axis=-1), 0.0), axis=mass.ndim - 1)


def _below(u: jax.Array, total: jax.Array) -> jax.Array:
    """u kept below `total` (u * total can round up onto it, past the last entry with mass)."""
    return jnp.minimum(u, jnp.nextafter(total, 0.0))


def rows_of(agent: Any) -> int:
    """The learners that sample a minibatch: the K modules, and the arbitrator if it learns."""
    return agent.num_modules + bool(agent.arbitrator.learns)


def check_update(arbitrator: Any, out: tuple) -> tuple[Any, jax.Array, jax.Array]:
    """An arbitrator's `update` output given importance weights: (state, loss, td [B]), or a ValueError naming it."""
    if not isinstance(out, tuple) or len(out) != 3:
        name = getattr(arbitrator, "label", type(arbitrator).__name__)
        raise ValueError(
            f"replay='prioritized': arbitrator {name!r} ({type(arbitrator).__name__}) returned "
            f"{len(out) if isinstance(out, tuple) else type(out).__name__} values from update; given "
            "batch.importance_weights [B] it must weigh its per-example loss by them and return (state, loss, td), "
            "td [B] the TD error whose magnitude sets each sample's priority (gracias_jax.arbitrators.base). "
            "Train it with replay='uniform' otherwise."
        )
    return out

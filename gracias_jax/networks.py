"""Flax networks with the paper's sizes (Tables 5 and 6), and the stacked module Q-nets.

The N module Q-networks share one architecture, so their parameters are stacked
along a leading axis of N and applied with `jax.vmap`: one batched matmul per
layer instead of N small ones. Module inputs of different widths are zero-padded
to the widest (`stack_module_obs`); a zero input contributes nothing and gets no
gradient, so the function class per module is unchanged.
"""

from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp


class MLP(nn.Module):
    """ReLU MLP with a linear output layer."""

    hidden: Sequence[int]
    out: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for width in self.hidden:
            x = nn.relu(nn.Dense(width)(x))
        return nn.Dense(self.out)(x)


class Actor(nn.Module):
    """DDPG actor: phi_AR(s) -> w in [0, 1]^N (tanh mapped to [0, 1]; paper 4.1)."""

    hidden: Sequence[int]
    num_modules: int
    normalize: bool = False

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        return squash_weights(self, MLP(self.hidden, self.num_modules)(x), self.normalize)


def squash_weights(actor: nn.Module, z: jax.Array, normalize: bool) -> jax.Array:
    """Pre-activations z -> w = (tanh(z) + 1) / 2 in [0, 1]^N (optionally / sum(w)).

    z is sown as `intermediates/preactivation` for `DDPGLearner`'s optional penalty on it."""
    actor.sow("intermediates", "preactivation", z)
    w = (jnp.tanh(z) + 1.0) / 2.0
    return normalize_weights(w) if normalize else w


class Critic(nn.Module):
    """DDPG critic: (phi_AR(s), w) -> Q_AR."""

    hidden: Sequence[int]

    @nn.compact
    def __call__(self, x: jax.Array, w: jax.Array) -> jax.Array:
        return MLP(self.hidden, 1)(jnp.concatenate([x, w], axis=-1))[..., 0]


def normalize_weights(w: jax.Array) -> jax.Array:
    """w / sum(w), uniform when every weight is zero."""
    total = jnp.sum(w, axis=-1, keepdims=True)
    uniform = jnp.full_like(w, 1.0 / w.shape[-1])
    return jnp.where(total > 1e-6, w / jnp.maximum(total, 1e-6), uniform)


def stack_module_obs(module_obs: Sequence[jax.Array]) -> jax.Array:
    """Tuple of phi_i(s) [..., D_i] -> one array [..., N, max D_i], zero-padded."""
    width = max(o.shape[-1] for o in module_obs)
    padded = [jnp.pad(o, [(0, 0)] * (o.ndim - 1) + [(0, width - o.shape[-1])]) for o in module_obs]
    return jnp.stack(padded, axis=-2)

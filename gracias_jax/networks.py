"""Flax networks with the paper's sizes (Tables 5 and 6), the stacked module Q-nets and the Nature CNNs.

The N module Q-networks share one architecture, so their parameters are stacked
along a leading axis of N and applied with `jax.vmap`: one batched matmul per
layer instead of N small ones. Module inputs of different widths are zero-padded
to the widest (`stack_module_obs`); a zero input contributes nothing and gets no
gradient, so the function class per module is unchanged.

The pixel domains' learners are the Nature-DQN CNN (Mnih et al. 2015: conv 32x8x8/4, 64x4x4/2,
64x3x3/1, dense 512): `NatureQNet` for every module (the K modules' parameters stacked and applied
with `vmap`, `QLearner(network=NatureQNet(...))`), Arbi-Q's arbitrator and the monolithic DDQN;
GRACIAS's arbitrator is a CNN DDPG (Lillicrap et al. 2016), `CNNActor` and `CNNCritic`, each with its
own torso of the same shape, the critic concatenating w after its torso. Frames are uint8; the
networks cast them to float and divide by 255. Their convolutions are `SliceConv` (im2col by slices
and one matmul: XLA:CPU runs `lax.conv`'s backward naively inside loops); `lax_conv=True` uses
`nn.Conv` instead (for GPUs; the same parameters, so a checkpoint loads under either).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

NATURE_CONV = ((32, 8, 4), (64, 4, 2), (64, 3, 1))  # (features, kernel, stride), Mnih et al. 2015
NATURE_DENSE = 512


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


# --------------------------------------------------------------------------------------------
# The Nature CNNs of the pixel domains (uint8 frames [..., 84, 84, 4])


def conv_init(key: jax.Array, shape: Sequence[int], dtype: Any = jnp.float32) -> jax.Array:
    """LeCun normal over fan-in kh*kw*C_in, as flax's default conv init, drawn as a 2-D matrix:
    the same distribution, but XLA:CPU compiles the 4-D draw several times slower (seconds per layer)."""
    fan_in = int(np.prod(shape[:-1]))
    return nn.initializers.lecun_normal()(key, (fan_in, shape[-1]), dtype).reshape(shape)


class SliceConv(nn.Module):
    """A VALID, strided 2-D convolution as im2col from slices and one matmul.

    The same function and parameters (`kernel` [kh, kw, C_in, F], `bias` [F]) as
    `nn.Conv(..., padding="VALID")`. Why: inside a `lax.scan`/`while_loop` XLA:CPU emits
    `lax.conv`'s backward (and stacked-parameter vmaps of it) with a naive loop instead of
    its Eigen kernels. Measured on the 2-core CPU, K = 4 Nature CNNs, batch 32, one gradient
    step inside a scan: lax.conv 2.6 s (unrolled over K) to 5.3 s (vmapped); slices 0.16 s
    vmapped. Slices and a dot batch well under vmap (a batched matmul), so the stacked
    modules are simply vmapped. When the stride divides the kernel (all three Nature convs
    but the last, stride 1) the input is first folded space-to-depth, so an 8x8/4 conv takes
    4 slices instead of 64 (a smaller program: faster compiles).
    """

    features: int
    size: int
    stride: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        c_in = x.shape[-1]
        kernel = self.param("kernel", conv_init, (self.size, self.size, c_in, self.features))
        bias = self.param("bias", nn.initializers.zeros, (self.features,))
        k, s = self.size, self.stride
        oh, ow = (x.shape[-3] - k) // s + 1, (x.shape[-2] - k) // s + 1
        if k % s == 0 and s > 1:  # space-to-depth: [.., H, W, C] -> [.., H/s, W/s, s*s*C], then a (k/s)^2 conv
            x = x[..., : s * (oh - 1) + k, : s * (ow - 1) + k, :]
            lead, (h, w) = x.shape[:-3], x.shape[-3:-1]
            x = x.reshape(lead + (h // s, s, w // s, s, c_in))
            x = jnp.moveaxis(x, -4, -3).reshape(lead + (h // s, w // s, s * s * c_in))  # (ri, rj, c) per cell
            q = k // s
            kernel = kernel.reshape(q, s, q, s, c_in, self.features).transpose(0, 2, 1, 3, 4, 5)
            k, s = q, 1
        cols = [
            x[..., i : i + s * (oh - 1) + 1 : s, j : j + s * (ow - 1) + 1 : s, :] for i in range(k) for j in range(k)
        ]
        patches = jnp.concatenate(cols, axis=-1)  # [..., oh, ow, k*k*C] in (i, j, c) order
        return patches @ kernel.reshape(-1, self.features) + bias


class NatureTorso(nn.Module):
    """uint8 frames [..., 84, 84, 4] -> features [..., 3136] (Mnih et al. 2015's three convs).

    `lax_conv=True` uses `nn.Conv` (same parameters, same function; faster outside loops and
    likely on GPU, far slower inside a scan on XLA:CPU, see `SliceConv`).
    """

    conv: Sequence[tuple[int, int, int]] = NATURE_CONV
    lax_conv: bool = False

    @nn.compact
    def __call__(self, frames: jax.Array) -> jax.Array:
        x = frames.astype(jnp.float32) / 255.0
        for i, (features, size, stride) in enumerate(self.conv):
            layer: nn.Module
            if self.lax_conv:
                layer = nn.Conv(
                    features, (size, size), (stride, stride), padding="VALID", kernel_init=conv_init, name=f"Conv_{i}"
                )
            else:
                layer = SliceConv(features, size, stride, name=f"Conv_{i}")
            x = nn.relu(layer(x))
        return x.reshape(x.shape[:-3] + (-1,))


class NatureQNet(nn.Module):
    """The Nature-DQN Q-network: torso, dense 512, one linear output per action."""

    num_actions: int
    dense: int = NATURE_DENSE
    conv: Sequence[tuple[int, int, int]] = NATURE_CONV
    lax_conv: bool = False  # `NatureTorso`'s: nn.Conv instead of SliceConv, same parameters

    @nn.compact
    def __call__(self, frames: jax.Array) -> jax.Array:
        x = nn.relu(nn.Dense(self.dense)(NatureTorso(tuple(self.conv), self.lax_conv)(frames)))
        return nn.Dense(self.num_actions)(x)


class CNNActor(nn.Module):
    """DDPG actor on frames: torso, dense, tanh mapped to w in [0, 1]^N (as `networks.Actor`)."""

    num_modules: int
    normalize: bool = False
    dense: int = NATURE_DENSE
    conv: Sequence[tuple[int, int, int]] = NATURE_CONV
    lax_conv: bool = False

    @nn.compact
    def __call__(self, frames: jax.Array) -> jax.Array:
        x = nn.relu(nn.Dense(self.dense)(NatureTorso(tuple(self.conv), self.lax_conv)(frames)))
        return squash_weights(self, nn.Dense(self.num_modules)(x), self.normalize)


class CNNCritic(nn.Module):
    """DDPG critic on frames: torso, then w concatenated (Lillicrap et al.), dense, one output."""

    dense: int = NATURE_DENSE
    conv: Sequence[tuple[int, int, int]] = NATURE_CONV
    lax_conv: bool = False

    @nn.compact
    def __call__(self, frames: jax.Array, w: jax.Array) -> jax.Array:
        x = jnp.concatenate([NatureTorso(tuple(self.conv), self.lax_conv)(frames), w.astype(jnp.float32)], axis=-1)
        x = nn.relu(nn.Dense(self.dense)(x))
        return nn.Dense(1)(x)[..., 0]

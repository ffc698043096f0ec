"""GRACIAS's arbitrator as the paper trains it: DDPG (Lillicrap et al. 2016) over w in [0,1]^K
(`gracias_jax.learners.DDPGLearner`). Exploration: with probability epsilon, uniform noise of
half-width `weight_noise` on w, clipped to [0, 1] (and normalised when `normalize_weights`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from gracias_jax.arbitrators.base import ArbitratorMinibatch, PixelNets, Traits, exploration_draws
from gracias_jax.fields import bounded
from gracias_jax.learners import DDPGBatch, DDPGLearner, DDPGState, learning_rates
from gracias_jax.networks import normalize_weights


@dataclass(frozen=True)
class DDPGFields:
    """DDPG's own setting, registered with it: `--set ddpg.preactivation_l2=C` (once `actor_preactivation_l2`)."""

    # Not in the paper: c * ||z||^2 on the DDPG actor's pre-tanh outputs z (0 = off), so w moves in
    # proportion to the critic's slope; against the saturation measured on Qbert (docs/qbert.md).
    preactivation_l2: float = bounded(0.0, lo=0)


def noisy_weights(w: jax.Array, key: jax.Array, epsilon: jax.Array, weight_noise: float, normalize: bool) -> jax.Array:
    """w, or w.p. epsilon w + U(-weight_noise, weight_noise)^K clipped to [0, 1] (then / sum if `normalize`)."""
    coin, u = exploration_draws(key, w.shape[-1])
    noisy = jnp.clip(w + (2.0 * u[: w.shape[-1]] - 1.0) * weight_noise, 0.0, 1.0)
    if normalize:
        noisy = normalize_weights(noisy)
    return jnp.where(coin < epsilon, noisy, w)


@dataclass(frozen=True)
class DDPG(Traits):
    label = "DDPG"
    learner: DDPGLearner
    weight_noise: float

    def init(self, key: jax.Array) -> DDPGState:
        return self.learner.init(key)

    def act(self, state: DDPGState, obs: jax.Array, key: jax.Array, epsilon: jax.Array) -> jax.Array:
        w = self.learner.weights(state.actor, obs)
        return noisy_weights(w, key, epsilon, self.weight_noise, self.learner.normalize)

    def update(
        self, state: DDPGState, batch: ArbitratorMinibatch, discount: jax.Array, key: jax.Array
    ) -> tuple[DDPGState, jax.Array] | tuple[DDPGState, jax.Array, jax.Array]:
        """(state, critic loss); under prioritised replay (`batch.importance_weights` [B]) the critic's loss
        weighted and (state, loss, td [B] = y - Q(s, w))."""
        b = batch  # DDPG draws nothing when it learns
        ddpg_batch = DDPGBatch(b.obs, b.weights, b.reward, discount, b.next_obs)
        if b.importance_weights is None:
            return self.learner.update(state, ddpg_batch)
        return self.learner.update_weighted(state, ddpg_batch, b.importance_weights)


def learner_from_config(
    config: Any, num_modules: int, obs_dim: int, nets: dict[str, Any], obs_shape: tuple[int, ...], **extra: Any
) -> DDPGLearner:
    """The actor-critic learner of the config's arbitrator fields (DDPG's and TD3's; `extra` goes to DDPGLearner)."""
    _, critic_lr, actor_lr = learning_rates(config)
    return DDPGLearner(
        obs_dim,
        num_modules,
        () if nets else config.arbitrator_hidden,  # given networks carry their own layers
        critic_lr,
        config.tau,
        config.normalize_weights,
        actor_network=nets.get("actor"),
        critic_network=nets.get("critic"),
        obs_shape=obs_shape,
        actor_learning_rate=actor_lr,
        **extra,
    )


def make(config: Any, num_modules: int, obs_dim: int, nets: dict[str, Any], obs_shape: tuple[int, ...]) -> DDPG:
    l2 = config.fields_of("ddpg").preactivation_l2
    return DDPG(
        learner_from_config(config, num_modules, obs_dim, nets, obs_shape, preactivation_l2=l2), config.weight_noise
    )


def pixel_networks(cnn: PixelNets, config: Any, num_modules: int) -> dict[str, Any]:
    """On a pixel domain: the actor and the critic as Nature CNNs (TD3's too)."""
    return dict(actor=cnn.actor(num_modules, config.normalize_weights), critic=cnn.critic())

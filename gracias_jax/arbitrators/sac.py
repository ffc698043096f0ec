"""GRACIAS's arbitrator learnt with SAC (Haarnoja et al. 2018, the learned-temperature version) over w in [0,1]^K.

The policy is a tanh-squashed Gaussian mapped affinely onto [0,1]^K: the actor gives mean and log-std
(clipped to SAC's [-20, 2]), u ~ N(mean, std^2), w = (tanh(u) + 1) / 2, and log pi(w | s) carries both
Jacobians (`losses.squashed_log_prob`). Twin critics regress on the soft target
y = r + discount * (min(Q1', Q2')(s', w') - alpha * log pi(w' | s')), w' ~ pi(. | s') from the current
actor; the actor minimises alpha * log pi(w | s) - min(Q1, Q2)(s, w) through the reparameterised w; log
alpha is learnt (Adam at the arbitrator's rate) towards the target entropy (-K by default). Only the
critics have targets, soft-updated with tau. The order is SAC's: critics, then the actor on the updated
critics, then alpha on the actor step's own log pi.

Exploration is the policy's own sampling whenever epsilon > 0; epsilon = 0 (the greedy test policy) is
the mean's squashed w. `update` draws its samples from a key carried in the state (split on every
update), not from the key the seam hands it, which came later (as TD3's: arbitrators/td3.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from gracias_jax import losses
from gracias_jax.arbitrators.base import ArbitratorMinibatch, PixelNets, Traits
from gracias_jax.arbitrators.td3 import init_actor_and_twins, twin_q
from gracias_jax.fields import bounded
from gracias_jax.learners import DDPGLearner, learning_rates
from gracias_jax.networks import MLP

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0  # SAC's usual clip on the actor's log-std


@dataclass(frozen=True)
class SACFields:
    """SAC's own settings, registered with it: `--set sac.target_entropy=X` (once `sac_target_entropy`, ...).

    Haarnoja et al. 2018, learned temperature: initial alpha 1, target entropy -K on w in [0,1]^K (-0.31K on
    SAC's [-1,1] scale); -K(1 + log 2), the [-1,1] default carried over, measured no better
    (docs/deviations.md, "Arbitrators")."""

    initial_alpha: float = bounded(1.0, lo=0, lo_open=True)
    target_entropy: float | None = bounded(None, optional="-(number of modules)")


@struct.dataclass
class SACState:
    actor: Any  # obs -> [2K]: mean, then log-std (before the clip)
    critics: Any  # the two critics' parameters, stacked: every leaf [2, ...]
    target_critics: Any
    log_alpha: jax.Array  # log of the temperature
    actor_opt: Any
    critic_opt: Any
    alpha_opt: Any
    key: jax.Array  # for the samples `update` draws


def squash(u: jax.Array) -> jax.Array:
    """u -> w = (tanh(u) + 1) / 2 in [0, 1]."""
    return (jnp.tanh(u) + 1.0) / 2.0


@dataclass(frozen=True)
class SAC(Traits):
    label = "SAC"
    learner: DDPGLearner  # the Gaussian actor (obs -> [2K]: mean, log-std), the critic module, optimisers, tau
    initial_alpha: float
    target_entropy: float

    @property
    def num_modules(self) -> int:
        return self.learner.num_modules

    def init(self, key: jax.Array) -> SACState:
        base = self.learner
        actor, critics, k_update = init_actor_and_twins(base, key)
        log_alpha = jnp.asarray(np.log(self.initial_alpha), jnp.float32)
        return SACState(
            actor,
            critics,
            critics,
            log_alpha,
            base.actor_optimizer.init(actor),
            base.optimizer.init(critics),
            base.optimizer.init(log_alpha),
            k_update,
        )

    def distribution(self, actor: Any, obs: Any) -> tuple[jax.Array, jax.Array]:
        """(mean, log-std clipped to [-20, 2]) of u, each [..., K]."""
        out = self.learner.actor.apply(actor, obs)
        k = self.num_modules
        return out[..., :k], jnp.clip(out[..., k:], LOG_STD_MIN, LOG_STD_MAX)

    def sample(self, actor: Any, obs: Any, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        """A batch obs [B, ...] -> (w ~ pi(. | s) [B, K], log pi(w | s) [B]), reparameterised."""
        mean, log_std = self.distribution(actor, obs)
        u = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape)
        return squash(u), jax.vmap(losses.squashed_log_prob)(u, mean, log_std)

    def act(self, state: SACState, obs: jax.Array, key: jax.Array, epsilon: jax.Array) -> jax.Array:
        mean, log_std = self.distribution(state.actor, obs)
        sampled = squash(mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape))
        return jnp.where(epsilon > 0, sampled, squash(mean))

    def actor_loss(
        self, actor: Any, critics: Any, alpha: jax.Array, obs: Any, key: jax.Array
    ) -> tuple[jax.Array, jax.Array]:
        """(mean of alpha * log pi(w | s) - min Q(s, w), log pi [B]) with w ~ pi(. | s) drawn with `key`."""
        w, log_prob = self.sample(actor, obs, key)
        q = twin_q(self.learner.critic, critics, obs, w)
        return jax.vmap(losses.sac_actor_loss, (0, 0, None))(log_prob, q, alpha).mean(), log_prob

    def update(
        self, state: SACState, batch: ArbitratorMinibatch, discount: jax.Array, key: jax.Array
    ) -> tuple[SACState, jax.Array] | tuple[SACState, jax.Array, jax.Array]:
        """(state, critic loss); under prioritised replay (`batch.importance_weights` [B]) the critics' loss
        weighted (the actor's and alpha's are not) and (state, loss, td [B]): (|y - Q_1| + |y - Q_2|) / 2
        (`losses.twin_priority_td`)."""
        b, base = batch, self.learner
        key, k_next, k_actor = jax.random.split(state.key, 3)  # the carried key, not the seam's
        alpha = jnp.exp(state.log_alpha)
        with jax.named_scope("sac_targets"):
            next_w, next_log_prob = self.sample(state.actor, b.next_obs, k_next)
            q_next = twin_q(base.critic, state.target_critics, b.next_obs, next_w)

        def critic_loss(critics):
            q = twin_q(base.critic, critics, b.obs, b.weights)
            return jax.vmap(losses.sac_critic_loss, (0, 0, 0, 0, 0, None))(
                q, b.reward, discount, q_next, next_log_prob, alpha
            ).mean()

        def weighted_critic_loss(critics):
            q = twin_q(base.critic, critics, b.obs, b.weights)
            target = jax.vmap(losses.sac_target, (0, 0, 0, 0, None))(b.reward, discount, q_next, next_log_prob, alpha)
            td = jax.vmap(losses.twin_critic_td)(q, target)
            per_example = jnp.sum(td**2, axis=-1)  # twin_critic_loss, per example
            return (b.importance_weights * per_example).mean(), jax.vmap(losses.twin_priority_td)(td)

        with jax.named_scope("sac_critic"):
            if b.importance_weights is None:  # uniform replay: the computation it always was
                (loss, grads), td = jax.value_and_grad(critic_loss)(state.critics), None
            else:
                (loss, td), grads = jax.value_and_grad(weighted_critic_loss, has_aux=True)(state.critics)
            step, critic_opt = base.optimizer.update(grads, state.critic_opt, state.critics)
            critics = optax.apply_updates(state.critics, step)
        with jax.named_scope("sac_actor"):
            grads, log_prob = jax.grad(self.actor_loss, has_aux=True)(state.actor, critics, alpha, b.obs, k_actor)
            step, actor_opt = base.actor_optimizer.update(grads, state.actor_opt, state.actor)
            actor = optax.apply_updates(state.actor, step)

        def alpha_loss(log_alpha):
            return jax.vmap(losses.sac_alpha_loss, (None, 0, None))(log_alpha, log_prob, self.target_entropy).mean()

        with jax.named_scope("sac_alpha"):
            grad = jax.grad(alpha_loss)(state.log_alpha)
            step, alpha_opt = base.optimizer.update(grad, state.alpha_opt, state.log_alpha)
            log_alpha = optax.apply_updates(state.log_alpha, step)
        target_critics = optax.incremental_update(critics, state.target_critics, base.tau)
        state = SACState(actor, critics, target_critics, log_alpha, actor_opt, critic_opt, alpha_opt, key)
        return (state, loss) if td is None else (state, loss, td)


def make(config: Any, num_modules: int, obs_dim: int, nets: dict[str, Any], obs_shape: tuple[int, ...]) -> SAC:
    if config.normalize_weights:
        raise ValueError("arbitrator 'sac' cannot normalize_weights: w / sum(w) has no density for its log pi.")
    if config.fields_of("ddpg").preactivation_l2:
        raise ValueError(
            "ddpg.preactivation_l2 (actor_preactivation_l2) is DDPG's penalty; arbitrator 'sac' does "
            "not take it (set it to 0)."
        )
    if nets and "gaussian_actor" not in nets:
        raise ValueError(
            f"arbitrator 'sac' with networks {sorted(nets)} also needs nets['gaussian_actor'] "
            "(one input -> [2K]: mean, then log-std)."
        )
    _, critic_lr, actor_lr = learning_rates(config)
    own = config.fields_of("sac")
    target_entropy = -float(num_modules) if own.target_entropy is None else own.target_entropy
    actor = nets["gaussian_actor"] if nets else MLP(tuple(config.arbitrator_hidden), 2 * num_modules)  # mean, log-std
    learner = DDPGLearner(
        obs_dim,
        num_modules,
        config.arbitrator_hidden,
        critic_lr,
        config.tau,
        actor_network=actor,
        critic_network=nets.get("critic"),
        obs_shape=obs_shape,
        actor_learning_rate=actor_lr,
    )
    return SAC(learner, own.initial_alpha, target_entropy)


def pixel_networks(cnn: PixelNets, config: Any, num_modules: int) -> dict[str, Any]:
    """On a pixel domain: the Gaussian actor (the screen -> w's mean and log-std, [2K]) and the critic as CNNs."""
    return dict(gaussian_actor=cnn.q(2 * num_modules), critic=cnn.critic())

"""GRACIAS's arbitrator learnt with TD3 (Fujimoto et al. 2018) over w in [0,1]^K.

The three changes TD3 makes to DDPG, and nothing else:

* twin critics, both regressing on the clipped double-Q target y = r + discount * min(Q1', Q2')(s', w');
* target policy smoothing: w' = clip(mu'(s') + clip(N(0, target_noise^2), -noise_clip, noise_clip), 0, 1),
  TD3's noise 0.2 and clip 0.5 on [-1, 1] scaled to the width of [0, 1] (0.1 and 0.25, docs/deviations.md);
* delayed policy updates: the actor (ascending Q1) and every target network move only on each
  `policy_delay`-th critic update.

Networks, optimisers, tau and `normalize_weights` are DDPG's (`learner`, a `DDPGLearner`). Exploration is
DDPG's too (`ddpg.noisy_weights`: w.p. epsilon, uniform noise on w), not TD3's Gaussian action noise, so
that GRACIAS with DDPG and with TD3 differ only in the learning rule. The smoothing noise is drawn from
a key carried in the state (split on every update), not from the key the seam hands `update`: that key came
later, and drawing from it would move every pinned TD3 number and change the checkpoints' layout.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from gracias_jax import losses
from gracias_jax.arbitrators.base import ArbitratorMinibatch, Traits
from gracias_jax.arbitrators.ddpg import learner_from_config, noisy_weights
from gracias_jax.fields import bounded
from gracias_jax.learners import DDPGLearner
from gracias_jax.networks import normalize_weights


@dataclass(frozen=True)
class TD3Fields:
    """TD3's own settings, registered with it: `--set td3.policy_delay=3` (once `td3_policy_delay`, ...).

    Fujimoto et al. 2018: target noise 0.2, clip 0.5 on actions in [-1, 1], policy delay 2; scaled to w in
    [0, 1], half the width: noise 0.1, clip 0.25 (docs/deviations.md)."""

    target_noise: float = bounded(0.1, lo=0)
    noise_clip: float = bounded(0.25, lo=0)
    policy_delay: int = bounded(2, kind=int, lo=1)


@struct.dataclass
class TD3State:
    actor: Any
    critics: Any  # the two critics' parameters, stacked: every leaf [2, ...]
    target_actor: Any
    target_critics: Any
    actor_opt: Any
    critic_opt: Any
    updates: jax.Array  # critic updates taken
    key: jax.Array  # for the target policy smoothing noise


def twin_q(critic: Any, critics: Any, obs: Any, w: jax.Array) -> jax.Array:
    """Both critics, stacked parameters [2, ...]: (obs [B, ...], w [B, K]) -> Q [B, 2]."""
    return jax.vmap(critic.apply, (0, None, None), -1)(critics, obs, w)


def init_actor_and_twins(learner: DDPGLearner, key: jax.Array) -> tuple[Any, Any, jax.Array]:
    """(actor params, twin critic params stacked along a leading axis of 2, a key left over): the
    learner's actor and two independent inits of its critic module (TD3's and SAC's)."""
    k_actor, k_critics, k_rest = jax.random.split(key, 3)
    obs = jnp.zeros(tuple(learner.obs_shape) or (learner.obs_dim,), jnp.float32)
    w = jnp.zeros((learner.num_modules,), jnp.float32)
    critics = jax.vmap(lambda k: learner.critic.init(k, obs, w))(jax.random.split(k_critics, 2))
    return learner.actor.init(k_actor, obs), critics, k_rest


def smoothed_weights(w: jax.Array, noise: jax.Array, noise_clip: float, normalize: bool) -> jax.Array:
    """TD3's target action, kept inside [0,1]^K: clip(w + clip(noise, -noise_clip, noise_clip), 0, 1)."""
    smoothed = jnp.clip(w + jnp.clip(noise, -noise_clip, noise_clip), 0.0, 1.0)
    return normalize_weights(smoothed) if normalize else smoothed


@dataclass(frozen=True)
class TD3(Traits):
    label = "TD3"
    learner: DDPGLearner  # the actor, the critic module, their optimisers, tau, normalize
    weight_noise: float  # exploration, as DDPG
    target_noise: float
    noise_clip: float
    policy_delay: int

    def init(self, key: jax.Array) -> TD3State:
        base = self.learner
        actor, critics, k_noise = init_actor_and_twins(base, key)
        return TD3State(
            actor,
            critics,
            actor,
            critics,
            base.actor_optimizer.init(actor),
            base.optimizer.init(critics),
            jnp.zeros((), jnp.int32),
            k_noise,
        )

    def act(self, state: TD3State, obs: jax.Array, key: jax.Array, epsilon: jax.Array) -> jax.Array:
        w = self.learner.weights(state.actor, obs)
        return noisy_weights(w, key, epsilon, self.weight_noise, self.learner.normalize)

    def target_weights(self, target_actor: Any, next_obs: Any, key: jax.Array) -> jax.Array:
        """w' of the smoothed target: mu'(s') plus clipped N(0, target_noise^2) noise, inside [0,1]^K."""
        w = self.learner.weights(target_actor, next_obs)
        noise = self.target_noise * jax.random.normal(key, w.shape)
        return smoothed_weights(w, noise, self.noise_clip, self.learner.normalize)

    def update(
        self, state: TD3State, batch: ArbitratorMinibatch, discount: jax.Array, key: jax.Array
    ) -> tuple[TD3State, jax.Array] | tuple[TD3State, jax.Array, jax.Array]:
        """(state, critic loss); under prioritised replay (`batch.importance_weights` [B]) the critics' loss
        weighted (the actor's is not) and (state, loss, td [B]): (|y - Q_1| + |y - Q_2|) / 2
        (`losses.twin_priority_td`)."""
        base, b = self.learner, batch
        key, k_noise = jax.random.split(state.key)  # the carried key, not the seam's (the module docstring)
        with jax.named_scope("td3_targets"):
            q_next = twin_q(
                base.critic,
                state.target_critics,
                b.next_obs,
                self.target_weights(state.target_actor, b.next_obs, k_noise),
            )

        def critic_loss(critics):
            q = twin_q(base.critic, critics, b.obs, b.weights)
            return jax.vmap(losses.td3_critic_loss)(q, b.reward, discount, q_next).mean()

        def weighted_critic_loss(critics):
            q = twin_q(base.critic, critics, b.obs, b.weights)
            td = jax.vmap(losses.twin_critic_td)(q, jax.vmap(losses.td3_target)(b.reward, discount, q_next))
            per_example = jnp.sum(td**2, axis=-1)  # twin_critic_loss, per example
            return (b.importance_weights * per_example).mean(), jax.vmap(losses.twin_priority_td)(td)

        with jax.named_scope("td3_critic"):
            if b.importance_weights is None:  # uniform replay: the computation it always was
                (loss, grads), td = jax.value_and_grad(critic_loss)(state.critics), None
            else:
                (loss, td), grads = jax.value_and_grad(weighted_critic_loss, has_aux=True)(state.critics)
            step, critic_opt = base.optimizer.update(grads, state.critic_opt, state.critics)
            critics = optax.apply_updates(state.critics, step)

        critic_1 = jax.tree.map(lambda p: p[0], critics)

        def actor_loss(actor):  # TD3 ascends Q1 alone
            q1 = base.critic.apply(critic_1, b.obs, base.actor.apply(actor, b.obs))
            return jax.vmap(losses.ddpg_actor_loss)(q1).mean()

        # Computed every call and selected: no Python branch on a traced count, and on a skipped step the
        # actor, its Adam state and every target stay exactly as they were.
        with jax.named_scope("td3_actor"):
            grads = jax.grad(actor_loss)(state.actor)
            step, actor_opt = base.actor_optimizer.update(grads, state.actor_opt, state.actor)
            actor = optax.apply_updates(state.actor, step)
            target_actor = optax.incremental_update(actor, state.target_actor, base.tau)
            target_critics = optax.incremental_update(critics, state.target_critics, base.tau)
        updates = state.updates + 1
        delayed = updates % self.policy_delay == 0
        new = (actor, actor_opt, target_actor, target_critics)
        old = (state.actor, state.actor_opt, state.target_actor, state.target_critics)
        actor, actor_opt, target_actor, target_critics = jax.tree.map(lambda n, o: jnp.where(delayed, n, o), new, old)
        state = TD3State(actor, critics, target_actor, target_critics, actor_opt, critic_opt, updates, key)
        return (state, loss) if td is None else (state, loss, td)


def make(config: Any, num_modules: int, obs_dim: int, nets: dict[str, Any], obs_shape: tuple[int, ...]) -> TD3:
    if config.fields_of("ddpg").preactivation_l2:
        raise ValueError(
            "ddpg.preactivation_l2 (actor_preactivation_l2) is DDPG's penalty; arbitrator 'td3' does "
            "not take it (set it to 0)."
        )
    learner = learner_from_config(config, num_modules, obs_dim, nets, obs_shape)
    own = config.fields_of("td3")
    return TD3(learner, config.weight_noise, own.target_noise, own.noise_clip, own.policy_delay)

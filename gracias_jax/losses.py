"""Losses for one example (the rlax style); callers vmap them over a minibatch."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def double_q_target(r: jax.Array, discount: jax.Array, q_next_target: jax.Array, q_next_online: jax.Array) -> jax.Array:
    """Double-DQN target: r + discount * Q_target(s', argmax_a Q_online(s', a))."""
    return r + discount * q_next_target[jnp.argmax(q_next_online)]


def double_q_loss(
    q: jax.Array, action: jax.Array, r: jax.Array, discount: jax.Array,
    q_next_target: jax.Array, q_next_online: jax.Array,
) -> jax.Array:
    """0.5 * (y - Q(s, a))^2 with y the Double-DQN target, held fixed."""
    target = jax.lax.stop_gradient(double_q_target(r, discount, q_next_target, q_next_online))
    return 0.5 * (target - q[action]) ** 2


def ddpg_critic_loss(q: jax.Array, r: jax.Array, discount: jax.Array, q_next_target: jax.Array) -> jax.Array:
    """(y - Q(s, w))^2 with y = r + discount * Q'(s', mu'(s')), paper appendix B eq. 6-7."""
    target = jax.lax.stop_gradient(r + discount * q_next_target)
    return (target - q) ** 2


def ddpg_actor_loss(q_of_actor_action: jax.Array, preactivation: jax.Array | None = None,
                    preactivation_l2: float = 0.0) -> jax.Array:
    """-Q(s, mu(s)): its gradient is the deterministic policy gradient, eq. 8.

    With `preactivation_l2` = c > 0, plus c * ||z||^2 on the actor's pre-tanh outputs z: near
    z = 0 the actor then settles where dQ/dw_i = 4 c z_i, i.e. w_i - 1/2 ~ (dQ/dw_i) / (8 c), so w
    leaves 1/2 in proportion to the critic's slope instead of at Adam's fixed speed (not in the paper)."""
    loss = -q_of_actor_action
    if preactivation_l2:
        loss = loss + preactivation_l2 * jnp.sum(preactivation ** 2)
    return loss

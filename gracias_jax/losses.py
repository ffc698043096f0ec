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


def ddpg_actor_loss(q_of_actor_action: jax.Array) -> jax.Array:
    """-Q(s, mu(s)): its gradient is the deterministic policy gradient, eq. 8."""
    return -q_of_actor_action

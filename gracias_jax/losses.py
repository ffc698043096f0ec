"""Losses for one example (the rlax style); callers vmap them over a minibatch.

Each critic's TD error has its function beside its loss (`double_q_td`, `ddpg_critic_td`, `twin_critic_td`):
prioritised replay (`gracias_jax.replay.prioritized`) sets a sample's priority from its magnitude, and the
weighted learners (`QLearner.update_weighted`, the arbitrators given `importance_weights`) weigh the per-example
losses those errors make. The unweighted losses are untouched: uniform replay computes exactly what it did."""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp


def double_q_target(r: jax.Array, discount: jax.Array, q_next_target: jax.Array, q_next_online: jax.Array) -> jax.Array:
    """Double-DQN target: r + discount * Q_target(s', argmax_a Q_online(s', a))."""
    return r + discount * q_next_target[jnp.argmax(q_next_online)]


def double_q_td(
    q: jax.Array,
    action: jax.Array,
    r: jax.Array,
    discount: jax.Array,
    q_next_target: jax.Array,
    q_next_online: jax.Array,
) -> jax.Array:
    """y - Q(s, a), y the Double-DQN target held fixed (rlax.double_q_learning's TD error):
    `double_q_loss` is 0.5 * td^2."""
    target = jax.lax.stop_gradient(double_q_target(r, discount, q_next_target, q_next_online))
    return target - q[action]


def double_q_loss(
    q: jax.Array,
    action: jax.Array,
    r: jax.Array,
    discount: jax.Array,
    q_next_target: jax.Array,
    q_next_online: jax.Array,
) -> jax.Array:
    """0.5 * (y - Q(s, a))^2 with y the Double-DQN target, held fixed."""
    target = jax.lax.stop_gradient(double_q_target(r, discount, q_next_target, q_next_online))
    return 0.5 * (target - q[action]) ** 2


def ddpg_critic_loss(q: jax.Array, r: jax.Array, discount: jax.Array, q_next_target: jax.Array) -> jax.Array:
    """(y - Q(s, w))^2 with y = r + discount * Q'(s', mu'(s')), paper appendix B eq. 6-7."""
    target = jax.lax.stop_gradient(r + discount * q_next_target)
    return (target - q) ** 2


def ddpg_critic_td(q: jax.Array, r: jax.Array, discount: jax.Array, q_next_target: jax.Array) -> jax.Array:
    """y - Q(s, w), y = r + discount * Q'(s', mu'(s')) held fixed: `ddpg_critic_loss` is td^2."""
    return jax.lax.stop_gradient(r + discount * q_next_target) - q


def ddpg_actor_loss(
    q_of_actor_action: jax.Array, preactivation: jax.Array | None = None, preactivation_l2: float = 0.0
) -> jax.Array:
    """-Q(s, mu(s)): its gradient is the deterministic policy gradient, eq. 8.

    With `preactivation_l2` = c > 0, plus c * ||z||^2 on the actor's pre-tanh outputs z: near
    z = 0 the actor then settles where dQ/dw_i = 4 c z_i, i.e. w_i - 1/2 ~ (dQ/dw_i) / (8 c), so w
    leaves 1/2 in proportion to the critic's slope instead of at Adam's fixed speed (not in the paper)."""
    loss = -q_of_actor_action
    if preactivation_l2:
        if preactivation is None:
            raise ValueError(
                "ddpg_actor_loss: preactivation_l2 > 0 needs the actor's pre-tanh outputs (preactivation)."
            )
        loss = loss + preactivation_l2 * jnp.sum(preactivation**2)
    return loss


# --- TD3 and SAC (twin critics: q and q_next are [2], one value per critic) --------------------


def twin_critic_loss(q: jax.Array, target: jax.Array) -> jax.Array:
    """sum_i (y - Q_i(s, w))^2 over the two critics, y held fixed: each critic gets DDPG's squared
    TD error (ddpg_critic_loss), as TD3's reference code sums the two MSEs."""
    chex.assert_shape(q, (2,))
    chex.assert_rank(target, 0)
    return jnp.sum((jax.lax.stop_gradient(target) - q) ** 2)


def twin_critic_td(q: jax.Array, target: jax.Array) -> jax.Array:
    """(y - Q_1, y - Q_2) [2], y held fixed: `twin_critic_loss` is the sum of their squares. One sample's
    priority is the mean of their magnitudes (`twin_priority_td`)."""
    chex.assert_shape(q, (2,))
    chex.assert_rank(target, 0)
    return jax.lax.stop_gradient(target) - q


def twin_priority_td(td: jax.Array) -> jax.Array:
    """The one TD error a sample of twin critics is prioritised by: (|y - Q_1| + |y - Q_2|) / 2. Both critics
    regress on every sample, so its priority is the mean size of the two errors it brings them (the min-target
    is already in y; neither critic alone, since the loss is their sum)."""
    chex.assert_shape(td, (2,))
    return jnp.mean(jnp.abs(td))


def td3_target(r: jax.Array, discount: jax.Array, q_next_target: jax.Array) -> jax.Array:
    """Clipped double-Q target y = r + discount * min(Q1', Q2')(s', w'), w' the smoothed target action."""
    chex.assert_shape(q_next_target, (2,))
    return r + discount * jnp.min(q_next_target)


def td3_critic_loss(q: jax.Array, r: jax.Array, discount: jax.Array, q_next_target: jax.Array) -> jax.Array:
    """TD3's critic loss (Fujimoto et al. 2018): both critics regress on the one clipped double-Q target."""
    return twin_critic_loss(q, td3_target(r, discount, q_next_target))


def squashed_log_prob(u: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """log pi(w | s) of w = (tanh(u) + 1) / 2, u ~ N(mean, exp(log_std)^2) per component [K].

    Change of variables twice: a = tanh(u) has log|da/du| = log(1 - tanh(u)^2), written stably as
    2 * (log 2 - u - softplus(-2u)); w = (a + 1) / 2 has log|dw/da| = log(1/2) per component."""
    chex.assert_rank(u, 1)
    chex.assert_equal_shape([u, mean, log_std])
    gaussian = -0.5 * ((u - mean) / jnp.exp(log_std)) ** 2 - log_std - 0.5 * jnp.log(2.0 * jnp.pi)
    log_tanh_jacobian = 2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u))
    return jnp.sum(gaussian - log_tanh_jacobian - jnp.log(0.5))


def sac_target(
    r: jax.Array, discount: jax.Array, q_next_target: jax.Array, log_prob_next: jax.Array, alpha: jax.Array
) -> jax.Array:
    """Soft target y = r + discount * (min(Q1', Q2')(s', w') - alpha * log pi(w' | s')), w' ~ pi(. | s')."""
    chex.assert_shape(q_next_target, (2,))
    chex.assert_rank([log_prob_next, alpha], 0)
    return r + discount * (jnp.min(q_next_target) - alpha * log_prob_next)


def sac_critic_loss(
    q: jax.Array,
    r: jax.Array,
    discount: jax.Array,
    q_next_target: jax.Array,
    log_prob_next: jax.Array,
    alpha: jax.Array,
) -> jax.Array:
    """SAC's critic loss (Haarnoja et al. 2018): both critics regress on the soft target."""
    return twin_critic_loss(q, sac_target(r, discount, q_next_target, log_prob_next, alpha))


def sac_actor_loss(log_prob: jax.Array, q: jax.Array, alpha: jax.Array) -> jax.Array:
    """alpha * log pi(w | s) - min(Q1, Q2)(s, w), w reparameterised from the actor (alpha held fixed)."""
    chex.assert_shape(q, (2,))
    chex.assert_rank([log_prob, alpha], 0)
    return jax.lax.stop_gradient(alpha) * log_prob - jnp.min(q)


def sac_alpha_loss(log_alpha: jax.Array, log_prob: jax.Array, target_entropy: float) -> jax.Array:
    """-log(alpha) * (log pi(w | s) + target entropy), the policy held fixed: alpha grows while the
    policy's entropy -log pi is below the target and shrinks while it is above."""
    chex.assert_rank([log_alpha, log_prob], 0)
    return -log_alpha * jax.lax.stop_gradient(log_prob + target_entropy)

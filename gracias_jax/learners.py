"""Learners as pure functions over pytrees: `init(key) -> state`, `update(state, batch) -> (state, loss)`.

Each also has `update_weighted(state, batch, importance_weights) -> (state, loss, td)` for prioritised
replay (`gracias_jax.replay.prioritized`): the per-example losses weighed by the minibatch's importance
weights, and each example's TD error returned beside the loss. `update` is what it always was.

* `QLearner`: K Double-DQN networks with stacked parameters (the modules; with
  K = 1 also the monolithic DDQN and Arbi-Q's arbitrator over module indices).
  Adam is elementwise, so one Adam over the stacked parameters is K
  independent Adams; a module is frozen by zeroing its gradient (Adam's moments
  then stay zero and its update is exactly 0).
* `DDPGLearner`: GRACIAS's arbitrator, actor phi_AR(s) -> w in [0, 1]^N and
  critic Q_AR(phi_AR(s), w), soft target updates.

Both default to the MLPs of `gracias_jax.networks`; a `network` (QLearner) or
`actor_network` / `critic_network` (DDPGLearner) field swaps in another flax
module with the same call signature, e.g. the Nature CNN of `gracias_jax.networks`,
and `obs_shape` then gives one input's shape (default `(obs_dim,)`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Self

import jax
import jax.numpy as jnp
import optax
from flax import struct

from gracias_jax import losses
from gracias_jax.networks import MLP, Actor, Critic

Schedule = Callable[[jax.Array], jax.Array]


@struct.dataclass
class QState:
    params: Any  # stacked: every leaf [K, ...]
    target_params: Any
    opt_state: Any
    updates: jax.Array  # number of gradient steps taken

    if TYPE_CHECKING:  # struct.dataclass adds it at run time, out of a type checker's sight

        def replace(self, **changes: Any) -> Self: ...


@struct.dataclass
class QBatch:
    obs: jax.Array  # [K, B, D]
    action: jax.Array  # [K, B]
    reward: jax.Array  # [K, B]
    discount: jax.Array  # [K, B]: gamma * (1 - terminated)
    next_obs: jax.Array  # [K, B, D]


@dataclass(frozen=True)
class QLearner:
    num_nets: int
    obs_dim: int
    num_actions: int
    hidden: Sequence[int]
    learning_rate: Schedule | float
    target_update_period: int
    trainable: tuple[bool, ...] = ()  # per net; empty = all trainable
    network: Any = None  # a flax module: one input -> Q [A]; None = MLP(hidden, num_actions)
    obs_shape: tuple[int, ...] = ()  # one input's shape; empty = (obs_dim,)

    @property
    def net(self) -> Any:
        return self.network if self.network is not None else MLP(tuple(self.hidden), self.num_actions)

    @property
    def optimizer(self) -> optax.GradientTransformation:
        return optax.adam(self.learning_rate)

    def init(self, key: jax.Array) -> QState:
        keys = jax.random.split(key, self.num_nets)
        dummy = jnp.zeros((self.num_nets,) + (tuple(self.obs_shape) or (self.obs_dim,)), jnp.float32)
        params = jax.vmap(self.net.init)(keys, dummy)
        return QState(params, params, self.optimizer.init(params), jnp.zeros((), jnp.int32))

    def q_values(self, params: Any, obs: jax.Array) -> jax.Array:
        """obs [K, ..., D] -> Q [K, ..., A]."""
        return jax.vmap(self.net.apply)(params, obs)

    def loss(self, params: Any, target_params: Any, batch: QBatch) -> tuple[jax.Array, jax.Array]:
        # s and s' in two forwards, not one over [s; s']: the backward then runs over s alone.
        q = self.q_values(params, batch.obs)
        q_next_online = jax.lax.stop_gradient(self.q_values(params, batch.next_obs))
        q_next_target = self.q_values(target_params, batch.next_obs)
        per_example = jax.vmap(jax.vmap(losses.double_q_loss))(
            q, batch.action, batch.reward, batch.discount, q_next_target, q_next_online
        )
        per_net = per_example.mean(axis=1)
        return per_net.sum(), per_net

    def weighted_loss(
        self, params: Any, target_params: Any, batch: QBatch, importance_weights: jax.Array
    ) -> tuple[jax.Array, tuple[jax.Array, jax.Array]]:
        """`loss` with every example's 0.5 td^2 weighed by its importance weight [K, B] (prioritised replay):
        (sum over nets, (per-net weighted mean [K], td [K, B]))."""
        q = self.q_values(params, batch.obs)
        q_next_online = jax.lax.stop_gradient(self.q_values(params, batch.next_obs))
        q_next_target = self.q_values(target_params, batch.next_obs)
        td = jax.vmap(jax.vmap(losses.double_q_td))(
            q, batch.action, batch.reward, batch.discount, q_next_target, q_next_online
        )
        per_net = (importance_weights * 0.5 * td**2).mean(axis=1)
        return per_net.sum(), (per_net, td)

    def update(self, state: QState, batch: QBatch) -> tuple[QState, jax.Array]:
        """One Adam step of every net on its own minibatch row: (state, per-net mean loss [K])."""
        with jax.named_scope("q_loss"):
            grads, per_net = jax.grad(self.loss, has_aux=True)(state.params, state.target_params, batch)
        return self._step(state, grads), per_net

    def update_weighted(
        self, state: QState, batch: QBatch, importance_weights: jax.Array
    ) -> tuple[QState, jax.Array, jax.Array]:
        """`update` on the importance-weighted loss (prioritised replay, weights [K, B]): (state, per-net weighted
        mean loss [K], td [K, B], each example's TD error y - Q(s, a), whose magnitude is its new priority)."""
        with jax.named_scope("q_loss"):
            grads, (per_net, td) = jax.grad(self.weighted_loss, has_aux=True)(
                state.params, state.target_params, batch, importance_weights
            )
        return self._step(state, grads), per_net, td

    def _step(self, state: QState, grads: Any) -> QState:
        if self.trainable and not all(self.trainable):
            mask = jnp.asarray(self.trainable, jnp.float32)
            grads = jax.tree.map(lambda g: g * mask.reshape((-1,) + (1,) * (g.ndim - 1)), grads)
        with jax.named_scope("q_optimizer"):
            step, opt_state = self.optimizer.update(grads, state.opt_state, state.params)
            params = optax.apply_updates(state.params, step)
            updates = state.updates + 1
            target = optax.periodic_update(params, state.target_params, updates, self.target_update_period)
        return QState(params, target, opt_state, updates)

    def with_params(self, state: QState, index: int, params: Any) -> QState:
        """Replace net `index` (online and target) by one net's `params`, zero-padding inputs."""

        def put(stacked: jax.Array, single: jax.Array) -> jax.Array:
            single = jnp.asarray(single)
            if single.shape[0] == 1 and single.ndim == stacked.ndim:
                single = single[0]  # a saved single-net stack [1, ...]
            target_shape = stacked.shape[1:]
            if single.ndim != len(target_shape) or any(s > t for s, t in zip(single.shape, target_shape)):
                raise ValueError(
                    f"pre-trained parameters of shape {single.shape} do not fit a module of shape "
                    f"{target_shape}: the checkpoint was trained with another network size or input."
                )
            single = jnp.pad(single, [(0, t - s) for s, t in zip(single.shape, target_shape)])
            return stacked.at[index].set(single)

        stacked = jax.tree.map(put, state.params, params)
        return state.replace(params=stacked, target_params=stacked)


@struct.dataclass
class DDPGState:
    actor: Any
    critic: Any
    target_actor: Any
    target_critic: Any
    actor_opt: Any
    critic_opt: Any


@struct.dataclass
class DDPGBatch:
    obs: jax.Array  # [B, D]
    weights: jax.Array  # [B, N]: the w that was executed
    reward: jax.Array  # [B]: global reward
    discount: jax.Array  # [B]
    next_obs: jax.Array  # [B, D]


@dataclass(frozen=True)
class DDPGLearner:
    obs_dim: int
    num_modules: int
    hidden: Sequence[int]
    learning_rate: Schedule | float
    tau: float
    normalize: bool = False
    actor_network: Any = None  # a flax module: obs -> w [N]; None = Actor(hidden, num_modules, normalize)
    critic_network: Any = None  # a flax module: (obs, w) -> Q; None = Critic(hidden)
    obs_shape: tuple[int, ...] = ()  # one input's shape; empty = (obs_dim,)
    actor_learning_rate: Schedule | float | None = None  # None: `learning_rate` for the actor too
    preactivation_l2: float = 0.0  # penalty c * ||z||^2 on the actor's pre-tanh outputs (losses.ddpg_actor_loss)

    @property
    def actor(self) -> Any:
        if self.actor_network is not None:
            return self.actor_network
        return Actor(tuple(self.hidden), self.num_modules, self.normalize)

    @property
    def critic(self) -> Any:
        return self.critic_network if self.critic_network is not None else Critic(tuple(self.hidden))

    @property
    def optimizer(self) -> optax.GradientTransformation:
        """The critic's optimiser (and the actor's, unless `actor_learning_rate` is set)."""
        return optax.adam(self.learning_rate)

    @property
    def actor_optimizer(self) -> optax.GradientTransformation:
        lr = self.learning_rate if self.actor_learning_rate is None else self.actor_learning_rate
        return optax.adam(lr)

    def init(self, key: jax.Array) -> DDPGState:
        k_actor, k_critic = jax.random.split(key)
        obs = jnp.zeros(tuple(self.obs_shape) or (self.obs_dim,), jnp.float32)
        actor = self.actor.init(k_actor, obs)
        critic = self.critic.init(k_critic, obs, jnp.zeros((self.num_modules,), jnp.float32))
        return DDPGState(actor, critic, actor, critic, self.actor_optimizer.init(actor), self.optimizer.init(critic))

    def weights(self, actor_params: Any, obs: jax.Array) -> jax.Array:
        return self.actor.apply(actor_params, obs)

    def update(self, state: DDPGState, batch: DDPGBatch) -> tuple[DDPGState, jax.Array]:
        """One critic step, then one actor step on the updated critic, then the soft targets: (state, critic loss)."""
        state, loss, _ = self._update(state, batch, None)
        return state, loss

    def update_weighted(
        self, state: DDPGState, batch: DDPGBatch, importance_weights: jax.Array
    ) -> tuple[DDPGState, jax.Array, jax.Array]:
        """`update` with the critic's per-example loss weighed by `importance_weights` [B] (prioritised replay;
        the actor's loss is not weighted): (state, weighted critic loss, td [B] = y - Q(s, w))."""
        state, loss, td = self._update(state, batch, importance_weights)
        if td is None:  # _update returns TD errors whenever it is given weights
            raise RuntimeError("DDPGLearner._update returned no TD errors for a weighted update.")
        return state, loss, td

    def _update(
        self, state: DDPGState, batch: DDPGBatch, importance_weights: jax.Array | None
    ) -> tuple[DDPGState, jax.Array, jax.Array | None]:
        with jax.named_scope("ddpg_targets"):
            next_w = self.actor.apply(state.target_actor, batch.next_obs)
            q_next = self.critic.apply(state.target_critic, batch.next_obs, next_w)

        def critic_loss(critic):
            q = self.critic.apply(critic, batch.obs, batch.weights)
            return jax.vmap(losses.ddpg_critic_loss)(q, batch.reward, batch.discount, q_next).mean()

        def weighted_critic_loss(critic, importance_weights):
            q = self.critic.apply(critic, batch.obs, batch.weights)
            td = jax.vmap(losses.ddpg_critic_td)(q, batch.reward, batch.discount, q_next)
            return (importance_weights * td**2).mean(), td

        with jax.named_scope("ddpg_critic"):
            if importance_weights is None:  # uniform replay: the computation it always was
                (loss, grads), td = jax.value_and_grad(critic_loss)(state.critic), None
            else:
                (loss, td), grads = jax.value_and_grad(weighted_critic_loss, has_aux=True)(
                    state.critic, importance_weights
                )
        with jax.named_scope("ddpg_optimizer"):
            step, critic_opt = self.optimizer.update(grads, state.critic_opt, state.critic)
            critic = optax.apply_updates(state.critic, step)

        def actor_loss(actor):
            if not self.preactivation_l2:
                q = self.critic.apply(critic, batch.obs, self.actor.apply(actor, batch.obs))
                return jax.vmap(losses.ddpg_actor_loss)(q).mean()
            w, sown = self.actor.apply(actor, batch.obs, mutable=["intermediates"])
            if "preactivation" not in sown.get("intermediates", {}):
                raise ValueError(
                    "preactivation_l2 needs an actor that sows its pre-tanh outputs: end it with "
                    "gracias_jax.networks.squash_weights."
                )
            z = sown["intermediates"]["preactivation"][0]
            q = self.critic.apply(critic, batch.obs, w)
            loss = jax.vmap(losses.ddpg_actor_loss, in_axes=(0, 0, None))(q, z, self.preactivation_l2)
            return loss.mean()

        with jax.named_scope("ddpg_actor"):
            grads = jax.grad(actor_loss)(state.actor)
        with jax.named_scope("ddpg_optimizer"):
            step, actor_opt = self.actor_optimizer.update(grads, state.actor_opt, state.actor)
            actor = optax.apply_updates(state.actor, step)
            target_actor = optax.incremental_update(actor, state.target_actor, self.tau)
            target_critic = optax.incremental_update(critic, state.target_critic, self.tau)
        return DDPGState(actor, critic, target_actor, target_critic, actor_opt, critic_opt), loss, td


def learning_rate(base: float, schedule: str, decay_steps: int, exponent: float) -> Schedule | float:
    """Constant, or base / (1 + t / decay_steps) ** exponent (paper Assumption 1)."""
    if schedule == "constant":
        return base
    return lambda t: base / (1.0 + t / decay_steps) ** exponent


def learning_rates(c: Any) -> tuple[Schedule | float, Schedule | float, Schedule | float | None]:
    """(module, arbitrator, DDPG actor or None) learning rates or schedules of a `TrainConfig`."""
    module_lr = learning_rate(c.module_lr, c.lr_schedule, c.lr_decay_steps, c.module_lr_exponent)
    arbitrator_lr = learning_rate(c.arbitrator_lr, c.lr_schedule, c.lr_decay_steps, c.arbitrator_lr_exponent)
    actor_lr = (
        None
        if c.actor_lr is None
        else learning_rate(c.actor_lr, c.lr_schedule, c.lr_decay_steps, c.arbitrator_lr_exponent)
    )
    return module_lr, arbitrator_lr, actor_lr

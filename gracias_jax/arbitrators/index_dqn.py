"""Arbi-Q's arbitrator: a Double-DQN over module indices (Russell and Zimdars 2003); w is the one-hot
vector of the chosen module, so the executed action is that module's greedy action (paper
Proposition 1). Exploration: epsilon-greedy over the indices. It learns on the index of the
module that acted (the argmax of the stored one-hot w)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from gracias_jax.arbitrators.base import ArbitratorMinibatch, PixelNets, Traits, exploration_draws
from gracias_jax.learners import QBatch, QLearner, QState, learning_rates


@dataclass(frozen=True)
class IndexDQN(Traits):
    label = "DQN over module indices"
    one_hot = True
    q: QLearner  # one net: phi_AR(s) -> Q over the K module indices

    @property
    def num_modules(self) -> int:
        return self.q.num_actions

    def init(self, key: jax.Array) -> QState:
        return self.q.init(key)

    def act(self, state: QState, obs: jax.Array, key: jax.Array, epsilon: jax.Array) -> jax.Array:
        k = self.num_modules
        coin, u = exploration_draws(key, k)
        q_index = self.q.q_values(state.params, obs[None])[0]
        random_index = jnp.floor(u[0] * k).astype(jnp.int32)
        return jax.nn.one_hot(jnp.where(coin < epsilon, random_index, jnp.argmax(q_index)), k)

    def update(
        self, state: QState, batch: ArbitratorMinibatch, discount: jax.Array, key: jax.Array
    ) -> tuple[QState, jax.Array] | tuple[QState, jax.Array, jax.Array]:
        """(state, loss); under prioritised replay (`batch.importance_weights` [B]) the loss weighted and
        (state, loss, td [B]), the index net's Double-DQN TD error on the index that acted."""
        b = batch  # Double-DQN draws nothing when it learns
        q_batch = QBatch(b.obs[None], jnp.argmax(b.weights, -1)[None], b.reward[None], discount[None], b.next_obs[None])
        if b.importance_weights is None:
            state, loss = self.q.update(state, q_batch)
            return state, loss[0]
        state, loss, td = self.q.update_weighted(state, q_batch, b.importance_weights[None])
        return state, loss[0], td[0]


def make(config: Any, num_modules: int, obs_dim: int, nets: dict[str, Any], obs_shape: tuple[int, ...]) -> IndexDQN:
    hidden = () if nets else config.arbitrator_hidden
    return IndexDQN(
        QLearner(
            1,
            obs_dim,
            num_modules,
            hidden,
            learning_rates(config)[1],
            config.target_update_period,
            network=nets.get("index"),
            obs_shape=obs_shape,
        )
    )


def pixel_networks(cnn: PixelNets, config: Any, num_modules: int) -> dict[str, Any]:
    """On a pixel domain: the Q-net over module indices as a Nature CNN."""
    return dict(index=cnn.q(num_modules))

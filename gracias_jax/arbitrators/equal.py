"""GM-Q's "arbitrator": w = 1 for every module, nothing learnt (paper Proposition 2: the greedy
action on the sum of the modules' Q-values). Exploration is epsilon-greedy on env actions."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from gracias_jax.arbitrators.base import ArbitratorMinibatch, Traits


@dataclass(frozen=True)
class EqualWeights(Traits):
    label = "equal weights"
    learns = False
    explores_actions = True
    num_modules: int

    def init(self, key: jax.Array) -> None:
        return None

    def act(self, state: Any, obs: jax.Array, key: jax.Array, epsilon: jax.Array) -> jax.Array:
        return jnp.ones((self.num_modules,), jnp.float32)

    def update(self, state: Any, batch: ArbitratorMinibatch, discount: jax.Array) -> tuple[Any, jax.Array]:
        return state, jnp.zeros(())


def make(config: Any, num_modules: int, obs_dim: int, nets: dict[str, Any], obs_shape: tuple[int, ...]) -> EqualWeights:
    return EqualWeights(num_modules)

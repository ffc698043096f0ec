"""GM-Q's "arbitrator": a fixed w, nothing learnt. By default w = 1 for every module (paper Proposition 2: the
greedy action on the sum of the modules' Q-values); with `equal.weights="preference"` (the front preset's GM-Q)
w = the env's preference, the global reward's weights (`env.preference(params)`): the zero-cost baseline of a
modular agent whose modules learn one objective each. The preference reaches `act` alone, never a module's
input or loss. Exploration is epsilon-greedy on env actions."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from gracias_jax.agents import AGENTS
from gracias_jax.arbitrators.base import ArbitratorMinibatch, Traits
from gracias_jax.fields import bounded

GMQ_WEIGHTS = ("ones", "preference")


@dataclass(frozen=True)
class EqualFields:
    """The fixed w's own setting, registered with it: `--set equal.weights=preference` (once `gmq_weights`)."""

    # GM-Q's w: "ones" (the paper's) or "preference" (the env's preference vector, its params' `weights`: the MO
    # domains'). Read by the agents whose modules are the env's (GM-Q); DDQN's and solo's single net keep w = 1.
    weights: str = bounded("ones", kind=str, choices=GMQ_WEIGHTS)


@dataclass(frozen=True)
class EqualWeights(Traits):
    label = "equal weights"
    learns = False
    explores_actions = True
    num_modules: int
    uses_preference: bool = False  # w = the preference `act` is given, instead of 1

    def init(self, key: jax.Array) -> None:
        return None

    def act(
        self, state: Any, obs: jax.Array, key: jax.Array, epsilon: jax.Array, preference: jax.Array | None = None
    ) -> jax.Array:
        if not self.uses_preference:
            return jnp.ones((self.num_modules,), jnp.float32)
        if preference is None or jnp.shape(preference) != (self.num_modules,):
            got = None if preference is None else jnp.shape(preference)
            raise ValueError(
                f"equal.weights='preference' (gmq_weights) weighs the {self.num_modules} modules by the "
                f"env's preference (its params' weights), got {got}; "
                "it needs an env that declares one (deep_sea_treasure, mo:<id>)."
            )
        return jnp.asarray(preference, jnp.float32)

    def update(
        self, state: Any, batch: ArbitratorMinibatch, discount: jax.Array, key: jax.Array
    ) -> tuple[Any, jax.Array]:
        return state, jnp.zeros(())


def make(config: Any, num_modules: int, obs_dim: int, nets: dict[str, Any], obs_shape: tuple[int, ...]) -> EqualWeights:
    by_preference = config.fields_of("equal").weights == "preference" and AGENTS[config.agent].modules == "env"
    return EqualWeights(num_modules, uses_preference=by_preference)


def pixel_networks(cnn: Any, config: Any, num_modules: int) -> dict[str, Any]:
    """On a pixel domain: none (nothing is learnt)."""
    return {}

"""Arbitrators by name: the one table, and `register` to add your own.

    from gracias_jax import arbitrators
    arbitrators.register("mine", make_mine)         # make_mine(config, num_modules, obs_dim, nets, obs_shape)
    gj.make_config(agent="gracias", arbitrator="mine")

A builder returns an object with the `Arbitrator` interface (`gracias_jax.arbitrators.base`):
`init`, `act`, `update`, and `label`, `one_hot`, `learns`, `explores_actions`. `nets` swaps in
flax modules for the MLPs (the Nature CNNs of `gracias_jax.networks`); `obs_shape` is then one input's shape.
An arbitrator's own constants are a frozen dataclass of fields beside it (`ddpg.DDPGFields`, `td3.TD3Fields`,
`sac.SACFields`), a base of `gracias_jax.config.TrainConfig`. Which agent has which arbitrator:
`gracias_jax.agents`.

| name  | w                     | learns with                                   |
|-------|-----------------------|-----------------------------------------------|
| ddpg  | free in [0,1]^K       | DDPG (the paper's)                            |
| td3   | free in [0,1]^K       | TD3: twin critics, target smoothing, delays   |
| sac   | free in [0,1]^K       | SAC: squashed Gaussian, learned temperature   |
| arbiq | one-hot module choice | Double-DQN over module indices                |
| equal | w = 1                 | nothing                                       |
"""

from __future__ import annotations

from typing import Any, Callable

from gracias_jax.arbitrators import ddpg, equal, index_dqn, sac, td3
from gracias_jax.arbitrators.base import Arbitrator, ArbitratorMinibatch

Builder = Callable[..., Arbitrator]  # (config, num_modules, obs_dim, nets, obs_shape) -> Arbitrator

_TABLE: dict[str, Builder] = {
    "ddpg": ddpg.make,
    "td3": td3.make,
    "sac": sac.make,
    "arbiq": index_dqn.make,
    "equal": equal.make,
}


def register(name: str, builder: Builder) -> None:
    """Add an arbitrator: `make_config(agent="gracias", arbitrator=name)` then trains with it."""
    if not name or not isinstance(name, str):
        raise ValueError(f"an arbitrator's name is a non-empty string, got {name!r}.")
    _TABLE[name] = builder


def names() -> tuple[str, ...]:
    return tuple(_TABLE)


def check_name(name: str) -> None:
    if name not in _TABLE:
        raise ValueError(f"unknown arbitrator {name!r}; known: {', '.join(_TABLE)} "
                         "(add one with gracias_jax.arbitrators.register).")


def make(name: str, config: Any, num_modules: int, obs_dim: int, nets: dict[str, Any] | None = None,
         obs_shape: tuple[int, ...] = ()) -> Arbitrator:
    check_name(name)
    return _TABLE[name](config, num_modules, obs_dim, dict(nets or {}), tuple(obs_shape))


__all__ = ["Arbitrator", "ArbitratorMinibatch", "register", "names", "check_name", "make"]

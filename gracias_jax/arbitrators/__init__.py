"""Arbitrators by name: the one table, and `register` to add your own with its settings.

    from gracias_jax import arbitrators
    arbitrators.register("mine", make_mine, fields=MineFields)  # make_mine(config, K, obs_dim, nets, obs_shape)
    gj.make_config(agent="gracias", arbitrator="mine", **{"mine.temperature": 0.5})  # --set mine.temperature=0.5

A builder returns an object with the `Arbitrator` interface (`gracias_jax.arbitrators.base`):
`init`, `act`, `update`, and `label`, `one_hot`, `learns`, `explores_actions`. `nets` swaps in
flax modules for the MLPs (the Nature CNNs of `gracias_jax.networks`); `obs_shape` is then one input's shape.

An arbitrator's own settings are a frozen dataclass of `gracias_jax.fields.bounded` fields (type, range,
default) given to `register` beside its builder (`ddpg.DDPGFields`, `td3.TD3Fields`, ...): `make_config`
and the sweep's `--set` take them as `<name>.<field>`, check them as every field is, and config.json records
them under the config's `arbitrators`; the builder reads them as `config.fields_of("mine")`. A plug-in that
trains on a pixel domain (`gracias_jax.families.ale`) also gives `pixel_networks(cnn, config, num_modules) -> {name:
flax module}`, built from `base.PixelNets`' CNNs. Which agent has which arbitrator: `gracias_jax.agents`.

| name  | w                     | learns with                                 | its settings                           |
|-------|-----------------------|---------------------------------------------|----------------------------------------|
| ddpg  | free in [0,1]^K       | DDPG (the paper's)                          | preactivation_l2                       |
| td3   | free in [0,1]^K       | TD3: twin critics, target smoothing, delays | target_noise, noise_clip, policy_delay |
| sac   | free in [0,1]^K       | SAC: squashed Gaussian, learned temperature | initial_alpha, target_entropy          |
| arbiq | one-hot module choice | Double-DQN over module indices              |                                        |
| equal | w = 1                 | nothing                                     | weights: ones, or GM-Q's preference    |
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from gracias_jax import fields as declared
from gracias_jax.arbitrators import ddpg, equal, index_dqn, sac, td3
from gracias_jax.arbitrators.base import Arbitrator, ArbitratorMinibatch, PixelNets

Builder = Callable[..., Arbitrator]  # (config, num_modules, obs_dim, nets, obs_shape) -> Arbitrator
PixelNetworks = Callable[[PixelNets, Any, int], dict[str, Any]]  # (cnn, config, num_modules) -> {name: module}


@dataclass(frozen=True)
class Plugin:
    """One arbitrator: its builder, its own settings' dataclass (or None), its networks on a pixel domain (or None)."""

    builder: Builder
    fields: type | None = None
    pixel_networks: PixelNetworks | None = None


_TABLE: dict[str, Plugin] = {
    "ddpg": Plugin(ddpg.make, ddpg.DDPGFields, ddpg.pixel_networks),
    "td3": Plugin(td3.make, td3.TD3Fields, ddpg.pixel_networks),
    "sac": Plugin(sac.make, sac.SACFields, sac.pixel_networks),
    "arbiq": Plugin(index_dqn.make, None, index_dqn.pixel_networks),
    "equal": Plugin(equal.make, equal.EqualFields, equal.pixel_networks),
}


def register(
    name: str, builder: Builder, fields: type | None = None, pixel_networks: PixelNetworks | None = None
) -> None:
    """Add an arbitrator: `make_config(agent="gracias", arbitrator=name)` then trains with it.

    `fields`: its own settings, a frozen dataclass whose every field is `gracias_jax.fields.bounded` (checked
    here, defaults included), set as `<name>.<field>`. `pixel_networks`: its networks on a pixel domain."""
    if not name or not isinstance(name, str) or "." in name:
        raise ValueError(f"an arbitrator's name is a non-empty string without '.', got {name!r}.")
    if fields is not None:
        declared.check_declared(fields, f"arbitrator {name!r}'s fields")
    _TABLE[name] = Plugin(builder, fields, pixel_networks)


def names() -> tuple[str, ...]:
    return tuple(_TABLE)


def check_name(name: str) -> None:
    if name not in _TABLE:
        raise ValueError(
            f"unknown arbitrator {name!r}; known: {', '.join(_TABLE)} (add one with gracias_jax.arbitrators.register)."
        )


def with_fields() -> dict[str, type]:
    """name -> its settings' dataclass, for every arbitrator registered with one, in the table's order."""
    return {name: p.fields for name, p in _TABLE.items() if p.fields is not None}


def make(
    name: str,
    config: Any,
    num_modules: int,
    obs_dim: int,
    nets: dict[str, Any] | None = None,
    obs_shape: tuple[int, ...] = (),
) -> Arbitrator:
    check_name(name)
    return _TABLE[name].builder(config, num_modules, obs_dim, dict(nets or {}), tuple(obs_shape))


def pixel_networks(name: str, cnn: PixelNets, config: Any, num_modules: int) -> dict[str, Any]:
    """Arbitrator `name`'s networks on a pixel domain, as its plug-in builds them from `cnn`."""
    check_name(name)
    build = _TABLE[name].pixel_networks
    if build is None:
        raise ValueError(
            f"arbitrator {name!r} has no networks for a pixel domain: register it with "
            "pixel_networks=f, f(cnn, config, num_modules) -> {name: flax module} "
            "(e.g. gracias_jax.arbitrators.ddpg.pixel_networks)."
        )
    return build(cnn, config, num_modules)


__all__ = [
    "Arbitrator",
    "ArbitratorMinibatch",
    "PixelNets",
    "Plugin",
    "register",
    "names",
    "check_name",
    "with_fields",
    "make",
    "pixel_networks",
]

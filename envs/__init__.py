"""Modular RL domains by name: `make`, `reward_settings`, `render`, `draw`, `check_env`, `register`.

A domain is a module (`envs/<name>.py`, or any importable `package.module`) that exports
`ENV_CLASS` and `REWARD_SETTINGS`, and optionally `PROTOCOL`, `ENV_KWARGS`, `check_relations`,
`render`, `draw` and `map_layout`: `envs/registry.py` lists them and resolves every name (a
registered one, a module path, or `mo:<gym id>`). `docs/own_domain.md` writes one from scratch, in
JAX or as a plain-Python simulator (`HostSimulator` and `HostEnv`, `envs/host_env.py`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from envs import param_checks
from envs.core import ModularEnvironment, Observation
from envs.env_check import EnvCheckError, check_env
from envs.host_env import HostEnv, HostSimulator
from envs.protocol import Protocol
from envs.registry import domain, names, protocol, register
from gracias_jax import fields

__all__ = [
    "make",
    "reward_settings",
    "render",
    "draw",
    "can_draw",
    "names",
    "check",
    "parse_overrides",
    "Observation",
    "ModularEnvironment",
    "register",
    "domain",
    "protocol",
    "Protocol",
    "check_env",
    "EnvCheckError",
    "HostEnv",
    "HostSimulator",
]

_domain = domain  # the one lookup (envs/registry.py)


def make(name: str, **overrides: Any) -> tuple[ModularEnvironment, Any]:
    """Build environment `name` and its default params, with fields overridden.

    Keys of `overrides` are params fields (physical constants, reward values) or
    the environment's constructor arguments (`ENV_KWARGS`, e.g. Qbert's `num_envs`).
    """
    domain = _domain(name)
    env_kwargs = {k: overrides.pop(k) for k in list(overrides) if k in getattr(domain, "ENV_KWARGS", ())}
    env = domain.ENV_CLASS(**env_kwargs)
    return env, replace_params(env.default_params, overrides, name, extra=getattr(domain, "ENV_KWARGS", ()))


def replace_params(params: Any, overrides: dict[str, Any], name: str, extra: tuple[str, ...] = ()) -> Any:
    """`params.replace(**overrides)`, refusing keys that are not params fields."""
    valid = [f.name for f in dataclasses.fields(params)]
    unknown = sorted(set(overrides) - set(valid))
    if unknown:
        raise ValueError(f"Unknown {name} override(s) {unknown}; valid keys: {', '.join(sorted(valid + list(extra)))}.")
    params = params.replace(**param_checks.checked_values(type(params), overrides, f"{name}: "))
    check(name, params)
    return params


def check(name: str, params: Any) -> None:
    """Refuse (one-line ValueError) params of `name` with a field of the wrong type or range, or fields that
    contradict each other (the domain's `check_relations`). Concrete, unbatched params only: never in a step."""
    param_checks.validate(params, f"{name}: ")
    found = _domain(name)  # its own check_relations, else its env class's (HostEnv's: one scale per module)
    relations = getattr(found, "check_relations", None) or getattr(found.ENV_CLASS, "check_relations", None)
    if relations is not None:
        try:
            relations(params)
        except ValueError as e:
            raise fields.FieldError(f"{name}: {e}") from None


def parse_overrides(name: str, texts: dict[str, str]) -> dict[str, Any]:
    """`--env-set KEY=VALUE` texts converted by the type each params field declares (constructor arguments,
    `ENV_KWARGS`, as Python literals); a value its field cannot be is refused naming the field."""
    domain = _domain(name)
    values = param_checks.parse_overrides(domain.ENV_CLASS.params_class, texts)
    params_fields = param_checks.checks(domain.ENV_CLASS.params_class)
    for key in set(texts) & set(getattr(domain, "ENV_KWARGS", ())) - set(params_fields):
        values[key] = fields.literal(key, texts[key])  # the constructor checks it
    return values


def reward_settings(name: str, index: int | None = None, **overrides: Any) -> Any:
    """The domain's module-reward settings (`REWARD_SETTINGS`) for `name` as params.

    With `index` (1-based, as the paper numbers them) one setting; without it all
    of them stacked along a leading axis, ready for `jax.vmap`. `overrides` change the other
    params fields (a field a setting fixes is refused: it would be silently replaced). Every setting
    is checked (`check`) before it is stacked.
    """
    domain = _domain(name)
    rows = domain.REWARD_SETTINGS
    fixed = sorted(set(overrides) & {key for row in rows for key in row})
    if fixed:
        raise ValueError(
            f"{name}: {', '.join(fixed)} {'is' if len(fixed) == 1 else 'are'} fixed by the paper's "
            "reward settings; choose a setting instead (the sweep's --settings)."
        )
    env, base = make(name, **overrides)
    if index is not None:
        if not 1 <= index <= len(rows):
            raise ValueError(f"{name} has reward settings 1..{len(rows)}, got {index}.")
        return replace_params(base, rows[index - 1], name)
    settings = [replace_params(base, row, name) for row in rows]
    # Stack through numpy so leaves are strongly typed: a slice then hits the same jit cache entry
    # as params built by hand.
    return jax.tree.map(lambda *leaves: jnp.asarray(np.stack([np.asarray(x) for x in leaves])), *settings)


def render(name: str, state: Any, params: Any, path: str) -> str:
    """Draw one (unbatched) state of `name` to a PNG at `path`; returns the path."""
    domain = _domain(name)
    if not callable(getattr(domain, "render", None)):
        raise ValueError(f"{name} exports no render(state, params, path); add one to draw a state to a PNG.")
    return domain.render(state, params, path)


def draw(name: str, ax: Any, state: Any, params: Any) -> None:
    """Draw one (unbatched) state of `name` onto the matplotlib Axes `ax` (as `render` draws it)."""
    if not can_draw(name):
        raise ValueError(
            f"{name} has no draw(ax, state, params) (Racetrack and Bunny World have one); use envs.render for a PNG."
        )
    _domain(name).draw(ax, state, params)


def can_draw(name: str) -> bool:
    """Whether `name` exports `draw(ax, state, params)` (what the sweep's GIFs need)."""
    return callable(getattr(_domain(name), "draw", None))

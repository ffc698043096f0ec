"""Modular RL domains: `make`, `reward_settings` and `render` by name.

Each domain lives in its own module (`envs/<name>.py`) and exports:

* `ENV_CLASS`: the environment class (its constructor takes `ENV_KWARGS`);
* `REWARD_SETTINGS`: the paper's five module-reward settings, as dicts of
  params field -> value, in the paper's order (setting 1 first);
* `render(state, params, path)`: draw one state to a PNG;
* `draw(ax, state, params)` (Racetrack, Bunny World): the same drawing onto a matplotlib Axes, which
  `render` and the sweep's rollout GIFs (`experiments.rollout`) share.
"""

from __future__ import annotations

import dataclasses
import importlib
from types import ModuleType
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from envs.core import ModularEnvironment, Observation
from gracias_jax import fields

__all__ = ["make", "reward_settings", "render", "draw", "names", "check", "parse_overrides", "Observation",
           "ModularEnvironment"]

_MODULES = {
    "bunny_world": "envs.bunny_world",
    "racetrack": "envs.racetrack",
    "qbert": "envs.qbert",
}


def names() -> tuple[str, ...]:
    return tuple(_MODULES)


def _domain(name: str) -> ModuleType:
    if name.startswith("mo:"):  # MO-Gymnasium ids (issue 21): a domain namespace built per id
        return importlib.import_module("envs.mo_gymnasium").domain(name[3:])
    if name not in _MODULES:
        raise ValueError(f"Unknown environment {name!r}; valid names: {', '.join(_MODULES)}.")
    return importlib.import_module(_MODULES[name])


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
        raise ValueError(
            f"Unknown {name} override(s) {unknown}; valid keys: {', '.join(sorted(valid + list(extra)))}."
        )
    params = params.replace(**fields.checked_values(params, overrides, f"{name}: "))
    check(name, params)
    return params


def check(name: str, params: Any) -> None:
    """Refuse (one-line ValueError) params of `name` with a field of the wrong type or range, or fields that
    contradict each other (the domain's `check_relations`). Concrete, unbatched params only: never in a step."""
    fields.validate(params, f"{name}: ")
    relations = getattr(_domain(name), "check_relations", None)
    if relations is not None:
        try:
            relations(params)
        except ValueError as e:
            raise fields.FieldError(f"{name}: {e}") from None


def parse_overrides(name: str, texts: dict[str, str]) -> dict[str, Any]:
    """`--env-set KEY=VALUE` texts converted by the type each params field declares (constructor arguments,
    `ENV_KWARGS`, as Python literals); a value its field cannot be is refused naming the field."""
    domain = _domain(name)
    values = fields.parse_overrides(domain.ENV_CLASS.params_class, texts)
    params_fields = fields.checks(domain.ENV_CLASS.params_class)
    for key in set(texts) & set(getattr(domain, "ENV_KWARGS", ())) - set(params_fields):
        values[key] = fields.literal(key, texts[key])  # the constructor checks it
    return values


def reward_settings(name: str, index: int | None = None, **overrides: Any) -> Any:
    """The paper's module-reward settings for `name` as params.

    With `index` (1-based, as the paper numbers them) one setting; without it all
    five stacked along a leading axis of 5, ready for `jax.vmap`. `overrides` change the other
    params fields (a field a setting fixes is refused: it would be silently replaced). Every setting
    is checked (`check`) before it is stacked.
    """
    domain = _domain(name)
    rows = domain.REWARD_SETTINGS
    fixed = sorted(set(overrides) & {key for row in rows for key in row})
    if fixed:
        raise ValueError(f"{name}: {', '.join(fixed)} {'is' if len(fixed) == 1 else 'are'} fixed by the paper's "
                         "reward settings; choose a setting instead (the sweep's --settings).")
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
    return _domain(name).render(state, params, path)


def draw(name: str, ax: Any, state: Any, params: Any) -> None:
    """Draw one (unbatched) state of `name` onto the matplotlib Axes `ax` (as `render` draws it)."""
    domain = _domain(name)
    if not hasattr(domain, "draw"):
        raise ValueError(f"{name} has no draw(ax, state, params) (Racetrack and Bunny World have one); "
                         "use envs.render for a PNG.")
    domain.draw(ax, state, params)

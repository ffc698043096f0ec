"""The open registry of domains: a name, or any importable module that exports what a domain exports.

    envs.register("gridworld", "my_package.gridworld")   # then envs.make("gridworld"), --env gridworld
    envs.domain("my_package.gridworld")                  # the same without registering: --env my_package.gridworld
    envs.domain("mo:deep-sea-treasure-v0")               # MO-Gymnasium, through envs/mo_gymnasium.py

`domain(name)` is the one lookup every `envs` function and the sweep go through. A domain is a
module (or any object, e.g. a `types.SimpleNamespace`) with these attributes:

* `ENV_CLASS` (required): an `envs.core.ModularEnvironment` subclass; its constructor takes `ENV_KWARGS`
  (a domain stepped on the host, `envs.host_env.HostEnv`, lists `num_envs` there);
* `REWARD_SETTINGS` (required): one or more module-reward settings, each a dict of params field -> value,
  setting 1 first (by convention the comparable one);
* `PROTOCOL` (optional, `envs.protocol.Protocol`): how the sweep runs it; `Protocol()` if absent;
* `ENV_KWARGS` (optional): constructor arguments that `envs.make` / `--env-set` accept;
* `check_relations(params)` (optional): raise a ValueError when fields contradict each other;
* `render(state, params, path)` (optional): one state to a PNG (`envs.render`);
* `draw(ax, state, params)` (optional): a state onto a matplotlib Axes; without it the sweep draws no GIFs;
* `map_layout(params)` (optional): `((x0, x1, y0, y1), [(x0, y0, x1, y1), ...])`, the extent of the
  arbitrator weight map and the walls drawn over it; without it the map spans the visited positions.
* `optimum(params, gamma=1.0)` (optional): the best global return discounted at gamma (1: undiscounted) any
  policy reaches with these params, or None where unknown; summary.md reports every agent's final return (and
  its discounted return, at the training discount) beside it (Deep Sea Treasure's);
* `true_front(params, gamma=1.0)` (optional): the Pareto front discounted at gamma, a list of vector returns
  (None where unknown at that discount); `--preset front` draws the agents' returns against it;
* `FRONT_IS_OPTIMAL` (optional, False if absent): True where `true_front` is the optimum (no policy's return
  lies beyond it: Deep Sea Treasure's), False where it is a reference a policy may beat (MO-Gymnasium's own
  approximations); the docs call the first "the true front" and the second a reference front.

`mo:<gym id>` resolves to `importlib.import_module("envs.mo_gymnasium").domain(gym_id)`, which
returns such an object (the MO-Gymnasium adapter).
"""

from __future__ import annotations

import importlib
from typing import Any

from envs.protocol import Protocol

BUILTIN = {
    "bunny_world": "envs.bunny_world",
    "racetrack": "envs.racetrack",
    "qbert": "envs.qbert",
    "qbert_ram": "envs.qbert_ram",
    "deep_sea_treasure": "envs.deep_sea_treasure",
}  # the pure-JAX port of mo:deep-sea-treasure-v0
MO_PREFIX = "mo:"
MO_MODULE = "envs.mo_gymnasium"

_registered: dict[str, str] = dict(BUILTIN)
_cache: dict[str, Any] = {}


def register(name: str, module: str) -> None:
    """Make `name` resolve to the importable module `module` (imported on first use, not now)."""
    if not isinstance(name, str) or not name or name.startswith(MO_PREFIX) or any(c.isspace() for c in name):
        raise ValueError(
            f"envs.register: name must be a non-empty string without spaces, not starting with "
            f"{MO_PREFIX!r}, got {name!r}."
        )
    if not isinstance(module, str) or not module:
        raise ValueError(
            f"envs.register({name!r}, ...): module must be an importable module path such as "
            f"'my_package.my_domain', got {module!r}."
        )
    if _registered.get(name, module) != module:
        raise ValueError(
            f"envs.register: {name!r} is already registered as {_registered[name]!r}; choose another name."
        )
    _registered[name] = module


def names() -> tuple[str, ...]:
    """The registered names (built-in domains first); any importable module path works as well."""
    return tuple(_registered)


def domain(name: str) -> Any:
    """The domain `name`: a registered name, an importable `package.module`, or `mo:<gym id>`.

    Raises a one-line ValueError when it cannot be found or lacks a required export.
    """
    if name in _cache:
        return _cache[name]
    if not isinstance(name, str) or not name:
        raise ValueError(f"environment name must be a non-empty string, got {name!r}.")
    if name.startswith(MO_PREFIX):
        found = _import(
            MO_MODULE,
            f"MO-Gymnasium domains ({MO_PREFIX}<gym id>) need the module {MO_MODULE}, which cannot be imported",
        ).domain(name[len(MO_PREFIX) :])
    else:
        path = _registered.get(name, name)
        if name not in _registered and "." not in name:
            raise ValueError(
                f"Unknown environment {name!r}; registered: {', '.join(_registered)}; or give an "
                "importable module path such as examples.treasure_grid (envs.register adds a name)."
            )
        found = _import(
            path,
            f"environment {name!r}: no module {path!r} can be imported (is its package on "
            "sys.path, e.g. run from the folder above it?)",
        )
    _check_exports(name, found)
    _cache[name] = found
    return found


def protocol(name: str) -> Protocol:
    """The domain's `PROTOCOL` (`Protocol()` when it declares none), checked against its settings."""
    found = domain(name)
    value = getattr(found, "PROTOCOL", None)
    if value is None:
        value = Protocol()
    elif not isinstance(value, Protocol):
        raise ValueError(f"{name}: PROTOCOL must be an envs.protocol.Protocol, got {type(value).__name__}.")
    num_modules = len(getattr(found.ENV_CLASS, "module_names", ())) or None
    return value.checked(name, len(found.REWARD_SETTINGS), num_modules)


def _import(path: str, missing: str) -> Any:
    try:
        return importlib.import_module(path)
    except ModuleNotFoundError as e:
        # Only the module itself (or a package above it) missing is "not found"; a missing import
        # inside it names that dependency instead.
        if e.name is not None and (path == e.name or path.startswith(e.name + ".")):
            raise ValueError(f"{missing}.") from None
        raise ValueError(f"{path} needs the package {e.name!r}, which is not installed ({e}).") from None


def _check_exports(name: str, found: Any) -> None:
    from envs.core import ModularEnvironment  # imported here: it starts JAX (gymnax)

    cls = getattr(found, "ENV_CLASS", None)
    if not (isinstance(cls, type) and issubclass(cls, ModularEnvironment)):
        raise ValueError(
            f"{name}: a domain must export ENV_CLASS, an envs.core.ModularEnvironment subclass; got {cls!r}."
        )
    if getattr(cls, "trainer_family", None) == "host" and "num_envs" not in getattr(found, "ENV_KWARGS", ()):
        raise ValueError(
            f"{name}: a domain of host games must list num_envs in ENV_KWARGS (the constructor's "
            f'arguments that envs.make and --num-envs pass), e.g. ENV_KWARGS = ("num_envs",).'
        )
    rows = getattr(found, "REWARD_SETTINGS", None)
    if not isinstance(rows, (tuple, list)) or not rows or not all(isinstance(r, dict) for r in rows):
        raise ValueError(
            f"{name}: a domain must export REWARD_SETTINGS, a non-empty tuple of dicts (params field "
            f"-> value), setting 1 first; got {rows!r}."
        )

"""The modular-environment API every domain shares.

It is gymnax 1.0's `Environment` (pure `reset`/`step` with auto-reset, frozen
`EnvParams`/`EnvState` dataclasses) plus what modular RL needs:

* the observation is an `Observation` pytree: the monolithic agent's input, the
  arbitrator's phi_AR(s) and one phi_i(s) per module;
* `info["module_rewards"]` (shape `[num_modules]`) carries the local rewards r_i
  beside the global reward that `step` returns;
* `module_names` names the modules in the order of those rewards;
* a params field that only the module rewards read is declared with `module_reward` (see there).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from gymnax.environments import environment, spaces


@struct.dataclass
class Observation:
    full: jax.Array  # the monolithic DDQN's input: everything the agent may see
    arbitrator: jax.Array  # phi_AR(s)
    modules: tuple[jax.Array, ...]  # phi_i(s), in the order of `module_names`


MODULE_REWARD = "module_reward"  # params field metadata: True when only the module rewards read the field


def module_reward(field: Any = dataclasses.MISSING) -> Any:
    """A params field that only the module rewards read, never the global reward or the dynamics:
    `finish_module_finish_reward: float = module_reward(bounded(15.0))`, or `module_reward(15.0)`.

    The sweep trains DDQN, which learns from the global reward alone, once per seed for all the reward
    settings when they differ in such fields only (`experiments.sweep.train.module_rewards_only_differ`);
    a setting that changes any unmarked field trains DDQN on every setting. Unmarked is always safe: it
    costs training time, never a wrong number."""
    if not isinstance(field, dataclasses.Field):
        field = dataclasses.field(default=field)
    return dataclasses.field(
        default=field.default, default_factory=field.default_factory, metadata={**field.metadata, MODULE_REWARD: True}
    )


def module_reward_fields(params: Any) -> frozenset[str]:
    """The names of the fields of a params dataclass (or instance) declared with `module_reward`."""
    return frozenset(f.name for f in dataclasses.fields(params) if f.metadata.get(MODULE_REWARD))


class ModularEnvironment(environment.Environment):
    """A gymnax environment with N reward modules and `num_actions` discrete actions.

    A domain declares `module_names`, `params_class` and `num_actions` (class attributes) and writes
    `reset_env`, `step_env` and `observation_space`; `default_params` is `params_class()` unless the
    domain overrides it (Bunny World: walls given to the constructor)."""

    module_names: tuple[str, ...] = ()
    params_class: type = environment.EnvParams

    @property
    def default_params(self) -> Any:
        return self.params_class()

    def action_space(self, params: Any = None) -> spaces.Discrete:
        return spaces.Discrete(self.num_actions)

    @property
    def num_modules(self) -> int:
        return len(self.module_names)

    def step(self, key: jax.Array, state: Any, action: Any, params: Any = None):
        """gymnax's auto-resetting step, with the input checks run before its jit.

        gymnax's `step` is jitted, so inside it every action is a tracer; checking here
        first also catches a concrete out-of-range action such as `env.step(key, state, 9)`.
        """
        params = self.default_params if params is None else params
        self.check_inputs(action, params)
        return super().step(key, state, action, params)

    def agent_position(self, state: Any) -> jax.Array:
        """The agent's (x, y) position, for maps of the arbitrator's weights."""
        raise NotImplementedError

    def preference(self, params: Any) -> jax.Array | None:
        """The preference vector [num_modules] an arbitrator may weigh the modules by (GM-Q's `equal.weights=
        "preference"`), or None: a domain whose global reward scalarises the modules' objectives (the MO domains:
        `weights @ r`) returns its weights. Given to the arbitrator's `act` alone, never to a module."""
        return None

    def check_inputs(self, action: Any, params: Any) -> None:
        """Trace-time checks of a step's inputs; raises a ValueError naming the problem.

        Only what is known while tracing can be checked: the params' type and
        shapes, the action's dtype and shape, and the action's value when it is a
        concrete number (not a tracer inside jit/vmap).
        """
        check_params(self, params)
        if action is None:
            return
        action = jnp.asarray(action) if not isinstance(action, jax.core.Tracer) else action
        if not jnp.issubdtype(action.dtype, jnp.integer):
            raise ValueError(
                f"{self.name}: action must be an integer index in [0, {self.num_actions}), got dtype {action.dtype}."
            )
        if action.shape != ():
            raise ValueError(
                f"{self.name}: step takes one scalar action per environment, got shape "
                f"{action.shape}; jax.vmap the step over a batch of environments."
            )
        if not isinstance(action, jax.core.Tracer):
            value = int(action)
            if not 0 <= value < self.num_actions:
                raise ValueError(
                    f"{self.name}: action {value} is out of range; valid actions are 0..{self.num_actions - 1}."
                )


def check_batched_actions(env: Any, action: Any, params: Any, action_names: tuple[str, ...] = ()) -> None:
    """`check_inputs` of an env that steps its `num_envs` games in one call (Qbert, MO-Gymnasium): params
    unbatched, one integer action per game, each in range when concrete (not a tracer)."""
    check_params(env, params)
    if action is None:
        return
    tracer = isinstance(action, jax.core.Tracer)
    action = action if tracer else jnp.asarray(action)
    if not jnp.issubdtype(action.dtype, jnp.integer):
        raise ValueError(f"{env.name}: actions must be integers, one per game, got dtype {action.dtype}.")
    if action.shape != (env.num_envs,):
        raise ValueError(
            f"{env.name}: step takes one action per game, shape ({env.num_envs},), got {action.shape}. "
            "This env is already batched (num_envs); do not jax.vmap it."
        )
    if not tracer and (int(action.min()) < 0 or int(action.max()) >= env.num_actions):
        names = f" ({', '.join(action_names)})" if action_names else ""
        raise ValueError(
            f"{env.name}: actions must be in 0..{env.num_actions - 1}{names}, got {np.asarray(action).tolist()}."
        )


def check_params(env: ModularEnvironment, params: Any) -> None:
    """Raise a ValueError if `params` is not one unbatched setting of this env's params."""
    if not isinstance(params, env.params_class):
        raise ValueError(
            f"{env.name}: params must be {env.params_class.__name__}, got "
            f"{type(params).__name__}; build them with envs.make(...) or envs.reward_settings(...)."
        )
    default = env.default_params
    for path, leaf in jax.tree_util.tree_leaves_with_path(params):
        expected = _leaf_at(default, path)
        if jnp.shape(leaf) != jnp.shape(expected):
            raise ValueError(
                f"{env.name}: params field {jax.tree_util.keystr(path)} has shape "
                f"{jnp.shape(leaf)}, expected {jnp.shape(expected)}. A batch of settings "
                "(e.g. envs.reward_settings(name)) must be jax.vmap-ped over, not passed whole."
            )


def _leaf_at(tree: Any, path: tuple) -> Any:
    for key in path:
        tree = getattr(tree, key.name) if hasattr(key, "name") else tree[key.idx]
    return tree


HOST_BATCH = "one env already steps a batch of num_envs games on the host. Build it with num_envs = (runs x games)."


def no_vmap(what: str, fix: str = HOST_BATCH):
    """Decorate a host call (ALE's FFI, an `io_callback`) so that `jax.vmap` raises "`what` cannot be
    jax.vmap-ped: `fix`" instead of handing one batch of host games a batch of handles or stepping them twice."""

    def decorate(fn):
        wrapped = jax.custom_batching.custom_vmap(fn)

        @wrapped.def_vmap
        def _rule(axis_size, in_batched, *args):
            raise ValueError(f"{what} cannot be jax.vmap-ped: {fix}")

        return wrapped

    return decorate

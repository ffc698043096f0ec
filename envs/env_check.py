"""`check_env(env, params)`: does an environment give the trainer what it relies on?

    import envs
    env, params = envs.make("examples.treasure_grid")
    envs.check_env(env, params)      # None, or an EnvCheckError naming the rule broken and what to change

The rules, in the order they are checked (each failure names its rule):

* `module_names`: a non-empty tuple of distinct strings, one per module reward;
* `num_actions`: an integer >= 1;
* `params`: `params` is one unbatched `env.params_class`;
* "no Python `if` on a traced value": `reset` and `step` trace under `jax.jit` (no `if`, `int()`,
  `float()` or numpy call on a value computed from the key, state, action or params: `jnp.where`,
  `jax.lax.cond`); the error names the env's own line that did it;
* `array state`: every leaf of the state (and of the observation and info) is an array: no strings or
  Python objects;
* `observation`: `reset` and `step` return an `envs.core.Observation` whose `full`, `arbitrator` and one
  `modules[i]` per module are finite numeric arrays of fixed shape (1-D float vectors on a pure-JAX env:
  the networks are MLPs), the same after a step as after a reset;
* `step outputs`: `step` returns gymnax 1.0's six-tuple (obs, state, reward, terminated, truncated, info)
  with a float reward and bool flags;
* `module_rewards`: `info["module_rewards"]` is a finite float array of shape `[num_modules]`;
* `final_observation`: `info["final_observation"]` is the step's observation before any auto-reset (the
  returned observation itself on a step that did not end the episode);
* `jit equals eager`: `reset` and `step` give the same numbers compiled and under `jax.disable_jit()`;
* `vmap over keys`: `jax.vmap` of `reset` / `step` over keys equals each key's call alone;
* `auto-reset`: the step that ends an episode returns a new episode's first state (`state.time == 0`);
* `terminated vs truncated`: an episode ends (truncated) once it reaches `params.max_steps_in_episode`, and
  `truncated` is set only there; a natural end is `terminated`;
* `action range`: a concrete out-of-range action is refused with an error.

`skip=("jit equals eager", "vmap over keys")` leaves out the two costly rules, for a domain whose own
tests check them more thoroughly.

An env with a `num_envs` attribute steps a batch of host-side games (Qbert's ALE games): every array
carries a leading `[num_envs]` axis, and the pure-JAX rules (jit equals eager, vmap, auto-reset,
terminated vs truncated) are not checked on it, since those games live outside JAX. A plain-Python
simulator (`envs.host_env.HostEnv`: MO-Gymnasium, Qbert on RAM, examples.forage) is held to the host
rules of `envs/host_check.py` instead: its outputs' shapes, reset seeding the games, final observations,
its episode cap, and snapshot/restore giving back the same games.
"""

from __future__ import annotations

import functools
import os
import re
import sys
import sysconfig
import traceback
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from envs.core import ModularEnvironment, Observation, check_params
from envs.host_env import HostEnv

ROLLOUT_CAP = 12  # the time limit the rollout rules run under: a short episode shows truncation cheaply
# The check's own programs (vmap, rollout) run once on a few steps: compiling them fast is what counts.
FAST_COMPILE = {"xla_backend_optimization_level": 0}


class EnvCheckError(ValueError):
    """An environment breaks a rule the trainer relies on; the message names the rule and the fix."""


def _fail(env: Any, rule: str, problem: str, fix: str) -> EnvCheckError:
    name = getattr(env, "name", type(env).__name__)
    return EnvCheckError(f"{name} breaks the rule '{rule}': {problem}; {fix}.")


SKIPPABLE = ("jit equals eager", "vmap over keys")  # the costly ones, which a domain's own tests may do better

# What JAX raises when Python asks a traced value for a concrete bool, int or numpy array (an `if`, `int()`,
# `np.asarray`): TracerBoolConversionError is a ConcretizationTypeError.
TRACER_ERRORS = (
    jax.errors.ConcretizationTypeError,
    jax.errors.TracerIntegerConversionError,
    jax.errors.TracerArrayConversionError,
)
TRACED_RULE = "no Python `if` on a traced value"
_TRACER_FIXES = {
    jax.errors.TracerBoolConversionError: "branch with jnp.where(cond, x, y) or jax.lax.cond(cond, f, g, ...), "
    "not a Python if / and / or / not",
    jax.errors.TracerIntegerConversionError: "index with the traced value itself (jnp.asarray(table)[i], "
    "jnp.take), not int() or a Python list",
    jax.errors.TracerArrayConversionError: "compute with jnp, not numpy, on traced values",
}
_OTHER_TRACER_FIX = (
    "keep traced values in jnp: no int() / float() / bool() of them, and branch with jnp.where or jax.lax.cond"
)
_LIBRARIES = ("jax", "jaxlib", "numpy", "flax", "gymnax")  # whose frames are not the env author's


def _library_dirs() -> tuple[str, ...]:
    dirs = [
        os.path.dirname(os.path.abspath(m.__file__)) + os.sep
        for m in map(sys.modules.get, _LIBRARIES)
        if m is not None and getattr(m, "__file__", None)
    ]
    return tuple(dirs) + (os.path.abspath(sysconfig.get_paths()["stdlib"]) + os.sep,)


def _user_line(error: BaseException) -> str:
    """' at FILE:LINE (`source`)' of the deepest traceback frame outside JAX, numpy, flax, gymnax, the standard
    library and this file: the env's own line that raised; '' when the traceback has none."""
    skip, here = _library_dirs(), os.path.abspath(__file__)
    for frame in reversed(traceback.extract_tb(error.__traceback__)):
        path = os.path.abspath(frame.filename)
        if path != here and not path.startswith(skip):
            shown = os.path.relpath(path) if path.startswith(os.getcwd() + os.sep) else path
            return f" at {shown}:{frame.lineno}" + (f" (`{frame.line.strip()}`)" if frame.line else "")
    return ""


def _traced(env: Any, fn: Callable[..., Any], *args: Any) -> Any:
    """`fn(*args)` (a jitted call), with JAX's tracer errors turned into the rule they break."""
    try:
        return fn(*args)
    except TRACER_ERRORS as e:
        fix = next((f for cls, f in _TRACER_FIXES.items() if isinstance(e, cls)), _OTHER_TRACER_FIX)
        raise _fail(
            env,
            TRACED_RULE,
            f"reset or step asked a traced value for a concrete value{_user_line(e)}: "
            f"{type(e).__name__} under jax.jit (the trainer jits and vmaps the env)",
            fix,
        ) from None  # the env's line is in the message; JAX's own stays in __context__
    except TypeError as e:
        if "not a valid JAX type" not in str(e):
            raise
        what = re.search(r"value of type (<class '[^']+'>) at output component (\S+),", str(e))
        where = f": a {what.group(1)} at {what.group(2)}" if what else f"{_user_line(e)}: {str(e).splitlines()[0]}"
        raise _fail(
            env,
            "array state",
            f"reset or step returned a leaf that is not an array{where}",
            "keep only arrays in the state, the observation and info (jnp.int32 codes for labels; "
            "no Python objects, no numpy RNGs)",
        ) from None


def check_env(
    env: ModularEnvironment,
    params: Any = None,
    key: jax.Array | None = None,
    compiler_options: dict[str, Any] | None = FAST_COMPILE,
    skip: Sequence[str] = (),
) -> None:
    """Raise an `EnvCheckError` on the first rule (module docstring) that `env` breaks; None if it keeps all.

    `params`: one setting (default: `env.default_params`); `compiler_options` go to the check's own jits;
    `skip`: rules of `SKIPPABLE` not to check (a domain whose own tests compare jit with eager and vmap
    with single envs over many steps, as Racetrack's and Bunny World's do).
    """
    unknown = sorted(set(skip) - set(SKIPPABLE))
    if unknown:
        raise ValueError(f"check_env: cannot skip {unknown}; skippable rules: {', '.join(SKIPPABLE)}.")
    if not isinstance(env, ModularEnvironment):
        raise _fail(
            env,
            "environment class",
            f"{type(env).__name__} is not an envs.core.ModularEnvironment",
            "subclass envs.core.ModularEnvironment (gymnax's Environment plus module_names)",
        )
    params = env.default_params if params is None else params
    key = jax.random.key(0) if key is None else key
    _check_names(env)
    try:
        check_params(env, params)
    except ValueError as e:
        raise _fail(env, "params", str(e), "pass one setting, e.g. envs.make(name)[1]") from None
    if isinstance(env, HostEnv):
        from envs import host_check  # it imports this module's helpers

        host_check.check_host_outputs(env)  # before any host call under JAX, whose errors name no method
    games = getattr(env, "num_envs", None)
    batch = () if games is None else (int(games),)
    k_reset, k_step, k_rest = jax.random.split(key, 3)
    action = jnp.zeros(batch, jnp.int32)
    if games is None:  # reset and step compiled as one program (the eager run below compares with it)
        reset, step = _traced(env, _jit(_reset_then_step, compiler_options), env, k_reset, k_step, action, params)
    else:  # host-side games: their own calls, in order
        reset = env.reset(k_reset, params)
        step = env.step(k_step, reset[1], action, params)
    _check_observation(env, reset[0], batch, "reset")
    _check_step(env, step, reset[0], batch)
    _check_action_range(env, k_step, reset[1], params, batch)
    if games is None:
        if "jit equals eager" not in skip:
            _check_jit_equals_eager(env, (reset, step), k_reset, k_step, action, params)
        if "vmap over keys" not in skip:
            _check_vmap(env, (reset, step), k_reset, k_step, k_rest, params, compiler_options)
        _check_rollout(env, k_rest, params, compiler_options)
    elif isinstance(env, HostEnv):  # a plain-Python simulator: its own rules (envs/host_check.py)
        host_check.check_host_rollouts(env, params, k_rest, compiler_options)


@functools.cache
def _jit_cached(fn: Any, options: tuple) -> Any:
    return jax.jit(fn, static_argnums=0, compiler_options=dict(options) or None)


def _jit(fn: Any, compiler_options: dict[str, Any] | None) -> Any:
    """`jax.jit(fn)` with the env (first argument) static, one per (fn, options): a second check of the same
    env with other params or keys compiles nothing new."""
    return _jit_cached(fn, tuple(sorted((compiler_options or {}).items())))


def _reset_then_step(
    env: ModularEnvironment, k_reset: jax.Array, k_step: jax.Array, action: jax.Array, params: Any
) -> tuple[Any, Any]:
    reset = env.reset(k_reset, params)
    return reset, env.step(k_step, reset[1], action, params)


def _check_names(env: ModularEnvironment) -> None:
    names = env.module_names
    if (
        not isinstance(names, tuple)
        or not names
        or not all(isinstance(n, str) and n for n in names)
        or len(set(names)) != len(names)
    ):
        raise _fail(
            env,
            "module_names",
            f"module_names is {names!r}",
            "set the class attribute module_names to a tuple of distinct module names, one per module "
            "reward, in the order of info['module_rewards']",
        )
    n = env.num_actions
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise _fail(env, "num_actions", f"num_actions is {n!r}", "return the number of discrete actions (>= 1)")


def _check_observation(env: ModularEnvironment, obs: Any, batch: tuple[int, ...], where: str) -> None:
    fix = (
        "return envs.core.Observation(full=..., arbitrator=..., modules=(phi_1, ..., phi_N)) with one array per module"
    )
    if not isinstance(obs, Observation):
        raise _fail(env, "observation", f"{where} returned a {type(obs).__name__} observation", fix)
    if not isinstance(obs.modules, tuple) or len(obs.modules) != env.num_modules:
        count = len(obs.modules) if isinstance(obs.modules, (tuple, list)) else type(obs.modules).__name__
        raise _fail(
            env,
            "observation",
            f"{where}: Observation.modules has {count} entries for "
            f"{env.num_modules} modules ({', '.join(env.module_names)})",
            fix,
        )
    views = [("full", obs.full), ("arbitrator", obs.arbitrator)] + [
        (f"modules[{i}]", m) for i, m in enumerate(obs.modules)
    ]
    for field, x in views:
        shape = getattr(x, "shape", None)
        if shape is None or not (jnp.issubdtype(x.dtype, jnp.number)):
            raise _fail(
                env,
                "observation",
                f"{where}: Observation.{field} is {type(x).__name__}, not a numeric array",
                "return a jnp array",
            )
        if batch:
            if tuple(shape[:1]) != batch:
                raise _fail(
                    env,
                    "observation",
                    f"{where}: Observation.{field} has shape {tuple(shape)}, expected a "
                    f"leading axis of num_envs={batch[0]}",
                    "one row per game",
                )
        elif len(shape) != 1 or not jnp.issubdtype(x.dtype, jnp.floating):
            raise _fail(
                env,
                "observation",
                f"{where}: Observation.{field} has shape {tuple(shape)} and dtype "
                f"{x.dtype}, expected a 1-D float vector",
                "flatten it (x.reshape(-1)) and cast it to float32: the networks are MLPs",
            )
        if not bool(jnp.all(jnp.isfinite(x))):
            raise _fail(
                env,
                "observation",
                f"{where}: Observation.{field} holds NaN or Inf",
                "keep observations finite (scale them to about [-1, 1])",
            )


def _check_step(env: ModularEnvironment, out: Any, obs0: Any, batch: tuple[int, ...]) -> None:
    if not isinstance(out, tuple) or len(out) != 6:
        raise _fail(
            env,
            "step outputs",
            f"step returned {type(out).__name__} of length {len(out) if isinstance(out, tuple) else '?'}",
            "return (obs, state, reward, terminated, truncated, info): subclass ModularEnvironment and "
            "implement step_env (gymnax's step adds truncation and auto-reset)",
        )
    obs, _, reward, terminated, truncated, info = out
    _check_observation(env, obs, batch, "step")
    if jax.tree.structure(obs) != jax.tree.structure(obs0) or any(
        a.shape != b.shape or a.dtype != b.dtype for a, b in zip(jax.tree.leaves(obs), jax.tree.leaves(obs0))
    ):
        raise _fail(
            env,
            "observation",
            "step's Observation differs in shape or dtype from reset's",
            "build both with the same get_obs",
        )
    reward = jnp.asarray(reward)
    if reward.shape != batch or not jnp.issubdtype(reward.dtype, jnp.floating):
        raise _fail(
            env,
            "step outputs",
            f"the reward has shape {reward.shape} and dtype {reward.dtype}, expected shape {batch} float",
            "return the global reward as a float32 scalar",
        )
    for flag, x in (("terminated", terminated), ("truncated", truncated)):
        x = jnp.asarray(x)
        if x.shape != batch or x.dtype != jnp.bool_:
            raise _fail(
                env,
                "step outputs",
                f"{flag} has shape {x.shape} and dtype {x.dtype}, expected shape {batch} bool",
                f"return {flag} as a bool scalar",
            )
    if not isinstance(info, dict) or "module_rewards" not in info:
        raise _fail(
            env,
            "module_rewards",
            "info has no 'module_rewards'",
            "put the module rewards r_1..r_N in info['module_rewards'] (shape [num_modules])",
        )
    r = jnp.asarray(info["module_rewards"])
    if r.shape != batch + (env.num_modules,) or not jnp.issubdtype(r.dtype, jnp.floating):
        raise _fail(
            env,
            "module_rewards",
            f"info['module_rewards'] has shape {r.shape} and dtype {r.dtype}, "
            f"expected shape {batch + (env.num_modules,)} float",
            "stack one float32 reward per module, in the order of module_names",
        )
    if not bool(jnp.all(jnp.isfinite(r))) or not bool(jnp.all(jnp.isfinite(reward))):
        raise _fail(env, "module_rewards", "a reward is NaN or Inf", "keep the rewards finite")
    final = info.get("final_observation")
    if not isinstance(final, Observation) or jax.tree.structure(final) != jax.tree.structure(obs):
        raise _fail(
            env,
            "final_observation",
            "info has no Observation 'final_observation'",
            "use gymnax's step (it adds the pre-reset observation), or add it yourself",
        )


def _check_action_range(
    env: ModularEnvironment, key: jax.Array, state: Any, params: Any, batch: tuple[int, ...]
) -> None:
    for bad in (env.num_actions, -1):
        action = jnp.full(batch, bad, jnp.int32)
        try:
            env.step(key, state, action, params)
        except Exception:  # noqa: BLE001 - any refusal will do; the env's own message says why
            continue
        raise _fail(
            env,
            "action range",
            f"step accepted the action {bad} (valid: 0..{env.num_actions - 1})",
            "call self.check_inputs(action, params) first in step_env, or keep ModularEnvironment.step",
        )


def _numbers(tree: Any) -> list[np.ndarray]:
    out = []
    for x in jax.tree.leaves(tree):
        if hasattr(x, "dtype") and jnp.issubdtype(x.dtype, jax.dtypes.prng_key):
            x = jax.random.key_data(x)
        out.append(np.asarray(x))
    return out


def _same(a: Any, b: Any) -> bool:
    xs, ys = _numbers(a), _numbers(b)
    return len(xs) == len(ys) and all(
        x.shape == y.shape
        and (np.allclose(x, y, rtol=1e-5, atol=1e-6) if np.issubdtype(x.dtype, np.inexact) else np.array_equal(x, y))
        for x, y in zip(xs, ys)
    )


def _check_jit_equals_eager(
    env: ModularEnvironment,
    compiled: tuple[Any, Any],
    k_reset: jax.Array,
    k_step: jax.Array,
    action: jax.Array,
    params: Any,
) -> None:
    compiled_reset, compiled_step = compiled
    with jax.disable_jit():
        eager_reset, eager_step = _reset_then_step(env, k_reset, k_step, action, params)
    for what, a, b in (("reset", compiled_reset, eager_reset), ("step", compiled_step, eager_step)):
        if not _same(a, b):
            raise _fail(
                env,
                "jit equals eager",
                f"{what} gives different numbers compiled and under jax.disable_jit()",
                "avoid Python control flow on traced values and host state (numpy RNGs, globals): use "
                "jnp.where / lax.cond and the key you are given",
            )


def _vmapped(
    env: ModularEnvironment, reset_keys: jax.Array, step_keys: jax.Array, actions: jax.Array, params: Any
) -> tuple[Any, Any]:
    obs, states = jax.vmap(env.reset, (0, None))(reset_keys, params)
    return (obs, states), jax.vmap(env.step, (0, 0, 0, None))(step_keys, states, actions, params)


def _check_vmap(
    env: ModularEnvironment,
    single: tuple[Any, Any],
    k_reset: jax.Array,
    k_step: jax.Array,
    key: jax.Array,
    params: Any,
    compiler_options: dict[str, Any] | None,
) -> None:
    """A batch of two keys, vmapped: its first member must equal `single`, the unbatched (reset, step) of
    the same keys and action 0 (one compile, no second run of the unbatched program)."""
    k_other, k_other_step = jax.random.split(key)
    reset_keys, step_keys = jnp.stack([k_reset, k_other]), jnp.stack([k_step, k_other_step])
    actions = jnp.asarray([0, 1 % env.num_actions], jnp.int32)

    try:
        batched = _jit(_vmapped, compiler_options)(env, reset_keys, step_keys, actions, params)
    except Exception as e:  # noqa: BLE001 - say which rule, keep the cause
        raise _fail(
            env,
            "vmap over keys",
            f"jax.vmap of reset/step raised {type(e).__name__}: {e}".replace("\n", " "),
            "write reset_env/step_env for one environment, with no Python branch on traced values",
        ) from e
    for what, b, a in zip(("reset", "step"), batched, single):
        if not _same(jax.tree.map(lambda x: x[0], b), a):
            raise _fail(
                env,
                "vmap over keys",
                f"the vmapped {what} of a key differs from the {what} of that key alone",
                "draw every random number from the key argument, and keep one environment's arrays unbatched",
            )


def _rollout(env_steps: tuple[ModularEnvironment, int], key: jax.Array, params: Any) -> tuple[jax.Array, ...]:
    """`steps` random actions from a reset: per step (terminated, truncated, obs == final_observation, state.time)."""
    env, steps = env_steps
    k_reset, k_steps = jax.random.split(key)
    obs, state = env.reset(k_reset, params)

    def step(carry, k):
        obs, state = carry
        k_act, k_env = jax.random.split(k)
        action = jax.random.randint(k_act, (), 0, env.num_actions)
        obs, state, _, terminated, truncated, info = env.step(k_env, state, action, params)
        same = jnp.all(
            jnp.stack(
                [jnp.all(a == b) for a, b in zip(jax.tree.leaves(obs), jax.tree.leaves(info["final_observation"]))]
            )
        )
        time = getattr(state, "time", jnp.zeros((), jnp.int32))
        return (obs, state), (terminated, truncated, same, time)

    return jax.lax.scan(step, (obs, state), jax.random.split(k_steps, steps))[1]


def _check_rollout(
    env: ModularEnvironment, key: jax.Array, params: Any, compiler_options: dict[str, Any] | None
) -> None:
    """Random actions under a short time limit: the auto-reset, final_observation and truncation rules."""
    cap = ROLLOUT_CAP
    if hasattr(params, "max_steps_in_episode"):
        cap = min(int(params.max_steps_in_episode), ROLLOUT_CAP)
        params = params.replace(max_steps_in_episode=cap)
    steps = 2 * cap + 2
    terminated, truncated, same, time = (
        np.asarray(x) for x in _traced(env, _jit(_rollout, compiler_options), (env, steps), key, params)
    )
    length = 0
    for t in range(steps):
        length += 1
        done = terminated[t] or truncated[t]
        if truncated[t] and length < cap:
            raise _fail(
                env,
                "terminated vs truncated",
                f"step {length} of an episode is truncated, before the time limit max_steps_in_episode={cap}",
                "report a natural end as terminated; truncated is for the time limit only",
            )
        if length >= cap and not done:
            raise _fail(
                env,
                "terminated vs truncated",
                f"an episode reached its time limit max_steps_in_episode={cap} without ending",
                "count steps in state.time (gymnax's is_truncated ends the episode there)",
            )
        if not done and not same[t]:
            raise _fail(
                env,
                "final_observation",
                f"info['final_observation'] differs from the observation on step "
                f"{length}, which did not end the episode",
                "final_observation is the step's own observation, before any auto-reset",
            )
        if done and time[t] != 0:
            raise _fail(
                env,
                "auto-reset",
                f"the step that ended an episode returned a state with time {time[t]}",
                "return the next episode's first state on a done step (gymnax's step does)",
            )
        if done:
            length = 0

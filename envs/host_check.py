"""The rules `envs.check_env` adds for a domain stepped on the host (`envs.host_env.HostEnv`).

Its games live outside JAX, so the pure-JAX rules (jit equals eager, vmap over keys) cannot hold; these
say instead what the trainer relies on of a simulator, in the order they are checked:

* `host outputs`: the simulator's `reset`, `step`, `restart` and `extras` return one row per game, of the
  declared widths (`observation_size`, `module_names`, `extra_columns`), numbers (called directly, outside
  JAX, so that the error names the method rather than an XLA callback);
* `reset seeds the games`: `reset` with the same key, then the same actions, gives the same numbers (a run
  is reproducible from its key: every random generator is seeded in `reset(seeds)`);
* `final_observation`: `info["final_observation"]` is the step's own observation where no episode ended;
* `episode cap`: no episode runs past `episode_cap` steps without ending (the test games stop there);
* `snapshot restores the games` (a simulator with `snapshot` / `restore` only): after `restore(snapshot())`
  the same actions give the same numbers again (a resumed run continues on the very same games).

The rollouts are one jitted `lax.scan` of `HOST_ROLLOUT_STEPS` random vector steps at most (fewer when two
episode caps fit in fewer).
"""

from __future__ import annotations

from typing import Any

import jax
import numpy as np

from envs.env_check import _fail, _jit
from envs.host_env import HostEnv

HOST_ROLLOUT_STEPS = 120  # vector steps per rollout: past two episode caps of a short domain, cheap on a long one


def check_host_outputs(env: HostEnv) -> None:
    """The rule `host outputs` (before anything runs under JAX)."""
    calls, e = env.calls, env.num_envs
    try:
        token, _ = calls.reset(np.uint32(0), np.arange(e, dtype=np.int32))
        for _ in range(2):  # the step's own outputs, and those after any restart it made
            token, _ = calls.step(token, np.zeros(e, np.int32))
        calls.rows(calls.simulator.restart(np.ones(e, bool)), calls.d, "restart", "observations")  # all at once
    except ValueError as error:
        raise _fail(
            env,
            "host outputs",
            str(error).removeprefix(f"{env.name}: ").rstrip("."),
            "return numpy arrays with one row per game: obs [E, observation_size], reward [E], module_rewards "
            "[E, len(module_names)], terminated and truncated bool [E] (envs/host_env.py)",
        ) from None


def check_host_rollouts(env: HostEnv, params: Any, key: jax.Array, compiler_options: dict[str, Any] | None) -> None:
    """The rules after `host outputs` (module docstring), on jitted rollouts of random actions."""
    k_reset, k_steps, k_more = jax.random.split(key, 3)
    steps = min(2 * env.episode_cap + 2, HOST_ROLLOUT_STEPS)
    rollout = _jit(_rollout, compiler_options)
    first = [rollout((env, steps), env.reset(k_reset, params)[1], k_steps, params) for _ in range(2)]
    if not _same(first[0][1], first[1][1]):
        raise _fail(
            env,
            "reset seeds the games",
            "two resets with the same key, then the same actions, gave different numbers",
            "seed every random generator of the games in reset(seeds) (np.random.default_rng(seed)) and "
            "keep nothing of an earlier run outside what reset sets",
        )
    state, (obs, final, _, _, terminated, truncated) = first[1]
    _check_endings(env, np.asarray(obs), np.asarray(final), np.asarray(terminated), np.asarray(truncated))
    if env.resumable:
        blob = env.snapshot()
        after = rollout((env, steps), state, k_more, params)[1]
        env.restore(blob)
        if not _same(after, rollout((env, steps), state, k_more, params)[1]):
            raise _fail(
                env,
                "snapshot restores the games",
                "after restore(snapshot()) the same actions gave different numbers",
                "put everything the games hold in snapshot() (positions, clocks, the state of every "
                "random generator) and set all of it in restore(blob)",
            )


def _rollout(env_steps: tuple[HostEnv, int], state: Any, key: jax.Array, params: Any) -> tuple[Any, tuple]:
    """`steps` vector steps of random actions from `state`: per step (obs, final obs, reward, module rewards,
    terminated, truncated)."""
    env, steps = env_steps

    def step(state: Any, k: jax.Array) -> tuple[Any, tuple]:
        k_act, k_env = jax.random.split(k)
        action = jax.random.randint(k_act, (env.num_envs,), 0, env.num_actions)
        obs, state, reward, terminated, truncated, info = env.step(k_env, state, action, params)
        return state, (obs.full, info["final_observation"].full, reward, info["module_rewards"], terminated, truncated)

    return jax.lax.scan(step, state, jax.random.split(key, steps))


def _same(a: Any, b: Any) -> bool:
    return all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


def _check_endings(
    env: HostEnv, obs: np.ndarray, final: np.ndarray, terminated: np.ndarray, truncated: np.ndarray
) -> None:
    """obs, final [T, E, D]; terminated, truncated [T, E]."""
    done = terminated | truncated
    kept = done[:, :, None] | (obs == final)
    if not kept.all():
        t, game = (int(i) for i in np.argwhere(~kept.all(axis=2))[0])
        raise _fail(
            env,
            "final_observation",
            f"on step {t + 1} game {game} did not end, yet info['final_observation'] "
            "differs from the observation returned",
            "keep HostEnv.step's final_observation (the step's own observation, before any restart)",
        )
    length = np.zeros(done.shape[1], np.int64)
    for t in range(done.shape[0]):
        length = np.where(done[t], 0, length + 1)
        if (length >= env.episode_cap).any():
            game = int(np.argmax(length >= env.episode_cap))
            raise _fail(
                env,
                "episode cap",
                f"game {game} played {env.episode_cap} steps without ending (episode_cap={env.episode_cap})",
                "end an episode truncated at its time limit, and set episode_cap to that limit",
            )

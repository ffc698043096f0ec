"""A simulator written in plain Python as a modular domain: numpy games in one class, the JAX plumbing here once.

    class Forage(HostSimulator):                # numpy only: E games at once
        module_names, num_actions, observation_size, episode_cap = ("eat", "flee"), 5, 6, 50
        def reset(self, seeds): ...             # int [E] -> obs [E, D]: every game anew, seeded
        def step(self, actions): ...            # int32 [E] -> obs [E, D], reward [E], module_rewards [E, M],
                                                #              terminated [E], truncated [E]
        def restart(self, done): ...            # bool [E] -> obs [E, D]: a new episode of each game in `done`

    class ForageEnv(HostEnv):                   # the domain's ENV_CLASS
        simulator_class = Forage

`HostEnv` is an `envs.core.ModularEnvironment` of the "host" trainer family (`gracias_jax.families.host`): the
trainer's `jit`/`lax.scan` reach the simulator through one `jax.experimental.io_callback(ordered=False)` per
reset and per vector step, all E games in it, ordered by a token that `HostState` threads reset -> step ->
step (an unordered call with a data dependency: `ordered=True` cannot be vmapped, and `pure_callback` must
never step a game, since XLA may drop a call whose output is unused or hoist it out of a loop). Each call
returns the token and ONE packed float32 array (`HostCalls`): every further output array of a host call
adds its own fixed cost to every call (benchmarks/mo_host_call.py times the call as it is: docs/benchmarks.md).
`jax.vmap` of either call raises (`envs.core.no_vmap`): the E games are the batch, and a grid's runs go one after
another on the same games.

What the simulator promises (`envs.check_env` checks each):

* `reset(seeds)` starts every game from its seed (the trainer derives the seeds from its key, so a run is
  reproducible: the same key, the same games); later episodes continue each game's own random stream;
* `step(actions)` returns the step's own observations (before any restart), the global reward, the module
  rewards in the order of `module_names`, and which games ended: `terminated` (a natural end) or
  `truncated` (the time limit, at most `episode_cap` steps, bootstrapped through);
* `restart(done)` starts a new episode of each game that ended; the env returns those first observations
  to act on and keeps the true last ones in `info["final_observation"]` (the replay's next observation):
  the auto-reset of every domain here, written once in `HostCalls.step`;
* optionally `snapshot() -> bytes` and `restore(blob)`: everything the games hold (positions, random
  generators), so that a run resumed from a checkpoint continues on the very same games
  (`gracias_jax.grids.one_by_one`); without them a resumed run gets new games;
* optionally `extras()`: per-game numbers read beside every observation (`extra_columns`, e.g. Qbert's
  lives), and `close()`.

The reward settings act on the JAX side: the default params are `HostParams`, whose `module_scales[i]`
multiplies module i's reward (`HostEnv.rewards`); a domain needing more overrides `rewards` (MO-Gymnasium:
the global reward is `weights @ r`) or `step` itself (Qbert: module rewards decomposed from the score).
Constants of the simulation are its constructor's arguments (`ENV_KWARGS`), not params: params never
reach the host.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from gymnax.environments import spaces
from jax.experimental import io_callback

from envs.core import ModularEnvironment, Observation, check_batched_actions, check_params, module_reward, no_vmap
from gracias_jax.fields import FLOATS, bounded


class HostSimulator:
    """A batch of `num_envs` games stepped in numpy on the host (module docstring); subclass it."""

    module_names: tuple[str, ...] = ()  # one per module reward, in the order of `step`'s module_rewards
    num_actions: int = 0  # discrete actions 0..num_actions-1
    action_names: tuple[str, ...] = ()  # optional: named in the refusal of an out-of-range action
    observation_size: int = 0  # D: each game's observation is a float vector [D]
    observation_bounds: tuple[float, float] = (-np.inf, np.inf)  # the observation_space's (low, high)
    episode_cap: int = 0  # the most steps an episode lasts (its time limit): bounds the greedy test games
    extra_columns: tuple[str, ...] = ()  # names of `extras()`' per-game numbers
    # False: `step` returns None for the module rewards, and the env computes them in JAX (Qbert's decomposition).
    module_rewards_on_host: bool = True

    def __init__(self, num_envs: int) -> None:
        self.num_envs = num_envs

    def reset(self, seeds: np.ndarray) -> np.ndarray:
        """Start every game anew from its seed (int [E]); its first observations, float [E, D]."""
        raise NotImplementedError

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray, np.ndarray]:
        """One action per game (int32 [E]): (obs [E, D] before any restart, reward [E], module_rewards [E, M],
        terminated bool [E], truncated bool [E])."""
        raise NotImplementedError

    def restart(self, done: np.ndarray) -> np.ndarray:
        """A new episode of every game where `done` (bool [E]); obs [E, D], read in the rows of `done` alone."""
        raise NotImplementedError

    def extras(self) -> np.ndarray:
        """float [E, len(extra_columns)]: per-game numbers of the current position (read after each call)."""
        return np.zeros((self.num_envs, 0), np.float32)

    def close(self) -> None:
        """Release what the games hold (the simulator is unusable afterwards)."""


class HostStep(NamedTuple):
    """One vector step as the JAX side sees it, unpacked from the host call's one array."""

    token: jax.Array  # uint32: the next host call's input
    obs: jax.Array  # float32 [E, D]: what to act on next (a new episode's first where one ended)
    final_obs: jax.Array  # float32 [E, D]: the step's own observations, before any restart
    reward: jax.Array  # float32 [E]
    module_rewards: jax.Array | None  # float32 [E, M]; None when the simulator leaves them to the env
    terminated: jax.Array  # bool [E]
    truncated: jax.Array  # bool [E]
    extras: jax.Array  # float32 [E, X]: `extras()` beside final_obs
    next_extras: jax.Array  # float32 [E, X]: `extras()` beside obs (after the restarts)


class HostCalls:
    """The two host calls of a simulator: their numpy bodies (`reset`, `step`: the simulator's outputs checked
    and packed into one float32 array) and their JAX side (`jax_reset`, `jax_step`: the io_callbacks)."""

    def __init__(self, simulator: HostSimulator, name: str) -> None:
        self.simulator, self.name = simulator, name
        s = simulator
        self.e, self.d, self.x = int(s.num_envs), int(s.observation_size), len(s.extra_columns)
        self.m = len(s.module_names) if s.module_rewards_on_host else 0
        token = jax.ShapeDtypeStruct((), jnp.uint32)
        first = jax.ShapeDtypeStruct((self.e, self.d + self.x), jnp.float32)
        packed = jax.ShapeDtypeStruct((self.e, 2 * self.d + 1 + self.m + 2 + 2 * self.x), jnp.float32)

        @no_vmap(f"{name}.reset")
        def jax_reset(token_in: jax.Array, seeds: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
            token_out, x = io_callback(self.reset, (token, first), token_in, seeds, ordered=False)
            return token_out, x[:, : self.d], x[:, self.d :]

        @no_vmap(f"{name}.step")
        def jax_step(token_in: jax.Array, actions: jax.Array) -> HostStep:
            token_out, x = io_callback(self.step, (token, packed), token_in, actions, ordered=False)
            d, m, k = self.d, self.m, 2 * self.d + 1 + self.m  # k: the column of `terminated`
            return HostStep(
                token_out,
                x[:, :d],
                x[:, d : 2 * d],
                x[:, 2 * d],
                x[:, 2 * d + 1 : k] if m else None,
                x[:, k] > 0.5,
                x[:, k + 1] > 0.5,
                x[:, k + 2 : k + 2 + self.x],
                x[:, k + 2 + self.x :],
            )

        self.jax_reset, self.jax_step = jax_reset, jax_step

    def reset(self, token: np.ndarray, seeds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(token + 1, float32 [E, D + X]: the first observations and their extras)."""
        obs = self.rows(self.simulator.reset(np.asarray(seeds)), self.d, "reset", "observations")
        return np.asarray(token + 1, np.uint32), self._with_extras(obs)

    def step(self, token: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(token + 1, float32 [E, 2D + 1 + M + 2 + 2X]: the observations to act on next, the true last ones, the
        reward, the module rewards, terminated, truncated, the extras at the last and at the next observations)."""
        sim = self.simulator
        out = sim.step(np.asarray(actions))
        if not isinstance(out, tuple) or len(out) != 5:
            raise ValueError(
                f"{self.name}: step must return (obs, reward, module_rewards, terminated, truncated), "
                f"got {type(out).__name__}{f' of length {len(out)}' if isinstance(out, tuple) else ''}."
            )
        obs, reward, module_rewards, terminated, truncated = out
        last = self.rows(obs, self.d, "step", "observations")
        reward = self.rows(reward, None, "step", "reward")
        terminated = self.rows(terminated, None, "step", "terminated", bool)
        truncated = self.rows(truncated, None, "step", "truncated", bool)
        if self.m:
            module_rewards = self.rows(module_rewards, self.m, "step", "module_rewards")
        elif module_rewards is not None:
            raise ValueError(f"{self.name}: module_rewards_on_host is False, so step returns None for them.")
        extras = self._extras()
        done = terminated | truncated
        first, next_extras = last, extras
        if done.any():  # the same-step auto-reset: act on the new episodes, keep the true last observations
            first = np.where(done[:, None], self.rows(sim.restart(done), self.d, "restart", "observations"), last)
            next_extras = np.where(done[:, None], self._extras(), extras) if self.x else extras
        parts = [first, last, reward[:, None]] + ([module_rewards] if self.m else [])
        parts += [terminated[:, None], truncated[:, None], extras, next_extras]
        return np.asarray(token + 1, np.uint32), np.concatenate(parts, axis=1, dtype=np.float32)

    def _with_extras(self, obs: np.ndarray) -> np.ndarray:
        return (
            np.concatenate([obs, self._extras()], axis=1, dtype=np.float32) if self.x else np.asarray(obs, np.float32)
        )

    def _extras(self) -> np.ndarray:
        return self.rows(self.simulator.extras(), self.x, "extras", "extras")

    def rows(self, value: Any, width: int | None, method: str, what: str, dtype: Any = None) -> np.ndarray:
        """`value` as an array of one row per game ([E] or [E, width]), or a ValueError naming the method."""
        x = np.asarray(value) if dtype is None else np.asarray(value).astype(dtype, copy=False)
        shape = (self.e,) if width is None else (self.e, width)
        if x.shape != shape or (dtype is None and not np.issubdtype(x.dtype, np.number) and x.dtype != bool):
            raise ValueError(
                f"{self.name}: {type(self.simulator).__name__}.{method} returned {what} of shape "
                f"{x.shape} and dtype {x.dtype}, expected shape {shape} (one row per game), numbers."
            )
        return x


@struct.dataclass
class HostParams:
    """A host domain's reward settings: `module_scales[i]` multiplies module i's reward (`HostEnv.rewards`)."""

    # only the module rewards read it: DDQN trains once per seed for settings that differ here alone
    module_scales: tuple = module_reward(bounded((1.0,), kind=FLOATS, lo=0, lo_open=True))


@struct.dataclass
class HostState:
    token: jax.Array  # uint32: threads the host calls in order
    obs: jax.Array  # float32 [E, D]: the current observations
    episode_return: jax.Array  # float32 [E]: global reward so far this episode
    episode_length: jax.Array  # int32 [E]


class HostEnv(ModularEnvironment):
    """The `ModularEnvironment` of a `HostSimulator` (module docstring): `num_envs` games, every array with
    that leading axis. A subclass names its `simulator_class` (its `module_names` become the class's); the
    constructor takes `num_envs` and the simulator's own arguments."""

    simulator_class: type[HostSimulator] = HostSimulator
    params_class: type = HostParams
    trainer_family = "host"  # gracias_jax.make_trainer: E host games per run, MLP learners (gracias_jax.families.host)

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        simulator = cls.__dict__.get("simulator_class")
        if simulator is not None and "module_names" not in cls.__dict__:
            cls.module_names = tuple(simulator.module_names)  # what the registry and the sweep read of a class

    def __init__(self, num_envs: int = 1, **simulator_args: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"{self.name}: num_envs must be an integer >= 1, got {num_envs!r}.")
        self.num_envs = int(num_envs)
        self.simulator = sim = self.make_simulator(**simulator_args)
        for what in ("num_actions", "observation_size", "episode_cap"):
            value = getattr(sim, what)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{self.name}: {type(sim).__name__}.{what} must be an integer >= 1, got {value!r}.")
        self.module_names = tuple(sim.module_names)
        self.calls = HostCalls(self.simulator, self.name)

    def make_simulator(self, **simulator_args: Any) -> HostSimulator:
        """The games: `simulator_class(num_envs, **simulator_args)`."""
        return self.simulator_class(self.num_envs, **simulator_args)

    @property
    def num_actions(self) -> int:
        return int(self.simulator.num_actions)

    @property
    def episode_cap(self) -> int:
        """The most steps an episode lasts: the host family's test games stop there."""
        return int(self.simulator.episode_cap)

    @property
    def default_params(self) -> Any:
        params = self.params_class()
        if hasattr(params, "module_scales") and len(params.module_scales) != self.num_modules:
            params = params.replace(module_scales=(1.0,) * self.num_modules)
        return params

    @classmethod
    def check_relations(cls, params: Any) -> None:
        """One scale per module (`envs.check` calls this when the domain exports no `check_relations`)."""
        scales, names = getattr(params, "module_scales", None), cls.module_names
        if scales is not None and names and len(scales) != len(names):
            raise ValueError(
                f"module_scales has {len(scales)} entries; {cls.__name__} has {len(names)} modules "
                f"({', '.join(names)}): write module_scales=({', '.join(['1.0'] * len(names))})."
            )

    def observation_space(self, params: Any = None) -> spaces.Box:
        """One game's observation (arrays returned carry a leading `num_envs` axis)."""
        low, high = self.simulator.observation_bounds
        return spaces.Box(low, high, (int(self.simulator.observation_size),), jnp.float32)

    def observation(self, x: jax.Array) -> Observation:
        """The learners' views of the observations x [E, D]: every module, the arbitrator and DDQN see the one
        vector (override to give each module its own phi_i, in JAX)."""
        return Observation(full=x, arbitrator=x, modules=(x,) * self.num_modules)

    def get_obs(self, state: Any, params: Any = None, key: Any = None) -> Observation:
        """The observation of `state`'s games (gymnax's hook; what `reset` and `step` return)."""
        return self.observation(state.obs)

    def reset_seeds(self, key: jax.Array) -> jax.Array:
        """The per-game seeds `reset(key, ...)` gives the simulator (int32 [num_envs])."""
        return jax.random.randint(key, (self.num_envs,), 0, np.iinfo(np.int32).max, jnp.int32)

    def host_reset(self, key: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        """Every game reset from `key`'s seeds: (token, obs [E, D], extras [E, X])."""
        return self.calls.jax_reset(jnp.zeros((), jnp.uint32), self.reset_seeds(key))

    def host_step(self, token: jax.Array, action: jax.Array) -> HostStep:
        """One vector step of the games, after `token`'s call."""
        return self.calls.jax_step(token, jnp.asarray(action, jnp.int32))

    def reset(self, key: jax.Array, params: Any = None) -> tuple[Observation, HostState]:
        params = self.default_params if params is None else params
        check_params(self, params)
        token, obs, _ = self.host_reset(key)
        zeros = jnp.zeros((self.num_envs,), jnp.float32)
        return self.observation(obs), HostState(token, obs, zeros, zeros.astype(jnp.int32))

    def step(self, key: jax.Array, state: HostState, action: jax.Array, params: Any = None):
        """Step all games once (`key` unused: each game draws from its own generator, seeded at `reset`); the
        gymnax 1.0 six-tuple, every array batched."""
        params = self.default_params if params is None else params
        self.check_inputs(action, params)
        out = self.host_step(state.token, action)
        reward, module_rewards, info = self.rewards(out, params)
        done = out.terminated | out.truncated
        episode_return, episode_length = state.episode_return + reward, state.episode_length + 1
        info = dict(
            info,
            module_rewards=module_rewards,
            episode_return=episode_return,
            episode_length=episode_length,
            final_observation=self.observation(out.final_obs),
        )
        state = HostState(out.token, out.obs, jnp.where(done, 0.0, episode_return), jnp.where(done, 0, episode_length))
        return self.observation(out.obs), state, reward, out.terminated, out.truncated, info

    def rewards(self, out: HostStep, params: Any) -> tuple[jax.Array, jax.Array, dict[str, jax.Array]]:
        """(global reward [E], module rewards [E, M], more info): the simulator's, module i's scaled by
        `params.module_scales[i]` where the params have them."""
        scales = getattr(params, "module_scales", None)
        module_rewards = (
            out.module_rewards
            if scales is None
            else out.module_rewards * jnp.stack([jnp.asarray(s, jnp.float32) for s in scales])
        )
        return out.reward, module_rewards, {}

    def check_inputs(self, action: Any, params: Any) -> None:
        """Trace-time checks: params unbatched, one integer action per game, in range when concrete."""
        check_batched_actions(self, action, params, tuple(self.simulator.action_names))

    @property
    def resumable(self) -> bool:
        """Whether the games can be saved with a checkpoint (the simulator has `snapshot` and `restore`)."""
        sim = self.simulator
        return callable(getattr(sim, "snapshot", None)) and callable(getattr(sim, "restore", None))

    def snapshot(self) -> bytes:
        """Everything the games hold (`simulator.snapshot()`), for `gracias_jax.grids.one_by_one`'s checkpoints."""
        if not self.resumable:
            raise NotImplementedError(f"{self.name}: {type(self.simulator).__name__} has no snapshot() / restore().")
        return self.simulator.snapshot()

    def restore(self, blob: bytes) -> None:
        """The games of `snapshot()`."""
        if not self.resumable:
            raise NotImplementedError(f"{self.name}: {type(self.simulator).__name__} has no snapshot() / restore().")
        self.simulator.restore(blob)

    def close(self) -> None:
        self.simulator.close()

"""MO-Gymnasium environments as modular domains: `--env mo:<id>`, e.g. `mo:deep-sea-treasure-v0`.

    env, params = envs.make("mo:resource-gathering-v0", num_envs=8)   # 8 games on the host
    obs, state = env.reset(key, params)                              # obs.full [8, D]
    obs, state, r, terminated, truncated, info = env.step(key, state, actions, params)   # actions int [8]

MO-Gymnasium (the Farama Foundation's `mo-gymnasium`, the `[mo]` extra) returns a vector reward,
one entry per objective; here module i learns objective i's reward, scaled by the reward
setting's `module_scales[i]`, and the global reward (the arbitrator's and DDQN's) is the linear
scalarisation `weights @ r` of the raw vector (`--env-set weights=(...)`, default all ones, as
MO-Gymnasium's `LinearReward`).

* **Batched, on the host, like Qbert on RAM**: a plain-Python simulator (`envs.host_env`, whose
  `HostEnv` holds the io_callback, the token and the packed outputs). One env object owns `num_envs`
  MO-Gymnasium games (Python objects, `MOGames`); `reset`/`step` take and return arrays with that
  leading axis, one host call per vector step. Do not `jax.vmap` them (it raises).
* **Auto-reset in the same step**, as gymnax: a game whose episode ended is reset at once, the
  returned observation is the new episode's first and `info["final_observation"]` holds the true
  last one (what the replay stores as next observation). Reset seeds come from the key
  (`reset_seeds`); later episodes of a game continue that game's own RNG, as `env.reset()` does.
  The games are not saved with a checkpoint: a resumed run gets new ones.
* **Observations** are flattened (`Discrete(n)` one-hot, as `gymnasium.spaces.flatten`; `Box` to one
  vector) and every element whose bounds are both finite is scaled to [0, 1] by
  (x - low) / (high - low); an element with an infinite bound (or high == low) is passed through
  unscaled. Every module, the arbitrator and DDQN see that one vector.
* **Episodes** end at termination or the env's own time limit (truncation, bootstrapped through);
  an id registered without a time limit gets `DEFAULT_EPISODE_CAP` steps (gymnasium's `TimeLimit`).
* **Reward settings**: setting 1 is every module at its own scale; setting k + 1 (k = 1..M)
  multiplies objective k's module reward by `SCALE_UP` (x10), so the paper's sensitivity
  experiment (one module's scale changed at a time) means the same thing here.

Refused before anything compiles (`domain(id)` raises `UnsupportedEnv`, one line saying why): ids
that are not registered, are not multi-objective (no `reward_space`), have non-`Discrete` actions,
non-flat observations (images, `Dict`, `Tuple`), or need a package that is not installed.
"""

from __future__ import annotations

import functools
import types
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs.host_env import HostEnv, HostSimulator, HostState, HostStep
from envs.protocol import Protocol
from gracias_jax.fields import FLOATS, bounded

INSTALL_HINT = 'pip install -e ".[mo]"  (or: pip install "mo-gymnasium>=1.3,<1.4")'
DEFAULT_EPISODE_CAP = 1000  # steps, for ids registered without a time limit (e.g. fruit-tree, fishwood)
DEFAULT_EPISODES = 200  # training episodes per run by default (no paper budget for these envs)
SCALE_UP = 10.0  # the factor of settings 2..M+1 on one objective's module reward
ENV_KWARGS = ("num_envs", "max_episode_steps")
# Ids whose `env.unwrapped.pareto_front(gamma=1.0)` is every undiscounted return a policy can reach that is
# not dominated (checked for these; `optimum` says None for every other id).
KNOWN_FRONTS = ("deep-sea-treasure-v0", "deep-sea-treasure-concave-v0")
# Ids whose `env.unwrapped.pareto_front(gamma)` gives the discounted front (MO-Gymnasium 1.3; minecart's is its
# own approximation, resource-gathering's the expected returns of its six candidate policies: references a policy
# may beat, as Envelope does on minecart; only KNOWN_FRONTS' are the optimum, `FRONT_IS_OPTIMAL`).
DISCOUNTED_FRONTS = KNOWN_FRONTS + ("minecart-v0", "resource-gathering-v0")
# The MO domains' discount and exploration (their PROTOCOL; the pure-JAX deep_sea_treasure's too). The discount is
# MORL-Baselines' benchmark default, gamma = 0.99 (Felten et al. 2023, "A Toolkit for Reliable Benchmarking and
# Research in Multi-Objective Reinforcement Learning"), whose evaluation (morl_baselines/common/evaluation.py)
# scores discounted vector returns; the paper's 0.9 (its Tables 5, 6) is for its own domains. Epsilon falls to its
# end value over a tenth of the run's training env steps.
MO_DISCOUNT = 0.99
MO_CONFIG = dict(module_gamma=MO_DISCOUNT, arbitrator_gamma=MO_DISCOUNT)
MO_EXPLORATION_FRACTION = 0.1


class UnsupportedEnv(ValueError):
    """An MO-Gymnasium id this adapter cannot run; the message is one line saying why."""


@struct.dataclass
class MOParams:
    """The scalarisation and the module reward scales, one entry per objective (tuples of floats, so a
    setting's params are a pytree of scalars)."""

    weights: tuple = bounded((1.0,), kind=FLOATS)  # global reward = weights @ r (MO-Gymnasium's LinearReward)
    module_scales: tuple = bounded((1.0,), kind=FLOATS, lo=0, lo_open=True)  # module i learns module_scales[i] * r_i


def require_mo() -> Any:
    try:
        import mo_gymnasium
    except ImportError as err:
        raise UnsupportedEnv(
            f"mo: environments need mo-gymnasium, which is not installed; install it: {INSTALL_HINT}"
        ) from err
    return mo_gymnasium


def _make(env_id: str, max_episode_steps: int | None = None) -> Any:
    """One MO-Gymnasium game, as `mo_gymnasium.make` builds it (the registered wrappers and time limit)."""
    mo = require_mo()
    import warnings

    with warnings.catch_warnings():  # gymnasium's deprecation/checker warnings, once per game otherwise
        warnings.simplefilter("ignore")
        return mo.make(env_id, max_episode_steps=max_episode_steps)


@functools.cache
def describe(env_id: str) -> dict[str, Any]:
    """What the adapter needs to know about `env_id` (spaces, objectives, time limit), or `UnsupportedEnv`."""
    require_mo()
    import gymnasium as gym

    where = f"mo:{env_id}"
    if env_id not in gym.registry:
        known = sorted(k for k, s in gym.registry.items() if "mo_gymnasium" in str(s.entry_point))
        raise UnsupportedEnv(f"{where}: no such registered environment; MO-Gymnasium's ids: {', '.join(known)}.")
    try:
        game = _make(env_id)
    except (ImportError, gym.error.DependencyNotInstalled) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise UnsupportedEnv(f"{where} needs a package that is not installed ({first}).") from None
    try:
        reward_space = getattr(game.unwrapped, "reward_space", None)
        action, observation = game.action_space, game.observation_space
        limit = gym.registry[env_id].max_episode_steps
    finally:
        game.close()
    if reward_space is None or len(getattr(reward_space, "shape", ()) or ()) != 1:
        raise UnsupportedEnv(
            f"{where} is not a multi-objective environment (no vector reward_space); use an MO-Gymnasium id."
        )
    if not isinstance(action, gym.spaces.Discrete):
        raise UnsupportedEnv(
            f"{where} has {_kind(action)} actions ({action}); GRACIAS's modules are DQNs over Discrete actions."
        )
    if isinstance(observation, gym.spaces.Discrete):
        low, high, dim = None, None, int(observation.n)
    elif isinstance(observation, gym.spaces.Box) and len(observation.shape) == 1:
        low, high, dim = (
            np.asarray(observation.low, np.float64),
            np.asarray(observation.high, np.float64),
            int(observation.shape[0]),
        )
    else:
        shape = getattr(observation, "shape", None)
        what = (
            "image" if isinstance(observation, gym.spaces.Box) and len(shape) == 3 else "non-flat"
        ) + f" observations ({type(observation).__name__}{'' if shape is None else ' ' + str(shape)})"
        raise UnsupportedEnv(f"{where} has {what}; only a flat Box(n) or Discrete observation is supported.")
    return dict(
        env_id=env_id,
        num_objectives=int(reward_space.shape[0]),
        num_actions=int(action.n),
        observation=observation,
        low=low,
        high=high,
        obs_dim=dim,
        time_limit=limit,
        episode_cap=limit or DEFAULT_EPISODE_CAP,
    )


def _kind(space: Any) -> str:
    import gymnasium as gym

    return "continuous (Box)" if isinstance(space, gym.spaces.Box) else type(space).__name__


def scaling(low: np.ndarray | None, high: np.ndarray | None, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """(offset, factor) with flat = (x - offset) * factor: [0, 1] where both bounds are finite and differ,
    the raw value elsewhere (offset 0, factor 1)."""
    if low is None:  # Discrete: one-hot is already in [0, 1]
        return np.zeros(dim, np.float32), np.ones(dim, np.float32)
    finite = np.isfinite(low) & np.isfinite(high) & (high > low)
    offset = np.where(finite, low, 0.0)
    factor = np.where(finite, 1.0 / np.where(finite, high - low, 1.0), 1.0)
    return offset.astype(np.float32), factor.astype(np.float32)


class MOGames(HostSimulator):
    """`n` MO-Gymnasium games stepped one after another in one host call (`envs.host_env`): the vector reward
    is the module rewards (the env weighs and scales them in JAX, `MOGymnasium.rewards`)."""

    def __init__(self, info: dict[str, Any], n: int, max_episode_steps: int | None = None) -> None:
        super().__init__(n)
        cap = max_episode_steps or (None if info["time_limit"] else info["episode_cap"])
        self.games = [_make(info["env_id"], cap) for _ in range(n)]
        space = info["observation"]
        self.discrete = int(space.start) if info["low"] is None else None  # Discrete(n, start)
        self.offset, self.factor = scaling(info["low"], info["high"], info["obs_dim"])
        self.module_names = tuple(f"objective_{i}" for i in range(info["num_objectives"]))
        self.num_actions, self.observation_size = info["num_actions"], info["obs_dim"]
        self.episode_cap = int(max_episode_steps or info["episode_cap"])

    def flat(self, observation: Any) -> np.ndarray:
        """One observation as the agent sees it: `gymnasium.spaces.flatten`'s vector (Discrete one-hot), scaled."""
        if self.discrete is not None:
            x = np.zeros(self.offset.shape, np.float32)
            x[int(observation) - self.discrete] = 1.0
            return x
        return (np.asarray(observation, np.float32).reshape(-1) - self.offset) * self.factor

    def reset(self, seeds: np.ndarray) -> np.ndarray:
        return np.stack([self.flat(game.reset(seed=int(s))[0]) for game, s in zip(self.games, seeds)])

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(obs, the vector rewards' sum (unweighted), the vector rewards [E, M], terminated, truncated)."""
        n, m = len(self.games), len(self.module_names)
        rewards, terminated, truncated = np.zeros((n, m), np.float32), np.zeros(n, bool), np.zeros(n, bool)
        last = np.zeros((n,) + self.offset.shape, np.float32)
        for i, (game, a) in enumerate(zip(self.games, actions.tolist())):
            obs, r, terminated[i], truncated[i], _ = game.step(a)
            rewards[i] = r
            last[i] = self.flat(obs)
        return last, rewards.sum(axis=1), rewards, terminated, truncated

    def restart(self, done: np.ndarray) -> np.ndarray:
        """A new episode of each game in `done`, continuing the game's own RNG (as `env.reset()` does)."""
        first = np.zeros((len(self.games),) + self.offset.shape, np.float32)
        for i in np.flatnonzero(done):
            first[i] = self.flat(self.games[i].reset()[0])
        return first

    def close(self) -> None:
        for game in self.games:
            game.close()


MOState = HostState  # token, obs, episode_return, episode_length


class MOGymnasium(HostEnv):
    """`num_envs` games of one MO-Gymnasium id; module i is objective i. Built per id by `domain(id)`."""

    params_class = MOParams
    env_id: str = ""

    def __init__(self, num_envs: int = 1, max_episode_steps: int | None = None) -> None:
        if max_episode_steps is not None and (
            not isinstance(max_episode_steps, (int, np.integer)) or max_episode_steps < 1
        ):
            raise ValueError(
                f"mo:{self.env_id}: max_episode_steps must be an integer >= 1 or None (the env's own "
                f"limit), got {max_episode_steps!r}."
            )
        self.info = describe(self.env_id)
        super().__init__(num_envs, max_episode_steps=max_episode_steps)

    def make_simulator(self, max_episode_steps: int | None = None) -> MOGames:
        return MOGames(self.info, self.num_envs, max_episode_steps)

    @property
    def num_objectives(self) -> int:
        return self.info["num_objectives"]

    @property
    def name(self) -> str:
        return f"mo:{self.env_id}"

    @property
    def default_params(self) -> MOParams:
        return MOParams(weights=(1.0,) * self.num_objectives, module_scales=(1.0,) * self.num_objectives)

    def preference(self, params: Any) -> jax.Array:
        """The global reward's weights: GM-Q's w with `equal.weights="preference"` (`envs.core`)."""
        return jnp.stack([jnp.asarray(w, jnp.float32) for w in params.weights])

    def rewards(self, out: HostStep, params: MOParams) -> tuple[jax.Array, jax.Array, dict[str, jax.Array]]:
        """The global reward `weights @ r` and module i's `module_scales[i] * r_i` of the vector reward r [E, M],
        itself in `info["reward_vector"]`."""
        vector = out.module_rewards
        reward = vector @ jnp.stack([jnp.asarray(w, jnp.float32) for w in params.weights])
        module_rewards = vector * jnp.stack([jnp.asarray(s, jnp.float32) for s in params.module_scales])
        return reward, module_rewards, dict(reward_vector=vector)


def reward_settings(num_objectives: int) -> tuple[dict[str, tuple[float, ...]], ...]:
    """Setting 1: every module at its own scale; setting k + 2: objective k's module reward x SCALE_UP (k from 0)."""
    rows = [(1.0,) * num_objectives]
    rows += [tuple(SCALE_UP if j == k else 1.0 for j in range(num_objectives)) for k in range(num_objectives)]
    return tuple(dict(module_scales=row) for row in rows)


def render(state: MOState, params: Any, path: str, env_index: int = 0) -> str:
    """Save game `env_index`'s observation, as the agent sees it (flat and scaled), as a bar chart PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    del params
    obs = np.asarray(state.obs)[env_index]
    fig = Figure(figsize=(4, 3), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.bar(np.arange(obs.size), obs)
    ax.set_xlabel("observation element")
    ax.set_title(
        f"game {env_index}: step {int(np.asarray(state.episode_length)[env_index])}, "
        f"return {float(np.asarray(state.episode_return)[env_index]):g}",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path)
    return path


@functools.cache
def true_front(env_id: str, gamma: float = 1.0) -> tuple[tuple[float, ...], ...] | None:
    """The env's own Pareto front at discount `gamma` (`env.unwrapped.pareto_front(gamma)`, MO-Gymnasium 1.3):
    undiscounted (gamma 1) for an id of `KNOWN_FRONTS`, discounted for one of `DISCOUNTED_FRONTS`; None for any
    other id."""
    if env_id not in (KNOWN_FRONTS if gamma == 1.0 else DISCOUNTED_FRONTS):
        return None
    game = _make(env_id)
    try:
        return tuple(tuple(float(x) for x in point) for point in game.unwrapped.pareto_front(gamma=gamma))
    finally:
        game.close()


def optimum(env_id: str, params: MOParams, gamma: float = 1.0) -> float | None:
    """The best global return (`params.weights @ r` summed over an episode, discounted at `gamma`; 1: undiscounted)
    any policy of `env_id` reaches: the front's best point. None where the front is unknown, or for a weight below 0
    (a dominated return can then score more than every point of the front)."""
    points = true_front(env_id, gamma)
    w = np.asarray(params.weights, np.float64)
    if points is None or np.any(w < 0):
        return None
    return max(float(w @ np.asarray(p)) for p in points)


@functools.cache
def domain(env_id: str) -> types.SimpleNamespace:
    """What a domain module exports (`envs/__init__.py`), for MO-Gymnasium id `env_id`; refuses an id this
    adapter cannot run (`UnsupportedEnv`, one line) before anything is built or compiled."""
    info = describe(env_id)
    m = info["num_objectives"]
    env_class = type(
        f"MOGymnasium[{env_id}]",
        (MOGymnasium,),
        dict(env_id=env_id, module_names=tuple(f"objective_{i}" for i in range(m))),
    )

    def check_relations(params: MOParams) -> None:
        for field in ("weights", "module_scales"):
            if len(getattr(params, field)) != m:
                raise ValueError(
                    f"{field} has {len(getattr(params, field))} entries; {env_id} has {m} objectives, "
                    f"write {field}=({', '.join(['1.0'] * m)})."
                )

    return types.SimpleNamespace(
        ENV_CLASS=env_class,
        ENV_KWARGS=ENV_KWARGS,
        REWARD_SETTINGS=reward_settings(m),
        render=render,
        check_relations=check_relations,
        NUM_OBJECTIVES=m,
        EPISODE_CAP=info["episode_cap"],
        HAS_TIME_LIMIT=info["time_limit"] is not None,
        optimum=functools.partial(optimum, env_id),  # (params, gamma=1) -> the best global return, or None (unknown)
        # (params, gamma=1) -> the front's points, None where unknown at that discount
        true_front=None if env_id not in DISCOUNTED_FRONTS else (lambda params, gamma=1.0: true_front(env_id, gamma)),
        FRONT_IS_OPTIMAL=env_id in KNOWN_FRONTS,
        # The domain's protocol (envs.protocol.Protocol, as every domain's): epochs of 10 episodes of the time
        # limit (an upper bound on an episode's length), DEFAULT_EPISODES training episodes per run; setting 2
        # (objective 0's module reward x10) is the incomparable one; the MO discount and exploration (MO_CONFIG).
        PROTOCOL=Protocol(
            episodes=DEFAULT_EPISODES,
            typical_episode_length=info["episode_cap"],
            comparable=1,
            incomparable=2,
            pretrain_module=0,
            config=dict(MO_CONFIG),
            exploration_fraction=MO_EXPLORATION_FRACTION,
        ),
    )

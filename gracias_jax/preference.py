"""Preference-conditioned agents: one training that serves every preference of a multi-objective domain.

    config = gj.make_config(agent="gracias_pc")          # or arbiq_pc, ddqn_pc (`gracias_jax.agents`)
    trainer = gj.make_trainer(config, env)               # env: deep_sea_treasure, mo:<id> (an env with a preference)
    learners, _ = trainer.train(key, env_params)
    metrics = trainer.evaluate(learners, env_params.replace(weights=omega), key)   # greedy at preference omega

On an MO domain the global reward is `omega . r` for the vector reward r. A conditioned agent draws omega
afresh for every training episode and learns from the scalarised reward of the episode's omega; its
arbitrator (and DDQN's one net) sees omega beside the state, so one set of learners serves every omega:

* **the env wrapper** `Conditioned(env, draw)`: omega lives in the env state, drawn at every (auto-)reset
  from Dirichlet(1) (uniform on the simplex) when `draw`, else the params' `weights` (the test games: a
  trainer's test env is the fixed one, so `evaluate` at params with `weights=omega` is the greedy policy at
  omega). The global reward is `omega . info["reward_vector"]`; the observation's `arbitrator` and `full`
  views get omega appended, its `modules` views never do: the modules learn one objective each, whatever
  omega is, and no module's input or loss ever depends on it;
* **relabelling** `relabel`: each transition of the arbitrator's minibatch (and of DDQN's, whose one net reads
  omega) is also learnt under `TrainConfig.preference_relabel` other preferences drawn from Dirichlet(1), its
  reward recomputed as omega' . r from the stored reward vector and omega replaced in both its observation and
  its next one (Envelope Q-learning's relabelling, Yang et al. 2019, without its envelope max over omega').

Any arbitrator trains conditioned through the same seam: the actor mu(s, omega), the critic Q(s, omega, w) of
DDPG, TD3 or SAC, Arbi-Q's index net Q(s, omega, i) are their own networks on the longer observation.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import chex
import jax
import jax.numpy as jnp
from flax import struct

from gracias_jax.arbitrators.base import ArbitratorMinibatch
from gracias_jax.replay import Minibatch


def draw(key: jax.Array, batch: tuple[int, ...], num_objectives: int) -> jax.Array:
    """Preferences [*batch, M] from Dirichlet(1): uniform on the simplex."""
    return jax.random.dirichlet(key, jnp.ones((num_objectives,), jnp.float32), batch)


def with_preference(obs: Any, omega: jax.Array) -> Any:
    """`obs` (an `envs.core.Observation`) with omega appended to the arbitrator's and the monolithic views; the
    modules' views unchanged."""

    def append(x: jax.Array) -> jax.Array:
        return jnp.concatenate([x, jnp.broadcast_to(omega, x.shape[:-1] + omega.shape[-1:])], axis=-1)

    return obs.replace(full=append(obs.full), arbitrator=append(obs.arbitrator))


@struct.dataclass
class PreferenceState:
    env: Any  # the wrapped env's state
    omega: jax.Array  # [M], or [E, M] for an env of E batched games
    episode_return: jax.Array  # the scalarised return so far ([] or [E]): batched games' info["episode_return"]


class Conditioned:
    """An MO env whose global reward is omega . r, omega in the state and in the arbitrator's and DDQN's views
    (module docstring). Everything else is the wrapped env's (gymnax's wrappers delegate alike)."""

    def __init__(self, env: Any, draw: bool) -> None:
        if env.preference(env.default_params) is None:
            raise ValueError(
                f"a preference-conditioned agent needs a multi-objective domain whose global reward is "
                f"weights @ r (deep_sea_treasure, mo:<id>); {env.name} declares no preference."
            )
        self.env, self.draw = env, draw
        self.num_objectives = int(jnp.shape(env.preference(env.default_params))[0])

    # omega is appended to the views: the wrapped env's compact observation (`gracias_jax.replay.flat`) would drop it
    compact_obs = expand_obs = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)

    def fixed(self) -> Conditioned:
        """The same games at omega = the params' weights (what a conditioned trainer's test games play)."""
        return Conditioned(self.env, draw=False)

    @property
    def batch(self) -> tuple[int, ...]:
        """() for one pure-JAX game, (E,) for an env of E batched games (the host family's)."""
        n = getattr(self.env, "num_envs", None)
        return () if n is None else (int(n),)

    def omega(self, key: jax.Array, params: Any) -> jax.Array:
        if self.draw:
            return draw(key, self.batch, self.num_objectives)
        return jnp.broadcast_to(self.env.preference(params), self.batch + (self.num_objectives,))

    def begin(self, obs: Any, state: Any, key: jax.Array, params: Any) -> tuple[Any, PreferenceState]:
        """New games' conditioned observation and state: a new omega for each (`omega`), no return yet."""
        omega = self.omega(key, params)
        return with_preference(obs, omega), PreferenceState(state, omega, jnp.zeros(omega.shape[:-1], jnp.float32))

    def scalarised(self, info: dict[str, Any], omega: jax.Array) -> jax.Array:
        return jnp.sum(info["reward_vector"] * omega, axis=-1)

    # What every family steps: reset and the auto-resetting step (a new omega for every new episode).

    def reset(self, key: jax.Array, params: Any = None) -> tuple[Any, PreferenceState]:
        params = self.env.default_params if params is None else params
        k_env, k_omega = jax.random.split(key)
        obs, state = self.env.reset(k_env, params)
        return self.begin(obs, state, k_omega, params)

    def step(self, key: jax.Array, state: PreferenceState, action: Any, params: Any = None) -> tuple:
        params = self.env.default_params if params is None else params
        k_env, k_omega = jax.random.split(key)
        obs, env_state, _, terminated, truncated, info = self.env.step(k_env, state.env, action, params)
        reward = self.scalarised(info, state.omega)
        done = terminated | truncated
        episode_return = state.episode_return + reward
        omega = jnp.where(done[..., None], self.omega(k_omega, params), state.omega)
        info = dict(
            info,
            final_observation=with_preference(info["final_observation"], state.omega),
            episode_return=episode_return,
        )
        new = PreferenceState(env_state, omega, jnp.where(done, 0.0, episode_return))
        return with_preference(obs, omega), new, reward, terminated, truncated, info

    # Pure-JAX games' test loop (`families.vector.VmapRuns`) and rollouts step without the auto-reset.

    def reset_env(self, key: jax.Array, params: Any) -> tuple[Any, PreferenceState]:
        k_env, k_omega = jax.random.split(key)
        obs, state = self.env.reset_env(k_env, params)
        return self.begin(obs, state, k_omega, params)

    def step_env(self, key: jax.Array, state: PreferenceState, action: Any, params: Any) -> tuple:
        obs, env_state, _, terminated, info = self.env.step_env(key, state.env, action, params)
        reward = self.scalarised(info, state.omega)
        new = dataclasses.replace(state, env=env_state, episode_return=state.episode_return + reward)
        return with_preference(obs, state.omega), new, reward, terminated, info

    def is_truncated(self, state: PreferenceState, params: Any) -> jax.Array:
        return self.env.is_truncated(state.env, params)

    def get_obs(self, state: PreferenceState, params: Any = None, key: Any = None) -> Any:
        """Batched games' current observations (`families.batched_games` acts on them)."""
        return with_preference(self.env.get_obs(state.env), state.omega)

    def agent_position(self, state: PreferenceState) -> jax.Array:
        return self.env.agent_position(state.env)


def conditioned(env: Any, test_env: Any = None) -> tuple[Conditioned, Conditioned]:
    """(the training env, omega drawn per episode; the test env, omega = the params' weights): the test games
    are `test_env`'s (host games) or `env`'s own (pure-JAX games, vmapped copies)."""
    return Conditioned(env, draw=True), Conditioned(env if test_env is None else test_env, draw=False)


# --------------------------------------------------------------------------------------------
# Relabelling: every sampled transition also learnt under other preferences


def relabelled(
    obs: jax.Array, next_obs: jax.Array, reward_vector: jax.Array, key: jax.Array, copies: int
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(obs, next_obs, reward) [B * (1 + copies), ...]: each transition of the batch [B, D + M] first under its own
    omega (its observation's last M entries), then under `copies` preferences drawn from Dirichlet(1), omega
    replaced in both observations and the reward omega' . r."""
    b, m = reward_vector.shape
    chex.assert_shape([obs, next_obs], (b, None))
    own = obs[:, -m:]
    omegas = jnp.concatenate([own[:, None], draw(key, (b, copies), m)], axis=1)  # [B, 1 + copies, M]

    def under(x: jax.Array) -> jax.Array:
        state = jnp.broadcast_to(x[:, None, :-m], (b, 1 + copies, x.shape[1] - m))
        return jnp.concatenate([state, omegas], axis=-1).reshape(b * (1 + copies), -1)

    reward = jnp.sum(reward_vector[:, None] * omegas, axis=-1).reshape(-1)
    return under(obs), under(next_obs), reward


def repeat(x: jax.Array, copies: int) -> jax.Array:
    """x [B, ...] -> [B * (1 + copies), ...], each row repeated in place (as `relabelled` lays its rows)."""
    return jnp.repeat(x, 1 + copies, axis=0)


def relabel(batch: Minibatch, key: jax.Array, copies: int, modules_read_preference: bool) -> Minibatch:
    """The minibatch with the arbitrator's transitions (and, if `modules_read_preference`, DDQN's: its one net
    reads omega) each learnt under its own and `copies` more preferences (`relabelled`); the modules of a modular
    agent never read omega, and keep their minibatches."""
    if copies == 0:
        return batch
    k_arbitrator, k_modules = jax.random.split(key)
    if batch.arbitrator is not None:
        a = batch.arbitrator
        obs, next_obs, reward = relabelled(a.obs, a.next_obs, a.reward_vector, k_arbitrator, copies)
        batch = dataclasses.replace(
            batch,
            arbitrator=ArbitratorMinibatch(
                obs, repeat(a.weights, copies), reward, repeat(a.terminated, copies), next_obs, reward_vector=None
            ),
        )
    if modules_read_preference:
        keys = jax.random.split(k_modules, batch.obs.shape[0])
        obs, next_obs, reward = jax.vmap(relabelled, (0, 0, 0, 0, None))(
            batch.obs, batch.next_obs, batch.reward_vector, keys, copies
        )
        batch = dataclasses.replace(
            batch,
            obs=obs,
            next_obs=next_obs,
            reward=reward,
            action=jax.vmap(repeat, (0, None))(batch.action, copies),
            terminated=jax.vmap(repeat, (0, None))(batch.terminated, copies),
        )
    return dataclasses.replace(batch, reward_vector=None)

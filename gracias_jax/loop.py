"""The one trainer of every domain: `make_loop(agent, replay, batching) -> Trainer`.

    trainer = gj.make_trainer(config, env)                   # any domain: vector, ALE or host games (`families`)
    learners, metrics = jax.jit(trainer.train)(key, env_params)
    runner = trainer.init(key, env_params); runner, metrics = trainer.epoch(runner, env_params, 0)

Which seams an env trains on is its own `trainer_family` class attribute, a `TrainerFamily` or its
name in `gracias_jax.families` (absent: "vector"), so this package imports no env.

One training step (`train_step` below), top to bottom, the same on every domain:

1. act and step: `batching.act_and_step` asks the agent for (w, action) in each game (`Agent.act`:
   argmax_a sum_i w_i Q_i(phi_i(s), a), the arbitrator's w epsilon-explored) and steps the games;
2. replay add: `memory.add` writes the step's transitions (module inputs, rewards, w);
3. once `learning_starts` env steps have passed: `memory.sample` draws one independent minibatch per
   learner, and `update` takes one gradient step of the K modules (`QLearner`, Double-DQN on each
   module's own reward) and then of the arbitrator (its own `update`, on the global reward and the
   executed w); under prioritised replay (`config.replay`) each learner weighs its loss by its row of the
   minibatch's importance weights, and `memory.set_priorities` takes every learner's TD errors back; a
   preference-conditioned agent (`gracias_jax.preference`) first relabels the minibatch of each learner that
   reads the preference (the arbitrator, DDQN-PC's net) with `preference_relabel` more preferences each.

Two seams hold what differs between the domains, each a small protocol with one implementation per
family of domains (`gracias_jax.families` names which an env gets):

* **the replay seam** (`gracias_jax.replay.ReplaySeam`: `init`, `add(memory, Step)`, `sample(memory,
  key, batch_size) -> Minibatch`): `replay.flat.FlatReplay`, a flat store of every transition's module
  inputs, rewards and arbitrator fields (one or E per step); `replay.frames.FrameReplay`, a ring of
  single frames whose stacks are rebuilt at sampling time; either wrapped by
  `replay.prioritized.Prioritized` (proportional prioritised replay, one row of priorities per learner; the
  one seam with `set_priorities`) when `config.replay == "prioritized"` (`families.make_trainer` wraps it);
* **the batching seam** (`BatchingSeam` below: reset, act-and-step, test games): `families.vector.VmapRuns`, one
  game per run (a grid vmaps whole runs from outside); `families.batched_games.BatchedGames`, E games of one
  batched ALE env per run (one update per vector step of E env steps), test games on a second env;
  `families.host.HostBatchedGames`, the same for E games stepped on the host (MO-Gymnasium, Qbert's RAM).

A "runner" is one run's whole state (learners, replay, games, key), the carry of its scans.

The rest is the same for every domain (one layout, so no domain replays another's streams):

* **Keys.** `init`: k_env, k_modules, k_arbitrator, carry = split(key, 4); every train step:
  carry, k_act, k_env, k_update = split(carry, 4), the arbitrator's `update` given fold_in(k_update,
  ARBITRATOR_KEY); every epoch's test games: carry, k_test = split(carry).
* **Epsilon.** An epoch's `epsilon` metric is the one its last train step acted with.
* **Losses.** `module_loss` and `arbitrator_loss` are the epoch's summed losses / max(updates, 1),
  and `updates` (learning updates in the epoch, float32) is reported for every domain.

The learning rule (`update`: the modules' `QLearner`, then the arbitrator's own `update`) exists once, here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, Self

import chex
import jax
import jax.numpy as jnp
import optax
from flax import struct

from gracias_jax import preference
from gracias_jax.agent import Agent, Learners, check_pretrained, init_learners
from gracias_jax.agents import AGENTS
from gracias_jax.cpu_rng import unroll_threefry_on_cpu
from gracias_jax.learners import QBatch
from gracias_jax.replay import Minibatch, ReplaySeam, Step
from gracias_jax.replay.prioritized import check_update

# --------------------------------------------------------------------------------------------
# The learning rule, once for every domain


# The arbitrator's update key is the step's update key folded with this. fold_in(k, i) is split(k, n)[i], and a
# draw of n values reads k's counters 0..n-1 (jax_threefry_partitionable): the largest uint32 is a counter no
# minibatch draw reaches: the arbitrator's key is none of the sampling's, and deriving it moves no draw.
ARBITRATOR_KEY = 0xFFFFFFFF
RELABEL_KEY = 0xFFFFFFFE  # the relabelling's preferences (a conditioned agent's): likewise no minibatch draw's


def update(
    agent: Agent, learners: Learners, batch: Minibatch, key: jax.Array
) -> tuple[Learners, jax.Array, jax.Array, jax.Array | None]:
    """One gradient step of every learner, each on its own minibatch: (learners, module losses [K], arbitrator
    loss, TD errors). `key`: the step's update key (the one its minibatch was sampled with).

    A minibatch with importance weights (prioritised replay, `gracias_jax.replay.prioritized`) gives each learner
    its own row of them and returns every learner's TD errors [rows, B] (the modules', then the arbitrator's if it
    learns: what sets each row's priorities); a uniform one (weights None) computes what it always did, TD errors
    None."""
    c = agent.config
    weighted = batch.importance_weights is not None
    q_batch = QBatch(batch.obs, batch.action, batch.reward, c.module_gamma * (1.0 - batch.terminated), batch.next_obs)
    td: jax.Array | None = None  # every learner's TD errors [rows, B] (weighted updates only)
    with jax.named_scope("module_update"):
        if batch.importance_weights is not None:
            modules, module_loss, module_td = agent.modules.update_weighted(
                learners.modules, q_batch, batch.importance_weights[: agent.num_modules]
            )
            td = module_td
        else:
            modules, module_loss = agent.modules.update(learners.modules, q_batch)
    chex.assert_shape(module_loss, (agent.num_modules,))  # one loss per module (the epoch sums them per step)
    arbitrator, arbitrator_loss = learners.arbitrator, jnp.zeros(())
    if agent.arbitrator.learns:
        b = batch.arbitrator  # its importance_weights: the minibatch's last row, or None
        if b is None:
            raise ValueError(
                f"the replay seam gave no arbitrator minibatch, and arbitrator {agent.arbitrator.label!r} "
                "learns: a ReplaySeam's sample must fill Minibatch.arbitrator for a learning arbitrator."
            )
        with jax.named_scope("arbitrator_update"):
            out = agent.arbitrator.update(
                arbitrator, b, c.arbitrator_gamma * (1.0 - b.terminated), jax.random.fold_in(key, ARBITRATOR_KEY)
            )
        if weighted:  # (state, loss, td [B]), or a ValueError naming the arbitrator
            arbitrator, arbitrator_loss, arbitrator_td = check_update(agent.arbitrator, out)
            td = jnp.concatenate([module_td, arbitrator_td[None]])
        else:
            arbitrator, arbitrator_loss = out[0], out[1]
    chex.assert_rank(arbitrator_loss, 0)
    return Learners(modules, arbitrator), module_loss, arbitrator_loss, td


# --------------------------------------------------------------------------------------------
# The env-batching seam: how runs, games and test episodes are laid out


class BatchingSeam(Protocol):
    """How acting is batched: `families.vector.VmapRuns` (vector domains), `families.batched_games.BatchedGames`
    (one ALE env, E games), `families.host.HostBatchedGames` (E host games). The keys are the trainer's, the
    same for every domain."""

    @property
    def num_games(self) -> int: ...  # games stepped per train step (one "vector step"); config counts are env steps
    @property
    def max_test_steps(self) -> int | None: ...  # None: every test episode runs to its end

    def reset(self, key: jax.Array, env_params: Any) -> tuple[Any, Any]: ...  # (obs, env_state)
    def runner(self, learners: Learners, memory: Any, obs: Any, env_state: Any, key: jax.Array) -> Any: ...
    def act_and_step(
        self, agent: Agent, runner: Any, k_act: jax.Array, k_env: jax.Array, epsilon: jax.Array, env_params: Any
    ) -> tuple[Any, Step, dict[str, jax.Array]]: ...
    def test_reset(self, key: jax.Array, env_params: Any) -> tuple[Any, Any]: ...  # test games' (obs, state)
    # (obs, state, r, terminated, truncated, the vector reward [n, M] of an env that has one, info["reward_vector"],
    # or None)
    def test_step(
        self, key: jax.Array, state: Any, action: jax.Array, env_params: Any
    ) -> tuple[Any, Any, jax.Array, jax.Array, jax.Array, jax.Array | None]: ...


# --------------------------------------------------------------------------------------------
# The trainer: init, train_step, epoch (train steps, then test games), for any pair of seams


@dataclass(frozen=True)
class Trainer:
    """One agent's run on one env, as pure functions (every domain alike; `make_trainer` builds it).

    * `init(key, env_params, pretrained=None) -> runner`: new learners, an empty replay, new games;
      `pretrained` (module index -> one module's parameters) replaces those modules' random
      initialisation for this run (a grid gives each run its own), over the ones `make_loop` was given;
    * `train_step(runner, env_params, t) -> (runner, step_stats)`: one vector step (one action in
      each of the batching seam's games) and one update of every learner; `t` counts vector steps
      and must not be batched (it decides epsilon and whether learning has started);
    * `epoch(runner, env_params, epoch_index) -> (runner, metrics)`: `train_steps_per_epoch / E`
      train steps, then `evaluate`; `epsilon` is the one the epoch's last train step acted with, the
      losses are summed over the epoch / max(`updates`, 1) (the same on every domain);
    * `evaluate(learners, env_params, key) -> metrics`: the greedy test games;
    * `train(key, env_params) -> (learners, metrics)`: the whole run, metrics leaves [num_epochs, ...].
    """

    agent: Agent
    init: Callable[..., Any]  # (key, env_params, pretrained=None) -> runner
    train_step: Callable[[Any, Any, jax.Array], tuple[Any, dict[str, jax.Array]]]
    epoch: Callable[[Any, Any, jax.Array], tuple[Any, dict[str, jax.Array]]]
    evaluate: Callable[[Learners, Any, jax.Array], dict[str, jax.Array]]

    def train(self, key: jax.Array, env_params: Any) -> tuple[Learners, dict[str, jax.Array]]:
        """The whole run as one pure, jittable (and, on vector envs, vmappable) function."""
        runner = self.init(key, env_params)
        runner, metrics = run_epochs(lambda r, i: self.epoch(r, env_params, i), runner, 0, self.agent.config.num_epochs)
        return runner.learners, metrics


def run_epochs(
    epoch: Callable[[Any, jax.Array], tuple[Any, Any]], carry: Any, first_epoch: Any, length: int
) -> tuple[Any, Any]:
    """The one epoch driver: `epoch(carry, i)` for i = first_epoch .. first_epoch + length - 1, one scan; metrics
    leaves [length, ...]. `Trainer.train` drives one run's epochs with it, `grids.chunked` a grid's (each chunk of
    epochs of every run of the grid, guarded)."""
    return jax.lax.scan(epoch, carry, first_epoch + jnp.arange(length))


Seams = Callable[..., tuple[Agent, ReplaySeam, BatchingSeam]]  # (config, env, test_env, **options)
Restart = Callable[[Any, Any, Any, jax.Array], Any]  # (runner, env, env_params, key) -> the runner with new games


@dataclass(frozen=True)
class TrainerFamily:
    """What the envs of one family train on, and what a sweep needs to know of them (`gracias_jax.families`).

    `seams(config, env, test_env, **options) -> (agent, ReplaySeam, BatchingSeam)`: the agent and the two
    seams of `make_loop`; `options` are the family's own `make_trainer` options. `restart`, for games
    that live outside JAX (ALE's C++, the host's Python): `restart(runner, env, env_params, key)` gives a
    resumed run new games, since a checkpoint cannot hold them; such a family's runs go one after another.
    """

    name: str
    seams: Seams
    restart: Restart | None = None

    @property
    def vmapped(self) -> bool:
        """Whether a grid's runs are one vmapped call (games inside JAX) or go one after another."""
        return self.restart is None


@struct.dataclass
class VectorSums:
    """The test games' sums of a vector reward [n, M], and the discounting of the global one."""

    discount: jax.Array  # gamma^t, gamma the modules' discount
    discounted_score: jax.Array  # the global return discounted so
    vec: jax.Array  # the vector return [n, M]
    dvec: jax.Array  # the discounted vector return [n, M]


@struct.dataclass
class GreedyGames:
    """The greedy test games as they play (the carry of `Trainer.evaluate`'s loop), one entry per game [n]."""

    obs: Any
    state: Any
    alive: jax.Array  # not finished yet
    score: jax.Array  # the global return so far
    length: jax.Array
    w_sum: jax.Array  # [n, K]: sum of the arbitrator's w over the game's steps
    step: jax.Array  # steps played (one counter for every game)
    key: jax.Array
    corner: jax.Array  # steps with every w_i within CORNER of 0 or 1
    at0: jax.Array  # [n, K]: steps with w_i within CORNER of 0
    at1: jax.Array  # [n, K]: ... of 1
    vectors: VectorSums | None  # an env with a vector reward; else None

    if TYPE_CHECKING:  # struct.dataclass adds it at run time, out of a type checker's sight

        def replace(self, **changes: Any) -> Self: ...


def make_loop(
    agent: Agent, memory: ReplaySeam, batching: BatchingSeam, pretrained: dict[int, Any] | None = None
) -> Trainer:
    """The `Trainer` of `agent` on a replay and a batching seam (`make_trainer` picks them from the env).

    `train_step` is one vector step (one action in each of the `batching.num_games` games) with
    one update of every learner; `t` counts vector steps and must not be batched (it decides
    epsilon and whether learning has started, the same for every run of a grid). One epoch is
    `train_steps_per_epoch / num_games` train steps, then greedy test games.
    """
    unroll_threefry_on_cpu()  # before the trainer is lowered; idempotent (cpu_rng.py says how to leave it off)
    c, e = agent.config, batching.num_games
    pretrained = check_pretrained(c, pretrained)
    epsilon = optax.linear_schedule(c.epsilon_start, c.epsilon_end, c.epsilon_decay_steps)
    start_after = max(c.learning_starts, c.batch_size)  # env steps before the first update
    no_update = lambda learners: (learners, jnp.zeros((agent.num_modules,)), jnp.zeros(()))  # noqa: E731

    def init(key: jax.Array, env_params: Any, run_pretrained: dict[int, Any] | None = None) -> Any:
        k_env, k_modules, k_arbitrator, key = jax.random.split(key, 4)
        obs, env_state = batching.reset(k_env, env_params)
        learners = init_learners(agent, k_modules, k_arbitrator, {**pretrained, **(run_pretrained or {})})
        return batching.runner(learners, memory.init(obs), obs, env_state, key)

    # A seam that takes TD errors back (prioritised replay) has `set_priorities`; the others' memories do not
    # change when the learners learn, so they stay out of the learning branch (and their programs as they were).
    set_priorities = getattr(memory, "set_priorities", None)
    relabel_copies = c.preference_relabel if agent.conditioned else 0
    net_reads_preference = AGENTS[c.agent].modules == "full"  # DDQN-PC's one net sees omega; modules never do

    def learn(learners: Learners, replay_memory: Any, key: jax.Array) -> tuple[Learners, jax.Array, jax.Array, Any]:
        with jax.named_scope("replay_sample"):
            batch = memory.sample(replay_memory, key, c.batch_size)
        if relabel_copies:
            with jax.named_scope("relabel"):
                k_relabel = jax.random.fold_in(key, RELABEL_KEY)
                batch = preference.relabel(batch, k_relabel, relabel_copies, net_reads_preference)
        learners, module_loss, arbitrator_loss, td = update(agent, learners, batch, key)
        if set_priorities is not None:
            with jax.named_scope("replay_priorities"):
                replay_memory = set_priorities(replay_memory, batch, td)
        return learners, module_loss, arbitrator_loss, replay_memory

    def train_step(runner: Any, env_params: Any, t: jax.Array) -> tuple[Any, dict[str, jax.Array]]:
        key, k_act, k_env, k_update = jax.random.split(runner.key, 4)
        env_steps = t * e  # before this step
        runner, step, stats = batching.act_and_step(agent, runner, k_act, k_env, epsilon(env_steps), env_params)
        with jax.named_scope("replay_add"):
            replay_memory = memory.add(runner.memory, step)
        ready = env_steps >= start_after  # t is not batched: a real branch under vmap
        if set_priorities is not None:
            learners, module_loss, arbitrator_loss, replay_memory = jax.lax.cond(
                ready,
                lambda: learn(runner.learners, replay_memory, k_update),
                lambda: (*no_update(runner.learners), replay_memory),
            )
        else:
            learners, module_loss, arbitrator_loss = jax.lax.cond(
                ready, lambda: learn(runner.learners, replay_memory, k_update)[:3], lambda: no_update(runner.learners)
            )
        stats = dict(
            **stats, module_loss=module_loss, arbitrator_loss=arbitrator_loss, updates=ready.astype(jnp.float32)
        )
        return runner.replace(learners=learners, memory=replay_memory, key=key), stats

    @jax.named_scope("test_episodes")
    def evaluate(learners: Learners, env_params: Any, key: jax.Array) -> dict[str, jax.Array]:
        """Greedy games (epsilon 0, no noise on w, no learning) until each has finished once, or
        `max_test_steps` steps; an unfinished game counts with its score so far. On an env with a vector
        reward (`test_step`'s sixth value), also its sum (`test_vec` [M]) and its sum discounted at the
        modules' training discount (`test_dvec` [M], sum_t gamma^t r_t), and the global reward so discounted
        (`test_dreturn`), each the mean over the test games."""
        k_reset, key = jax.random.split(key)
        obs, state = batching.test_reset(k_reset, env_params)
        n = jax.tree.leaves(obs)[0].shape[0]
        zeros, k = jnp.zeros((n,), jnp.float32), agent.num_modules
        vector = jax.eval_shape(batching.test_step, key, state, jnp.zeros((n,), jnp.int32), env_params)[5]
        games = GreedyGames(
            obs=obs,
            state=state,
            alive=jnp.ones((n,), bool),
            score=zeros,
            length=zeros,
            w_sum=jnp.zeros((n, k)),
            step=jnp.zeros((), jnp.int32),
            key=key,
            corner=zeros,
            at0=jnp.zeros((n, k)),
            at1=jnp.zeros((n, k)),
            vectors=None
            if vector is None
            else VectorSums(jnp.ones((n,)), zeros, jnp.zeros(vector.shape), jnp.zeros(vector.shape)),
        )

        def go_on(g: GreedyGames) -> jax.Array:
            return (
                jnp.any(g.alive)
                if batching.max_test_steps is None
                else jnp.any(g.alive) & (g.step < batching.max_test_steps)
            )

        def body(g: GreedyGames) -> GreedyGames:
            key, k_step = jax.random.split(g.key)  # at epsilon 0 no acting key is used: greedy w and action
            greedy: Any = 0.0  # epsilon 0, a Python float as it always was (a weak-typed constant in the program)
            w, action = jax.vmap(agent.act, (None, 0, 0, None, None))(
                learners, g.obs, jax.random.split(k_step, n), greedy, agent.preference(env_params)
            )
            obs, state, r, terminated, truncated, vector = batching.test_step(k_step, g.state, action, env_params)
            live = g.alive.astype(jnp.float32)
            at0, at1 = w < CORNER, w > 1.0 - CORNER
            g = g.replace(
                corner=g.corner + jnp.all(at0 | at1, -1) * live,
                at0=g.at0 + at0 * live[:, None],
                at1=g.at1 + at1 * live[:, None],
            )
            if vector is not None and g.vectors is not None:
                v = g.vectors
                g = g.replace(
                    vectors=VectorSums(
                        v.discount * c.module_gamma,
                        v.discounted_score + v.discount * r * live,
                        v.vec + vector * live[:, None],
                        v.dvec + (v.discount * live)[:, None] * vector,
                    )
                )
            return g.replace(
                obs=obs,
                state=state,
                alive=g.alive & ~(terminated | truncated),
                score=g.score + r * live,
                length=g.length + live,
                w_sum=g.w_sum + w * live[:, None],
                step=g.step + 1,
                key=key,
            )

        g = jax.lax.while_loop(go_on, body, games)
        steps = jnp.maximum(g.length.sum(), 1.0)
        metrics = dict(
            test_return=g.score.mean(),
            test_length=g.length.mean(),
            weights=g.w_sum.sum(0) / jnp.maximum(g.length.sum(), 1.0),
            w_corner=g.corner.sum() / steps,
            w_at0=g.at0.sum(0) / steps,
            w_at1=g.at1.sum(0) / steps,
        )
        if batching.max_test_steps is not None:
            metrics["test_finished"] = 1.0 - g.alive.mean()
        if g.vectors is not None:
            v = g.vectors
            metrics.update(test_dreturn=v.discounted_score.mean(), test_vec=v.vec.mean(0), test_dvec=v.dvec.mean(0))
        return metrics

    vector_steps = c.train_steps_per_epoch // e

    def epoch(runner: Any, env_params: Any, epoch_index: jax.Array) -> tuple[Any, dict[str, jax.Array]]:
        ts = epoch_index * vector_steps + jnp.arange(vector_steps)
        runner, totals = run_steps(train_step, runner, env_params, ts)
        key, k_test = jax.random.split(runner.key)
        runner = runner.replace(key=key)
        env_steps = (ts[-1] + 1) * e
        metrics = dict(**train_metrics(totals, jnp.maximum(totals["updates"], 1.0)), updates=totals["updates"])
        metrics.update(
            epsilon=epsilon(env_steps - e),  # the epsilon the epoch's last train step acted with
            env_steps=env_steps.astype(jnp.float32),
            **evaluate(runner.learners, env_params, k_test),
        )
        return runner, metrics

    return Trainer(agent, init, train_step, epoch, evaluate)


def run_steps(train_step: Callable, runner: Any, env_params: Any, steps: jax.Array) -> tuple[Any, dict[str, jax.Array]]:
    """`train_step` for every global step in `steps` (one scan); returns the runner and the summed step stats."""

    def step(carry, t):
        runner, totals = carry
        runner, stats = train_step(runner, env_params, t)
        return (runner, jax.tree.map(jnp.add, totals, stats)), None

    _, example = jax.eval_shape(train_step, runner, env_params, jnp.zeros((), jnp.int32))
    totals = jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), example)
    (runner, totals), _ = jax.lax.scan(step, (runner, totals), steps)
    return runner, totals


CORNER = 0.01  # w_i within this of 0 or 1 counts as saturated (the `w_corner`, `w_at0`, `w_at1` metrics)

# Metrics that are NaN by design (no training episode finished in that epoch): not checked by `is_healthy`.
MAY_BE_NAN = ("train_return", "train_length")


def is_healthy(learners: Any, metrics: dict[str, jax.Array]) -> jax.Array:
    """True when every parameter, optimiser state and (non-optional) epoch metric is finite: the NaN/Inf guard."""
    checked = [learners] + [v for k, v in metrics.items() if k not in MAY_BE_NAN]
    leaves = [jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(checked) if jnp.issubdtype(x.dtype, jnp.inexact)]
    return jnp.all(jnp.stack(leaves)) if leaves else jnp.bool_(True)


def train_metrics(totals: dict[str, jax.Array], updates: jax.Array) -> dict[str, jax.Array]:
    """An epoch's training metrics from `run_steps`'s summed stats; `updates`: learning updates made.

    `train_return` / `train_length` are NaN when no training episode finished in the epoch.
    """
    episodes = jnp.maximum(totals["done"], 1.0)
    return dict(
        train_return=jnp.where(totals["done"] > 0, totals["episode_return"] / episodes, jnp.nan),
        train_length=jnp.where(totals["done"] > 0, totals["episode_length"] / episodes, jnp.nan),
        train_episodes=totals["done"],
        module_loss=totals["module_loss"] / updates,
        arbitrator_loss=totals["arbitrator_loss"] / updates,
    )

"""Qbert (pixel frames, one batched ALE env) on the one trainer: the "ale" `trainer_family`.

    env, params = envs.make("qbert", num_envs=4)
    trainer = gj.make_trainer(config, env)                   # prints the replay memory estimate
    learners, metrics = jax.jit(trainer.train)(key, params)  # metrics leaves [num_epochs, ...]

The same `Trainer` as every domain's, for agents gracias, gmq, arbiq,
ddqn (and solo): acting, ALE stepping (XLA FFI, inside the compiled program),
replay writes, updates and the test games all run in one `lax.scan`. The
trainer itself (`init`, `train_step`, `update`, the epoch and test loop, acting)
is `gracias_jax.loop`; this module holds only what is pixel-specific
and plugs it into the trainer's two seams (`ale_seams`):

* `FrameReplay` (the replay seam) over a `FrameRing` of single frames, and
* `BatchedGames` (the env-batching seam): one batched ALE env, E games per run,
  test games on a second env;

plus the Qbert agent on `gracias_jax.networks`' Nature CNNs (`make_qbert_agent`)
and the replay estimate (`replay_bytes`); the run defaults are `envs.qbert.QBERT_CONFIG`.
`make_trainer`'s options here: `max_test_steps`, `global_reward_scale`, `conv`,
`dense`, `lax_conv`, `verbose`.

What differs from the vector domains (`FlatReplay`, `VmapRuns` in `gracias_jax.train`):

* **Networks.** Every module is the Nature-DQN CNN (Mnih et al. 2015: conv
  32x8x8/4, 64x4x4/2, 64x3x3/1, dense 512), the K modules' parameters stacked
  and applied with `vmap` (`QLearner(network=NatureQNet(...))`). GRACIAS's
  arbitrator is a CNN DDPG (Lillicrap et al. 2016): actor and critic each have
  their own torso of the same shape; the critic concatenates w after its torso.
  Arbi-Q's arbitrator and the monolithic DDQN are the same CNN Q-net. Frames
  are uint8 everywhere; the networks cast them to float and divide by 255.
  `config.module_hidden` / `arbitrator_hidden` are not used.
* **One run per env, E games per run.** The env steps `E = env.num_envs` games
  at once; one *vector step* is one action in each of the E games, and each
  learner takes **one gradient step per vector step** (so E env steps per
  update: E = 4 is Nature DQN's "update every 4 steps"). Counts in `config`
  (`train_steps_per_epoch`, `learning_starts`, `epsilon_decay_steps`,
  `buffer_size`) are env steps summed over the E games;
  `train_steps_per_epoch` must be a multiple of E. Runs cannot be vmapped (the
  ALE games live in C++): run seeds one after another (the compiled `train`
  is reused; `reset(key)` reseeds the games).
* **Replay: a frame ring, every frame stored once** (`FrameRing`). Per vector
  step and game it stores only the newest 84x84 frame (7,056 bytes), the
  action, the global and the env's module rewards, `terminated`, the executed
  w (arbitrated agents) and whether that observation starts an episode. A
  transition tau is (stack(tau), a, r, r_1..r_N, terminated, stack(tau + 1)):
  both stacks are rebuilt from the ring at sampling time (frames tau-3..tau+1,
  zeroing frames before an episode's first, exactly as ALE pads its stack
  after a reset: checked in the tests). So the 4 modules and the arbitrator
  share one copy of the pixels, and a transition costs 1/8 of storing its
  obs and next-obs stacks (1/(8(N+1)) of N+1 separate buffers). The estimate
  is printed before anything is allocated (`replay_bytes`).
* **Reset steps are never learned from.** ALE's auto-reset step (the step
  after a game ends; `info["is_reset_step"]`) is stored in the ring (its
  frame is the new episode's first) but is no transition: the sampler rejects
  it and redraws (`sample`), so every learner draws uniformly among the real
  transitions. The transition that ends a game is a normal one (bootstrapping
  stops on `terminated` only).
* **Test games.** A second `Qbert` env with `num_envs = test_episodes` plays
  greedy games (epsilon 0, no noise on w, no learning) after each epoch until
  every game has finished once, or `max_test_steps` steps; `test_return` is
  the mean score of those first games (an unfinished game counts with its
  score so far; `test_finished` is the fraction that finished).
* **Metrics.** Besides the vector domains' ones: `test_finished`.
* **CPU speed.** Convolutions are `SliceConv` (im2col by slices + one matmul),
  because XLA:CPU runs `lax.conv`'s backward naively inside loops; the CNN
  Q-learners forward s' apart from s; the agent draws its parameters with the
  "rbg" PRNG (`Agent.param_rng`: faster compiles). Measured numbers: docs/qbert.md, "Training on Qbert".
  `lax_conv=True` (a `make_trainer` option) uses `nn.Conv` instead, for the GPU comparison
  (`benchmarks/gpu_check.sh`); the same parameters, so a checkpoint loads under either.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from gracias_jax.agent import Agent, Learners, make_learners, module_rewards_for
from gracias_jax.config import TrainConfig
from gracias_jax.loop import ArbitratorMinibatch, Minibatch, Step
from gracias_jax.networks import NATURE_CONV, NATURE_DENSE, CNNActor, CNNCritic, NatureQNet

FRAME = (84, 84)  # one greyscale frame
STACK = 4  # frames per observation (newest last)
QBERT_MAX_TEST_STEPS = 27_000  # ALE's own episode cap (108k frames)


# --------------------------------------------------------------------------------------------
# Replay: a ring of single frames; stacks rebuilt on sampling


@struct.dataclass
class FrameRing:
    """`steps` vector steps x E games. Slot tau % steps holds observation tau's newest frame and
    the fields of transition tau (from observation tau to tau + 1)."""

    frames: jax.Array  # uint8 [steps, E, 84, 84]: newest frame of observation tau
    start: jax.Array  # bool [steps, E]: observation tau is an episode's first (ALE zero-pads it)
    action: jax.Array  # int32 [steps, E]
    reward: jax.Array  # float32 [steps, E]: global reward
    module_rewards: jax.Array  # float32 [steps, E, M]: the env's module rewards
    terminated: jax.Array  # bool [steps, E]
    weights: Any  # float32 [steps, E, K] (arbitrated agents) or None
    count: jax.Array  # int32: transitions written per game (= vector steps taken)

    @property
    def steps(self) -> int:
        return self.frames.shape[0]

    @property
    def num_envs(self) -> int:
        return self.frames.shape[1]


def ring_steps(buffer_size: int, num_envs: int) -> int:
    """Slots per game so that `buffer_size` transitions (over all games) can be sampled."""
    return math.ceil(buffer_size / num_envs) + STACK


def replay_bytes(buffer_size: int, num_envs: int, num_env_modules: int, num_weights: int | None) -> dict[str, int]:
    """Bytes of each `FrameRing` field, computed from the layout alone (nothing is allocated)."""
    cells = ring_steps(buffer_size, num_envs) * num_envs
    out = dict(
        frames=cells * FRAME[0] * FRAME[1],  # uint8
        start=cells,  # bool
        action=cells * 4,
        reward=cells * 4,
        module_rewards=cells * 4 * num_env_modules,
        terminated=cells,
        weights=cells * 4 * num_weights if num_weights else 0,
        count=4,
    )
    out["total"] = sum(out.values())
    return out


def ring_init(steps: int, first_frames: jax.Array, num_env_modules: int, num_weights: int | None) -> FrameRing:
    """An empty ring whose observation 0 is `first_frames` [E, 84, 84, 4] (just after a reset)."""
    e = first_frames.shape[0]
    frames = jnp.zeros((steps, e) + FRAME, jnp.uint8).at[0].set(first_frames[..., -1])
    start = jnp.zeros((steps, e), bool).at[0].set(True)
    zeros = lambda *shape: jnp.zeros((steps, e) + shape, jnp.float32)  # noqa: E731
    return FrameRing(
        frames=frames, start=start, action=jnp.zeros((steps, e), jnp.int32), reward=zeros(),
        module_rewards=zeros(num_env_modules), terminated=jnp.zeros((steps, e), bool),
        weights=zeros(num_weights) if num_weights else None, count=jnp.zeros((), jnp.int32),
    )


def ring_add(ring: FrameRing, next_frames: jax.Array, is_reset_step: jax.Array, action: jax.Array,
             reward: jax.Array, module_rewards: jax.Array, terminated: jax.Array,
             weights: jax.Array | None) -> FrameRing:
    """Write one vector step: transition `count` and observation `count + 1` (its newest frame).

    `is_reset_step` marks the games ALE reset this step: their transition is not a real one
    (the sampler skips it) and their new observation starts an episode.
    """
    slot, nxt = ring.count % ring.steps, (ring.count + 1) % ring.steps
    return ring.replace(
        frames=ring.frames.at[nxt].set(next_frames[..., -1]),
        start=ring.start.at[nxt].set(is_reset_step),
        action=ring.action.at[slot].set(action.astype(jnp.int32)),
        reward=ring.reward.at[slot].set(reward),
        module_rewards=ring.module_rewards.at[slot].set(module_rewards),
        terminated=ring.terminated.at[slot].set(terminated),
        weights=None if ring.weights is None else ring.weights.at[slot].set(weights),
        count=ring.count + 1,
    )


def available(ring: FrameRing) -> jax.Array:
    """Transitions per game that can be sampled: the newest ones whose 5 frames are all intact."""
    return jnp.minimum(ring.count, ring.steps - STACK)


def is_transition(ring: FrameRing, tau: jax.Array, env: jax.Array) -> jax.Array:
    """False where transition tau of game `env` is ALE's reset step (its next obs starts an episode)."""
    return ~ring.start[(tau + 1) % ring.steps, env]


MAX_REDRAWS = 64  # a reset step is at most 1 in 2 transitions, so a draw survives with p <= 2^-64


def sample(ring: FrameRing, key: jax.Array, shape: tuple[int, ...]) -> tuple[jax.Array, jax.Array]:
    """(tau, env) int [shape]: uniform over the stored transitions that are not reset steps.

    Draws uniformly over (recent tau, game) and redraws every reset step it hit until none is
    left: rejection sampling, so the result is uniform over the real transitions.
    """
    n = jnp.maximum(available(ring), 1)

    def draw(key):
        k_tau, k_env = jax.random.split(key)
        tau = ring.count - 1 - jax.random.randint(k_tau, shape, 0, n)
        return tau, jax.random.randint(k_env, shape, 0, ring.num_envs)

    def redraw(carry):
        key, tau, env, i = carry
        key, sub = jax.random.split(key)
        new_tau, new_env = draw(sub)
        ok = is_transition(ring, tau, env)
        return key, jnp.where(ok, tau, new_tau), jnp.where(ok, env, new_env), i + 1

    def bad(carry):
        _, tau, env, i = carry
        return jnp.any(~is_transition(ring, tau, env)) & (i < MAX_REDRAWS)

    key, sub = jax.random.split(key)
    _, tau, env, _ = jax.lax.while_loop(bad, redraw, (key, *draw(sub), jnp.zeros((), jnp.int32)))
    return tau, env


def stacks(ring: FrameRing, tau: jax.Array, env: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(obs, next_obs) uint8 [..., 84, 84, 4] of transitions (tau, env), rebuilt from the ring."""
    times = tau[..., None] + jnp.arange(-STACK + 1, 2)  # tau-3 .. tau+1
    slots, envs_ = times % ring.steps, env[..., None]
    frames, starts = ring.frames[slots, envs_], ring.start[slots, envs_]  # [..., 5, 84, 84], [..., 5]

    def stack(offset):  # observation tau + offset: frames offset .. offset+3 of the window
        channels = []
        for c in range(STACK):
            newer_start = jnp.any(starts[..., offset + c + 1: offset + STACK], axis=-1)  # a reset after it
            channels.append(jnp.where(newer_start[..., None, None], 0, frames[..., offset + c, :, :]))
        return jnp.stack(channels, axis=-1).astype(jnp.uint8)

    return stack(0), stack(1)


@dataclass(frozen=True)
class FrameReplay:
    """The replay seam on pixels (`loop.ReplaySeam`): a `FrameRing` of `steps` vector steps.

    Every learner's input is the stacked screen, so one (tau, game) draw per minibatch row gives
    the module inputs and the arbitrator's alike; module rewards are picked from the env's at
    sampling time (`agent.module_rewards`), and the global reward the arbitrator / DDQN learns
    from is scaled by `global_reward_scale`.
    """

    agent: Agent
    steps: int
    global_reward_scale: float = 1.0

    @property
    def num_weights(self) -> int | None:
        return self.agent.num_modules if self.agent.arbitrator.learns else None

    def init(self, first_obs: Any) -> FrameRing:
        return ring_init(self.steps, first_obs.full, self.agent.env.num_modules, self.num_weights)

    def add(self, ring: FrameRing, step: Step) -> FrameRing:
        return ring_add(ring, step.next_obs.full, step.is_reset_step, step.action, step.reward, step.module_rewards,
                        step.terminated, step.weights if self.num_weights else None)

    def sample(self, ring: FrameRing, key: jax.Array, batch_size: int) -> Minibatch:
        k = self.agent.num_modules
        rows = k + (self.agent.arbitrator.learns)  # one independent minibatch per learner
        tau, game = sample(ring, key, (rows, batch_size))
        obs, next_obs = stacks(ring, tau, game)
        slot = tau % ring.steps
        action, terminated = ring.action[slot, game], ring.terminated[slot, game].astype(jnp.float32)
        reward = ring.reward[slot, game] * self.global_reward_scale
        # Module i's reward on its own minibatch: agent.module_rewards picks it from (r, r_1..r_M).
        per_module = jax.vmap(jax.vmap(self.agent.module_rewards))(reward[:k], ring.module_rewards[slot[:k], game[:k]])
        module_reward = per_module[jnp.arange(k), :, jnp.arange(k)]  # [K, B]: row i, module i
        arbitrator = None
        if self.agent.arbitrator.learns:
            arbitrator = ArbitratorMinibatch(obs[k], ring.weights[slot[k], game[k]], reward[k], terminated[k],
                                             next_obs[k])
        return Minibatch(obs[:k], action[:k], module_reward, terminated[:k], next_obs[:k], arbitrator)


# --------------------------------------------------------------------------------------------
# Env batching: one batched ALE env, E games per run


@struct.dataclass
class QbertRunner:
    learners: Learners
    memory: FrameRing
    env_state: Any  # envs.qbert.QbertState (its frames are the current observations)
    key: jax.Array


@dataclass(frozen=True)
class BatchedGames:
    """The env-batching seam on ALE (`loop.BatchingSeam`): one env steps its E games at once (one
    vector step; one update of every learner per vector step), test games on `test_env` (built
    with `num_envs = test_episodes`) until each has finished once or `max_test_steps` steps."""

    env: Any
    test_env: Any = None
    max_test_steps: int | None = QBERT_MAX_TEST_STEPS
    test_episodes: int = 0  # the games a test env built here plays (when `test_env` is None)

    @property
    def num_games(self) -> int:
        return self.env.num_envs

    @functools.cached_property
    def test_games(self) -> Any:
        """`test_env`, or one built on first use (a train_step alone never starts the test games)."""
        if self.test_env is not None:
            return self.test_env
        return type(self.env)(num_envs=self.test_episodes, sticky_actions=getattr(self.env, "sticky_actions", 0.0))

    def reset(self, key: jax.Array, env_params: Any) -> tuple[Any, Any]:
        return self.env.reset(key, env_params)

    def runner(self, learners: Learners, memory: FrameRing, obs: Any, env_state: Any, key: jax.Array) -> QbertRunner:
        return QbertRunner(learners, memory, env_state, key)

    def act_and_step(self, agent: Agent, runner: QbertRunner, k_act: jax.Array, k_env: jax.Array,
                     epsilon: jax.Array, env_params: Any) -> tuple[QbertRunner, Step, dict[str, jax.Array]]:
        obs = self.env.get_obs(runner.env_state)  # the env's own views of its current frames
        w, action = jax.vmap(agent.act, (None, 0, 0, None))(
            runner.learners, obs, jax.random.split(k_act, self.num_games), epsilon)
        next_obs, env_state, r, terminated, truncated, info = self.env.step(k_env, runner.env_state, action, env_params)
        step = self.transition(obs, w, action, r, terminated, next_obs, info)
        done = terminated | truncated
        stats = dict(
            done=done.sum().astype(jnp.float32),
            episode_return=jnp.where(done, info["episode_return"], 0.0).sum(),
            episode_length=jnp.where(done, info["episode_length"], 0).sum().astype(jnp.float32),
        )
        return runner.replace(env_state=env_state), step, stats

    def transition(self, obs: Any, w: jax.Array, action: jax.Array, r: jax.Array, terminated: jax.Array,
                   next_obs: Any, info: dict[str, jax.Array]) -> Step:
        """What the replay stores of a vector step: ALE's next observation is the new game's first
        after an auto-reset, so the reset step is marked (the ring never samples it)."""
        return Step(obs, w, action, r, info["module_rewards"], terminated, next_obs, info["is_reset_step"])

    def test_reset(self, key: jax.Array, env_params: Any) -> tuple[Any, Any]:
        return self.test_games.reset(key, env_params)

    def test_step(self, key: jax.Array, state: Any, action: jax.Array,
                  env_params: Any) -> tuple[Any, Any, jax.Array, jax.Array, jax.Array]:
        obs, state, r, terminated, truncated, _ = self.test_games.step(key, state, action, env_params)
        return obs, state, r, terminated, truncated


# --------------------------------------------------------------------------------------------
# The Qbert agent and seams: `loop.make_trainer` on an env whose `trainer_family` is "ale"


def make_qbert_agent(config: TrainConfig, env: Any, conv=NATURE_CONV, dense: int = NATURE_DENSE,
                     lax_conv: bool = False) -> Agent:
    """`agent.Agent` with CNN learners: its `act` picks a* = argmax_a sum_i w_i Q_i for one game.
    `lax_conv`: every torso uses `nn.Conv` instead of `SliceConv` (same parameters)."""
    c = config
    module_rewards = module_rewards_for(c, env)
    k = 1 if c.agent in ("ddqn", "solo") else env.num_modules
    shape, conv, lc = FRAME + (STACK,), tuple(conv), lax_conv
    nets = dict(module=NatureQNet(env.num_actions, dense, conv, lc),
                actor=CNNActor(k, c.normalize_weights, dense, conv, lc), critic=CNNCritic(dense, conv, lc),
                index=NatureQNet(k, dense, conv, lc),
                gaussian_actor=NatureQNet(2 * k, dense, conv, lc))  # SAC: the same CNN, mean and log-std of w's [2K]
    pixels = int(np.prod(shape))
    modules, arbitrator = make_learners(c, env, k, pixels, pixels, nets, shape)
    every_module_sees_the_screen = lambda obs: jnp.broadcast_to(obs.full[None], (k,) + obs.full.shape)  # noqa: E731
    # The ~10M CNN parameters are drawn with XLA's RngBitGenerator: threefry over them doubles the
    # compile time of `init` (12 s vs 6.6 s on the 2-core CPU).
    return Agent(c, env, modules, arbitrator, every_module_sees_the_screen, module_rewards, param_rng="rbg")


def check_vector_steps(config: TrainConfig, num_games: int) -> None:
    """An epoch must be whole vector steps of `num_games` env steps (ALE and host games alike)."""
    if config.train_steps_per_epoch % num_games:
        raise ValueError(f"train_steps_per_epoch {config.train_steps_per_epoch} must be a multiple of the env's "
                         f"num_envs {num_games} (one vector step = {num_games} env steps).")


def ale_seams(
    config: TrainConfig, env: Any, test_env: Any = None, *, max_test_steps: int = QBERT_MAX_TEST_STEPS,
    global_reward_scale: float = 1.0, conv=NATURE_CONV, dense: int = NATURE_DENSE, lax_conv: bool = False,
    verbose: bool = True,
) -> tuple[Agent, FrameReplay, BatchedGames]:
    """The "ale" family of `loop.make_trainer`: CNN learners, `FrameReplay`, `BatchedGames`.

    `global_reward_scale` multiplies the global reward the arbitrator / DDQN learns from (metrics
    stay in game points). `lax_conv=True`: `nn.Conv` torsos instead of `SliceConv` (for GPUs).
    Prints the replay memory estimate unless `verbose=False`. `test_env`
    is built (`num_envs = test_episodes`) when the epoch first needs it and none was given.
    """
    c, e = config, env.num_envs
    check_vector_steps(c, e)
    agent = make_qbert_agent(config, env, conv, dense, lax_conv)
    memory = FrameReplay(agent, ring_steps(c.buffer_size, e), global_reward_scale)
    if verbose:
        print(describe_replay(c.buffer_size, e, env.num_modules, memory.num_weights, agent.num_modules), flush=True)
    return agent, memory, BatchedGames(env, test_env, max_test_steps, c.test_episodes)


def restart_games(runner: QbertRunner, env: Any, env_params: Any, key: jax.Array) -> QbertRunner:
    """`runner` (e.g. restored from a checkpoint) with new games in `env`, for a resumed run.

    ALE's emulator state lives in C++ and is not checkpointed, so a resumed run resets its
    games: the current observation becomes a new episode's first frame, marked as an episode
    start in the ring, which makes the transition into it (one per game) a reset step that is
    never sampled, exactly as after ALE's own auto-reset.
    """
    _, env_state = env.reset(key, env_params)
    memory = runner.memory
    slot = memory.count % memory.steps
    memory = memory.replace(frames=memory.frames.at[slot].set(env_state.frames[..., -1]),
                            start=memory.start.at[slot].set(True))
    return runner.replace(memory=memory, env_state=env_state)


def describe_replay(buffer_size: int, num_envs: int, num_env_modules: int, num_weights: int | None,
                    num_learners: int) -> str:
    """The line printed before the replay is allocated."""
    b = replay_bytes(buffer_size, num_envs, num_env_modules, num_weights)
    cells = ring_steps(buffer_size, num_envs) * num_envs
    copies = cells * 2 * STACK * FRAME[0] * FRAME[1] * (num_learners + (num_weights is not None))
    return (f"replay: {ring_steps(buffer_size, num_envs):,} steps x {num_envs} games = {cells:,} slots "
            f"(buffer_size {buffer_size:,}); estimated {_mb(b['total'])} ({_mb(b['frames'])} frames, "
            f"every frame once); obs + next-obs stacks per learner would take {_mb(copies)}")


def _mb(n: int) -> str:
    return f"{n / 2**30:.2f} GiB" if n >= 2**30 else f"{n / 2**20:.1f} MiB"

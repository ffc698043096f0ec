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

* `FrameReplay` (the replay seam, `gracias_jax.frame_replay`) over a `FrameRing` of single frames, and
* `BatchedGames` (the env-batching seam): one batched ALE env, E games per run,
  test games on a second env;

plus the Qbert agent on `gracias_jax.networks`' Nature CNNs (`make_qbert_agent`);
the run defaults are `envs.qbert.QBERT_CONFIG`.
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
* **Replay: a frame ring, every frame stored once** (`gracias_jax.frame_replay`); ALE's reset
  steps are stored but never sampled.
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
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from gracias_jax.agent import Agent, Learners, make_learners, module_rewards_for
from gracias_jax.config import TrainConfig
from gracias_jax.frame_replay import FRAME, STACK, FrameReplay, FrameRing, describe_replay, ring_steps
from gracias_jax.loop import Step
from gracias_jax.networks import NATURE_CONV, NATURE_DENSE, CNNActor, CNNCritic, NatureQNet

QBERT_MAX_TEST_STEPS = 27_000  # ALE's own episode cap (108k frames)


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

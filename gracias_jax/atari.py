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
* `BatchedGames` (the env-batching seam, `gracias_jax.batched_games`): one batched ALE env, E games per run,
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
* **One run per env, E games per run** (`gracias_jax.batched_games`).
* **Replay: a frame ring, every frame stored once** (`gracias_jax.frame_replay`); ALE's reset
  steps are stored but never sampled.
* **Metrics.** Besides the vector domains' ones: `test_finished`.
* **CPU speed.** Convolutions are `SliceConv` (im2col by slices + one matmul),
  because XLA:CPU runs `lax.conv`'s backward naively inside loops; the CNN
  Q-learners forward s' apart from s; the agent draws its parameters with the
  "rbg" PRNG (`Agent.param_rng`: faster compiles). Measured numbers: docs/qbert.md, "Training on Qbert".
  `lax_conv=True` (a `make_trainer` option) uses `nn.Conv` instead, for the GPU comparison
  (`benchmarks/gpu_check.sh`); the same parameters, so a checkpoint loads under either.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from gracias_jax.agent import Agent, make_learners, module_rewards_for
from gracias_jax.batched_games import BatchedGames, GamesRunner, check_vector_steps
from gracias_jax.config import TrainConfig
from gracias_jax.frame_replay import FRAME, STACK, FrameReplay, describe_replay, ring_steps
from gracias_jax.networks import NATURE_CONV, NATURE_DENSE, CNNActor, CNNCritic, NatureQNet

QBERT_MAX_TEST_STEPS = 27_000  # ALE's own episode cap (108k frames)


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


def restart_games(runner: GamesRunner, env: Any, env_params: Any, key: jax.Array) -> GamesRunner:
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

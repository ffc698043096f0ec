"""Pixel games of one batched ALE env (Qbert) on the one trainer: the "ale" `trainer_family`.

    env, params = envs.make("qbert", num_envs=4)
    trainer = gj.make_trainer(config, env)                   # prints the replay memory estimate
    learners, metrics = jax.jit(trainer.train)(key, params)  # metrics leaves [num_epochs, ...]

The same `Trainer` as every domain's (`gracias_jax.loop`), for agents gracias, gmq, arbiq, ddqn
(and solo): acting, ALE stepping (XLA FFI, inside the compiled program), replay writes, updates
and the test games all run in one `lax.scan`. `ale_seams` plugs in

* `FrameReplay` (the replay seam, `gracias_jax.replay.frames`): a ring of single frames, every frame
  stored once; ALE's reset steps are stored but never sampled;
* `BatchedGames` (the env-batching seam, `gracias_jax.families.batched_games`): one batched ALE env, E games
  per run and one update of every learner per vector step, test games on a second env;

and the agent of `make_cnn_agent`: every learner is one of `gracias_jax.networks`' Nature CNNs
on the stacked screen (`config.module_hidden` / `arbitrator_hidden` are not used; the arbitrator's are
what its plug-in's `pixel_networks` builds, `gracias_jax.arbitrators`), its
parameters drawn with the "rbg" PRNG (`Agent.param_rng`: faster compiles). `make_trainer`'s options
here: `max_test_steps`, `global_reward_scale`, `conv`, `dense`, `lax_conv` (`nn.Conv` torsos
instead of `SliceConv`, for the GPU comparison: `benchmarks/gpu_check.sh`), `verbose`. Metrics:
the vector domains' and `test_finished`. Qbert's run defaults are `envs.qbert.QBERT_CONFIG`;
measured speeds: docs/qbert.md, "Training on Qbert".
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from gracias_jax import arbitrators
from gracias_jax.agent import Agent, arbitrator_name, make_learners, module_rewards_for
from gracias_jax.agents import AGENTS
from gracias_jax.arbitrators.base import PixelNets
from gracias_jax.config import TrainConfig
from gracias_jax.families.batched_games import BatchedGames, GamesRunner, check_vector_steps
from gracias_jax.loop import TrainerFamily
from gracias_jax.networks import NATURE_CONV, NATURE_DENSE
from gracias_jax.replay.frames import FRAME, STACK, FrameReplay, describe_replay, ring_steps

MAX_TEST_STEPS = 27_000  # ALE's own episode cap (108k frames)


def make_cnn_agent(
    config: TrainConfig,
    env: Any,
    conv: Sequence[Sequence[int]] = NATURE_CONV,
    dense: int = NATURE_DENSE,
    lax_conv: bool = False,
) -> Agent:
    """`agent.Agent` with CNN learners, each on the whole stacked screen: its `act` picks
    a* = argmax_a sum_i w_i Q_i for one game. `lax_conv`: every torso uses `nn.Conv` instead of
    `SliceConv` (same parameters)."""
    c = config
    module_rewards = module_rewards_for(c, env)
    k = AGENTS[c.agent].num_nets(env.num_modules)
    shape, cnn = FRAME + (STACK,), PixelNets(tuple(conv), dense, lax_conv)
    # The modules' Q-nets, and the arbitrator's own networks as its plug-in builds them (`pixel_networks`).
    nets = dict(module=cnn.q(env.num_actions), **arbitrators.pixel_networks(arbitrator_name(c), cnn, c, k))
    pixels = int(np.prod(shape))
    modules, arbitrator = make_learners(c, env, k, pixels, pixels, nets, shape)
    every_module_sees_the_screen = lambda obs: jnp.broadcast_to(obs.full[None], (k,) + obs.full.shape)  # noqa: E731
    # The CNNs' millions of parameters are drawn with XLA's RngBitGenerator: threefry over them makes `init`
    # much slower to compile on CPU (no benchmark in the repo keeps that timing).
    return Agent(c, env, modules, arbitrator, every_module_sees_the_screen, module_rewards, param_rng="rbg")


def ale_seams(
    config: TrainConfig,
    env: Any,
    test_env: Any = None,
    *,
    max_test_steps: int = MAX_TEST_STEPS,
    global_reward_scale: float = 1.0,
    conv: Sequence[Sequence[int]] = NATURE_CONV,
    dense: int = NATURE_DENSE,
    lax_conv: bool = False,
    verbose: bool = True,
) -> tuple[Agent, FrameReplay, BatchedGames]:
    """The "ale" family's seams: CNN learners, `FrameReplay`, `BatchedGames`.

    `global_reward_scale` multiplies the global reward the arbitrator / DDQN learns from (metrics
    stay in game points). `lax_conv=True`: `nn.Conv` torsos instead of `SliceConv` (for GPUs).
    Prints the replay memory estimate unless `verbose=False`. `test_env`
    is built (`num_envs = test_episodes`) when the epoch first needs it and none was given.
    """
    c, e = config, env.num_envs
    check_vector_steps(c, e)
    agent = make_cnn_agent(config, env, conv, dense, lax_conv)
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
    wrapped = getattr(runner.memory, "inner", None)  # under prioritised replay, the store it wraps
    ring = runner.memory if wrapped is None else wrapped
    slot = ring.count % ring.steps
    ring = ring.replace(frames=ring.frames.at[slot].set(env_state.frames[..., -1]), start=ring.start.at[slot].set(True))
    memory = ring if wrapped is None else runner.memory.replace(inner=ring)  # (the reset step is then invalid)
    return runner.replace(memory=memory, env_state=env_state)


FAMILY = TrainerFamily("ale", ale_seams, restart_games)

"""How fast GRACIAS's CNN DDPG arbitrator drives its weights w to the corners of [0, 1]^4 on Qbert.

    python -m experiments.diagnostics.qbert_weights                     # every variant, 300 updates each
    python -m experiments.diagnostics.qbert_weights --updates 100 --variants paper,actor_lr_1e-5

Random play fills a frame ring (4 games, `--fill` vector steps), then each variant trains a fresh
DDPG arbitrator (same seed, same initial parameters, same minibatches) from that fixed replay on
the global reward, with no modules and no acting: only the arbitrator's own dynamics. Every
`--every` updates it prints the mean w over a fixed probe batch of states, the spread of w over the
states (the state dependence GRACIAS is for) and the fraction of weights within 0.02 of 0 or 1.
Variants (`VARIANTS`): the paper's single rate for actor and critic, a 10x smaller actor rate,
Lillicrap et al.'s critic rate 10x the actor's, the critic alone for the first updates, w
normalised to sum 1 (paper 4.1's optional constraint, `normalize_weights`), and a penalty
c * ||z||^2 on the actor's pre-tanh outputs (`actor_preactivation_l2`, not in the paper). It also
prints the critic's mean |dQ/dw| on the probe states, the slope the actor follows.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Sequence

from experiments import cli

# name -> (critic lr, actor lr, updates before the actor's first one, w normalised to sum 1,
#          penalty on the actor's pre-tanh outputs)
VARIANTS = {
    "paper": (1e-4, 1e-4, 0, False, 0.0),
    "actor_lr_1e-5": (1e-4, 1e-5, 0, False, 0.0),
    "critic_lr_1e-3": (1e-3, 1e-4, 0, False, 0.0),
    "critic_first_100": (1e-4, 1e-4, 100, False, 0.0),
    "normalized": (1e-4, 1e-4, 0, True, 0.0),
    "preactivation_l2_1e-3": (1e-4, 1e-4, 0, False, 1e-3),
    "preactivation_l2_1e-2": (1e-4, 1e-4, 0, False, 1e-2),
}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.diagnostics.qbert_weights", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--updates", type=cli.positive("--updates"), default=300)
    parser.add_argument("--every", type=cli.positive("--every"), default=25)
    parser.add_argument("--fill", type=cli.positive("--fill"), default=500, help="vector steps of random play")
    parser.add_argument("--batch-size", type=cli.positive("--batch-size"), default=32)
    parser.add_argument("--variants", type=cli.agent_list(tuple(VARIANTS)), default=tuple(VARIANTS))
    parser.add_argument("--seed", type=cli.positive("--seed", allow_zero=True), default=0)
    args = parser.parse_args(argv)

    import jax
    import jax.numpy as jnp
    import numpy as np

    import envs
    from envs.qbert import QBERT_CONFIG
    from gracias_jax.config import make_config
    from gracias_jax.families import make_trainer
    from gracias_jax.learners import DDPGBatch
    from gracias_jax.loop import run_steps
    from gracias_jax.replay import frames

    games = 4
    env, params = envs.make("qbert", num_envs=games, num_threads=1)
    fill_steps = args.fill * games
    config = make_config(
        **{
            **QBERT_CONFIG,
            "agent": "gracias",
            "buffer_size": fill_steps,
            "learning_starts": 10 * fill_steps,
            "batch_size": args.batch_size,
        }
    )
    trainer = make_trainer(config, env, verbose=False)
    agent, init, train_step = trainer.agent, trainer.init, trainer.train_step
    runner = jax.jit(init)(jax.random.PRNGKey(args.seed), params)
    runner, _ = jax.jit(lambda r: run_steps(train_step, r, params, jnp.arange(args.fill)))(runner)
    memory = runner.memory
    probe_tau, probe_env = frames.sample(memory, jax.random.PRNGKey(10_000), (64,))
    probe, _ = frames.stacks(memory, probe_tau, probe_env)
    print(
        f"replay: {args.fill} vector steps x {games} games of random play, global reward total "
        f"{float(memory.reward.sum()):.0f}; probe: 64 states",
        flush=True,
    )

    base = agent.arbitrator.learner  # the DDPG learner itself (gracias_jax.arbitrators.ddpg.DDPG)
    for name in args.variants:
        critic_lr, actor_lr, critic_first, normalize, l2 = VARIANTS[name]
        actor = dataclasses.replace(base.actor, normalize=normalize)
        learner = dataclasses.replace(
            base,
            learning_rate=critic_lr,
            actor_learning_rate=actor_lr,
            normalize=normalize,
            actor_network=actor,
            preactivation_l2=l2,
        )
        warmup = dataclasses.replace(learner, actor_learning_rate=0.0)  # Adam at rate 0: the actor stays put

        def step(state, key, learner=learner, warmup=warmup, use_actor=True):
            tau, game = frames.sample(memory, key, (args.batch_size,))
            obs, next_obs = frames.stacks(memory, tau, game)
            slot = tau % memory.steps
            batch = DDPGBatch(
                obs,
                memory.weights[slot, game],
                memory.reward[slot, game],
                config.arbitrator_gamma * (1.0 - memory.terminated[slot, game]),
                next_obs,
            )
            return (learner if use_actor else warmup).update(state, batch)[0]

        update = jax.jit(step)
        critic_update = jax.jit(lambda s, k: step(s, k, use_actor=False))
        weights = jax.jit(lambda s, frames, learner=learner: learner.actor.apply(s.actor, frames))
        slope = jax.jit(
            lambda s, frames, learner=learner: jnp.abs(
                jax.grad(lambda w_: learner.critic.apply(s.critic, frames, w_).sum())(
                    learner.actor.apply(s.actor, frames)
                )
            ).mean()
        )
        state = learner.init(jax.random.PRNGKey(args.seed + 1))
        print(
            f"\n{name}: critic lr {critic_lr:g}, actor lr {actor_lr:g}, critic alone for the first "
            f"{critic_first} updates"
            + (", w / sum(w)" if normalize else "")
            + (f", pre-tanh penalty {l2:g}" if l2 else ""),
            flush=True,
        )
        print(
            "  updates | mean w (life, color_transition, disc, green) | spread over states | saturated | "
            "critic |dQ/dw|",
            flush=True,
        )
        start = time.perf_counter()
        for i in range(args.updates + 1):
            if i % args.every == 0:
                w = np.asarray(weights(state, probe))
                saturated = float(np.mean((w < 0.02) | (w > 0.98)))
                print(
                    f"  {i:7d} | {np.array2string(w.mean(0), precision=3)} | {w.std(0).mean():.3f} | "
                    f"{saturated:.0%} | {float(slope(state, probe)):.2g}",
                    flush=True,
                )
            if i < args.updates:
                key = jax.random.fold_in(jax.random.PRNGKey(args.seed + 2), i)
                state = (critic_update if i < critic_first else update)(state, key)
        print(f"  ({time.perf_counter() - start:.0f} s)", flush=True)
    env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())

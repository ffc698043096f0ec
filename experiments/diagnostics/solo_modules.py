"""Does each Bunny World module learn its own sub-task? Train it alone, then test its greedy policy.

    python -m experiments.diagnostics.solo_modules  # every variant, 100 epochs x 1000 steps, 3 seeds
    python -m experiments.diagnostics.solo_modules --variants lr_3e-4 --modules avoid_predator --epochs 40

Each variant trains CollectFood (module 0) and AvoidPredator (module 1) alone on their own rewards
(agent "solo": the paper's Table 5 Double-DQN acting on its own greedy policy, epsilon-greedy), in
a vmapped grid over seeds, then tests each seed's greedy policy:

* CollectFood: how often its greedy action is the move toward the closest food on 2048 fixed start
  states (a module that ignores the state scores about 0.25), how many distinct greedy actions it
  uses there, the share of its ReLU units that are zero on every one of those states (dead: they pass
  no gradient and never recover), and food eaten per step in 256 greedy episodes, against the
  "walk to the closest food" heuristic of `envs.bunny_world` (the bar: >= 80% toward the
  food and >= half the heuristic's food per step);
* AvoidPredator: mean episode length (survival, up to the 1000-step cap) in the same episodes,
  against the greedy "flee" heuristic (the bar: >= half of it).

Variants change the module learning rate (the paper's 1e-2 against 1e-3 and the Bunny World
protocol's 3e-4) and the observation
encoding (`features`: offsets from the agent, or absolute positions).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from typing import Any

from experiments import cli

# name -> (TrainConfig overrides, Bunny World params overrides)
VARIANTS: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
    "lr_3e-4": ({"module_lr": 3e-4}, {}),  # the Bunny World protocol's rate
    "lr_1e-3": ({"module_lr": 1e-3}, {}),
    "paper_lr": ({"module_lr": 1e-2}, {}),
    "lr_1e-3_absolute": ({"module_lr": 1e-3}, {"features": "absolute"}),
    "paper_lr_absolute": ({"module_lr": 1e-2}, {"features": "absolute"}),
}


def dead_units(net: Any, module_params: Any, inputs: Any) -> list[float]:
    """Per hidden layer of one `networks.MLP`, the share of ReLU units that are 0 on every input."""
    import jax.numpy as jnp

    _, captured = net.apply(module_params, inputs, capture_intermediates=True, mutable=["intermediates"])
    layers = captured["intermediates"]
    hidden = [layers[f"Dense_{i}"]["__call__"][0] for i in range(len(net.hidden))]  # pre-ReLU outputs
    return [float(jnp.mean(jnp.all(h <= 0.0, axis=0))) for h in hidden]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.diagnostics.solo_modules", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--epochs", type=cli.positive("--epochs"), default=100, help="epochs of 1000 env steps")
    parser.add_argument("--seeds", type=cli.positive("--seeds"), default=3)
    parser.add_argument("--variants", type=cli.agent_list(tuple(VARIANTS)), default=tuple(VARIANTS))
    parser.add_argument("--episodes", type=cli.positive("--episodes"), default=256, help="greedy test episodes")
    parser.add_argument(
        "--modules",
        type=cli.agent_list(("collect_food", "avoid_predator")),
        default=("collect_food", "avoid_predator"),
        help="which modules to train (default: both)",
    )
    args = parser.parse_args(argv)

    import jax
    import jax.numpy as jnp
    import numpy as np

    import envs
    from envs.bunny_world import closest_food
    from experiments.diagnostics.bunny_policies import episode_stats, greedy_move, heuristic_policies
    from gracias_jax.config import make_config
    from gracias_jax.families import make_trainer
    from gracias_jax.grids.layout import run_keys

    print(
        "variant | module | seed | greedy = toward food | distinct greedy actions | dead units per layer | "
        "food / step | length"
    )
    for name in args.variants:
        config_over, env_over = VARIANTS[name]
        env, params = envs.make("bunny_world", **env_over)
        probe = jax.vmap(lambda key, env=env, params=params: env.reset_env(key, params)[1])(
            jax.random.split(jax.random.PRNGKey(99), 2048)
        )
        toward = jax.vmap(lambda s, params=params: greedy_move(s, params, closest_food(s), 1.0))(probe)
        for policy in ("random", "closest_food", "flee"):
            play = jax.jit(
                lambda key, policy=policy, env=env, params=params: episode_stats(
                    env, params, heuristic_policies(params)[policy], key, args.episodes
                )
            )(jax.random.PRNGKey(7))
            print(
                f"{name} | ({policy} policy) | | | | | {float(play['food'].sum() / play['length'].sum()):.3f} | "
                f"{float(play['length'].mean()):.0f}",
                flush=True,
            )
        for module in (env.module_names.index(m) for m in args.modules):
            config = make_config(
                agent="solo", solo_module=module, num_epochs=args.epochs, train_steps_per_epoch=1000, **config_over
            )
            trainer = make_trainer(config, env)
            agent = trainer.agent
            start = time.perf_counter()
            learners, _ = jax.jit(jax.vmap(trainer.train, in_axes=(0, None)))(run_keys(0, args.seeds), params)
            learners = jax.block_until_ready(learners)  # dispatch is asynchronous: time the training itself
            seconds = time.perf_counter() - start

            def module_q(module_params, state, agent=agent, env=env, params=params):
                return agent.modules.q_values(module_params, agent.module_obs(env.get_obs(state, params)))[0]

            @jax.jit  # states as arguments: closed over, XLA would constant-fold their 2048-state program
            def evaluate(module_params, probe, toward, module_q=module_q, env=env, params=params):
                greedy = jnp.argmax(jax.vmap(lambda s: module_q(module_params, s))(probe), axis=-1)
                play = episode_stats(
                    env,
                    params,
                    lambda key, s: jnp.argmax(module_q(module_params, s)),
                    jax.random.PRNGKey(7),
                    args.episodes,
                )
                return greedy, jnp.mean(greedy == toward), play

            probe_inputs = jax.vmap(
                lambda s, agent=agent, env=env, params=params: agent.module_obs(env.get_obs(s, params))[0]
            )(probe)
            for seed in range(args.seeds):
                module_params = jax.tree.map(lambda x, seed=seed: x[seed], learners.modules.params)
                greedy, agree, play = evaluate(module_params, probe, toward)
                one_net = jax.tree.map(lambda x: x[0], module_params)  # the stack of K = 1 module
                dead = "/".join(f"{d:.0%}" for d in dead_units(agent.modules.net, one_net, probe_inputs))
                print(
                    f"{name} | {env.module_names[module]} | {seed} | {float(agree):.2f} | "
                    f"{len(np.unique(np.asarray(greedy)))} | {dead} | "
                    f"{float(play['food'].sum() / play['length'].sum()):.3f} | {float(play['length'].mean()):.0f}",
                    flush=True,
                )
            print(
                f"({name}, {env.module_names[module]}: {args.seeds} seeds x {args.epochs}k steps trained in "
                f"{seconds:.0f} s)",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Does Bunny World's CollectFood module learn its sub-task? Train it alone, then test its greedy policy.

    python -m experiments.food_module                         # every variant, 40 epochs x 1000 steps, 3 seeds
    python -m experiments.food_module --variants paper,easiest --epochs 200

Each variant trains the CollectFood module on its own reward (agent "solo", module 0, the paper's
Table 5 Double-DQN and this project's defaults) in a vmapped grid over seeds, then reports, per seed:
how often its greedy action is the move toward the closest food on 2048 fixed start states (a
module that ignores the state scores about 0.25), how many distinct greedy actions it uses there,
the mean gap between its two best Q-values, the share of its ReLU units that are zero on every one
of those states (dead: they pass no gradient and never recover), per hidden layer, and food eaten /
episode length in 256 greedy episodes
of up to 1000 steps. The same episodes are played by a random policy and by the hand-written
"walk to the closest food" policy of `envs.bunny_world` for scale. Variants take away the
predator (capture radius 0), Table 2's -10 per step, the learner's own exploration (epsilon 1
throughout: off-policy learning from random play) or the sparsity (100 particles instead of 10).
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any, Sequence

from experiments import cli

# name -> (TrainConfig overrides, Bunny World params overrides)
NO_CAPTURE = dict(capture_radius=0.0)
VARIANTS: dict[str, tuple[dict[str, Any], dict[str, Any]]] = {
    "paper": ({}, {}),
    "no_capture": ({}, NO_CAPTURE),
    "no_capture_no_time_penalty": ({}, {**NO_CAPTURE, "food_module_time_penalty": 0.0}),
    "no_capture_lr_1e-3": ({"module_lr": 1e-3}, NO_CAPTURE),
    "no_capture_gamma_0.99": ({"module_gamma": 0.99}, NO_CAPTURE),
    "no_capture_random_play": ({"epsilon_end": 1.0}, NO_CAPTURE),
    "easiest": ({"epsilon_end": 1.0}, {**NO_CAPTURE, "food_module_time_penalty": 0.0, "num_food": 100}),
    "easiest_lr_1e-3": ({"epsilon_end": 1.0, "module_lr": 1e-3},
                        {**NO_CAPTURE, "food_module_time_penalty": 0.0, "num_food": 100}),
    "lr_1e-3": ({"module_lr": 1e-3}, {}),
}


def dead_units(net: Any, module_params: Any, inputs: Any) -> list[float]:
    """Per hidden layer of one `networks.MLP`, the share of ReLU units that are 0 on every input."""
    import jax.numpy as jnp

    _, captured = net.apply(module_params, inputs, capture_intermediates=True, mutable=["intermediates"])
    layers = captured["intermediates"]
    hidden = [layers[f"Dense_{i}"]["__call__"][0] for i in range(len(net.hidden))]  # pre-ReLU outputs
    return [float(jnp.mean(jnp.all(h <= 0.0, axis=0))) for h in hidden]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.food_module", description=__doc__.split("\n\n")[0])
    parser.add_argument("--epochs", type=cli.positive("--epochs"), default=40, help="epochs of 1000 env steps")
    parser.add_argument("--seeds", type=cli.positive("--seeds"), default=3)
    parser.add_argument("--variants", type=cli.agent_list(tuple(VARIANTS)), default=tuple(VARIANTS))
    parser.add_argument("--episodes", type=cli.positive("--episodes"), default=256, help="greedy test episodes")
    args = parser.parse_args(argv)

    import jax
    import jax.numpy as jnp
    import numpy as np

    import envs
    from envs.bunny_world import _greedy_move, _policies, closest_food, episode_stats
    from gracias_jax.config import make_config
    from gracias_jax.grid import run_keys
    from gracias_jax.train import make_train, make_train_step

    print("variant | seed | greedy = toward food | distinct greedy actions | top-2 Q gap | dead units per layer | "
          "food / episode | length")
    for name in args.variants:
        config_over, env_over = VARIANTS[name]
        env, params = envs.make("bunny_world", **env_over)
        config = make_config(agent="solo", solo_module=0, num_epochs=args.epochs, train_steps_per_epoch=1000,
                             **config_over)
        agent, _, _ = make_train_step(config, env)
        start = time.perf_counter()
        learners, _ = jax.jit(jax.vmap(make_train(config, env), in_axes=(0, None)))(run_keys(0, args.seeds), params)
        seconds = time.perf_counter() - start

        def module_q(module_params, state):
            obs = env.get_obs(state, params)
            return agent.modules.q_values(module_params, agent.module_obs(obs))[0]  # [A]

        def start_state(key):
            return env.reset_env(key, params)[1]

        probe = jax.vmap(start_state)(jax.random.split(jax.random.PRNGKey(99), 2048))
        toward = jax.vmap(lambda s: _greedy_move(s, params, closest_food(s), 1.0))(probe)

        @jax.jit  # states as arguments: closed over, XLA would constant-fold their 2048-state program
        def evaluate(module_params, probe, toward):
            q = jax.vmap(lambda s: module_q(module_params, s))(probe)
            top2 = jnp.sort(q, axis=-1)[:, -2:]
            greedy = jnp.argmax(q, axis=-1)
            play = episode_stats(env, params, lambda key, s: jnp.argmax(module_q(module_params, s)),
                                 jax.random.PRNGKey(7), args.episodes)
            return greedy, jnp.mean(greedy == toward), jnp.mean(top2[:, 1] - top2[:, 0]), play

        probe_inputs = jax.vmap(lambda s: agent.module_obs(env.get_obs(s, params))[0])(probe)
        for seed in range(args.seeds):
            module_params = jax.tree.map(lambda x: x[seed], learners.modules.params)
            greedy, agree, gap, play = evaluate(module_params, probe, toward)
            one_net = jax.tree.map(lambda x: x[0], module_params)  # the stack of K = 1 module
            dead = "/".join(f"{d:.0%}" for d in dead_units(agent.modules.net, one_net, probe_inputs))
            print(f"{name} | {seed} | {float(agree):.2f} | {len(np.unique(np.asarray(greedy)))} | {float(gap):.3f} | "
                  f"{dead} | {float(play['food'].mean()):.2f} | {float(play['length'].mean()):.0f}", flush=True)
        for policy in ("random", "closest_food"):
            play = jax.jit(lambda key, policy=policy: episode_stats(env, params, _policies(params)[policy], key,
                                                                     args.episodes))(jax.random.PRNGKey(7))
            print(f"{name} | ({policy} policy) | | | | | {float(play['food'].mean()):.2f} | "
                  f"{float(play['length'].mean()):.0f}", flush=True)
        print(f"({name}: {args.seeds} seeds x {args.epochs}k steps trained in {seconds:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

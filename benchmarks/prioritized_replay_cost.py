"""What prioritised replay costs a training epoch: one run's epoch (the domain's env steps, then its greedy test
episodes) with `replay="uniform"` and `replay="prioritized"`, the preset's sizes (buffer 50k, batch 32), timed
interleaved (uniform, prioritised, uniform, ...) so that a noisy shared machine slows both alike.

    python benchmarks/prioritized_replay_cost.py --out docs/results/per-step-cost/cost.json
    python benchmarks/prioritized_replay_cost.py --envs racetrack --agents gracias --epochs 4

docs/results.md ("Prioritised replay against uniform") reads the JSON it writes.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=["racetrack", "bunny_world"])
    parser.add_argument("--agents", nargs="+", default=["gracias", "gmq"])
    parser.add_argument("--epochs", type=int, default=6, help="timed epochs per replay (after one to compile)")
    parser.add_argument("--out", default=None, help="write the medians here as JSON")
    args = parser.parse_args()

    import jax

    import envs
    import gracias_jax as gj

    rows = []
    for env_name in args.envs:
        env, params = envs.make(env_name)
        steps = envs.domain(env_name).PROTOCOL.steps_per_epoch  # the sweep's epoch on this domain
        for agent in args.agents:
            timed = {}
            for replay in ("uniform", "prioritized"):
                config = gj.make_config(agent=agent, replay=replay, num_epochs=50, train_steps_per_epoch=steps)
                trainer = gj.make_trainer(config, env)
                runner = jax.jit(trainer.init)(jax.random.PRNGKey(0), params)
                epoch = jax.jit(trainer.epoch)
                runner, metrics = epoch(runner, params, 0)  # compiles; learning starts inside it
                jax.block_until_ready(metrics)
                timed[replay] = [epoch, runner, []]
            for i in range(1, args.epochs + 1):
                for entry in timed.values():
                    epoch, runner, times = entry
                    start = time.perf_counter()
                    runner, metrics = epoch(runner, params, i)
                    jax.block_until_ready(metrics)
                    times.append(time.perf_counter() - start)
                    entry[1] = runner
            medians = {replay: statistics.median(entry[2]) for replay, entry in timed.items()}
            rows.append(
                dict(
                    env=env_name,
                    agent=agent,
                    env_steps_per_epoch=steps,
                    epochs=args.epochs,
                    uniform_s=medians["uniform"],
                    prioritized_s=medians["prioritized"],
                    ratio=medians["prioritized"] / medians["uniform"],
                )
            )
            print(
                f"{env_name} {agent}: epoch of {steps:,} env steps, median over {args.epochs}: uniform "
                f"{medians['uniform']:.3f} s, prioritised {medians['prioritized']:.3f} s "
                f"({medians['prioritized'] / medians['uniform']:.2f}x)",
                flush=True,
            )
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as f:
            json.dump(
                dict(
                    machine=platform.processor() or platform.machine(),
                    cpus=os.cpu_count(),
                    jax=jax.__version__,
                    rows=rows,
                ),
                f,
                indent=1,
            )
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

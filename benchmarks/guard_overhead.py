"""What the NaN/Inf guard and checkpointed chunks cost: the sweep's batched runs with and without them.

Racetrack GRACIAS, 10 runs (5 settings x 2 seeds) on one XLA device, 4 epochs of 1000 env steps,
compiled once per variant, median of `--repeats` timed calls, all in one process:

    python benchmarks/guard_overhead.py

- `unguarded`: every epoch in one call, no finiteness checks (the baseline);
- `guarded`: the same with the guard (per-run check of learners and metrics, and a select that
  freezes a diverged run's state), as the sweep runs it;
- `guarded, chunks of 1 + checkpoint`: the sweep with `--checkpoint-every 1`: one call per epoch
  and an orbax save of the whole state after each (a worst case: the default is every 10 epochs).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import jax

import envs
from gracias_jax.config import make_config
from gracias_jax.grids.chunked import flat_inputs, make_runs, run_grid


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--epochs", type=int, default=4)
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    env, _ = envs.make("racetrack")
    params = envs.reward_settings("racetrack")
    config = make_config(agent="gracias", num_epochs=args.epochs, train_steps_per_epoch=1000)
    inputs = flat_inputs(0, args.seeds, params)
    runs = 5 * args.seeds
    steps = runs * args.epochs * config.train_steps_per_epoch
    variants = {
        "unguarded": dict(batch=make_runs(config, env, guard=False)),
        "guarded": dict(batch=make_runs(config, env)),
        "guarded, chunks of 1 + checkpoint": dict(batch=make_runs(config, env), checkpoint_every=1),
    }
    times: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(args.repeats):
        for name, v in variants.items():
            with tempfile.TemporaryDirectory() as folder:
                every = v.get("checkpoint_every")
                result = run_grid(
                    v["batch"],
                    inputs,
                    5,
                    args.seeds,
                    jax.devices()[:1],
                    checkpoint_every=every,
                    checkpoint_dir=os.path.join(folder, "ck") if every else None,
                )
            times[name].append(result.run_s)  # compile time excluded; the checkpoint saves included
    base = statistics.median(times["unguarded"])
    print(
        f"{runs} runs x {args.epochs} epochs x 1000 steps, 1 device, {args.repeats} repeats; "
        f"{time.strftime('%Y-%m-%d')}, jax {jax.__version__}, {os.cpu_count()} cores"
    )
    for name, ts in times.items():
        med = statistics.median(ts)
        print(
            f"{name:36s} median {med:7.2f} s  {steps / med:7,.0f} env-steps/s  x{med / base:.3f} of unguarded  "
            f"runs: {', '.join(f'{t:.2f}' for t in ts)}"
        )


if __name__ == "__main__":
    main()

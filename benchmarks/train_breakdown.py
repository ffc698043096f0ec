"""Where a GRACIAS training step's time goes: full learning vs. no learning vs. no arbitrator.

25 runs (5 seeds x 5 reward settings) of Racetrack on one XLA device, 1000 env steps per
call, median of 3 timed calls after a compile:

    python benchmarks/train_breakdown.py
"""

from __future__ import annotations

import statistics
import time

import jax
import jax.numpy as jnp

import envs
import gracias_jax as gj
from gracias_jax.grids.layout import make_grid, run_keys

STEPS = 1000


def bench(name: str, config: gj.TrainConfig) -> float:
    env, _ = envs.make("racetrack")
    settings = envs.reward_settings("racetrack")
    trainer = gj.make_trainer(config, env)

    def fused(key, params):
        runner = trainer.init(key, params)
        runner, stats = jax.lax.scan(lambda r, t: trainer.train_step(r, params, t), runner, jnp.arange(STEPS))
        return stats["module_loss"].sum()

    grid, keys = make_grid(fused), run_keys(0, 5)
    jax.block_until_ready(grid(keys, settings))
    times = []
    for _ in range(3):
        start = time.perf_counter()
        jax.block_until_ready(grid(keys, settings))
        times.append(time.perf_counter() - start)
    rate = 25 * STEPS / statistics.median(times)
    print(f"| {name} | {rate:,.0f} | {1e6 / rate * 25:.0f} |", flush=True)
    return rate


if __name__ == "__main__":
    print("| variant (25 runs, 1 device) | env-steps/s | us per grid step |\n|---|---:|---:|")
    bench("gracias, full learning", gj.make_config(agent="gracias", learning_starts=32))
    bench("gracias, no learning (act + env + replay)", gj.make_config(agent="gracias", learning_starts=10**6))
    bench("gmq: module updates, no arbitrator", gj.make_config(agent="gmq", learning_starts=32))

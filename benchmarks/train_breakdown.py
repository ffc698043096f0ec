"""Where a GRACIAS training step's time goes: full learning vs. no learning vs. no arbitrator.

25 runs (5 seeds x 5 reward settings) of Racetrack on one XLA device, `--steps` (1000) env steps
per call, median of `--repeats` (3) timed calls after a compile:

    python benchmarks/train_breakdown.py
    python benchmarks/train_breakdown.py --record docs/benchmarks/train_breakdown-DATE.json --beside "nothing"

With `--record PATH` the raw numbers (every timed call's rate, each first call's time) are also written
to a JSON record (benchmarks/record.py), from which docs/benchmarks.md's table is generated.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from anywhere in the repo

import envs  # noqa: E402
import gracias_jax as gj  # noqa: E402
from benchmarks import record  # noqa: E402
from gracias_jax.grids.layout import make_grid, run_keys  # noqa: E402

ENV = "racetrack"
SEEDS = 5  # x the domain's 5 reward settings = 25 runs
# (key, the table's label, agent, learning_starts): no learning = learning never starts within the call
VARIANTS = (
    ("full", "gracias, full learning", "gracias", 32),
    ("no_learning", "gracias, no learning (act + env + replay)", "gracias", 10**6),
    ("no_arbitrator", "gmq: module updates, no arbitrator", "gmq", 32),
)
COLUMNS = {
    "variant": "'full' (GRACIAS, every learner updated per env step), 'no_learning' (GRACIAS acting, env and "
    "replay writes; learning_starts beyond the call) or 'no_arbitrator' (GM-Q: the module updates, no arbitrator)",
    "label": "the table's name of the variant",
    "agent": "gracias_jax agent",
    "learning_starts": "env step from which the learners update",
    "runs": "runs of the grid (seeds x reward settings), on one XLA device",
    "steps_per_call": "env steps per run per timed call",
    "rates": "env-steps/s of each timed call, summed over the runs, in order (the table shows their median)",
    "first_call_s": "seconds of the first call (compile + one call)",
}


def bench(label: str, config: gj.TrainConfig, steps: int, repeats: int) -> dict:
    """One variant's row: `repeats` timed calls of the 25-run grid after a first (compile) call."""
    env, _ = envs.make(ENV)
    settings = envs.reward_settings(ENV)
    trainer = gj.make_trainer(config, env)

    def fused(key, params):
        runner = trainer.init(key, params)
        runner, stats = jax.lax.scan(lambda r, t: trainer.train_step(r, params, t), runner, jnp.arange(steps))
        return stats["module_loss"].sum()

    grid, keys = make_grid(fused), run_keys(0, SEEDS)
    runs = SEEDS * jax.tree.leaves(settings)[0].shape[0]
    start = time.perf_counter()
    jax.block_until_ready(grid(keys, settings))
    first_call_s = time.perf_counter() - start
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(grid(keys, settings))
        times.append(time.perf_counter() - start)
    rates = [runs * steps / t for t in times]
    rate = statistics.median(rates)
    print(f"| {label} | {rate:,.0f} | {1e6 / rate * runs:.0f} |", flush=True)
    return {"runs": runs, "steps_per_call": steps, "rates": rates, "first_call_s": first_call_s}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=1000, help="env steps per run per timed call")
    parser.add_argument("--repeats", type=int, default=3, help="timed calls per variant (median reported)")
    record.add_flags(parser)
    args = record.parse(parser, argv)
    print("| variant (25 runs, 1 device) | env-steps/s | us per grid step |\n|---|---:|---:|")
    rows = []
    for key, label, agent, learning_starts in VARIANTS:
        config = gj.make_config(agent=agent, learning_starts=learning_starts)
        row = bench(label, config, args.steps, args.repeats)
        rows.append({"variant": key, "label": label, "agent": agent, "learning_starts": learning_starts, **row})
    if args.record:
        config = gj.make_config(agent="gracias")
        record.write(
            args.record,
            name="train_breakdown",
            command=sys.argv,
            rows=rows,
            columns=COLUMNS,
            beside=args.beside,
            extra={
                "settings": {"env": ENV, "seeds": SEEDS, "steps": args.steps, "repeats": args.repeats},
                "config": {k: getattr(config, k) for k in ("arbitrator", "batch_size")},
                "num_modules": envs.make(ENV)[0].num_modules,
            },
        )


if __name__ == "__main__":
    main()

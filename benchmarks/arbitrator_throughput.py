"""Env-steps/s of each arbitrator's 25-run grid (5 seeds x 5 reward settings), timed interleaved.

Every arbitrator's fused training scan (one update of every learner per env step, batch 32) is
compiled first; then the timed calls go round-robin (ddpg, td3, sac, ..., ddpg, td3, ...), so that
a noisy shared machine slows every arbitrator alike, and the table reports each one's median and
its ratio to DDPG's, measured in the same minutes. Runs are split over one host device per core.

    python benchmarks/arbitrator_throughput.py                      # Racetrack and Bunny World
    python benchmarks/arbitrator_throughput.py --envs racetrack --arbitrators ddpg td3 --steps 500
    python benchmarks/arbitrator_throughput.py --record docs/benchmarks/arbitrator-DATE.json --beside "nothing"

With `--record PATH` the raw numbers (every timed call's rate) are also written to a JSON record
(benchmarks/record.py), from which docs/benchmarks.md's table is generated.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from anywhere in the repo

from benchmarks import record  # noqa: E402

RUNS = 25  # 5 seeds x 5 reward settings
COLUMNS = {
    "env": "domain name (envs.make)",
    "arbitrator": "GRACIAS arbitrator (gracias_jax.arbitrators)",
    "runs": "runs per grid call (5 seeds x 5 reward settings)",
    "steps_per_run": "env steps per run per timed call",
    "first_call_s": "seconds of the first call (compile and one grid call)",
    "rates": "env-steps/s of each timed call, all runs summed, in call order (the table: median, min-max)",
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=["racetrack", "bunny_world"])
    parser.add_argument(
        "--arbitrators",
        nargs="+",
        default=["ddpg", "td3", "sac"],
        help="GRACIAS arbitrators (gracias_jax.arbitrators); the first is the baseline",
    )
    parser.add_argument("--steps", type=int, default=1000, help="env steps per run per timed call")
    parser.add_argument("--repeats", type=int, default=5, help="timed calls per arbitrator")
    parser.add_argument("--devices", type=int, default=os.cpu_count() or 1)
    record.add_flags(parser)
    args = record.parse(parser)

    from gracias_jax.grids.layout import use_host_devices

    use_host_devices(args.devices)
    import jax
    import jax.numpy as jnp

    import envs
    import gracias_jax as gj
    from gracias_jax.grids.layout import make_grid, run_keys

    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, {len(jax.devices())} "
        f"devices; date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; {args.steps} env steps per run "
        f"per call, 25 runs, median of {args.repeats} interleaved calls"
    )
    print(
        "| env | arbitrator | env-steps/s (median, 25 runs) | min - max | vs. "
        + args.arbitrators[0]
        + " | first call (s) |"
    )
    print("|---|---|---:|---:|---:|---:|")
    raw = []
    for name in args.envs:
        env, _ = envs.make(name)
        params, keys = envs.reward_settings(name), run_keys(0, 5)
        grids, first_call = {}, {}
        for arbitrator in args.arbitrators:
            config = gj.make_config(
                agent="gracias", arbitrator=arbitrator, learning_starts=32, epsilon_decay_steps=args.steps
            )
            trainer = gj.make_trainer(config, env)

            def fused(key, p, trainer=trainer):
                runner = trainer.init(key, p)
                runner, stats = jax.lax.scan(
                    lambda r, step: trainer.train_step(r, p, step), runner, jnp.arange(args.steps)
                )
                return stats["module_loss"].sum()

            grids[arbitrator] = make_grid(fused)
            start = time.perf_counter()
            jax.block_until_ready(grids[arbitrator](keys, params))
            first_call[arbitrator] = time.perf_counter() - start
        times: dict[str, list[float]] = {a: [] for a in args.arbitrators}
        for _ in range(args.repeats):
            for arbitrator in args.arbitrators:
                start = time.perf_counter()
                jax.block_until_ready(grids[arbitrator](keys, params))
                times[arbitrator].append(time.perf_counter() - start)
        rate = {a: RUNS * args.steps / statistics.median(t) for a, t in times.items()}
        for a, t in times.items():
            raw.append(
                {
                    "env": name,
                    "arbitrator": a,
                    "runs": RUNS,
                    "steps_per_run": args.steps,
                    "first_call_s": first_call[a],
                    "rates": [RUNS * args.steps / x for x in t],
                }
            )
            lo, hi = RUNS * args.steps / max(t), RUNS * args.steps / min(t)
            print(
                f"| {name} | {a} | {rate[a]:,.0f} | {lo:,.0f} - {hi:,.0f} | {rate[a] / rate[args.arbitrators[0]]:.2f}x "
                f"| {first_call[a]:.1f} |",
                flush=True,
            )
    if args.record:
        settings = {k: getattr(args, k) for k in ("envs", "arbitrators", "steps", "repeats", "devices")}
        settings["devices_used"] = len(jax.devices())
        record.write(
            args.record,
            name="arbitrator_throughput",
            command=sys.argv,
            rows=raw,
            columns=COLUMNS,
            beside=args.beside,
            extra={"settings": settings},
        )


if __name__ == "__main__":
    main()

"""Env-steps/s of GRACIAS with full learning (one update of every learner per env step, batch 32).

For each domain it times:
* the fused scan (`Trainer.train_step` under `lax.scan`), jit(vmap) over 1, 5 and 25 runs
  (25 = 5 seeds x 5 reward settings) on one XLA device, and 25 runs split over one host
  device per core (a fresh subprocess: the device count is fixed when JAX starts);
* the baseline: the same `train_step`, jitted, driven one env step at a time from a Python
  loop (how the authors' code and most PyTorch code run), one run.

Every figure is the median of `--repeats` timed calls after a warm-up (compile) call;
throughput is summed over the runs of the grid.

    python benchmarks/train_throughput.py                 # both domains, ~10 min on 2 cores
    python benchmarks/train_throughput.py --envs racetrack --steps 1000
    python benchmarks/train_throughput.py --host-devices 1 --runs 1,25   # on one GPU (gpu_check.sh)

On a GPU, `--host-devices 1`: the split over host devices is a CPU measurement (more than one
device there fails the worker's device-count check).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time


def worker(args: argparse.Namespace) -> list[dict]:
    from gracias_jax.grids.layout import use_host_devices

    use_host_devices(args.devices)
    import jax
    import jax.numpy as jnp

    import envs
    import gracias_jax as gj
    from gracias_jax.grids.layout import make_grid, run_keys

    assert len(jax.devices()) == args.devices, jax.devices()
    device = f"{jax.devices()[0].platform.upper()} {jax.devices()[0].device_kind}"
    rows = []
    for name in args.envs:
        env, _ = envs.make(name)
        settings = envs.reward_settings(name)
        config = gj.make_config(agent="gracias", learning_starts=32, epsilon_decay_steps=args.steps)
        trainer = gj.make_trainer(config, env)

        def fused(key, params, trainer=trainer):
            runner = trainer.init(key, params)
            runner, stats = jax.lax.scan(
                lambda r, t_: trainer.train_step(r, params, t_), runner, jnp.arange(args.steps)
            )
            return stats["module_loss"].sum()

        grid = make_grid(fused)
        for runs in args.runs if args.devices == 1 else [25]:
            seeds, num_settings = (runs, 1) if runs < 25 else (5, 5)
            params = jax.tree.map(lambda x, n=num_settings: x[:n], settings)
            keys = run_keys(0, seeds)
            start = time.perf_counter()
            jax.block_until_ready(grid(keys, params))
            compile_s = time.perf_counter() - start
            times = []
            for _ in range(args.repeats):
                start = time.perf_counter()
                jax.block_until_ready(grid(keys, params))
                times.append(time.perf_counter() - start)
            rows.append(
                dict(
                    env=name,
                    how=f"fused scan, {args.devices} device(s)",
                    runs=runs,
                    device=device,
                    steps_per_s=runs * args.steps / statistics.median(times),
                    spread=[runs * args.steps / t for t in (max(times), min(times))],
                    first_call_s=compile_s,
                )
            )
            progress(rows[-1])
        if args.devices == 1:  # the Python-loop baseline
            params = jax.tree.map(lambda x: x[0], settings)
            step = jax.jit(trainer.train_step)
            runner = jax.jit(trainer.init)(jax.random.PRNGKey(0), params)
            runner, _ = step(runner, params, jnp.int32(0))  # compile
            jax.block_until_ready(runner)
            times = []
            for _ in range(args.repeats):
                start = time.perf_counter()
                for t in range(args.loop_steps):
                    runner, _ = step(runner, params, jnp.int32(t + 40))
                jax.block_until_ready(runner)
                times.append(time.perf_counter() - start)
            rows.append(
                dict(
                    env=name,
                    how="Python loop, jitted train_step per env step",
                    runs=1,
                    device=device,
                    steps_per_s=args.loop_steps / statistics.median(times),
                    spread=[args.loop_steps / t for t in (max(times), min(times))],
                    first_call_s=0.0,
                )
            )
            progress(rows[-1])
    return rows


def progress(row: dict) -> None:
    """One line on stderr as each measurement ends (stdout is the worker's JSON): a run cut short
    by a timeout keeps what it measured."""
    print(
        f"{row['env']}, {row['how']}, {row['runs']} runs: {row['steps_per_s']:,.0f} env-steps/s "
        f"(first call {row['first_call_s']:.1f} s)",
        file=sys.stderr,
        flush=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=["bunny_world", "racetrack"])
    parser.add_argument("--steps", type=int, default=2000, help="env steps per run per timed call")
    parser.add_argument("--loop-steps", type=int, default=500, help="env steps per timed call of the Python loop")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--host-devices", type=int, default=os.cpu_count() or 1)
    parser.add_argument(
        "--runs",
        type=lambda s: [int(n) for n in s.split(",")],
        default=[1, 5, 25],
        help="grid sizes on one device, comma-separated (25 = 5 seeds x 5 settings; default 1,5,25)",
    )
    parser.add_argument("--devices", type=int, default=None, help=argparse.SUPPRESS)  # worker mode
    args = parser.parse_args()
    if any(not 1 <= r <= 25 for r in args.runs):
        parser.error("--runs: 1 to 24 (seeds of one setting) or 25 (5 seeds x 5 settings)")
    if args.devices is not None:
        print(json.dumps(worker(args)))
        return
    rows = []
    for devices in sorted({1, args.host_devices}):
        cmd = [
            sys.executable,
            __file__,
            "--devices",
            str(devices),
            "--steps",
            str(args.steps),
            "--loop-steps",
            str(args.loop_steps),
            "--repeats",
            str(args.repeats),
            "--runs",
            ",".join(map(str, args.runs)),
            "--envs",
            *args.envs,
        ]
        # the worker's stderr passes through, so a failing worker says why (stdout is its JSON)
        out = subprocess.run(cmd, check=True, stdout=subprocess.PIPE, text=True).stdout
        rows += json.loads(out.strip().splitlines()[-1])
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"{' / '.join(sorted({r['device'] for r in rows}))}; "
        f"date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; steps per run per call: {args.steps}"
    )
    print(
        "| env | how | runs | env-steps/s (median, summed over runs) | min - max | vs. Python loop | first call (s) |"
    )
    print("|---|---|---:|---:|---:|---:|---:|")
    for name in args.envs:
        base = next(r["steps_per_s"] for r in rows if r["env"] == name and r["how"].startswith("Python"))
        for r in (r for r in rows if r["env"] == name):
            lo, hi = r["spread"]
            print(
                f"| {name} | {r['how']} | {r['runs']} | {r['steps_per_s']:,.0f} | {lo:,.0f} - {hi:,.0f} | "
                f"{r['steps_per_s'] / base:.1f}x | {r['first_call_s']:.1f} |"
            )


if __name__ == "__main__":
    main()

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
    python benchmarks/train_throughput.py --record docs/benchmarks/train_throughput-DATE.json --beside "nothing"

With `--record PATH` the raw numbers (every timed call's rate, each first call's time) are also written
to a JSON record (benchmarks/record.py), from which docs/benchmarks.md's table is generated.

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
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from anywhere in the repo

from benchmarks import record  # noqa: E402  (imports no JAX: the worker sets its device count first)

# The authors' released TF1 code (Python 2.7, TensorFlow 1.9; one run, full learning, driven one env step at a
# time from Python) on 2 cores of a machine of this kind, measured before this project began: env-steps/s per
# domain. A fact the project was given, not a measurement any script here makes or can repeat (the code is not
# in this repository); docs/benchmarks.md's "x the authors' code" ratios divide the record's rates by it.
AUTHORS_TF1_STEPS_PER_S = {"bunny_world": 78, "racetrack": 84}

COLUMNS = {
    "env": "domain name (envs.make)",
    "method": "'fused_scan' (train_step under lax.scan, jit(vmap) over the runs) or 'python_loop' (one run, a "
    "jitted train_step called per env step from Python)",
    "devices": "XLA host devices of the worker process (the runs are split over them)",
    "runs": "runs of the grid (25 = 5 seeds x 5 reward settings; else seeds of setting 1)",
    "device": "the worker's first device: platform and kind",
    "steps_per_call": "env steps per run per timed call (scan length, or loop length)",
    "rates": "env-steps/s of each timed call, summed over the runs, in order (the table shows their median)",
    "first_call_s": "seconds of the first call (compile + one call); null for the loop (not timed)",
}


def worker(args: argparse.Namespace) -> dict:
    from gracias_jax.grids.layout import use_host_devices

    use_host_devices(args.devices)
    import jax
    import jax.numpy as jnp

    import envs
    import gracias_jax as gj
    from gracias_jax.grids.layout import make_grid, run_keys

    assert len(jax.devices()) == args.devices, jax.devices()
    device = f"{jax.devices()[0].platform.upper()} {jax.devices()[0].device_kind}"
    rows, facts = [], {}
    for name in args.envs:
        env, _ = envs.make(name)
        settings = envs.reward_settings(name)
        config = gj.make_config(agent="gracias", learning_starts=32, epsilon_decay_steps=args.steps)
        trainer = gj.make_trainer(config, env)
        facts[name] = {
            "num_modules": env.num_modules,
            "num_settings": int(jax.tree.leaves(settings)[0].shape[0]),
            "config": {k: getattr(config, k) for k in ("agent", "arbitrator", "batch_size", "learning_starts")},
        }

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
                    method="fused_scan",
                    devices=args.devices,
                    runs=runs,
                    device=device,
                    steps_per_call=args.steps,
                    rates=[runs * args.steps / t for t in times],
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
                    method="python_loop",
                    devices=args.devices,
                    runs=1,
                    device=device,
                    steps_per_call=args.loop_steps,
                    rates=[args.loop_steps / t for t in times],
                    first_call_s=None,
                )
            )
            progress(rows[-1])
    return {"rows": rows, "facts": facts}


def how(row: dict) -> str:
    """The table's 'how' of a row."""
    if row["method"] == "python_loop":
        return "Python loop, jitted train_step per env step"
    return f"fused scan, {row['devices']} device(s)"


def progress(row: dict) -> None:
    """One line on stderr as each measurement ends (stdout is the worker's JSON): a run cut short
    by a timeout keeps what it measured."""
    first = row["first_call_s"] or 0.0
    print(
        f"{row['env']}, {how(row)}, {row['runs']} runs: {statistics.median(row['rates']):,.0f} env-steps/s "
        f"(first call {first:.1f} s)",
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
    record.add_flags(parser)
    args = record.parse(parser)
    if any(not 1 <= r <= 25 for r in args.runs):
        parser.error("--runs: 1 to 24 (seeds of one setting) or 25 (5 seeds x 5 settings)")
    if args.devices is not None:
        print(json.dumps(worker(args)))
        return
    rows, facts = [], {}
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
        result = json.loads(out.strip().splitlines()[-1])
        rows += result["rows"]
        facts.update(result["facts"])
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
        base = next(statistics.median(r["rates"]) for r in rows if r["env"] == name and r["method"] == "python_loop")
        for r in (r for r in rows if r["env"] == name):
            rate, first = statistics.median(r["rates"]), r["first_call_s"]
            print(
                f"| {name} | {how(r)} | {r['runs']} | {rate:,.0f} | {min(r['rates']):,.0f} - {max(r['rates']):,.0f} | "
                f"{rate / base:.1f}x | {'' if first is None else f'{first:.1f}'} |"
            )
    if args.record:
        settings = {k: getattr(args, k) for k in ("envs", "steps", "loop_steps", "repeats", "host_devices", "runs")}
        record.write(
            args.record,
            name="train_throughput",
            command=sys.argv,
            rows=rows,
            columns=COLUMNS,
            beside=args.beside,
            extra={"settings": settings, "envs": facts},
        )


if __name__ == "__main__":
    main()

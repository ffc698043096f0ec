"""Env-steps/s of GRACIAS training on Deep Sea Treasure: the mo: host adapter vs the pure-JAX port.

Both through `gj.make_trainer` with the same config (GRACIAS, DDPG arbitrator, one update of every learner per
env step, batch 32, learning from step 32 on), one run of one game each (the adapter with `num_envs=1`: one host
call per env step; the port vmapped inside the scan as every vector domain), reward setting 1, the convex map
(`--concave` for the other). One jitted `lax.scan` of `Trainer.train_step` over `--steps` steps per call (no test
games); both compiled first, then `--repeats` timed calls of each, alternating so that both see the same load.
The table gives medians (min-max) and the ratio port / adapter.

    python benchmarks/dst_port.py                     # about a minute on 2 cores
    python benchmarks/dst_port.py --steps 4000 --repeats 5 --concave
    python benchmarks/dst_port.py --record docs/benchmarks/dst_port-DATE.json --beside "nothing"

With `--record PATH` the raw numbers (every repeat's rate) are also written to a JSON record
(benchmarks/record.py), from which docs/benchmarks.md's numbers are generated.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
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
from gracias_jax.loop import run_steps  # noqa: E402

COLUMNS = {
    "domain": "envs.make name ('mo:deep-sea-treasure...' the host adapter, 'deep_sea_treasure' the pure-JAX port)",
    "method": "'host_adapter' (1 game, one io_callback per step) or 'jax_port' (in the scan)",
    "steps_per_call": "env steps per timed call (one jitted lax.scan of Trainer.train_step)",
    "first_call_s": "seconds of the first call (compile and the first steps)",
    "rates": "env-steps/s of each timed call, in order (the table: median, min-max)",
}


def prepare(name: str, steps: int, concave: bool) -> tuple:
    """(jitted scan of `steps` train steps, runner): GRACIAS on domain `name`, reward setting 1."""
    config = gj.make_config(agent="gracias", learning_starts=32, epsilon_decay_steps=steps, train_steps_per_epoch=steps)
    if name.startswith("mo:"):
        env, _ = envs.make(name, num_envs=1)
        test_env, _ = envs.make(name, num_envs=config.test_episodes)
        params = envs.reward_settings(name, 1)
        trainer = gj.make_trainer(config, env, test_env=test_env)
    else:
        env, _ = envs.make(name)
        params = envs.reward_settings(name, 1, concave=concave)
        trainer = gj.make_trainer(config, env)
    runner = jax.jit(trainer.init)(jax.random.PRNGKey(0), params)
    scan = jax.jit(lambda runner, ts: run_steps(trainer.train_step, runner, params, ts)[0])
    return scan, runner


def fmt(x: float) -> str:
    return f"{x / 1e3:.2f}k"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=2000, help="env steps per timed call")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--concave", action="store_true", help="the concave map (deep-sea-treasure-concave-v0)")
    record.add_flags(parser)
    a = record.parse(parser)
    host = "mo:deep-sea-treasure-concave-v0" if a.concave else "mo:deep-sea-treasure-v0"
    names = (host, "deep_sea_treasure")
    load = os.getloadavg()
    print(
        f"# {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, {platform.node()}, "
        f"{os.cpu_count()} CPUs, jax {jax.__version__}, {jax.devices()[0]}; load average {load[0]:.2f} "
        f"{load[1]:.2f} {load[2]:.2f}; GRACIAS, 1 run, {a.steps} env steps x {a.repeats} repeats"
    )
    runs, first_s = {}, {}
    for name in names:
        start = time.perf_counter()
        scan, runner = prepare(name, a.steps, a.concave)
        runner = jax.block_until_ready(scan(runner, jnp.arange(a.steps)))  # compile; learning has started after it
        first_s[name] = time.perf_counter() - start
        runs[name] = [scan, runner]
    rates = {name: [] for name in names}
    for r in range(a.repeats):
        ts = jnp.arange(a.steps) + (r + 1) * a.steps
        for name in names:
            scan, runner = runs[name]
            start = time.perf_counter()
            runs[name][1] = jax.block_until_ready(scan(runner, ts))
            rates[name].append(a.steps / (time.perf_counter() - start))
    print("| domain | how | first call (s) | env-steps/s (median) | min - max |")
    print("|---|---|---:|---:|---:|")
    for name, how in zip(names, ("host adapter, 1 game (one io_callback per step)", "pure-JAX port (in the scan)")):
        x = rates[name]
        print(f"| {name} | {how} | {first_s[name]:.1f} | {fmt(statistics.median(x))} | {fmt(min(x))} - {fmt(max(x))} |")
    ratio = statistics.median(rates[names[1]]) / statistics.median(rates[names[0]])
    print(f"port / adapter: {ratio:.2f}x (medians); load average after: {os.getloadavg()[0]:.2f}")
    if a.record:
        raw = [
            {"domain": n, "method": m, "steps_per_call": a.steps, "first_call_s": first_s[n], "rates": rates[n]}
            for n, m in zip(names, ("host_adapter", "jax_port"))
        ]
        settings = {k: getattr(a, k) for k in ("steps", "repeats", "concave")}
        record.write(
            a.record,
            name="dst_port",
            command=sys.argv,
            rows=raw,
            columns=COLUMNS,
            beside=a.beside,
            extra={"settings": settings},
        )


if __name__ == "__main__":
    main()

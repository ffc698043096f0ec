"""Random-policy environment throughput (env-steps/s) of the pure-JAX domains.

For each domain and batch size B, one `jax.jit` of a `lax.scan` over steps of
`jax.vmap(env.step)` with uniformly random actions (sampled inside the scan, so the
sampling is part of the cost) is compiled, warmed up, then timed `--repeats` times;
the table shows the median (and the min-max range). The baseline is the same
environment stepped one env at a time from a Python loop calling one jitted
single-env step (action sampling included in that jitted call).

    python benchmarks/env_throughput.py                    # bunny_world and racetrack
    python benchmarks/env_throughput.py --envs racetrack --steps 500
    python benchmarks/env_throughput.py --record docs/benchmarks/env_throughput-DATE.json --beside "nothing"

With `--record PATH` the raw numbers (every repeat's rate) are also written to a JSON record
(benchmarks/record.py), from which docs/benchmarks.md's table is generated.

The scan length is `--steps`, shortened for a batch where the rate measured at the previous,
smaller batch predicts a call longer than `--target-seconds` (the table lists the length used).

A domain that fails to import or build is reported as skipped. Qbert steps through a
host call into the ALE with its own batching and is not a `jax.vmap` domain: it is not
benchmarked here.
"""

from __future__ import annotations

import argparse
import datetime
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from anywhere in the repo

import envs  # noqa: E402
from benchmarks import record  # noqa: E402

DEFAULT_ENVS = ("bunny_world", "racetrack")
DEFAULT_SIZES = (1, 16, 256, 4096, 65536)


def fused_runner(env: Any, params: Any, batch: int, steps: int) -> Callable:
    """jit(scan over `steps` of vmap(env.step)) with random actions; returns (state, key, sum r)."""
    vstep = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    def run(state: Any, key: jax.Array) -> tuple[Any, jax.Array, jax.Array]:
        def body(carry, _):
            state, key, total = carry
            key, k_act, k_step = jax.random.split(key, 3)
            actions = jax.random.randint(k_act, (batch,), 0, env.num_actions)
            _, state, reward, *_ = vstep(jax.random.split(k_step, batch), state, actions, params)
            return (state, key, total + reward.sum()), None

        (state, key, total), _ = jax.lax.scan(body, (state, key, jnp.float32(0)), None, length=steps)
        return state, key, total  # the reward sum keeps XLA from dropping any work

    return jax.jit(run)


def time_fused(env: Any, params: Any, batch: int, steps: int, repeats: int) -> list[float]:
    """Env-steps/s of each timed call, after one warm-up (compile) call."""
    key = jax.random.PRNGKey(0)
    _, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(key, batch), params)
    run = fused_runner(env, params, batch, steps)
    state, key, total = run(state, key)  # compile + warm-up
    jax.block_until_ready(total)
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        state, key, total = run(state, key)
        jax.block_until_ready(total)
        rates.append(batch * steps / (time.perf_counter() - start))
    return rates


def time_python_loop(env: Any, params: Any, steps: int, repeats: int) -> list[float]:
    """Env-steps/s of a Python loop calling one jitted single-env step (with its action draw)."""

    @jax.jit
    def one(state: Any, key: jax.Array) -> tuple[Any, jax.Array, jax.Array]:
        key, k_act, k_step = jax.random.split(key, 3)
        action = jax.random.randint(k_act, (), 0, env.num_actions)
        _, state, reward, *_ = env.step(k_step, state, action, params)
        return state, key, reward

    key = jax.random.PRNGKey(0)
    _, state = env.reset(key, params)
    state, key, reward = one(state, key)
    jax.block_until_ready(reward)
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(steps):
            state, key, reward = one(state, key)
        jax.block_until_ready(reward)
        rates.append(steps / (time.perf_counter() - start))
    return rates


COLUMNS = {
    "env": "domain name (envs.make)",
    "method": "'python_loop' (one env, a Python loop of a jitted step) or 'jit_scan_vmap' (B envs, one call)",
    "batch": "envs stepped together (1 for the loop)",
    "steps_per_call": "steps per timed call (scan length, or loop length)",
    "rates": "env-steps/s of each timed call, in order (the table shows their median and min-max)",
}


def fmt(rate: float) -> str:
    return f"{rate / 1e6:.2f}M" if rate >= 1e6 else f"{rate / 1e3:.1f}k"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", default=",".join(DEFAULT_ENVS), help="comma-separated domain names")
    parser.add_argument("--sizes", default=",".join(map(str, DEFAULT_SIZES)), help="vmapped batch sizes")
    parser.add_argument("--steps", type=int, default=1000, help="scan length per timed call (at most)")
    parser.add_argument(
        "--target-seconds",
        type=float,
        default=0.5,
        help="aim for timed calls this long: shorten the scan where the previous, smaller batch's "
        "rate predicts a longer call (keeps slow domains and huge batches affordable)",
    )
    parser.add_argument("--repeats", type=int, default=5, help="timed calls per cell (median reported)")
    parser.add_argument("--loop-steps", type=int, default=2000, help="steps per timed Python loop")
    record.add_flags(parser)
    args = record.parse(parser, argv)
    sizes = [int(s) for s in args.sizes.split(",")]

    print(
        f"# machine: {os.cpu_count()} CPUs ({len(os.sched_getaffinity(0))} usable), {record.cpu_model()}; "
        f"jax {jax.__version__} on {jax.devices()[0].platform}; "
        f"{datetime.datetime.now().astimezone():%Y-%m-%d %H:%M %Z}",
        flush=True,
    )
    print("# command: python " + " ".join(["benchmarks/env_throughput.py", *sys.argv[1:]]), flush=True)
    rows, raw, skipped = [], [], {}
    for name in args.envs.split(","):
        try:
            env, params = envs.make(name)
            loop = time_python_loop(env, params, args.loop_steps, args.repeats)
        except Exception as exc:  # a domain being written elsewhere may not import yet
            print(f"# {name}: skipped ({type(exc).__name__}: {exc})", flush=True)
            skipped[name] = f"{type(exc).__name__}: {exc}"
            continue
        base = statistics.median(loop)
        rows.append((name, "Python loop, 1 env", args.loop_steps, loop, 1.0))
        raw.append({"env": name, "method": "python_loop", "batch": 1, "steps_per_call": args.loop_steps, "rates": loop})
        print(f"# {name}: Python loop {fmt(base)} steps/s", flush=True)
        estimate = base  # throughput grows with the batch, so the last rate bounds the next cost
        for batch in sizes:
            steps = int(max(1, min(args.steps, args.target_seconds * estimate / batch)))
            rates = time_fused(env, params, batch, steps, args.repeats)
            estimate = max(estimate, statistics.median(rates))
            ratio = statistics.median(rates) / base
            rows.append((name, f"jit(scan(vmap)), B={batch}", steps, rates, ratio))
            raw.append(
                {"env": name, "method": "jit_scan_vmap", "batch": batch, "steps_per_call": steps, "rates": rates}
            )
            print(f"# {name}: B={batch} {fmt(statistics.median(rates))} steps/s", flush=True)

    print()
    print("| env | how | steps per call | env-steps/s (median) | min - max | vs. Python loop |")
    print("|---|---|---:|---:|---:|---:|")
    for name, how, steps, rates, ratio in rows:
        print(
            f"| {name} | {how} | {steps} | {fmt(statistics.median(rates))} | "
            f"{fmt(min(rates))} - {fmt(max(rates))} | {ratio:.1f}x |"
        )
    if args.record:
        settings = {k: getattr(args, k) for k in ("envs", "sizes", "steps", "target_seconds", "repeats", "loop_steps")}
        record.write(
            args.record,
            name="env_throughput",
            command=sys.argv,
            rows=raw,
            columns=COLUMNS,
            beside=args.beside,
            extra={"settings": settings, "skipped": skipped},
        )


if __name__ == "__main__":
    main()

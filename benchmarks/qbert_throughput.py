"""Qbert env-steps/s: the jitted `lax.scan` path (ALE via XLA FFI) vs raw AtariVectorEnv from Python.

    python benchmarks/qbert_throughput.py --num-envs 1,4,16 --steps 1000 --repeats 5

Both sides play uniformly random paper actions (NOOP, UP, RIGHT, LEFT, DOWN).
The jitted side runs `steps` Qbert steps (reward decomposition and module
rewards included) in one compiled `lax.scan`; the raw side calls
`AtariVectorEnv.step` from a Python loop with pre-drawn numpy actions. The two
are timed alternately, `repeats` times each, and the medians are reported, so
a noisy shared machine hurts both alike. Prints a markdown table.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def time_raw(num_envs: int, steps: int, repeats: int, seed: int, num_threads: int):
    """A generator: each next() times one repeat of the Python loop, in env-steps/s."""
    from ale_py import AtariVectorEnv

    from envs.qbert import MINIMAL_ACTION_INDEX

    vec = AtariVectorEnv("qbert", num_envs=num_envs, num_threads=num_threads, reward_clipping=False)
    vec.reset(seed=seed)
    table = np.asarray(MINIMAL_ACTION_INDEX, np.int32)
    rng = np.random.default_rng(seed)
    for _ in range(repeats + 1):  # the first is a warm-up
        actions = table[rng.integers(0, 5, size=(steps, num_envs))]
        start = time.perf_counter()
        for a in actions:
            vec.step(a)
        yield num_envs * steps / (time.perf_counter() - start)
    vec.close()


def time_jitted(num_envs: int, steps: int, repeats: int, seed: int, num_threads: int):
    """A generator: each next() times one compiled scan of `steps` Qbert steps, in env-steps/s."""
    import envs

    env, params = envs.make("qbert", num_envs=num_envs, num_threads=num_threads)

    @jax.jit
    def play(key, state):
        def body(carry, key):
            state, total = carry
            action = jax.random.randint(key, (num_envs,), 0, env.num_actions)
            obs, state, reward, terminated, truncated, info = env.step(key, state, action, params)
            # consume the outputs a trainer would use, so nothing is optimised away
            total = total + reward.sum() + info["module_rewards"].sum() + obs.full[:, 0, 0, -1].sum()
            return (state, total), None

        (state, total), _ = jax.lax.scan(body, (state, jnp.float32(0)), jax.random.split(key, steps))
        return state, total

    key = jax.random.key(seed)
    _, state = env.reset(key, params)
    for i in range(repeats + 1):  # the first compiles and warms up
        key, sub = jax.random.split(key)
        start = time.perf_counter()
        state, total = jax.block_until_ready(play(sub, state))
        yield num_envs * steps / (time.perf_counter() - start)
    env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", default="1,4,16", help="comma-separated batch sizes")
    parser.add_argument("--steps", type=int, default=1000, help="steps per timed repeat")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--num-threads", type=int, default=0, help="ALE worker threads (0: ALE default)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    import ale_py

    sizes = [int(n) for n in args.num_envs.split(",")]
    rows = []
    for n in sizes:
        raw = time_raw(n, args.steps, args.repeats, args.seed, args.num_threads)
        jit = time_jitted(n, args.steps, args.repeats, args.seed, args.num_threads)
        next(raw), next(jit)  # warm-ups (the jitted one includes compilation)
        raw_sps, jit_sps = [], []
        for _ in range(args.repeats):  # alternate, so load changes hit both sides
            raw_sps.append(next(raw))
            jit_sps.append(next(jit))
        for gen in (raw, jit):
            next(gen, None)  # let each close its games
        rows.append((n, statistics.median(raw_sps), statistics.median(jit_sps), min(raw_sps), max(raw_sps),
                     min(jit_sps), max(jit_sps)))
        print(f"num_envs={n}: raw {rows[-1][1]:.0f}, jitted {rows[-1][2]:.0f} env-steps/s", flush=True)

    print()
    print(f"Machine: {cpu_name()}, {os.cpu_count()} cores, {jax.devices()[0].platform.upper()} "
          f"(JAX {jax.__version__}, ale-py {ale_py.__version__}, Python {platform.python_version()}), "
          f"{datetime.date.today().isoformat()}. {args.steps} steps x {args.repeats} repeats, "
          f"ALE threads {args.num_threads or 'default'}.")
    print()
    print("| num_envs | raw AtariVectorEnv, Python loop (env-steps/s) | jitted Qbert, lax.scan (env-steps/s) "
          "| jitted / raw |")
    print("|---:|---:|---:|---:|")
    for n, raw, jit, rlo, rhi, jlo, jhi in rows:
        print(f"| {n} | {raw:,.0f} ({rlo:,.0f}-{rhi:,.0f}) | {jit:,.0f} ({jlo:,.0f}-{jhi:,.0f}) | {jit / raw:.2f} |")
    print()
    print("Medians over repeats; the range (min-max) in brackets.")


if __name__ == "__main__":
    main()

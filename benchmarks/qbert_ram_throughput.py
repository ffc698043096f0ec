"""Qbert on RAM (`--env qbert_ram`): each agent's training env-steps/s beside ALE stepping alone, in one command.

    python -m benchmarks.qbert_ram_throughput --agents gracias,gmq,arbiq,ddqn --steps 2000 --repeats 3

The ceiling is the host call's body (`envs.host_env.HostCalls.step` on `envs.qbert_ram.RamGames`, the step,
the same-step restarts and the packing) from a plain Python loop: E games,
random paper actions, RAM read and encoded, no JAX at all. Each agent's side is one compiled `lax.scan`
of `steps` vector steps of `make_trainer(...).train_step` on the same E games (acting, the host call, the
reward decomposition, replay writes and one update of every learner per vector step), learning from the
first step, with the domain's own config (`envs.qbert_ram.RAM_CONFIG`). The two sides are timed
alternately, `repeats` times each after a warm-up, and the medians reported, so load on the shared
machine hurts both alike. Prints a markdown table (docs/benchmarks.md).

    python -m benchmarks.qbert_ram_throughput --record docs/benchmarks/qbert_ram-DATE.json --beside "nothing"

With `--record PATH` the raw numbers (every repeat's rate, both sides) are also written to a JSON record
(benchmarks/record.py), from which docs/benchmarks.md's table is generated.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Iterator

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks import record
from benchmarks.qbert_throughput import machine_line

COLUMNS = {
    "agent": "make_config agent",
    "games": "games per run (E)",
    "steps_per_call": "vector steps per timed repeat",
    "ale_rates": "env-steps/s of the host call's body from a Python loop (the ceiling), each repeat in order",
    "train_rates": "env-steps/s of the compiled training scan, each repeat in order (alternating with ale_rates)",
}


def alternate_runs(a, b, repeats: int) -> tuple[list[float], list[float]]:
    """Every repeat's first field of what timers `a` and `b` yield, timed alternately `repeats` times after one
    warm-up each, so load changes hit both sides; then lets each close. (benchmarks.qbert_throughput's
    `alternate_medians`, keeping the raw repeats for the record.)"""
    next(a), next(b)
    a_runs, b_runs = [], []
    for _ in range(repeats):
        a_runs.append(next(a)[0])
        b_runs.append(next(b)[0])
    for gen in (a, b):
        next(gen, None)
    return a_runs, b_runs


def time_ale(num_envs: int, steps: int, repeats: int, seed: int, observation: str) -> Iterator[tuple[float]]:
    """Each next(): env-steps/s of `steps` calls of the host call's body from Python (the ceiling)."""
    from envs.host_env import HostCalls
    from envs.qbert_ram import RamGames

    games = HostCalls(RamGames(num_envs, 0.0, 30, 108_000, observation), "qbert_ram")
    token, _ = games.reset(np.uint32(0), np.arange(num_envs) + seed)
    rng = np.random.default_rng(seed)
    for _ in range(repeats + 1):  # the first is a warm-up
        actions = rng.integers(0, 5, size=(steps, num_envs))
        start = time.perf_counter()
        for a in actions:
            token, _ = games.step(token, a)
        yield (num_envs * steps / (time.perf_counter() - start),)


def time_training(
    agent: str, num_envs: int, steps: int, repeats: int, seed: int, observation: str
) -> Iterator[tuple[float]]:
    """Each next(): env-steps/s of one compiled scan of `steps` learning vector steps."""
    import envs
    import gracias_jax as gj
    from envs.qbert_ram import RAM_CONFIG

    env, params = envs.make("qbert_ram", num_envs=num_envs, observation=observation)
    test_env, _ = envs.make("qbert_ram", num_envs=1, observation=observation)
    batch = RAM_CONFIG["batch_size"]
    config = gj.make_config(
        **{**RAM_CONFIG, "agent": agent, "learning_starts": 0, "train_steps_per_epoch": num_envs, "buffer_size": 50_000}
    )
    trainer = gj.make_trainer(config, env, test_env=test_env)

    def play(runner, t0):
        def body(runner, t):
            runner, stats = trainer.train_step(runner, params, t)
            return runner, stats["updates"]

        return jax.lax.scan(body, runner, t0 + jnp.arange(steps))

    play = jax.jit(play, donate_argnums=0)
    runner = jax.jit(trainer.init)(jax.random.PRNGKey(seed), params)
    offset = -(-batch // num_envs)  # learning needs a batch of env steps first: start past that
    for i in range(repeats + 1):  # the first compiles and warms up
        start = time.perf_counter()
        runner, updates = jax.block_until_ready(play(runner, jnp.int32(offset + i * steps)))
        assert float(updates.sum()) == steps, "every vector step must update every learner"
        yield (num_envs * steps / (time.perf_counter() - start),)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agents", default="gracias,gmq,arbiq,ddqn")
    parser.add_argument("--num-envs", type=int, default=4, help="games per run (the domain's default 4)")
    parser.add_argument("--steps", type=int, default=2000, help="vector steps per timed repeat")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--observation", default="bytes", choices=("bytes", "bits"))
    record.add_flags(parser)
    args = record.parse(parser)
    args.num_threads = 0  # machine_line's field (no ALE threads here: the games step one after another)
    load_before = os.getloadavg()[0]
    rows, raw = [], []
    for agent in args.agents.split(","):
        ale_runs, train_runs = alternate_runs(
            time_ale(args.num_envs, args.steps, args.repeats, args.seed, args.observation),
            time_training(agent, args.num_envs, args.steps, args.repeats, args.seed, args.observation),
            args.repeats,
        )
        ale, train = statistics.median(ale_runs), statistics.median(train_runs)
        rows.append((agent, ale, train))
        raw.append(
            {
                "agent": agent,
                "games": args.num_envs,
                "steps_per_call": args.steps,
                "ale_rates": ale_runs,
                "train_rates": train_runs,
            }
        )
        print(
            f"{agent}: ALE alone {ale:,.0f} env-steps/s, training {train:,.0f} ({train / ale:.2f} of ALE)", flush=True
        )
    print()
    print(
        machine_line(
            args,
            load_before,
            f"qbert_ram ({args.observation}), {args.num_envs} games per run, "
            f"{args.steps} vector steps x {args.repeats} repeats",
            "after (other jobs share these cores)",
        )
    )
    print()
    print("| agent | ALE alone (host call body, Python loop): env-steps/s | training: env-steps/s | training / ALE |")
    print("|---|---:|---:|---:|")
    for agent, ale, train in rows:
        print(f"| {agent} | {ale:,.0f} | {train:,.0f} | {train / ale:.2f} |")
    print()
    print(
        "Medians over repeats, the two sides timed alternately. Training: one update of every learner per "
        f"vector step of {args.num_envs} games (env-steps/s = {args.num_envs} x updates/s)."
    )
    if args.record:
        import ale_py

        settings = {k: getattr(args, k) for k in ("agents", "num_envs", "steps", "repeats", "seed", "observation")}
        record.write(
            args.record,
            name="qbert_ram_throughput",
            command=["-m", "benchmarks.qbert_ram_throughput", *sys.argv[1:]],
            rows=raw,
            columns=COLUMNS,
            beside=args.beside,
            extra={"settings": settings, "ale_py": ale_py.__version__},
        )


if __name__ == "__main__":
    main()

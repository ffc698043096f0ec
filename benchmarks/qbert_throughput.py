"""Qbert env-steps/s: the jitted `lax.scan` path (ALE via XLA FFI) vs raw AtariVectorEnv from Python.

    python benchmarks/qbert_throughput.py --num-envs 1,4,16 --steps 1000 --repeats 5

Both sides play uniformly random paper actions (NOOP, UP, RIGHT, LEFT, DOWN).
The jitted side runs `steps` Qbert steps (reward decomposition and module
rewards included) in one compiled `lax.scan`; the raw side calls
`AtariVectorEnv.step` from a Python loop with pre-drawn numpy actions. The two
are timed alternately, `repeats` times each, and the medians are reported, so
a noisy shared machine hurts both alike. Prints a markdown table. With `--record PATH --beside TEXT`
(benchmarks/record.py) it also writes every timed repeat's rates to a JSON record, from which
docs/qbert.md's "Throughput" table is generated (experiments/published/sections/bench_qbert.py):

    python benchmarks/qbert_throughput.py --record docs/benchmarks/qbert_throughput-DATE.json --beside "nothing"

With `--train`, the same for full learning instead (`gracias_jax.families.ale`):

    python benchmarks/qbert_throughput.py --train --num-envs 1,4,16 --steps 20 --repeats 3

Each timed repeat is one compiled `lax.scan` of `steps` vector steps of
`make_trainer(...).train_step` (acting with the 4 Nature-CNN modules and the CNN DDPG
arbitrator, ALE stepping, frame-ring writes, and one update of every learner
per vector step: 4 Double-DQN modules + DDPG, batch `--batch-size`), learning
from the first step. Alongside, the same scan with learning switched off
(acting + ALE + replay writes only) shows where the time goes. `--lax-conv` builds every
torso with `nn.Conv` instead of `SliceConv` (the GPU comparison: benchmarks/gpu_check.sh).
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from anywhere in the repo

from benchmarks import record  # noqa: E402


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _rates(env_steps: int, start: float, cpu: float) -> tuple[float, float]:
    """(env-steps per wall second, env-steps per CPU second of this process, all its threads)."""
    return env_steps / (time.perf_counter() - start), env_steps / max(time.process_time() - cpu, 1e-9)


def alternate_runs(a, b, repeats: int) -> tuple[list[tuple[float, ...]], list[tuple[float, ...]]]:
    """What timers `a` and `b` yield, timed alternately `repeats` times after one warm-up each
    (compilation), so load changes hit both sides; then lets each close. One tuple per repeat."""
    next(a), next(b)
    a_runs, b_runs = [], []
    for _ in range(repeats):
        a_runs.append(next(a))
        b_runs.append(next(b))
    for gen in (a, b):
        next(gen, None)
    return a_runs, b_runs


def _medians(runs: list[tuple[float, ...]]) -> tuple[float, ...]:
    return tuple(statistics.median(r[i] for r in runs) for i in range(len(runs[0])))


def alternate_medians(a, b, repeats: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Medians of each field of what `alternate_runs` times."""
    a_runs, b_runs = alternate_runs(a, b, repeats)
    return _medians(a_runs), _medians(b_runs)


def time_sizes(args: argparse.Namespace, timers, progress) -> list[tuple[int, tuple, tuple]]:
    """(E, medians of timer a, medians of timer b) for each E of `--num-envs`; `timers(E) -> (a, b)`,
    `progress(E, a, b)` is the line printed as each size finishes."""
    rows = []
    for n in [int(n) for n in args.num_envs.split(",")]:
        a, b = alternate_medians(*timers(n), args.repeats)
        rows.append((n, a, b))
        print(progress(n, a, b), flush=True)
    return rows


def machine_line(args: argparse.Namespace, load_before: float, what: str, after: str = "after") -> str:
    import ale_py

    device = jax.devices()[0]
    return (
        f"Machine: {cpu_name()}, {os.cpu_count()} cores, {device.platform.upper()} {device.device_kind} "
        f"(JAX {jax.__version__}, ale-py {ale_py.__version__}, Python {platform.python_version()}), "
        f"{datetime.date.today().isoformat()}. {what}, ALE threads {args.num_threads or 'default'}. "
        f"1-min load average {load_before:.1f} before, {os.getloadavg()[0]:.1f} {after}."
    )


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
        start, cpu = time.perf_counter(), time.process_time()
        for a in actions:
            vec.step(a)
        yield _rates(num_envs * steps, start, cpu)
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
    for _ in range(repeats + 1):  # the first compiles and warms up
        key, sub = jax.random.split(key)
        start, cpu = time.perf_counter(), time.process_time()
        state, total = jax.block_until_ready(play(sub, state))
        yield _rates(num_envs * steps, start, cpu)
    env.close()


def time_training(
    num_envs: int,
    steps: int,
    repeats: int,
    seed: int,
    num_threads: int,
    agent: str,
    batch_size: int,
    learn: bool,
    lax_conv: bool = False,
):
    """A generator: each next() times one compiled scan of `steps` vector steps with learning (or
    with learning switched off), in env-steps/s."""
    import envs
    import gracias_jax as gj
    from envs.qbert import QBERT_CONFIG

    env, params = envs.make("qbert", num_envs=num_envs, num_threads=num_threads)
    config = gj.make_config(
        **{
            **QBERT_CONFIG,
            "agent": agent,
            "batch_size": batch_size,
            "buffer_size": max(10_000, 2 * batch_size * num_envs),
            "learning_starts": 0 if learn else 10**9,
            "train_steps_per_epoch": num_envs,
        }
    )
    trainer = gj.make_trainer(config, env, verbose=False, lax_conv=lax_conv)

    def play(runner, t0):
        def body(runner, t):
            runner, stats = trainer.train_step(runner, params, t)
            return runner, stats["updates"]

        return jax.lax.scan(body, runner, t0 + jnp.arange(steps))

    play = jax.jit(play, donate_argnums=0)
    runner = jax.jit(trainer.init)(jax.random.PRNGKey(seed), params)
    offset = -(-batch_size // num_envs)  # learning needs a batch of env steps first: start past that
    for i in range(repeats + 1):  # the first compiles and warms up
        start, cpu = time.perf_counter(), time.process_time()
        runner, updates = jax.block_until_ready(play(runner, jnp.int32(offset + i * steps)))
        assert float(updates.sum()) == (steps if learn else 0)
        yield _rates(num_envs * steps, start, cpu)
    env.close()


COLUMNS = {
    "num_envs": "games stepped together (one AtariVectorEnv / one Qbert env of that many games)",
    "steps": "vector steps per timed repeat (env-steps per repeat: num_envs x steps)",
    "raw_wall": "raw AtariVectorEnv.step from a Python loop: env-steps per wall second, each timed repeat in order",
    "raw_cpu": "the same repeats: env-steps per CPU second of the process (all its threads)",
    "jit_wall": "jitted Qbert.step in one lax.scan: env-steps per wall second, each timed repeat in order "
    "(alternating with raw_wall's)",
    "jit_cpu": "the same repeats: env-steps per CPU second of the process (all its threads)",
}


def not_timed():
    """Stands in for the acting-only timer under --no-acting (one compile fewer per size)."""
    while True:
        yield math.nan, math.nan


def _num(x: float, fmt: str) -> str:
    return "not timed" if math.isnan(x) else format(x, fmt)


def train_main(args: argparse.Namespace) -> None:
    load_before = os.getloadavg()[0]

    def timers(n):
        timer = lambda learn: time_training(
            n,
            args.steps,
            args.repeats,
            args.seed,
            args.num_threads,  # noqa: E731
            args.agent,
            args.batch_size,
            learn,
            args.lax_conv,
        )
        return timer(True), not_timed() if args.no_acting else timer(False)

    progress = lambda n, learn, act: (  # noqa: E731
        f"num_envs={n}: learning {learn[0]:.1f} env-steps/s ({learn[0] / n:.2f} vector steps/s), "
        f"acting only {_num(act[0], '.0f')} env-steps/s"
    )
    rows = [(n, *learn, *act) for n, learn, act in time_sizes(args, timers, progress)]
    print()
    conv = "lax.conv (nn.Conv)" if args.lax_conv else "SliceConv"
    print(
        machine_line(
            args,
            load_before,
            f"Agent {args.agent}, batch {args.batch_size}, convolutions {conv}, "
            f"{args.steps} vector steps x {args.repeats} repeats",
        )
    )
    print()
    print(
        "| games per run (E) | learning: env-steps/s | updates/s (per learner) | learning, per CPU s "
        "| acting + ALE + replay only: env-steps/s | per CPU s |"
    )
    print("|---:|---:|---:|---:|---:|---:|")
    for n, wall, cpu, act_wall, act_cpu in rows:
        print(
            f"| {n} | {wall:,.1f} | {wall / n:,.2f} | {cpu:,.1f} | {_num(act_wall, ',.0f')} | {_num(act_cpu, ',.0f')} |"
        )
    print()
    learners = {
        "gracias": "4 modules + the DDPG arbitrator",
        "arbiq": "4 modules + the DQN arbitrator",
        "gmq": "4 modules",
        "ddqn": "one network",
    }[args.agent]
    print(
        f"Learning: one update of every learner ({learners}) per vector step of E games, so "
        "env-steps/s = E x updates/s. Medians over repeats."
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", default="1,4,16", help="comma-separated batch sizes")
    parser.add_argument("--steps", type=int, default=1000, help="steps per timed repeat (--train: vector steps)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--num-threads", type=int, default=0, help="ALE worker threads (0: ALE default)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--train", action="store_true", help="time full learning (gracias_jax.families.ale) instead")
    parser.add_argument(
        "--agent",
        default="gracias",
        choices=("gracias", "gmq", "arbiq", "ddqn"),
        help="--train: which agent (default gracias)",
    )
    parser.add_argument("--batch-size", type=int, default=32, help="--train: minibatch per learner (default 32)")
    parser.add_argument(
        "--lax-conv",
        action="store_true",
        help="--train: nn.Conv torsos instead of SliceConv (same parameters; for GPUs)",
    )
    parser.add_argument(
        "--no-acting", action="store_true", help="--train: skip the acting-only scan (half the compiles)"
    )
    record.add_flags(parser)
    args = record.parse(parser)
    if (args.lax_conv or args.no_acting) and not args.train:
        parser.error("--lax-conv and --no-acting time training: add --train")
    if args.record and args.train:
        parser.error("--record writes the raw-environment comparison: drop --train")
    if args.train:
        return train_main(args)

    load_before = os.getloadavg()[0]
    timers = lambda n: (
        time_raw(n, args.steps, args.repeats, args.seed, args.num_threads),  # noqa: E731
        time_jitted(n, args.steps, args.repeats, args.seed, args.num_threads),
    )
    progress = lambda n, raw, jit: (  # noqa: E731
        f"num_envs={n}: wall raw {raw[0]:.0f}, jitted {jit[0]:.0f}; per CPU second raw {raw[1]:.0f}, "
        f"jitted {jit[1]:.0f} env-steps/s"
    )
    rows, raw_rows = [], []
    for n in [int(n) for n in args.num_envs.split(",")]:
        raw_runs, jit_runs = alternate_runs(*timers(n), args.repeats)
        raw, jit = _medians(raw_runs), _medians(jit_runs)
        rows.append((n, raw[0], jit[0], raw[1], jit[1]))
        raw_rows.append(
            {
                "num_envs": n,
                "steps": args.steps,
                "raw_wall": [r[0] for r in raw_runs],
                "raw_cpu": [r[1] for r in raw_runs],
                "jit_wall": [r[0] for r in jit_runs],
                "jit_cpu": [r[1] for r in jit_runs],
            }
        )
        print(progress(n, raw, jit), flush=True)
    print()
    print(
        machine_line(
            args, load_before, f"{args.steps} steps x {args.repeats} repeats", "after (other jobs share these cores)"
        )
    )
    print()
    print(
        "| num_envs | raw AtariVectorEnv, Python loop | jitted Qbert, lax.scan | jitted / raw "
        "| raw, per CPU s | jitted, per CPU s | jitted / raw (CPU) |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for n, raw, jit, raw_cpu, jit_cpu in rows:
        print(
            f"| {n} | {raw:,.0f} | {jit:,.0f} | {jit / raw:.2f} | {raw_cpu:,.0f} | {jit_cpu:,.0f} "
            f"| {jit_cpu / raw_cpu:.2f} |"
        )
    print()
    print(
        "env-steps/s, medians over repeats: per wall-clock second, and per CPU second of the process "
        "(all its threads; less sensitive to other jobs on the machine)."
    )
    if args.record:
        import ale_py

        settings = {k: getattr(args, k) for k in ("num_envs", "steps", "repeats", "num_threads", "seed")}
        record.write(
            args.record,
            name="qbert_throughput",
            command=sys.argv,
            rows=raw_rows,
            columns=COLUMNS,
            beside=args.beside,
            extra={"settings": settings, "ale_py": ale_py.__version__},
        )


if __name__ == "__main__":
    main()

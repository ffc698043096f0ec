"""Where a training step's time goes, per XLA op: a `jax.profiler` trace of one grid call on the CPU.

Runs `--runs` runs (5 seeds x 5 reward settings for 25) of `--agent` on `--env`, one XLA device,
`--steps` env steps per call, compiles, traces one call, and prints
* the top `--top` ops by their own time (time inside an op minus the ops it runs inside it,
  e.g. a `while` minus its body), with the JAX source op each one lowers (its `op_name`),
* that time summed per part of the step (the `jax.named_scope`s of `gracias_jax.loop` and
  `gracias_jax.learners`; "rng" is every op whose op_name names a random primitive).

    python benchmarks/train_profile.py --env racetrack
    python benchmarks/train_profile.py --env bunny_world --env-set num_food=150
    python benchmarks/train_profile.py --record docs/benchmarks/train_profile-DATE.json --beside "nothing"

With `--record PATH` the raw numbers (every op's own time and calls in the traced call, its op_name and part,
and the untraced call's time) are also written to a JSON record (benchmarks/record.py), from which
docs/benchmarks.md's profile tables are generated.
"""

from __future__ import annotations

import argparse
import collections
import glob
import gzip
import json
import re
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from anywhere in the repo

from benchmarks import record  # noqa: E402

# The named scopes of a step, most specific first (an op is counted in the first one its op_name contains).
PARTS = (
    "rng",
    "test_episodes",
    "q_optimizer",
    "q_loss",
    "ddpg_targets",
    "ddpg_critic",
    "ddpg_actor",
    "ddpg_optimizer",
    "replay_sample",
    "arbitrator_update",
    "module_update",
    "act",
    "env_step",
    "replay_add",
)
RNG_OPS = (
    "threefry",
    "random_bits",
    "random_split",
    "random_fold_in",
    "random_wrap",
    "random_unwrap",
    "rng_bit_generator",
    "philox",
    "randint",
    "uniform",
)


def part_of(op_name: str) -> str:
    if any(name in op_name for name in RNG_OPS):
        return "rng"
    for part in PARTS[1:]:
        if f"/{part}/" in op_name or op_name.endswith(f"/{part}") or f"({part})" in op_name:
            return part
    return "other (scan carry, cond, stats)"


def self_times(events: list[dict]) -> tuple[dict[str, float], dict[str, int]]:
    """(exclusive microseconds, calls) per event name: nested events (same thread) are subtracted from their parent."""
    totals: dict[str, float] = collections.Counter()
    calls: dict[str, int] = collections.Counter()
    by_thread = collections.defaultdict(list)
    for e in events:
        if e.get("ph") == "X" and "dur" in e:
            by_thread[(e.get("pid"), e.get("tid"))].append(e)
    for thread_events in by_thread.values():
        thread_events.sort(key=lambda e: (e["ts"], -e["dur"]))
        stack: list[list] = []  # [end, name, child time]
        for e in thread_events:
            while stack and e["ts"] >= stack[-1][0]:
                stack.pop()
            if stack:
                stack[-1][2] += e["dur"]
            stack.append([e["ts"] + e["dur"], e["name"], 0.0])
            e["_frame"] = stack[-1]
        for e in thread_events:
            totals[e["name"]] += e["dur"] - e["_frame"][2]
            calls[e["name"]] += 1
    return totals, calls


COLUMNS = {
    "op": "the XLA op (its instruction name in the compiled HLO)",
    "op_name": "the JAX source op it lowers (its op_name metadata)",
    "part": "the part of the step it is counted in (part_of(op_name))",
    "own_us": "its own time in the traced call, microseconds (its events minus the ops they run inside them)",
    "calls": "its events in the traced call (runs of the op)",
}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="racetrack")
    parser.add_argument(
        "--env-set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an environment parameter, e.g. num_food=150 (repeatable)",
    )
    parser.add_argument("--agent", default="gracias")
    parser.add_argument("--runs", type=int, default=25, help="1, 5 (seeds) or 25 (5 seeds x 5 settings)")
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--test-episodes", type=int, default=0, help="also run this many greedy test episodes")
    parser.add_argument("--top", type=int, default=12)
    record.add_flags(parser)
    args = record.parse(parser, argv)

    import jax
    import jax.numpy as jnp

    import envs
    import gracias_jax as gj
    from experiments.cli import override
    from gracias_jax.grids.layout import run_keys

    env_overrides = dict(override(text) for text in args.env_set)
    env, _ = envs.make(args.env, **env_overrides)
    seeds, settings = (args.runs, 1) if args.runs < 25 else (5, 5)
    params = jax.tree.map(
        lambda x: jnp.repeat(x[:settings], seeds, axis=0), envs.reward_settings(args.env, **env_overrides)
    )
    keys = jnp.tile(run_keys(0, seeds), settings)
    config = gj.make_config(
        agent=args.agent, learning_starts=32, train_steps_per_epoch=args.steps, test_episodes=max(args.test_episodes, 1)
    )
    trainer = gj.make_trainer(config, env)
    if args.test_episodes:

        def fused(key, params):
            return trainer.epoch(trainer.init(key, params), params, jnp.int32(0))[1]["test_return"]
    else:

        def fused(key, params):
            runner = trainer.init(key, params)
            runner, stats = jax.lax.scan(lambda r, t: trainer.train_step(r, params, t), runner, jnp.arange(args.steps))
            return stats["module_loss"].sum()

    compiled = jax.jit(jax.vmap(fused)).lower(keys, params).compile()
    op_names = dict(re.findall(r"%([\w.\-]+) = .*?op_name=\"([^\"]+)\"", compiled.as_text()))
    jax.block_until_ready(compiled(keys, params))
    start = time.perf_counter()
    jax.block_until_ready(compiled(keys, params))
    wall = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as folder:
        with jax.profiler.trace(folder, create_perfetto_trace=True):
            jax.block_until_ready(compiled(keys, params))
        (path,) = glob.glob(f"{folder}/**/*.trace.json.gz", recursive=True)
        with gzip.open(path) as f:
            trace = json.load(f)
    events = trace["traceEvents"] if isinstance(trace, dict) else trace
    own, calls = self_times(events)
    own = {name: us for name, us in own.items() if name in op_names}
    total = sum(own.values())
    ops_per_step = sum(calls[name] for name in own) / args.steps
    print(
        f"{args.env} {env_overrides or ''} {args.agent}, {args.runs} runs x {args.steps} steps, 1 device: "
        f"{wall:.2f} s untraced ({args.runs * args.steps / wall:,.0f} env-steps/s), "
        f"{total / 1e6:.2f} s in XLA ops traced, {ops_per_step:.0f} ops run per step "
        f"({total / args.steps / max(ops_per_step, 1):.1f} us each on average)"
    )
    print("\n| rank | op | own time (% of ops) | JAX op_name |\n|---:|---|---:|---|")
    for rank, (name, us) in enumerate(sorted(own.items(), key=lambda kv: -kv[1])[: args.top], 1):
        print(f"| {rank} | {name} | {100 * us / total:.1f}% | {op_names[name].split('/', 1)[-1][-110:]} |")
    parts, part_calls = collections.Counter(), collections.Counter()
    for name, us in own.items():
        parts[part_of(op_names[name])] += us
        part_calls[part_of(op_names[name])] += calls[name]
    print("\n| part of the step | own time (% of ops) | ops run per step |\n|---|---:|---:|")
    for part, us in parts.most_common():
        print(f"| {part} | {100 * us / total:.1f}% | {part_calls[part] / args.steps:.0f} |")
    if args.record:
        rows = [
            {"op": name, "op_name": op_names[name], "part": part_of(op_names[name]), "own_us": us, "calls": calls[name]}
            for name, us in sorted(own.items(), key=lambda kv: -kv[1])
        ]
        settings = {k: getattr(args, k) for k in ("env", "env_set", "agent", "runs", "steps", "test_episodes", "top")}
        record.write(
            args.record,
            name="train_profile",
            command=sys.argv,
            rows=rows,
            columns=COLUMNS,
            beside=args.beside,
            extra={"settings": settings, "untraced_s": [wall]},
        )


if __name__ == "__main__":
    main()

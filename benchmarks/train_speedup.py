"""Before/after training throughput: this tree against another checkout (e.g. the commit before a change).

For each env x agent x device count, two long-lived worker processes, one importing this tree's
`gracias_jax` and one the other checkout's (`--base-root`), each compile the same grid call
(`--runs` runs: 5 seeds x 5 reward settings for 25; one `lax.scan` of `train_step` over `--steps`
env steps with one update of every learner per step, batch 32, learning from step 32 on), then
take turns: base call, new call, base call, ... `--calls` times each, so both see the same load
on a shared machine. Reported: env-steps/s summed over the runs (median over calls of wall
time, and of the process's CPU time, which other jobs on the machine disturb less), the new /
base ratio of each, and the first call (compile + one run) of each.

    git worktree add ../gracias-base 7eff193      # the tree to compare against
    python -m benchmarks.train_speedup --base-root ../gracias-base
    python -m benchmarks.train_speedup --base-root ../gracias-base --envs bunny_world --env-set num_food=150
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def worker(args: argparse.Namespace) -> None:
    """Compile one grid call from `args.root`'s packages, then time one call per line read from stdin."""
    sys.path.insert(0, args.root)
    from gracias_jax.grids.layout import use_host_devices

    use_host_devices(args.devices)
    import jax
    import jax.numpy as jnp

    import envs
    import gracias_jax as gj
    from gracias_jax.grids.layout import make_grid, run_keys

    assert len(jax.devices()) == args.devices and gj.__file__.startswith(args.root), (jax.devices(), gj.__file__)
    env_set = json.loads(args.env_json)
    env, _ = envs.make(args.env, **env_set)
    seeds, num_settings = (args.runs, 1) if args.runs < 25 else (5, 5)
    params = jax.tree.map(lambda x: x[:num_settings], envs.reward_settings(args.env, **env_set))
    config = gj.make_config(agent=args.agent, learning_starts=32, epsilon_decay_steps=args.steps)
    trainer = gj.make_trainer(config, env)

    def fused(key, params):
        runner = trainer.init(key, params)
        runner, stats = jax.lax.scan(lambda r, t: trainer.train_step(r, params, t), runner, jnp.arange(args.steps))
        return stats["module_loss"].sum()

    grid, keys = make_grid(fused), run_keys(0, seeds)
    start = time.perf_counter()
    first = jax.block_until_ready(grid(keys, params))
    print(json.dumps(dict(first_call_s=time.perf_counter() - start, loss=float(first.sum()))), flush=True)
    for line in sys.stdin:
        if line.strip() != "run":
            break
        wall, cpu = time.perf_counter(), time.process_time()
        jax.block_until_ready(grid(keys, params))
        print(json.dumps(dict(wall_s=time.perf_counter() - wall, cpu_s=time.process_time() - cpu)), flush=True)


def compare(args: argparse.Namespace, env: str, agent: str, devices: int) -> dict:
    procs = {}
    for label, root in (("base", args.base_root), ("new", ROOT)):  # started one after the other: compile alone
        cmd = [
            sys.executable,
            os.path.abspath(__file__),
            "--worker",
            "--root",
            root,
            "--env",
            env,
            "--env-json",
            json.dumps(args.env_overrides),
            "--agent",
            agent,
            "--devices",
            str(devices),
            "--runs",
            str(args.runs),
            "--steps",
            str(args.steps),
        ]
        env_vars = dict(os.environ, XLA_FLAGS=args.new_xla_flags if label == "new" else "", PYTHONPATH=root)
        procs[label] = subprocess.Popen(
            cmd, cwd=root, env=env_vars, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )
        procs[label].first = json.loads(procs[label].stdout.readline())
    calls = {label: [] for label in procs}
    for _ in range(args.calls):
        for label, proc in procs.items():
            proc.stdin.write("run\n")
            proc.stdin.flush()
            calls[label].append(json.loads(proc.stdout.readline()))
    for proc in procs.values():
        proc.stdin.close()
        proc.wait()
    steps = args.runs * args.steps
    row = dict(env=env, agent=agent, devices=devices)
    for label in procs:
        row[label] = dict(
            wall=steps / statistics.median(c["wall_s"] for c in calls[label]),
            cpu=steps / statistics.median(c["cpu_s"] for c in calls[label]) * devices,  # per-core rate x cores
            spread=[steps / c["wall_s"] for c in calls[label]],
            first_call_s=procs[label].first["first_call_s"],
        )
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--base-root", help="the checkout to compare against (its gracias_jax, envs)")
    parser.add_argument("--envs", nargs="+", default=["racetrack", "bunny_world"])
    parser.add_argument(
        "--env-set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an environment parameter for both trees, e.g. num_food=150 (repeatable)",
    )
    parser.add_argument("--agents", nargs="+", default=["gracias"])
    parser.add_argument("--devices", nargs="+", type=int, default=[2, 1], help="host device counts to time")
    parser.add_argument("--runs", type=int, default=25)
    parser.add_argument("--steps", type=int, default=400, help="env steps per run per timed call")
    parser.add_argument("--calls", type=int, default=5, help="timed calls of each tree, taken in turns")
    parser.add_argument("--new-xla-flags", default="", help="XLA_FLAGS for this tree's worker only (to time a flag)")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    for hidden in ("--root", "--env", "--agent", "--env-json"):
        parser.add_argument(hidden, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        args.devices, args.runs, args.steps = int(args.devices[0]), int(args.runs), int(args.steps)
        worker(args)
        return
    if not args.base_root or not os.path.isdir(os.path.join(args.base_root, "gracias_jax")):
        parser.error(
            "--base-root must be a checkout with gracias_jax/ (e.g. `git worktree add ../gracias-base 7eff193`)"
        )
    args.base_root = os.path.abspath(args.base_root)
    from experiments.cli import override

    args.env_overrides = dict(override(text) for text in args.env_set)
    print(
        f"date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; {os.cpu_count()} cores; base: "
        f"{args.base_root}; {args.runs} runs x {args.steps} steps per call, {args.calls} calls each, in turns; "
        f"env overrides: {args.env_overrides or 'none'}",
        flush=True,
    )
    print(
        "| env | agent | devices | base env-steps/s | new env-steps/s | new / base (wall) | new / base (CPU time) "
        "| first call base / new (s) |\n|---|---|---:|---:|---:|---:|---:|---:|",
        flush=True,
    )
    for env in args.envs:
        for agent in args.agents:
            for devices in args.devices:
                r = compare(args, env, agent, devices)
                b, n = r["base"], r["new"]
                print(
                    f"| {env} | {agent} | {devices} | {b['wall']:,.0f} | {n['wall']:,.0f} | "
                    f"{n['wall'] / b['wall']:.2f}x | {n['cpu'] / b['cpu']:.2f}x | "
                    f"{b['first_call_s']:.0f} / {n['first_call_s']:.0f} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()

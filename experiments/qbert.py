"""Qbert runs (paper G.3): `python -m experiments.qbert [--steps N] [--agents ...] [--out DIR]`.

    python -m experiments.qbert                                    # the paper's budget: 30M steps per run
    python -m experiments.qbert --steps 400000 --agents gracias,ddqn --buffer-size 100000
    python -m experiments.qbert --steps 2000 --epoch-steps 1000 --test-episodes 2 --buffer-size 512 \\
        --learning-starts 1500 --batch-size 8 --max-test-steps 100 --num-envs 2 --out /tmp/qbert-smoke

Defaults are the paper's protocol (appendix E: 30M env steps, 40k-step training epochs, each
followed by 20 greedy test episodes) and the DQN/DDPG hyper-parameters of
`gracias_jax.atari.QBERT_CONFIG`. Every (agent, reward setting, seed) is one run of
`gracias_jax.atari` on one batched ALE env (`--num-envs` games per run, one update of every
learner per vector step); runs go one after another (ALE games cannot be vmapped), reusing the
compiled program across seeds and settings. Each epoch is one compiled call (`--fused`: the
whole run in one call, no progress until it ends).

Writes into `--out`: config.json (flags, TrainConfig, replay estimate, versions) at the start,
metrics.csv (one row per agent, setting, seed, epoch; the column names of experiments.sweep's
metrics.csv plus test_finished) after every epoch, checkpoints/<run>/ (the training state, every
`--checkpoint-every` epochs, removed when the run finishes) and learners/<run>/ (the final
learners). The replay estimate is printed, and checked against the free memory, before anything is
allocated.

Reliability: `--resume DIR` continues a killed command with its own flags: finished runs are
kept, the others restart from their last checkpoint (learners, optimiser states, replay, PRNG key)
with new ALE games, since the emulators' state is not checkpointed (so a resumed run is not
bit-identical to an uninterrupted one). A run whose parameters, losses or test metrics stop being
finite is stopped after that epoch (its row has diverged=1) and the others go on.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import datetime
import json
import math
import os
import platform
import shlex
import shutil
import signal
import sys
import time
from typing import Any, Sequence

from experiments import cli

AGENTS = ("gracias", "gmq", "arbiq", "ddqn")
PAPER_STEPS = 30_000_000
PAPER_EPOCH_STEPS = 40_000
PAPER_TEST_EPISODES = 20
RESERVED_KEYS = ("agent", "num_epochs", "train_steps_per_epoch", "test_episodes")  # flags of their own


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.qbert", description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=cli.positive("--steps"), default=PAPER_STEPS,
                        help=f"env steps per run, all its games together (default {PAPER_STEPS:,}, the paper's)")
    parser.add_argument("--epoch-steps", type=cli.positive("--epoch-steps"), default=PAPER_EPOCH_STEPS,
                        help=f"training env steps per epoch (default {PAPER_EPOCH_STEPS:,})")
    parser.add_argument("--test-episodes", type=cli.positive("--test-episodes"), default=PAPER_TEST_EPISODES,
                        help=f"greedy test games after each epoch (default {PAPER_TEST_EPISODES})")
    parser.add_argument("--max-test-steps", type=cli.positive("--max-test-steps"), default=None,
                        help="bound on a test epoch's steps (default 27000, ALE's episode cap)")
    parser.add_argument("--agents", type=cli.agent_list(AGENTS), default=AGENTS, help=f"comma-separated, from {', '.join(AGENTS)}")
    parser.add_argument("--settings", type=cli.setting_list(5, "Qbert (paper Table 3)"), default=(1,), help="reward settings (Table 3), e.g. 1,3 or all")
    parser.add_argument("--seeds", type=cli.positive("--seeds"), default=1, help="seeds per (agent, setting) (default 1)")
    parser.add_argument("--seed", type=cli.positive("--seed", allow_zero=True), default=0, help="base seed (default 0)")
    parser.add_argument("--num-envs", type=cli.positive("--num-envs"), default=None,
                        help="ALE games per run, stepped together; one update per learner per vector step "
                             "(default 4: Nature DQN's one update per 4 env steps)")
    parser.add_argument("--buffer-size", type=cli.positive("--buffer-size"), help="replay transitions (default 1M)")
    parser.add_argument("--batch-size", type=cli.positive("--batch-size"), help="minibatch (default 32)")
    parser.add_argument("--learning-starts", type=cli.positive("--learning-starts", allow_zero=True),
                        help="env steps before the first update (default 50k)")
    parser.add_argument("--global-reward-scale", type=cli.number("--global-reward-scale", lo=0, lo_open=True),
                        default=1.0,
                        help="multiplies the game score the arbitrator / DDQN learn from (default 1)")
    parser.add_argument("--sticky-actions", type=cli.number("--sticky-actions", lo=0, hi=1), default=0.0,
                        help="ALE repeat_action_probability (default 0)")
    parser.add_argument("--num-threads", type=cli.positive("--num-threads", allow_zero=True), default=0,
                        help="ALE worker threads (0: ALE's default)")
    parser.add_argument("--set", type=cli.override, action="append", default=[], metavar="KEY=VALUE",
                        help="override a TrainConfig field, e.g. --set module_lr=2.5e-4 (repeatable)")
    parser.add_argument("--fused", action="store_true", help="each run as one compiled call (no per-epoch output)")
    parser.add_argument("--no-memory-check", action="store_true",
                        help="allocate the replay even when the estimate exceeds the free memory")
    parser.add_argument("--out", help="output folder (default runs/qbert-<timestamp>)")
    parser.add_argument("--checkpoint-every", type=cli.positive("--checkpoint-every", allow_zero=True), default=10,
                        help="save each run's training state (learners, optimiser states, replay, key) every K "
                             "epochs under OUT/checkpoints/, so that a killed run can --resume (0: never; "
                             "default 10; not with --fused)")
    parser.add_argument("--resume", metavar="DIR",
                        help="continue the runs of DIR with its own flags (finished runs are kept, the others go on "
                             "from their last checkpoint with new ALE games, see docs/qbert.md)")
    parser.add_argument("--debug-kill-after-checkpoints", type=int, default=0, help=argparse.SUPPRESS)
    return parser


RESUME_MAY_CHANGE = ("--no-memory-check",)  # flags that do not change the numbers
_NOT_RESUMED = {"--out": 1, "--no-memory-check": 0, "--debug-kill-after-checkpoints": 1}  # flag -> values


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """Parse and check every flag before JAX starts (a bad one exits with code 2)."""
    from gracias_jax import fields
    from gracias_jax.atari import QBERT_CONFIG, QBERT_MAX_TEST_STEPS, QBERT_NUM_ENVS
    from gracias_jax.config import TrainConfig, make_config

    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    given = argv
    if parser.parse_args(argv).resume:
        argv = cli.resume_argv(parser, argv, lambda record: record["argv"], "Qbert run", RESUME_MAY_CHANGE,
                               _NOT_RESUMED)
    args = parser.parse_args(argv)
    args.argv, args.resumed = argv, given != argv
    args.num_envs = args.num_envs or QBERT_NUM_ENVS
    args.max_test_steps = args.max_test_steps or QBERT_MAX_TEST_STEPS
    if args.epoch_steps % args.num_envs:
        parser.error(f"--epoch-steps {args.epoch_steps} must be a multiple of --num-envs {args.num_envs}")
    if args.steps < args.epoch_steps:
        parser.error(f"--steps {args.steps} is less than one epoch (--epoch-steps {args.epoch_steps})")
    args.num_epochs = args.steps // args.epoch_steps
    if args.num_epochs * args.epoch_steps != args.steps:
        print(f"note: --steps {args.steps} is not a multiple of --epoch-steps {args.epoch_steps}; running "
              f"{args.num_epochs} epochs = {args.num_epochs * args.epoch_steps} steps", file=sys.stderr)
    reserved = sorted(set(dict(args.set)) & set(RESERVED_KEYS))
    if reserved:
        parser.error(f"--set {', '.join(reserved)}: use --agents / --steps / --epoch-steps / --test-episodes")
    try:
        overrides = fields.parse_overrides(TrainConfig, dict(args.set))
    except ValueError as e:
        parser.error(f"--set: {e}")
    for flag, key in (("buffer_size", "buffer_size"), ("batch_size", "batch_size"),
                      ("learning_starts", "learning_starts")):
        if getattr(args, flag) is not None:
            overrides[key] = getattr(args, flag)
    args.config = {**QBERT_CONFIG, **overrides, "num_epochs": args.num_epochs,
                   "train_steps_per_epoch": args.epoch_steps, "test_episodes": args.test_episodes}
    try:
        make_config(**args.config)
    except ValueError as e:
        parser.error(str(e))
    args.out = args.out or os.path.join("runs", f"qbert-{datetime.datetime.now().strftime('%Y%m%d-%H%M%S')}")
    args.command = "python -m experiments.qbert" + "".join(" " + shlex.quote(a) for a in argv)
    return args


def free_memory_bytes() -> int | None:
    """What the replay may take: the default device's memory limit, or the host's available RAM."""
    import jax

    device = jax.devices()[0]
    if device.platform != "cpu":
        stats = device.memory_stats() or {}
        limit = stats.get("bytes_limit")
        return None if limit is None else int(limit) - int(stats.get("bytes_in_use", 0))
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


@dataclasses.dataclass
class Result:
    out: str
    rows: list[dict[str, Any]]
    last_runner: Any = None  # the final QbertRunner of the last per-epoch run (None with --fused)
    exit_code: int = 0
    problems: list[str] = dataclasses.field(default_factory=list)  # runs stopped by the NaN/Inf guard


COLUMNS = ("agent", "setting", "seed", "epoch", "env_steps", "train_episodes", "train_episodes_total",
           "test_return", "test_length", "test_finished", "train_return", "train_length", "epsilon",
           "loss_arbitrator")


def metric_rows(agent: str, setting: int, seed: int, metrics: dict[str, Any], module_names: Sequence[str],
                first_epoch: int, episodes_before: float, wall_s: float, diverged: bool = False) -> list[dict[str, Any]]:
    """One row per epoch from metrics leaves [epochs, ...] (the sweep's column names)."""
    import numpy as np

    m = {k: np.asarray(v) for k, v in metrics.items()}
    rows, total = [], episodes_before
    for i in range(m["test_return"].shape[0]):
        total += float(m["train_episodes"][i])
        row = dict(agent=agent, setting=setting, seed=seed, epoch=first_epoch + i + 1,
                   env_steps=float(m["env_steps"][i]), train_episodes=float(m["train_episodes"][i]),
                   train_episodes_total=total)
        for name in ("test_return", "test_length", "test_finished", "train_return", "train_length", "epsilon"):
            row[name] = float(m[name][i])
        row["loss_arbitrator"] = float(m["arbitrator_loss"][i]) if agent in ("gracias", "arbiq") else math.nan
        loss, weights = m["module_loss"][i], m["weights"][i]
        single = loss.shape[-1] == 1
        for j, name in enumerate(module_names):
            row[f"loss_{name}"] = math.nan if single else float(loss[j])
        row["loss_monolithic"] = float(loss[0]) if single else math.nan
        for j, name in enumerate(module_names):
            row[f"w_{name}"] = math.nan if single else float(weights[j])
        row["updates"] = float(m["updates"][i])
        row["wall_s"] = wall_s
        row["diverged"] = int(diverged)
        rows.append(row)
    return rows


def write_csv(rows: list[dict[str, Any]], path: str) -> None:
    columns = list(COLUMNS) + [c for c in (rows[0] if rows else {}) if c not in COLUMNS]
    tmp = path + ".tmp"
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    os.replace(tmp, path)


def read_csv(path: str) -> list[dict[str, Any]]:
    """The rows `write_csv` wrote (numbers back as int / float; rewriting them gives the same text)."""
    if not os.path.isfile(path):
        return []
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    ints = ("setting", "seed", "epoch", "diverged")
    return [{k: (v if k == "agent" else int(v) if k in ints else float(v)) for k, v in row.items()} for row in rows]


def run_name(agent: str, setting: int, seed: int) -> str:
    return f"{agent}-setting{setting}-seed{seed}"


def _kill_self() -> None:
    os.kill(os.getpid(), signal.SIGKILL)  # --debug-kill-after-checkpoints: for the kill-and-resume test


def run(argv: Sequence[str] | None = None) -> Result:
    """Check the flags, then train every (agent, setting, seed) one after another."""
    args = parse_args(argv)
    import envs
    from gracias_jax.config import make_config

    os.makedirs(args.out, exist_ok=True)
    env, _ = envs.make("qbert", num_envs=args.num_envs, sticky_actions=args.sticky_actions,
                       num_threads=args.num_threads)
    test_env, _ = envs.make("qbert", num_envs=args.test_episodes, sticky_actions=args.sticky_actions,
                            num_threads=args.num_threads)
    configs = {agent: make_config(**{**args.config, "agent": agent}) for agent in args.agents}
    csv_path = os.path.join(args.out, "metrics.csv")
    session = Session(args, env, csv_path, Result(args.out, []))
    try:
        estimates = replay_estimates(args, env, configs)
        if estimates is None:
            session.result.exit_code = 2
            return session.result
        if not args.resumed:
            write_config(args, env, configs, estimates)
        previous = read_csv(csv_path) if args.resumed else []
        for agent, config in configs.items():
            programs = compile_programs(args, config, env, test_env)
            for setting in args.settings:
                for seed in range(args.seed, args.seed + args.seeds):
                    done = [r for r in previous if (r["agent"], r["setting"], r["seed"]) == (agent, setting, seed)]
                    train_one(session, programs, agent, setting, seed, done)
    finally:
        env.close()
        test_env.close()
    problems = session.result.problems
    print(f"wrote {csv_path} and {os.path.join(args.out, 'config.json')}"
          + (f"; {len(problems)} run(s) stopped by the NaN/Inf guard" if problems else ""), flush=True)
    return session.result


@dataclasses.dataclass
class Session:
    """What the runs of one command share: flags, the training env, the metrics file, the result."""

    args: argparse.Namespace
    env: Any
    csv_path: str
    result: Result
    checkpoints_saved: int = 0

    @property
    def rows(self) -> list[dict[str, Any]]:
        return self.result.rows


def replay_estimates(args: argparse.Namespace, env: Any, configs: dict[str, Any]) -> dict[str, int] | None:
    """Replay bytes per agent, or None (with the error printed) when they do not fit the free memory."""
    from gracias_jax import atari

    estimates = {agent: atari.replay_bytes(c.buffer_size, args.num_envs, env.num_modules,
                                           env.num_modules if agent in ("gracias", "arbiq") else None)["total"]
                 for agent, c in configs.items()}
    free = free_memory_bytes()
    if free is not None and max(estimates.values()) > 0.9 * free and not args.no_memory_check:
        print(f"error: the replay needs an estimated {max(estimates.values()) / 2**30:.2f} GiB, more than 90% of "
              f"the {free / 2**30:.2f} GiB free; pass a smaller --buffer-size (or --no-memory-check)",
              file=sys.stderr)
        return None
    return estimates


def write_config(args: argparse.Namespace, env: Any, configs: dict[str, Any], estimates: dict[str, int]) -> None:
    import jax

    with open(os.path.join(args.out, "config.json"), "w") as f:
        json.dump(dict(
            command=args.command, argv=args.argv, env="qbert", agents=list(args.agents),
            settings=list(args.settings), seeds=list(range(args.seed, args.seed + args.seeds)),
            steps=args.num_epochs * args.epoch_steps, num_envs=args.num_envs,
            max_test_steps=args.max_test_steps, sticky_actions=args.sticky_actions,
            global_reward_scale=args.global_reward_scale, fused=args.fused,
            config={a: dataclasses.asdict(c) for a, c in configs.items()},
            replay_bytes_estimate=estimates, module_names=list(env.module_names),
            versions=dict(jax=jax.__version__, python=platform.python_version()),
            device=str(jax.devices()[0]), date=datetime.datetime.now().isoformat(timespec="seconds"),
        ), f, indent=2, default=str)


def compile_programs(args: argparse.Namespace, config: Any, env: Any, test_env: Any) -> dict[str, Any]:
    """One agent's jitted programs, reused by all its settings and seeds: `train` (--fused) or
    `init`, `epoch` (also returns `is_healthy`) and `restart` (new games for a resumed run)."""
    import jax

    from gracias_jax import atari
    from gracias_jax.train import is_healthy

    opts = dict(max_test_steps=args.max_test_steps, global_reward_scale=args.global_reward_scale)
    if args.fused:
        return dict(train=jax.jit(atari.make_qbert_train(config, env, test_env, **opts)))
    _, init, epoch = atari.make_qbert_epoch_fns(config, env, test_env, **opts)

    def guarded_epoch(runner, params, i):
        runner, metrics = epoch(runner, params, i)
        return runner, metrics, is_healthy(runner.learners, metrics)

    return dict(
        init=jax.jit(init),
        epoch=jax.jit(guarded_epoch, donate_argnums=0),
        restart=jax.jit(lambda runner, params, key: atari.restart_games(runner, env, params, key), donate_argnums=0),
    )


def train_one(session: Session, programs: dict[str, Any], agent: str, setting: int, seed: int,
              done: list[dict[str, Any]]) -> None:
    """One (agent, setting, seed) run: skipped when `done` says it finished, else trained (from its
    checkpoint when resuming), its rows appended to the metrics file after every epoch."""
    import jax
    import jax.numpy as jnp

    import envs
    from gracias_jax import atari, checkpoint

    args, rows = session.args, session.rows
    name = run_name(agent, setting, seed)
    state_dir = os.path.join(args.out, "checkpoints", name)
    learners_dir = os.path.join(args.out, "learners", name)
    if done and (any(r["diverged"] for r in done) or os.path.isdir(learners_dir)):
        print(f"{name}: finished before (kept from {session.csv_path})", flush=True)
        rows += done
        return
    params = envs.reward_settings("qbert", setting)
    key = jax.random.PRNGKey(seed)
    start = time.perf_counter()
    print(f"{agent} setting {setting} seed {seed}: {args.num_epochs} epochs of {args.epoch_steps} "
          f"steps ({args.num_envs} games)", flush=True)
    if args.fused:
        learners, metrics = jax.block_until_ready(programs["train"](key, params))
        rows += metric_rows(agent, setting, seed, metrics, session.env.module_names, 0, 0.0, time.perf_counter() - start)
        write_csv(rows, session.csv_path)
        checkpoint.save_state(learners_dir, args.num_epochs, learners, dict(run=name, epoch=args.num_epochs))
        return
    first, episodes, restored = 0, 0.0, None
    if args.resumed:
        template = jax.eval_shape(programs["init"], key, params)
        template = dict(learners=template.learners, memory=template.memory, key=template.key)
        restored = checkpoint.restore_latest_state(state_dir, template, name=f"run {name}")
    if restored is None:
        runner = programs["init"](key, params)
    else:
        first, state, meta = restored
        episodes = float(meta["episodes"])
        rows += [r for r in done if r["epoch"] <= first]
        runner = atari.QbertRunner(state["learners"], state["memory"], None, state["key"])
        runner = programs["restart"](runner, params, jax.random.fold_in(key, first))
        print(f"  resumed from the checkpoint of epoch {first} (new ALE games)", flush=True)
    for i in range(first, args.num_epochs):
        runner, metrics, healthy = programs["epoch"](runner, params, jnp.int32(i))
        metrics = jax.tree.map(lambda x: x[None], jax.device_get(metrics))
        new = metric_rows(agent, setting, seed, metrics, session.env.module_names, i, episodes,
                          time.perf_counter() - start, diverged=not bool(healthy))
        episodes = new[-1]["train_episodes_total"]
        rows += new
        write_csv(rows, session.csv_path)
        if not healthy:
            last = f"; its last good state is the checkpoint in {state_dir}" if os.path.isdir(state_dir) else ""
            problem = (f"{name}: a loss, parameter or test metric became NaN/Inf in epoch {i + 1}; "
                       f"that run was stopped (its row has diverged=1{last}), the other runs go on. "
                       "Try a smaller learning rate (--set module_lr=..., arbitrator_lr=...) or "
                       "--global-reward-scale")
            print(f"error: {problem}", file=sys.stderr, flush=True)
            session.result.problems.append(problem)
            session.result.last_runner = runner
            return
        r = new[-1]
        print(f"  epoch {i + 1}/{args.num_epochs}: test {r['test_return']:.0f} "
              f"(finished {r['test_finished']:.0%}), train {r['train_return']:.0f} over "
              f"{r['train_episodes']:.0f} games, {r['wall_s']:.0f} s", flush=True)
        if args.checkpoint_every and (i + 1) % args.checkpoint_every == 0 and i + 1 < args.num_epochs:
            checkpoint.save_state(state_dir, i + 1, dict(learners=runner.learners, memory=runner.memory, key=runner.key),
                                  dict(run=name, epoch=i + 1, episodes=episodes))
            session.checkpoints_saved += 1
            if session.checkpoints_saved == args.debug_kill_after_checkpoints:
                _kill_self()
    # finished: keep the final learners (not the replay) and drop the resumable state
    checkpoint.save_state(learners_dir, args.num_epochs, runner.learners,
                          dict(run=name, epoch=args.num_epochs, episodes=episodes))
    shutil.rmtree(state_dir, ignore_errors=True)
    session.result.last_runner = runner


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m experiments.qbert ...`; the sweep may dispatch `--env qbert` here. Exit code 2 for a bad flag or a
    checkpoint that `--resume` cannot read (the runs before it are kept)."""
    from gracias_jax.checkpoint import CheckpointError  # imports jax, but does not start it

    try:
        return run(argv).exit_code
    except CheckpointError as e:
        print(f"python -m experiments.qbert: error: --resume: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

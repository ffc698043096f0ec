"""Qbert runs (paper G.3): `python -m experiments.qbert [--steps N] [--agents ...] [--out DIR]`.

    python -m experiments.qbert                                    # the paper's budget: 30M steps per run
    python -m experiments.qbert --steps 400000 --agents gracias,ddqn --buffer-size 100000
    python -m experiments.qbert --steps 2000 --epoch-steps 1000 --test-episodes 2 --buffer-size 512 \\
        --learning-starts 1500 --batch-size 8 --max-test-steps 100 --num-envs 2 --out runs/qbert-smoke

Defaults are the paper's protocol (appendix E: 30M env steps, 40k-step training epochs, each
followed by 20 greedy test episodes) and the DQN/DDPG hyper-parameters of
`gracias_jax.atari.QBERT_CONFIG`. Every (agent, reward setting, seed) is one run of
`gracias_jax.atari` on one batched ALE env (`--num-envs` games per run, one update of every
learner per vector step); runs go one after another (ALE games cannot be vmapped), reusing the
compiled program across seeds and settings. Each epoch is one compiled call (`--fused`: the
whole run in one call, no progress until it ends).

Writes the run folder every domain writes (`experiments.run_folder`): config.json (flags,
TrainConfig, replay estimate, versions) at the start, metrics.csv (one row per agent, setting,
seed, epoch; the column names of experiments.sweep's metrics.csv plus test_finished, updates,
wall_s) after every epoch, and at the end summary.md (final returns, the paper's Qbert claims of
section 5, problems, time) and figures/ (learning curves, final returns, the sensitivity grid for
several settings, the arbitrator's weights over training); also checkpoints/<run>/ (the training
state, every `--checkpoint-every` epochs, removed when the run finishes) and learners/<run>/ (the
final learners). The replay estimate is printed, and checked against the free memory, before
anything is allocated. One run's loop is `experiments.qbert_runs`.

Reliability: `--resume DIR` continues a killed command with its own flags: finished runs are
kept, the others restart from their last checkpoint (learners, optimiser states, replay, PRNG key)
with new ALE games, since the emulators' state is not checkpointed (so a resumed run is not
bit-identical to an uninterrupted one). A run whose parameters, losses or test metrics stop being
finite is stopped after that epoch (its row has diverged=1) and the others go on.
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys
from typing import Any, Sequence

from experiments import cli
from experiments import presets as P

AGENTS = ("gracias", "gmq", "arbiq", "ddqn")  # the default; --agents also takes gracias_td3, gracias_sac
QBERT_AGENTS = tuple(a for a in P.AGENTS if a != "gracias_lfs")  # no pre-trained presets on Qbert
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
    parser.add_argument("--agents", type=cli.agent_list(QBERT_AGENTS), default=AGENTS,
                        help=f"comma-separated, from {', '.join(QBERT_AGENTS)} (default {','.join(AGENTS)})")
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
    args.command = cli.command_line("python -m experiments.qbert", argv)
    return args


def run(argv: Sequence[str] | None = None) -> Any:
    """Check the flags, then train every (agent, setting, seed) one after another and write the run folder;
    returns the `qbert_runs.Result`."""
    args = parse_args(argv)
    import envs
    from experiments.qbert_runs import qbert_domain, run_all

    args.domain = qbert_domain()
    os.makedirs(os.path.join(args.out, "figures"), exist_ok=True)
    env, _ = envs.make("qbert", num_envs=args.num_envs, sticky_actions=args.sticky_actions,
                       num_threads=args.num_threads)
    test_env, _ = envs.make("qbert", num_envs=args.test_episodes, sticky_actions=args.sticky_actions,
                            num_threads=args.num_threads)
    return run_all(args, env, test_env)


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

"""MO-Gymnasium runs: `python -m experiments.sweep --env mo:<id> [...]` (or `python -m experiments.mo --env mo:<id>`).

    python -m experiments.sweep --env mo:deep-sea-treasure-v0 --episodes 200 --seeds 3
    python -m experiments.sweep --env mo:resource-gathering-v0 --preset sensitivity --env-set "weights=(1,1,1)"
    python -m experiments.sweep --env mo:minecart-v0 --agents gracias,ddqn --num-envs 8 --steps-per-epoch 4000

Module i learns objective i's reward, the arbitrator and DDQN the scalarised `weights @ r`
(`envs.mo_gymnasium`, which also says how observations are scaled and which ids are refused).
Reward settings: 1 = every module at its own scale, k + 1 = objective k's module reward x10 (so an
id with M objectives has M + 1 settings; `--preset incomparable` runs setting 2, `comparable` 1,
`default` and `sensitivity` all). The pre-trained presets are not available here yet.

The protocol is the sweep's: `--episodes E` is E / 10 epochs of `--steps-per-epoch` env steps (default
10 episodes of the id's time limit, an upper bound on its episodes' length), each followed by
`--test-episodes` greedy test games. Each run plays `--num-envs` games on the host, stepped together by
one host call per vector step (one update of every learner per vector step), and runs go one after
another (`experiments.qbert_runs`, the driver of every host-batched domain: the same run folder,
metrics.csv columns, checkpoints, NaN/Inf guard and `--resume`, with new games on resume).
"""

from __future__ import annotations

import argparse
import datetime
import os
import shlex
import sys
from typing import Any, Sequence

from experiments import cli
from experiments import presets as P

AGENTS = tuple(a for a in P.AGENTS if a != "gracias_lfs")  # no pre-trained presets here (yet)
DEFAULT_NUM_ENVS = 4
PRESETS = ("default", "comparable", "incomparable", "sensitivity")
RESERVED_KEYS = ("agent", "solo_module", "num_epochs", "frozen_modules", "train_steps_per_epoch", "test_episodes")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m experiments.sweep --env mo:<id>", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="", help="mo:<MO-Gymnasium id>, e.g. mo:deep-sea-treasure-v0")
    parser.add_argument("--preset", choices=PRESETS, default="default", help="which settings and agents (default: default)")
    parser.add_argument("--episodes", type=cli.positive("--episodes"),
                        help="training episodes per run, a multiple of 10 (default: the domain's, 200)")
    parser.add_argument("--seeds", type=cli.positive("--seeds"), help="seeds per (agent, setting) (default: the preset's)")
    parser.add_argument("--seed", type=cli.positive("--seed", allow_zero=True), default=0, help="base seed (default 0)")
    parser.add_argument("--settings", help="reward settings, e.g. 1,2 or all (default: the preset's)")
    parser.add_argument("--agents", type=cli.agent_list(AGENTS), help=f"comma-separated, from {', '.join(AGENTS)}")
    parser.add_argument("--num-envs", type=cli.positive("--num-envs"), default=DEFAULT_NUM_ENVS,
                        help=f"games per run, stepped together by one host call (default {DEFAULT_NUM_ENVS})")
    parser.add_argument("--steps-per-epoch", type=cli.positive("--steps-per-epoch"),
                        help="training env steps per epoch, a multiple of --num-envs (default: 10 x the time limit)")
    parser.add_argument("--test-episodes", type=cli.positive("--test-episodes"), default=10,
                        help="greedy test games per epoch (default 10)")
    parser.add_argument("--set", type=cli.override, action="append", default=[], metavar="KEY=VALUE",
                        help="override a TrainConfig field, e.g. --set module_lr=1e-3 (repeatable)")
    parser.add_argument("--env-set", type=cli.override, action="append", default=[], metavar="KEY=VALUE",
                        help="weights=(...) (the global reward's scalarisation, default all ones) or "
                             "max_episode_steps=N (the episode cap; default the id's own time limit)")
    parser.add_argument("--out", help="output folder (default runs/<preset>-mo-<id>-<timestamp>)")
    parser.add_argument("--checkpoint-every", type=cli.positive("--checkpoint-every", allow_zero=True), default=10,
                        help="save each run's training state every K epochs under OUT/checkpoints/ (0: never)")
    parser.add_argument("--resume", metavar="DIR", help="continue the runs of DIR with its own flags (new games)")
    parser.add_argument("--debug-kill-after-checkpoints", type=int, default=0, help=argparse.SUPPRESS)
    return parser


_NOT_RESUMED = {"--out": 1, "--debug-kill-after-checkpoints": 1}


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """Parse and check every flag, the id included, before anything compiles (a bad one exits with code 2)."""
    import envs
    from envs.mo_gymnasium import domain
    from gracias_jax import fields
    from gracias_jax.config import TrainConfig, make_config

    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    given = argv
    if parser.parse_args(argv).resume:
        argv = cli.resume_argv(parser, argv, lambda record: record["argv"], "MO-Gymnasium run", (), _NOT_RESUMED)
    args = parser.parse_args(argv)
    args.argv, args.resumed = argv, given != argv
    if not args.env.startswith("mo:"):  # (not argparse's required=True: --resume DIR alone must parse)
        parser.error(f"--env {args.env!r}: MO-Gymnasium environments are named mo:<id>")
    try:
        d = domain(args.env[3:])
    except ValueError as e:
        parser.error(str(e))
    preset = P.PRESETS[args.preset]
    args.episodes = args.episodes or d.PROTOCOL.episodes
    num_settings = len(d.REWARD_SETTINGS)
    settings = dict(default=tuple(range(1, num_settings + 1)), sensitivity=tuple(range(1, num_settings + 1)),
                    comparable=(d.PROTOCOL.comparable,), incomparable=(d.PROTOCOL.incomparable,))[args.preset]
    try:
        args.settings = (cli.setting_list(num_settings, f"{args.env} (1 + one per objective)")(args.settings)
                         if args.settings else settings)
    except argparse.ArgumentTypeError as e:
        parser.error(f"--settings: {e}")
    args.agents = args.agents or tuple(a for a in preset.agents if a in AGENTS)
    args.seeds = args.seeds or preset.seeds
    try:
        args.num_epochs = P.num_epochs(args.episodes)
    except ValueError as e:
        parser.error(str(e))
    texts = dict(args.env_set)
    if "num_envs" in texts:
        parser.error("--env-set num_envs: use --num-envs")
    try:
        args.env_overrides = envs.parse_overrides(args.env, texts)
        args.env_kwargs = {k: args.env_overrides.pop(k) for k in list(args.env_overrides) if k in d.ENV_KWARGS}
        for setting in args.settings:
            envs.reward_settings(args.env, setting, **args.env_overrides)
    except (ValueError, TypeError) as e:
        parser.error(f"--env-set: {e}")
    args.episode_cap = args.env_kwargs.get("max_episode_steps") or d.EPISODE_CAP
    # default: the domain's protocol, 10 episodes of the time limit (or of --env-set max_episode_steps), rounded up
    # to whole vector steps
    args.epoch_steps = args.steps_per_epoch or -(-P.EPISODES_PER_EPOCH * args.episode_cap // args.num_envs) * args.num_envs
    if args.epoch_steps % args.num_envs:
        parser.error(f"--steps-per-epoch {args.epoch_steps} must be a multiple of --num-envs {args.num_envs}")
    reserved = sorted(set(dict(args.set)) & set(RESERVED_KEYS))
    if reserved:
        parser.error(f"--set {', '.join(reserved)}: decided by the command (--agents / --episodes / "
                     "--steps-per-epoch / --test-episodes)")
    try:
        overrides = fields.parse_overrides(TrainConfig, dict(args.set))
        args.config = {**overrides, "num_epochs": args.num_epochs, "train_steps_per_epoch": args.epoch_steps,
                       "test_episodes": args.test_episodes}
        config = make_config(**args.config)
    except ValueError as e:
        parser.error(f"--set: {e}")
    if config.buffer_size < args.num_envs:
        parser.error(f"--set buffer_size={config.buffer_size} must be at least --num-envs {args.num_envs}")
    args.max_test_steps = args.episode_cap
    args.out = args.out or os.path.join(
        "runs", f"{args.preset}-mo-{args.env[3:]}-{datetime.datetime.now().strftime('%Y%m%d-%H%M%S')}")
    args.command = "python -m experiments.sweep" + "".join(" " + shlex.quote(a) for a in argv)
    args.domain = mo_domain(args.env)
    return args


def mo_domain(name: str) -> Any:
    """The `experiments.qbert_runs.HostDomain` of MO-Gymnasium id `name` ("mo:<id>")."""
    from experiments.qbert_runs import HostDomain

    def epoch_fns(args, config, env, test_env):
        from gracias_jax import host_games

        return host_games.make_host_epoch_fns(config, env, test_env)

    def restart(runner, env, params, key):
        from gracias_jax import host_games

        return host_games.restart_games(runner, env, params, key)

    def replay_bytes(args, env, agent, config):
        from gracias_jax import host_games

        return host_games.replay_bytes(host_games.make_host_loop(config, env, env)[0], env, config.buffer_size)

    def meta(args):
        return dict(preset=args.preset, env=name, title=f"# Sweep `{args.preset}` on {name} (MO-Gymnasium)",
                    description=(
                        "Module i learns objective i's reward, the arbitrator and DDQN the scalarised reward "
                        f"(weights {args.weights}); setting 1 has every module at its own scale, setting k + 1 "
                        f"objective k's module reward x10. Each run plays {args.num_envs} games on the host, and "
                        "runs go one after another."),
                    budget=f"{args.episodes} training episodes (about; the epochs are step-based)",
                    episodes=args.episodes)

    def record(args):
        return dict(preset=args.preset, episodes=args.episodes, episode_cap=args.episode_cap,
                    max_test_steps=args.max_test_steps, env_overrides=args.env_overrides, weights=args.weights,
                    env_kwargs=args.env_kwargs)

    return HostDomain(name, epoch_fns, restart, replay_bytes, meta, record)


def run(argv: Sequence[str] | None = None) -> Any:
    """Check the flags, then train every (agent, setting, seed) one after another and write the run folder;
    returns the `qbert_runs.Result`."""
    args = parse_args(argv)
    import envs
    from experiments.qbert_runs import run_all

    os.makedirs(os.path.join(args.out, "figures"), exist_ok=True)
    env, params = envs.make(args.env, num_envs=args.num_envs, **args.env_kwargs, **args.env_overrides)
    args.weights = params.weights
    test_env, _ = envs.make(args.env, num_envs=args.test_episodes, **args.env_kwargs)
    return run_all(args, env, test_env)


def main(argv: Sequence[str] | None = None) -> int:
    """Exit code 0 (a run stopped by the NaN/Inf guard is listed in summary.md, as for Qbert); 2 for a bad flag,
    an id the adapter cannot run, a replay that does not fit, or a checkpoint that `--resume` cannot read."""
    from gracias_jax.checkpoint import CheckpointError

    try:
        return run(argv).exit_code
    except CheckpointError as e:
        print(f"python -m experiments.sweep: error: --resume: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

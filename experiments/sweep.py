"""Every experiment of the paper in one command: `python -m experiments.sweep [--preset NAME] ...`.

    python -m experiments.sweep                                  # small default grid, minutes on 2 cores
    python -m experiments.sweep --preset incomparable --env bunny_world
    python -m experiments.sweep --preset sensitivity --episodes 500 --seeds 3 --out runs/sens
    python -m experiments.sweep --preset pretrained-one --pretrain-module avoid_collision

Each agent's grid of (reward setting x seed) runs is one compiled call, split
over one CPU device per core. Outputs, in one folder per run (`--out`):
config.json, metrics.csv, figures/*.png, figures/rollout_<agent>.gif (one
greedy episode per agent), summary.md (and, for the pre-trained presets,
modules/ with the pre-trained module checkpoints).

Every flag is checked before JAX compiles anything; a bad one exits with code 2.
The flags that need no domain are checked before JAX starts (`parse_flags`); the
device count is set then (it must be set before JAX initialises), and only then is
the domain imported (importing gymnax starts JAX) and what depends on it checked:
its reward settings, its protocol's defaults, `--env-set` (`resolve_domain`).
`--env` takes a built-in name, a name added by `envs.register`, any importable
module that exports a domain (`docs/own_domain.md`), or `mo:<gym id>`.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
from typing import Any, Sequence

from experiments import cli
from experiments import presets as P

RESERVED_KEYS = ("agent", "solo_module", "num_epochs", "frozen_modules")  # decided by the sweep itself


# ------------------------------------------------------------------------------------------------
# Command line (pure Python: runs before JAX is imported)


def build_parser() -> argparse.ArgumentParser:
    presets = "\n".join(f"  {p.name:15s} {p.description}" for p in P.PRESETS.values())
    parser = argparse.ArgumentParser(
        prog="python -m experiments.sweep",
        description="Run the paper's experiments (GRACIAS, GM-Q, Arbi-Q, DDQN) and write metrics, figures and a "
                    "report.",
        epilog=f"presets:\n{presets}\n\nagents: {', '.join(P.AGENTS)} (gracias_lfs: GRACIAS learning from "
               "scratch, for the pre-trained presets)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--preset", choices=tuple(P.PRESETS), default="default",
                        help="which experiment (default: default)")
    parser.add_argument("--env", default="racetrack",
                        help="domain: racetrack (default), bunny_world, a name added by envs.register, any importable "
                             "module that exports a domain (e.g. examples.treasure_grid, docs/own_domain.md), or "
                             "mo:<gym id> (an MO-Gymnasium id, through `python -m experiments.mo`, see its --help). --env qbert runs "
                             "`python -m experiments.qbert` with the other flags (see its --help: --steps, --agents, "
                             "--settings, --seeds)")
    parser.add_argument("--episodes", type=cli.positive("--episodes"),
                        help="training episodes per run, a multiple of 10 (default: the preset's; paper: "
                             "Racetrack 2000, Bunny World 4000)")
    parser.add_argument("--seeds", type=cli.positive("--seeds"), help="seeds per (agent, setting) (default: the preset's)")
    parser.add_argument("--seed", type=cli.positive("--seed", allow_zero=True), default=0, help="base seed (default 0)")
    parser.add_argument("--settings", type=cli.setting_list(None, "the domain"),
                        help="reward settings, e.g. 1,5 or all (default: the preset's); checked against the domain's")
    parser.add_argument("--agents", type=cli.agent_list(tuple(P.AGENTS)), help=f"comma-separated, from {', '.join(P.AGENTS)}")
    parser.add_argument("--out", help="output folder (default: runs/<preset>-<env>-<timestamp>)")
    parser.add_argument("--devices", type=cli.positive("--devices"), default=os.cpu_count() or 1,
                        help="CPU devices to split the runs over (default: one per core)")
    parser.add_argument("--quiet", action="store_true", help="no progress display (CI); compiled without callbacks")
    parser.add_argument("--steps-per-epoch", type=cli.positive("--steps-per-epoch"),
                        help="training env steps per epoch (default: the domain's PROTOCOL, envs/protocol.py)")
    parser.add_argument("--test-episodes", type=cli.positive("--test-episodes"),
                        help="greedy test episodes per epoch (default 10)")
    parser.add_argument("--set", type=cli.override, action="append", default=[], metavar="KEY=VALUE",
                        help="override a TrainConfig field for every agent, e.g. --set module_lr=5e-4 (repeatable)")
    parser.add_argument("--env-set", type=cli.override, action="append", default=[], metavar="KEY=VALUE",
                        help="override an environment parameter (a field of its EnvParams, not one the reward "
                             "settings fix), e.g. --env-set num_food=100 (repeatable)")
    parser.add_argument("--pretrain-module", help="pretrained-one: the module to pre-train, by name or index "
                                                  "(default: avoid_collision / avoid_predator)")
    parser.add_argument("--pretrain-episodes", type=cli.positive("--pretrain-episodes"),
                        help="training episodes of each pre-trained module (default: --episodes)")
    parser.add_argument("--map-episodes", type=cli.positive("--map-episodes", allow_zero=True), default=10,
                        help="greedy episodes per run for the arbitrator weight map (0: no map; default 10)")
    parser.add_argument("--gif-frames", type=cli.positive("--gif-frames", allow_zero=True), default=100,
                        help="most frames of each agent's GIF of one greedy episode, figures/rollout_<agent>.gif "
                             "(0: no GIFs; default 100)")
    parser.add_argument("--fast-compile", action="store_true",
                        help="less XLA optimisation: compiles 2-3x faster, runs slower (smoke tests, CI)")
    parser.add_argument("--checkpoint-every", type=cli.positive("--checkpoint-every", allow_zero=True), default=10,
                        help="save the whole training state every K epochs under OUT/checkpoints/, so that a killed "
                             "sweep can --resume (0: no checkpoints; default 10)")
    parser.add_argument("--resume", metavar="DIR",
                        help="continue the sweep that wrote DIR (a killed one, or a finished one: nothing reruns) "
                             "with its own flags; only --quiet and --devices may be given beside it")
    parser.add_argument("--distributed", action="store_true",
                        help="several hosts: call jax.distributed.initialize() first (the cluster is detected on "
                             "SLURM, Open MPI and Cloud TPU; elsewhere set JAX_COORDINATOR_ADDRESS, "
                             "JAX_NUM_PROCESSES, JAX_PROCESS_ID), shard the runs over every host's devices, and "
                             "write the outputs from process 0 (README: several hosts)")
    parser.add_argument("--debug-kill-after-checkpoints", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--cache-dir", default=os.path.join("~", ".cache", "gracias-jax", "xla"),
                        help="persistent XLA compilation cache ('' to disable). JAX does not persist programs "
                             "with host callbacks, so only --quiet runs (and the weight-map rollouts) reuse it")
    return parser


RESUME_MAY_CHANGE = ("--quiet", "--devices", "--distributed")  # flags that do not change the numbers
_NOT_RESUMED = {"--out": 1, "--devices": 1, "--quiet": 0, "--distributed": 0, "--debug-kill-after-checkpoints": 1}  # flag -> values


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """Parse and validate every flag (exit code 2 with a clear message on a bad one): `parse_flags`, then
    `resolve_domain` (which imports the domain and so starts JAX)."""
    return resolve_domain(parse_flags(argv))


def parse_flags(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """The checks that need no domain (pure Python: JAX not started). `resolve_domain` does the rest."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    given = argv
    if parser.parse_args(argv).resume:
        argv = cli.resume_argv(parser, argv, lambda record: record["args"]["argv"], "sweep",
                               RESUME_MAY_CHANGE, _NOT_RESUMED)
    args = parser.parse_args(argv)
    args.argv = argv
    args.resumed = given != argv
    preset = P.PRESETS[args.preset]
    args.agents = args.agents or preset.agents
    args.seeds = args.seeds or preset.seeds
    try:
        if args.episodes is not None:
            P.num_epochs(args.episodes)
        if args.pretrain_episodes is not None:
            P.num_epochs(args.pretrain_episodes)
    except ValueError as e:
        parser.error(str(e))
    if args.gif_frames == 1:
        parser.error("--gif-frames must be 0 (no GIFs) or at least 2 (the first and the last state)")
    if "gracias_lfs" in args.agents and preset.pretrain == "none":
        parser.error("gracias_lfs (GRACIAS learning from scratch) only differs from gracias in the "
                     "pretrained-one and pretrained-all presets")
    if args.pretrain_module is not None and preset.pretrain != "one":
        parser.error("--pretrain-module applies to --preset pretrained-one only")
    reserved = sorted(set(dict(args.set)) & set(RESERVED_KEYS))
    if reserved:
        parser.error(f"--set {', '.join(reserved)}: decided by the sweep (use --agents / --episodes / the preset)")
    from gracias_jax import fields  # imports jax, but does not start it
    from gracias_jax.config import TrainConfig, make_config

    try:  # --set alone here; with the domain's defaults (its PROTOCOL.config) again in resolve_domain
        given = {k: v for k, v in (("train_steps_per_epoch", args.steps_per_epoch),
                                   ("test_episodes", args.test_episodes)) if v is not None}
        make_config(**given, **fields.parse_overrides(TrainConfig, dict(args.set)))
    except ValueError as e:
        parser.error(f"--set: {e}")
    args.out = args.out or os.path.join(
        "runs", f"{args.preset}-{args.env.replace(':', '_')}-{datetime.datetime.now().strftime('%Y%m%d-%H%M%S')}")
    args.command = cli.command_line("python -m experiments.sweep", argv)
    args._parser = parser
    return args


def resolve_domain(args: argparse.Namespace) -> argparse.Namespace:
    """What the domain decides (its settings, budget, epoch length, config defaults; `PROTOCOL`), checked.

    Imports the domain, which starts JAX: run it after the device count is set. Nothing compiles.
    """
    parser = args._parser
    preset = P.PRESETS[args.preset]
    try:
        protocol = P.protocol(args.env)
        num_settings = P.num_settings(args.env)
    except ValueError as e:
        parser.error(f"--env {args.env}: {e}")
    if args.settings is None:
        args.settings = preset.settings_of(args.env)
    elif args.settings == ():  # "all"
        args.settings = tuple(range(1, num_settings + 1))
    elif max(args.settings) > num_settings:
        parser.error(f"reward setting(s) {[s for s in args.settings if s > num_settings]} out of range: "
                     f"{args.env} has settings 1..{num_settings}")
    args.episodes = args.episodes or preset.budget(args.env)
    args.pretrain_episodes = args.pretrain_episodes or args.episodes
    args.steps_per_epoch = args.steps_per_epoch or protocol.steps_per_epoch
    args.test_episodes = args.test_episodes or protocol.test_episodes
    args.num_epochs = P.num_epochs(args.episodes)
    args.pretrain_epochs = P.num_epochs(args.pretrain_episodes)
    from gracias_jax import fields  # imports jax, but does not start it
    from gracias_jax.config import TrainConfig, make_config

    try:
        # The domain's measured defaults (its PROTOCOL.config), then --set.
        overrides = {**protocol.config, **fields.parse_overrides(TrainConfig, dict(args.set))}
        make_config(num_epochs=args.num_epochs, train_steps_per_epoch=args.steps_per_epoch,
                    test_episodes=args.test_episodes, **overrides)
    except ValueError as e:
        parser.error(f"--set: {e}")
    args.overrides = overrides
    return args


def check_env_flags(args: argparse.Namespace, module_names: Sequence[str]) -> None:
    """The checks that need the environment (run once JAX may start, still before any compile)."""
    import envs

    try:
        args.env_overrides = envs.parse_overrides(args.env, dict(args.env_set))
        for k in args.settings:  # each setting's params checked by field and relation (envs.check)
            envs.reward_settings(args.env, k, **args.env_overrides)
    except (ValueError, TypeError) as e:
        args._parser.error(f"--env-set: {e}")
    args.pretrain_index = P.protocol(args.env).pretrain_module
    text = args.pretrain_module
    if text is None:
        return
    if text.isdigit() and int(text) < len(module_names):
        args.pretrain_index = int(text)
    elif text in module_names:
        args.pretrain_index = list(module_names).index(text)
    else:
        args._parser.error(f"--pretrain-module {text!r} is not a module of {args.env}: "
                           f"{', '.join(f'{i}={n}' for i, n in enumerate(module_names))}")


# ------------------------------------------------------------------------------------------------
# The sweep


def run(argv: Sequence[str] | None = None) -> Any:
    """Check the flags, set the device count, run the sweep; returns the finished `orchestrate.Sweep`."""
    args = parse_flags(argv)
    from gracias_jax.grid import use_host_devices

    use_host_devices(args.devices)  # before anything starts JAX (importing envs does)
    if args.distributed:
        import jax

        jax.config.update("jax_cpu_collectives_implementation", "gloo")  # CPU hosts; GPUs/TPUs use their own
        jax.distributed.initialize()
    import envs
    from experiments.orchestrate import Sweep
    from gracias_jax.checkpoint import CheckpointError

    resolve_domain(args)
    check_env_flags(args, envs.make(args.env)[0].module_names)

    sweep = Sweep(args)
    try:
        sweep.run()
    except CheckpointError as e:  # exit 2 like a bad flag: the folder's checkpoints cannot be resumed as they are
        args._parser.exit(2, f"{args._parser.prog}: error: --resume {args.out}: {e}\n")
    return sweep


def resumed_env(argv: Sequence[str]) -> str | None:
    """The "env" recorded in the config.json of the folder that `--resume DIR` names, or None (no --resume, no
    readable record: the sweep's own --resume reports what is wrong)."""
    argv = list(argv)
    for i, a in enumerate(argv):
        resumed = a.split("=", 1)[1] if a.startswith("--resume=") else argv[i + 1] if a == "--resume" and i + 1 < len(argv) else None
        if resumed is not None:
            try:
                with open(os.path.join(resumed, "config.json")) as f:
                    return str(json.load(f).get("env", ""))
            except (OSError, ValueError, AttributeError):
                return None
    return None


def qbert_argv(argv: Sequence[str]) -> list[str] | None:
    """The flags for `experiments.qbert` when `--env qbert` is asked for (its own trainer and flags), or when
    `--resume DIR` names a Qbert run's folder; else None."""
    argv = list(argv)
    for i, a in enumerate(argv):
        if a == "--env=qbert" or (a == "--env" and argv[i + 1:i + 2] == ["qbert"]):
            return argv[:i] + argv[i + (1 if "=" in a else 2):]
    return argv if resumed_env(argv) == "qbert" else None


def mo_argv(argv: Sequence[str]) -> list[str] | None:
    """`argv` itself when it asks for an MO-Gymnasium domain (`--env mo:<id>`: its own driver, `experiments.mo`,
    which takes --env too) or resumes one's folder; else None."""
    argv = list(argv)
    for i, a in enumerate(argv):
        if a.startswith("--env=mo:") or (a == "--env" and argv[i + 1:i + 2] and argv[i + 1].startswith("mo:")):
            return argv
    return argv if (resumed_env(argv) or "").startswith("mo:") else None


def main(argv: Sequence[str] | None = None) -> int:
    """Run a sweep; exit code 0, 1 if some agent failed (the others' results are written), 2 for bad flags.

    `--env qbert` runs the Qbert experiment (`python -m experiments.qbert`, the
    paper's 30M steps by default, `--steps` to override) with the other flags.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    mo = mo_argv(argv)
    if mo is not None:  # MO-Gymnasium: host-stepped games, the runs of experiments.qbert_runs
        from experiments import mo as mo_experiment

        return mo_experiment.main(mo)
    qbert = qbert_argv(argv)
    if qbert is not None:
        from experiments import qbert as qbert_experiment

        return qbert_experiment.main(qbert)
    return run(argv).exit_code


if __name__ == "__main__":
    sys.exit(main())

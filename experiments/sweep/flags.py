"""Stage 1 of a sweep, its command line: the flags (or `--resume DIR`'s record) as the frozen `SweepSpec` of
experiments.sweep.spec, which every later stage reads.

Every flag is checked once, before JAX compiles anything; a bad one exits with code 2. The flags that need
no domain are checked before JAX starts (`parse_flags`: the device count is set after it, before JAX
initialises); then the domain is imported (importing gymnax starts JAX), the flags it adds are parsed
(a host-games domain's: `experiments.host_domains`) and what it decides is resolved: its reward settings,
budget and epoch length (`build_spec`). What needs the domain's env built (the settings' params,
`--env-set`, the configs with its defaults) is checked where they are built, in the plan (`plan.make_plan`).
`--resume DIR` takes the spec from DIR's record instead, and a sweep into a folder that holds another record
is refused naming the differing fields, before anything there is written (`against_folder`).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import os
import sys
from collections.abc import Sequence
from typing import Any

from experiments import cli, presets as P
from experiments.sweep.spec import (
    RUNTIME,
    SpecError,
    SweepSpec,
    cross_check,
    differences,
    from_record,
    read_record,
    typed_set,
)
from gracias_jax.agents import SWEEP_AGENTS


def build_parser(add_help: bool = True) -> argparse.ArgumentParser:
    presets = "\n".join(f"  {p.name:15s} {p.description}" for p in P.PRESETS.values())
    parser = argparse.ArgumentParser(
        prog="python -m experiments.sweep",
        description="Run the paper's experiments (GRACIAS, GM-Q, Arbi-Q, DDQN) and write metrics, figures and a "
        "report.",
        epilog=f"presets:\n{presets}\n\nagents: {', '.join(SWEEP_AGENTS)} (gracias_lfs: GRACIAS learning from "
        "scratch, for the pre-trained presets)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        add_help=add_help,
        allow_abbrev=False,  # --steps (Qbert's) is not --steps-per-epoch
    )
    parser.add_argument(
        "--preset", choices=tuple(P.PRESETS), default="default", help="which experiment (default: default)"
    )
    parser.add_argument(
        "--env",
        default="racetrack",
        help="domain: racetrack (default), bunny_world, a name added by envs.register, any importable "
        "module that exports a domain (e.g. examples.treasure_grid, docs/own_domain.md), or "
        "mo:<gym id> (an MO-Gymnasium id). Qbert and MO-Gymnasium add flags of their own "
        "(`--env qbert --help`, `--env mo:<id> --help`)",
    )
    parser.add_argument(
        "--episodes",
        type=cli.positive("--episodes"),
        help="training episodes per run, a multiple of 10 (default: the preset's; paper: "
        "Racetrack 2000, Bunny World 4000)",
    )
    parser.add_argument(
        "--seeds", type=cli.positive("--seeds"), help="seeds per (agent, setting) (default: the preset's)"
    )
    parser.add_argument("--seed", type=cli.positive("--seed", allow_zero=True), default=0, help="base seed (default 0)")
    parser.add_argument(
        "--settings",
        type=cli.setting_list(None, "the domain"),
        help="reward settings, e.g. 1,5 or all (default: the preset's); checked against the domain's",
    )
    parser.add_argument(
        "--agents", type=cli.agent_list(SWEEP_AGENTS), help=f"comma-separated, from {', '.join(SWEEP_AGENTS)}"
    )
    parser.add_argument(
        "--out",
        help="output folder (default: runs/<preset>-<env>-<timestamp>); one that holds a "
        "sweep is resumed if its record is this command's, else refused",
    )
    parser.add_argument(
        "--devices",
        type=cli.positive("--devices"),
        default=os.cpu_count() or 1,
        help="CPU devices to split the runs over (default: one per core)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress display (CI); compiled without callbacks")
    parser.add_argument(
        "--steps-per-epoch",
        type=cli.positive("--steps-per-epoch"),
        help="training env steps per epoch (default: the domain's PROTOCOL, envs/protocol.py)",
    )
    parser.add_argument(
        "--test-episodes", type=cli.positive("--test-episodes"), help="greedy test episodes per epoch (default 10)"
    )
    parser.add_argument(
        "--set",
        type=cli.override,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a TrainConfig field for every agent, e.g. --set module_lr=5e-4, or an "
        "arbitrator's own setting, e.g. --set td3.policy_delay=3 (repeatable)",
    )
    parser.add_argument(
        "--env-set",
        type=cli.override,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override an environment parameter (a field of its EnvParams, not one the reward "
        "settings fix), e.g. --env-set num_food=100 (repeatable)",
    )
    parser.add_argument(
        "--pretrain-module",
        help="pretrained-one: the module to pre-train, by name or index (default: avoid_collision / avoid_predator)",
    )
    parser.add_argument(
        "--pretrain-episodes",
        type=cli.positive("--pretrain-episodes"),
        help="training episodes of each pre-trained module (default: --episodes)",
    )
    parser.add_argument(
        "--map-episodes",
        type=cli.positive("--map-episodes", allow_zero=True),
        default=10,
        help="greedy episodes per run for the arbitrator weight map (0: no map; default 10)",
    )
    parser.add_argument(
        "--gif-frames",
        type=cli.positive("--gif-frames", allow_zero=True),
        default=100,
        help="most frames of each agent's GIF of one greedy episode, figures/rollout_<agent>.gif "
        "(0: no GIFs; default 100)",
    )
    parser.add_argument(
        "--fast-compile",
        action="store_true",
        help="less XLA optimisation: compiles faster, runs slower (smoke tests, CI)",
    )
    parser.add_argument(
        "--checkpoint-every",
        type=cli.positive("--checkpoint-every", allow_zero=True),
        default=10,
        help="save the whole training state every K epochs under OUT/checkpoints/, so that a killed "
        "sweep can --resume (0: no checkpoints; default 10)",
    )
    parser.add_argument(
        "--resume",
        metavar="DIR",
        help="continue the sweep that wrote DIR (a killed one, or a finished one: nothing reruns) "
        "from its record (DIR/config.json's spec); only --quiet, --devices, --distributed, "
        "--cache-dir and --tensorboard may be given beside it (and --env, naming the domain of "
        "that record)",
    )
    parser.add_argument(
        "--distributed",
        action="store_true",
        help="several hosts: call jax.distributed.initialize() first (the cluster is detected on "
        "SLURM, Open MPI and Cloud TPU; elsewhere set JAX_COORDINATOR_ADDRESS, "
        "JAX_NUM_PROCESSES, JAX_PROCESS_ID), shard the runs over every host's devices, and "
        "write the outputs from process 0 (docs/reliability.md: 'Several devices and several hosts')",
    )
    parser.add_argument("--debug-kill-after-checkpoints", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument(
        "--cache-dir",
        default=os.path.join("~", ".cache", "gracias-jax", "xla"),
        help="persistent XLA compilation cache ('' to disable). JAX does not persist programs "
        "with host callbacks, so only --quiet runs (and the weight-map rollouts) reuse it",
    )
    parser.add_argument(
        "--tensorboard",
        metavar="DIR",
        help="also write each run's per-epoch scalars (metrics.csv's columns) as TensorBoard event "
        "files, DIR/<agent>/setting<k>/seed<r>, for `tensorboard --logdir DIR`; needs "
        'tensorboardX (pip install -e ".[tensorboard]")',
    )
    return parser


# The flags that do not change the numbers.
RESUME_MAY_CHANGE = ("--quiet", "--devices", "--distributed", "--cache-dir", "--tensorboard")


def parse_args(argv: Sequence[str] | None = None) -> SweepSpec:
    """Parse and check every flag (exit code 2 with a clear message on a bad one) into the sweep's spec:
    `parse_flags`, then `build_spec` (which imports the domain and so starts JAX)."""
    return build_spec(parse_flags(argv))


def parse_flags(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """The flags that need no domain, parsed and checked (pure Python: JAX not started). `build_spec` does the rest.

    The flags a domain adds (Qbert's, MO-Gymnasium's: `experiments.host_domains`) are left in `args.rest` for
    `build_spec`, which knows the domain; so is --help, which lists them. With `--resume DIR` the spec comes from
    DIR/config.json instead (`args.resumed_spec`), parsed here, so that a record that does not parse is refused
    before JAX starts.
    """
    parser = build_parser(add_help=False)
    argv = list(sys.argv[1:] if argv is None else argv)
    args, rest = parser.parse_known_args(argv)
    args._parser, args.argv, args.rest = parser, argv, rest
    args.resumed_spec = None
    if args.resume:
        args.resumed_spec = _resumed_spec(parser, argv, args)
        args.out = args.resume
        _check_tensorboard(parser, args.resumed_spec.tensorboard)
        return args
    _check_tensorboard(parser, args.tensorboard)
    preset = P.PRESETS[args.preset]
    args.agents = args.agents or preset.agents
    args.seeds = args.seeds or preset.seeds
    problem = cross_check(
        args.preset, args.agents, args.episodes, args.pretrain_episodes, args.gif_frames, [k for k, _ in args.set]
    )
    if problem:
        parser.error(problem[1])
    if args.pretrain_module is not None and preset.pretrain != "one":
        parser.error("--pretrain-module applies to --preset pretrained-one only")
    args.typed_set = _typed_flags(parser, "--set", args.set)
    from gracias_jax.config import make_config  # imports jax, but does not start it

    try:  # --set alone here; the plan builds every agent's config with the domain's defaults (its PROTOCOL.config)
        given = {
            k: v
            for k, v in (("train_steps_per_epoch", args.steps_per_epoch), ("test_episodes", args.test_episodes))
            if v is not None
        }
        make_config(**given, **dict(args.typed_set))
    except ValueError as e:
        parser.error(f"--set: {e}")
    args.out = args.out or os.path.join(
        "runs", f"{args.preset}-{args.env.replace(':', '_')}-{datetime.datetime.now().strftime('%Y%m%d-%H%M%S')}"
    )
    args.command = cli.command_line("python -m experiments.sweep", argv)
    return args


def _typed_flags(parser: argparse.ArgumentParser, flag: str, pairs: list[tuple[str, str]]) -> tuple:
    """KEY=VALUE texts of TrainConfig fields (an arbitrator's as `<arbitrator>.<field>`), typed and checked
    (`typed_set`); exit 2 naming the flag."""
    from gracias_jax.config import parse_overrides  # imports jax, but does not start it

    try:
        return typed_set(parse_overrides(dict(pairs)))
    except ValueError as e:
        parser.error(f"{flag}: {e}")


def _resumed_spec(parser: argparse.ArgumentParser, argv: list[str], args: argparse.Namespace) -> SweepSpec:
    """The spec recorded in `--resume DIR`'s config.json, with this command's RUNTIME flags."""
    cli.refuse_beside_resume(parser, argv, "sweep", RESUME_MAY_CHANGE + ("--env",))
    record = read_record(args.resume)
    if record is None:
        parser.error(
            f"--resume {args.resume}: no sweep record there ({os.path.join(args.resume, 'config.json')} "
            "is missing or not JSON); give the --out folder of a sweep"
        )
    refuse_merged(parser, args.resume, record)
    given = {a.split("=")[0] for a in argv}
    there = (record.get("spec") or {}).get("env") if isinstance(record.get("spec"), dict) else None
    if "--env" in given and args.env != there:  # `experiments.qbert --resume DIR` names its domain
        parser.error(f"--resume {args.resume}: that folder holds a sweep on {there}, not on {args.env}")
    runtime = dict(out=args.resume, quiet=args.quiet, devices=args.devices, distributed=args.distributed, resumed=True)
    if "--cache-dir" in given:
        runtime["cache_dir"] = args.cache_dir
    if "--tensorboard" in given:  # else the record's: the resumed runs' event files go where the others went
        runtime["tensorboard"] = args.tensorboard
    try:
        return from_record(record.get("spec"), **runtime)
    except SpecError as e:
        parser.error(
            f"--resume {args.resume}: its sweep record (config.json) does not parse: {e} "
            "(resume it with the version that wrote it, or start it again with another --out)"
        )


def _check_tensorboard(parser: argparse.ArgumentParser, folder: str | None) -> None:
    """Exit 2 before anything trains if --tensorboard is asked for without tensorboardX installed."""
    from experiments import tensorboard_events

    if folder and not tensorboard_events.available():
        parser.error(f"--tensorboard {folder}: tensorboardX is not installed; {tensorboard_events.INSTALL}")


def _domain_flags(args: argparse.Namespace) -> tuple[argparse.ArgumentParser, Any]:
    """The flags the domain adds (a host-games one's), parsed from `args.rest` into `args`; exit 2 on one that
    neither knows. --help lists every flag. Returns (the parser of every flag, the domain's host entry or None).
    Imports the domain."""
    from experiments import host_domains

    parser = build_parser()  # every flag: its usage line and --help name the domain's too
    try:
        host = host_domains.of(args.env)
    except ValueError as e:
        parser.error(f"--env {args.env}: {e}")
    if host is not None:
        host.add_flags(parser)
    if {"-h", "--help"} & set(args.argv):
        parser.parse_args(args.argv)  # prints the help and exits 0
    args.set_shortcuts = []
    if host is not None:
        own = argparse.ArgumentParser(
            prog=parser.prog, usage=parser.format_usage()[len("usage: ") :], add_help=False, allow_abbrev=False
        )
        host.add_flags(own)
        own.parse_args(args.rest, namespace=args)  # the flags parsed above are kept (argparse sets no default)
    elif args.rest:
        parser.error(f"unrecognized arguments: {' '.join(args.rest)}")
    if args.set_shortcuts:  # the domain's shortcuts for --set KEY=N (--buffer-size N)
        both = sorted({k for k, _ in args.set_shortcuts} & {k for k, _ in args.set})
        if both:
            parser.error(f"--set {', '.join(both)} is also given by its own flag; give one")
        args.typed_set = typed_set({**dict(args.typed_set), **dict(_typed_flags(parser, "--set", args.set_shortcuts))})
    return parser, host


def build_spec(args: argparse.Namespace) -> SweepSpec:
    """The sweep's spec: the domain's flags parsed and what the domain decides (its settings, budget, epoch
    length; `PROTOCOL`) resolved (exit 2 on a bad flag). Imports the domain, which starts JAX: run it after the
    device count is set. Builds no env and compiles nothing."""
    if args.resumed_spec is not None:
        return args.resumed_spec
    parser, host = _domain_flags(args)
    preset = P.PRESETS[args.preset]
    try:
        protocol = P.protocol(args.env)
        if preset.settings in ("front", "conditioned"):  # both need a preference: the global reward's weights
            from experiments import front

            problem = front.problem(args.env, dict(args.env_set), f"--preset {args.preset}")
            if problem:
                parser.error(problem)
        num_settings = P.num_settings(args.env, args.preset)
    except ValueError as e:
        parser.error(f"--env {args.env}: {e}")
    domain_set: tuple[tuple[str, Any], ...] = ()
    if host is not None:
        if preset.pretrain != "none":
            parser.error(
                f"--preset {args.preset}: the pre-trained presets do not run on {args.env} (games on the host) yet"
            )
        problem = host.resolve(args, protocol)
        if problem:
            parser.error(problem)
        domain_set = tuple(sorted((k, getattr(args, k)) for k in host.recorded))
    settings = args.settings
    if settings is None:
        settings = preset.settings_of(args.env)
    elif settings == ():  # "all"
        settings = tuple(range(1, num_settings + 1))
    episodes = args.episodes or preset.budget(args.env)
    try:
        return SweepSpec(
            preset=args.preset,
            env=args.env,
            agents=tuple(args.agents),
            settings=tuple(settings),
            episodes=episodes,
            seeds=args.seeds,
            seed=args.seed,
            steps_per_epoch=args.steps_per_epoch or protocol.steps_per_epoch,
            test_episodes=args.test_episodes or protocol.test_episodes,
            set=args.typed_set,
            env_set=tuple(sorted(dict(args.env_set).items())),
            domain_set=domain_set,
            pretrain_module=_pretrain_index(parser, args.env, args.pretrain_module, protocol),
            pretrain_episodes=args.pretrain_episodes or episodes,
            map_episodes=args.map_episodes,
            gif_frames=args.gif_frames,
            fast_compile=args.fast_compile,
            checkpoint_every=args.checkpoint_every,
            out=args.out,
            quiet=args.quiet,
            devices=args.devices,
            distributed=args.distributed,
            cache_dir=args.cache_dir,
            tensorboard=args.tensorboard or "",
            command=args.command,
            debug_kill_after_checkpoints=args.debug_kill_after_checkpoints,
        )
    except SpecError as e:  # what the flags' own checks let through, e.g. a domain's odd budget
        parser.error(str(e))


def _pretrain_index(parser: argparse.ArgumentParser, env: str, text: str | None, protocol: Any) -> int:
    """--pretrain-module (a name or an index) as the module's index; the domain's own choice without it. The
    names are the env class's `module_names`; the plan checks the index against the env it builds."""
    import envs

    if text is None:
        return protocol.pretrain_module
    if text.isdigit():
        return int(text)
    names = list(envs.domain(env).ENV_CLASS.module_names)
    if text in names:
        return names.index(text)
    parser.error(
        f"--pretrain-module {text!r} is not a module of {env}: {', '.join(f'{i}={n}' for i, n in enumerate(names))}"
    )


def refuse_merged(parser: argparse.ArgumentParser, folder: str, record: dict[str, Any]) -> None:
    """A merged folder (`experiments.sweep.merge`) has no checkpoints and no one sweep's keys: going on with it
    would train every run again from zero and overwrite the merge."""
    if "members" in record:
        parser.error(
            f"{folder} is a merged folder (python -m experiments.sweep.merge): it holds no checkpoints to go on "
            "from; resume or rerun its member sweeps, then merge them again into a new folder"
        )


def against_folder(parser: argparse.ArgumentParser, spec: SweepSpec) -> SweepSpec:
    """`spec` as it goes on in its `--out`: resumed when the folder holds the same record, refused (exit 2,
    nothing written) when it holds another, unchanged when it holds none."""
    if spec.resumed or not os.path.exists(os.path.join(spec.out, "config.json")):
        return spec
    record = read_record(spec.out)
    refuse_merged(parser, spec.out, record or {})
    try:
        there = from_record((record or {}).get("spec"), **{k: getattr(spec, k) for k in RUNTIME})
    except SpecError as e:
        parser.error(
            f"--out {spec.out} already holds a run folder whose config.json is no sweep record this version "
            f"reads ({e}); give another --out"
        )
    differ = differences(there, spec)
    if differ:
        parser.error(
            f"--out {spec.out} already holds another sweep: {'; '.join(differ)} differ; give another --out, "
            f"or resume that one (--resume {spec.out})"
        )
    return dataclasses.replace(spec, resumed=True)

"""Every experiment of the paper in one command: `python -m experiments.sweep [--preset NAME] ...`.

    python -m experiments.sweep                                  # small default grid, minutes on 2 cores
    python -m experiments.sweep --preset incomparable --env bunny_world
    python -m experiments.sweep --preset sensitivity --episodes 500 --seeds 3 --out runs/sens
    python -m experiments.sweep --preset pretrained-one --pretrain-module avoid_collision

    python -m experiments.sweep --env qbert --steps 400000 --agents gracias,ddqn   # Qbert's flags: --env qbert --help

Each agent's grid of (reward setting x seed) runs is one compiled call, split
over one CPU device per core; on a domain whose games live on the host (Qbert's ALE games,
MO-Gymnasium's) its runs go one after another (`experiments.host_grid`), through the same code. Outputs, in one folder per run (`--out`):
config.json, metrics.csv, figures/*.png, figures/rollout_<agent>.gif (one
greedy episode per agent), summary.md (and, for the pre-trained presets,
modules/ with the pre-trained module checkpoints).

Every flag is checked before JAX compiles anything; a bad one exits with code 2.
The flags that need no domain are checked before JAX starts (`parse_flags`); the
device count is set then (it must be set before JAX initialises), and only then is
the domain imported (importing gymnax starts JAX) and what depends on it checked:
its reward settings, its protocol's defaults, `--env-set` (`build_spec`). What comes out is a frozen
`experiments.sweep_spec.SweepSpec`: every later step reads it (never the argparse Namespace), config.json
records it, `--resume DIR` rebuilds the sweep from that record, and a sweep into a folder that holds
another record is refused naming the differing fields, before anything there is written.
`--env` takes a built-in name, a name added by `envs.register`, any importable
module that exports a domain (`docs/own_domain.md`), or `mo:<gym id>`. A host-games domain adds flags of
its own (`experiments.host_domains`), parsed once the domain is known and recorded in the spec.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import sys
from typing import Any, Sequence

from experiments import cli
from experiments import presets as P
from experiments import sweep_spec
from experiments.sweep_spec import SweepSpec
from gracias_jax.agents import SWEEP_AGENTS


# ------------------------------------------------------------------------------------------------
# Command line (pure Python: runs before JAX is imported)


def build_parser(add_help: bool = True) -> argparse.ArgumentParser:
    presets = "\n".join(f"  {p.name:15s} {p.description}" for p in P.PRESETS.values())
    parser = argparse.ArgumentParser(
        prog="python -m experiments.sweep",
        description="Run the paper's experiments (GRACIAS, GM-Q, Arbi-Q, DDQN) and write metrics, figures and a "
                    "report.",
        epilog=f"presets:\n{presets}\n\nagents: {', '.join(SWEEP_AGENTS)} (gracias_lfs: GRACIAS learning from "
               "scratch, for the pre-trained presets)",
        formatter_class=argparse.RawDescriptionHelpFormatter, add_help=add_help,
        allow_abbrev=False,  # --steps (Qbert's) is not --steps-per-epoch
    )
    parser.add_argument("--preset", choices=tuple(P.PRESETS), default="default",
                        help="which experiment (default: default)")
    parser.add_argument("--env", default="racetrack",
                        help="domain: racetrack (default), bunny_world, a name added by envs.register, any importable "
                             "module that exports a domain (e.g. examples.treasure_grid, docs/own_domain.md), or "
                             "mo:<gym id> (an MO-Gymnasium id). Qbert and MO-Gymnasium add flags of their own "
                             "(`--env qbert --help`, `--env mo:<id> --help`)")
    parser.add_argument("--episodes", type=cli.positive("--episodes"),
                        help="training episodes per run, a multiple of 10 (default: the preset's; paper: "
                             "Racetrack 2000, Bunny World 4000)")
    parser.add_argument("--seeds", type=cli.positive("--seeds"), help="seeds per (agent, setting) (default: the preset's)")
    parser.add_argument("--seed", type=cli.positive("--seed", allow_zero=True), default=0, help="base seed (default 0)")
    parser.add_argument("--settings", type=cli.setting_list(None, "the domain"),
                        help="reward settings, e.g. 1,5 or all (default: the preset's); checked against the domain's")
    parser.add_argument("--agents", type=cli.agent_list(SWEEP_AGENTS), help=f"comma-separated, from {', '.join(SWEEP_AGENTS)}")
    parser.add_argument("--out", help="output folder (default: runs/<preset>-<env>-<timestamp>); one that holds a "
                                      "sweep is resumed if its record is this command's, else refused")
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
                             "from its record (DIR/config.json's spec); only --quiet, --devices, --distributed and "
                             "--cache-dir may be given beside it (and --env, naming the domain of that record)")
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


RESUME_MAY_CHANGE = ("--quiet", "--devices", "--distributed", "--cache-dir")  # flags that do not change the numbers


def parse_args(argv: Sequence[str] | None = None) -> SweepSpec:
    """Parse and validate every flag (exit code 2 with a clear message on a bad one) into the sweep's spec:
    `parse_flags`, then `build_spec` (which imports the domain and so starts JAX)."""
    return build_spec(parse_flags(argv))


def parse_flags(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """The checks that need no domain (pure Python: JAX not started). `build_spec` does the rest.

    The flags a domain adds (Qbert's, MO-Gymnasium's: `experiments.host_domains`) are left for `build_spec`,
    which knows the domain; so is --help, which lists them. With `--resume DIR` the spec comes from
    DIR/config.json instead (`resumed_spec`), parsed here, so that a record that does not parse is refused
    before JAX starts.
    """
    parser = build_parser(add_help=False)
    argv = list(sys.argv[1:] if argv is None else argv)
    args, _ = parser.parse_known_args(argv)
    args._parser, args.argv = parser, argv
    args.resumed_spec = None
    if args.resume:
        args.resumed_spec = _resumed_spec(parser, argv, args)
        args.out = args.resume
        return args
    _check_flags(parser, args)
    args.out = args.out or os.path.join(
        "runs", f"{args.preset}-{args.env.replace(':', '_')}-{datetime.datetime.now().strftime('%Y%m%d-%H%M%S')}")
    args.command = cli.command_line("python -m experiments.sweep", argv)
    return args


def _check_flags(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """The flags' checks that need no domain; sets args.agents, args.seeds, args.typed_set."""
    preset = P.PRESETS[args.preset]
    args.agents = args.agents or preset.agents
    args.seeds = args.seeds or preset.seeds
    problem = sweep_spec.cross_check(args.preset, args.agents, args.episodes, args.pretrain_episodes,
                                     args.gif_frames, [k for k, _ in args.set])
    if problem:
        parser.error(problem[1])
    if args.pretrain_module is not None and preset.pretrain != "one":
        parser.error("--pretrain-module applies to --preset pretrained-one only")
    from gracias_jax import fields  # imports jax, but does not start it
    from gracias_jax.config import TrainConfig, make_config

    try:  # --set alone here; with the domain's defaults (its PROTOCOL.config) again in build_spec
        args.typed_set = sweep_spec.typed_set(fields.parse_overrides(TrainConfig, dict(args.set)))
        given = {k: v for k, v in (("train_steps_per_epoch", args.steps_per_epoch),
                                   ("test_episodes", args.test_episodes)) if v is not None}
        make_config(**given, **dict(args.typed_set))
    except ValueError as e:
        parser.error(f"--set: {e}")


def _domain_flags(args: argparse.Namespace) -> tuple[argparse.ArgumentParser, argparse.Namespace, Any]:
    """Every flag parsed again, strictly, with the flags of the domain (a host-games one's); exit 2 on one
    that neither knows. Returns (parser, args, the domain's host entry or None). Imports the domain."""
    from experiments import host_domains

    parser = build_parser()
    try:
        host = host_domains.of(args.env)
    except ValueError as e:
        parser.error(f"--env {args.env}: {e}")
    if host is not None:
        host.add_flags(parser)
    full = parser.parse_args(args.argv)
    full._parser, full.argv, full.resumed_spec, full.out, full.command = (
        parser, args.argv, None, args.out, args.command)
    _check_flags(parser, full)  # again: the domain's shortcuts (--buffer-size) add to --set
    return parser, full, host


def _resumed_spec(parser: argparse.ArgumentParser, argv: list[str], args: argparse.Namespace) -> SweepSpec:
    """The spec recorded in `--resume DIR`'s config.json, with this command's RUNTIME flags."""
    cli.refuse_beside_resume(parser, argv, "sweep", RESUME_MAY_CHANGE + ("--env",))
    record = read_record(args.resume)
    if record is None:
        parser.error(f"--resume {args.resume}: no sweep record there ({os.path.join(args.resume, 'config.json')} "
                     "is missing or not JSON); give the --out folder of a sweep")
    given = {a.split("=")[0] for a in argv}
    there = (record.get("spec") or {}).get("env") if isinstance(record.get("spec"), dict) else None
    if "--env" in given and args.env != there:  # `experiments.qbert --resume DIR` names its domain
        parser.error(f"--resume {args.resume}: that folder holds a sweep on {there}, not on {args.env}")
    runtime = dict(out=args.resume, quiet=args.quiet, devices=args.devices, distributed=args.distributed,
                   resumed=True)
    if "--cache-dir" in given:
        runtime["cache_dir"] = args.cache_dir
    try:
        return sweep_spec.from_record(record.get("spec"), **runtime)
    except sweep_spec.SpecError as e:
        parser.error(f"--resume {args.resume}: its sweep record (config.json) does not parse: {e} "
                     "(resume it with the version that wrote it, or start it again with another --out)")


def read_record(folder: str) -> dict[str, Any] | None:
    """FOLDER/config.json as JSON, or None where there is none (or it is not a JSON object)."""
    try:
        with open(os.path.join(folder, "config.json")) as f:
            record = json.load(f)
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None


def build_spec(args: argparse.Namespace) -> SweepSpec:
    """The sweep's spec: what the domain decides (its settings, budget, epoch length, config defaults;
    `PROTOCOL`) resolved, and everything checked against the domain (exit 2 on a bad flag).

    Imports the domain, which starts JAX: run it after the device count is set. Nothing compiles.
    """
    if args.resumed_spec is not None:
        spec = args.resumed_spec
        _check_domain(args._parser, spec)
        return spec
    parser, args, host = _domain_flags(args)
    preset = P.PRESETS[args.preset]
    try:
        protocol = P.protocol(args.env)
        if preset.settings == "front":
            from experiments import front

            problem = front.problem(args.env, dict(args.env_set))
            if problem:
                parser.error(problem)
        num_settings = P.num_settings(args.env, args.preset)
    except ValueError as e:
        parser.error(f"--env {args.env}: {e}")
    domain_set: tuple[tuple[str, Any], ...] = ()
    if host is not None:
        if preset.pretrain != "none":
            parser.error(f"--preset {args.preset}: the pre-trained presets do not run on {args.env} (games on the "
                         "host) yet")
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
    pretrain_module = _pretrain_index(parser, args.env, args.pretrain_module)
    try:
        spec = SweepSpec(
            preset=args.preset, env=args.env, agents=tuple(args.agents), settings=tuple(settings), episodes=episodes,
            seeds=args.seeds, seed=args.seed, steps_per_epoch=args.steps_per_epoch or protocol.steps_per_epoch,
            test_episodes=args.test_episodes or protocol.test_episodes, set=args.typed_set,
            env_set=tuple(sorted(dict(args.env_set).items())), domain_set=domain_set,
            pretrain_module=pretrain_module,
            pretrain_episodes=args.pretrain_episodes or episodes, map_episodes=args.map_episodes,
            gif_frames=args.gif_frames, fast_compile=args.fast_compile, checkpoint_every=args.checkpoint_every,
            out=args.out, quiet=args.quiet, devices=args.devices, distributed=args.distributed,
            cache_dir=args.cache_dir, command=args.command,
            debug_kill_after_checkpoints=args.debug_kill_after_checkpoints)
    except sweep_spec.SpecError as e:  # what the flags' own checks let through, e.g. a domain's odd budget
        parser.error(str(e))
    _check_domain(parser, spec)
    return spec


def _check_domain(parser: argparse.ArgumentParser, spec: SweepSpec) -> None:
    """What needs the domain: its settings, the configs with its defaults, `--env-set`, the pre-trained module."""
    import envs
    from gracias_jax.config import make_config

    try:
        num_settings = P.num_settings(spec.env, spec.preset)
    except ValueError as e:
        parser.error(f"--env {spec.env}: {e}")
    if max(spec.settings) > num_settings:
        parser.error(f"reward setting(s) {[s for s in spec.settings if s > num_settings]} out of range: "
                     f"{spec.env} has settings 1..{num_settings}"
                     + (" (preference vectors of --preset front)" if P.PRESETS[spec.preset].settings == "front" else ""))
    try:
        make_config(num_epochs=spec.num_epochs, train_steps_per_epoch=spec.steps_per_epoch,
                    test_episodes=spec.test_episodes, **spec.overrides)
    except ValueError as e:
        parser.error(f"--set: {e}")
    try:
        for k in spec.settings:  # each setting's params checked by field and relation (envs.check)
            P.setting_params(spec.preset, spec.env, k, spec.env_overrides)
    except (ValueError, TypeError) as e:
        parser.error(f"--env-set: {e}")
    names = envs.make(spec.env)[0].module_names
    if spec.pretrain_module >= len(names):
        parser.error(f"pretrain module {spec.pretrain_module} is not a module of {spec.env}: "
                     f"{', '.join(f'{i}={n}' for i, n in enumerate(names))}")


def _pretrain_index(parser: argparse.ArgumentParser, env: str, text: str | None) -> int:
    """--pretrain-module (a name or an index) as the module's index; the domain's own choice without it."""
    import envs

    if text is None:
        return P.protocol(env).pretrain_module
    names = list(envs.make(env)[0].module_names)
    if text.isdigit() and int(text) < len(names):
        return int(text)
    if text in names:
        return names.index(text)
    parser.error(f"--pretrain-module {text!r} is not a module of {env}: "
                 f"{', '.join(f'{i}={n}' for i, n in enumerate(names))}")


def against_folder(parser: argparse.ArgumentParser, spec: SweepSpec) -> SweepSpec:
    """`spec` as it goes on in its `--out`: resumed when the folder holds the same record, refused (exit 2,
    nothing written) when it holds another, unchanged when it holds none."""
    if spec.resumed or not os.path.exists(os.path.join(spec.out, "config.json")):
        return spec
    record = read_record(spec.out)
    try:
        there = sweep_spec.from_record((record or {}).get("spec"), **{k: getattr(spec, k) for k in sweep_spec.RUNTIME})
    except sweep_spec.SpecError as e:
        parser.error(f"--out {spec.out} already holds a run folder whose config.json is no sweep record this version "
                     f"reads ({e}); give another --out")
    differ = sweep_spec.differences(there, spec)
    if differ:
        parser.error(f"--out {spec.out} already holds another sweep: {'; '.join(differ)} differ; give another --out, "
                     f"or resume that one (--resume {spec.out})")
    return dataclasses.replace(spec, resumed=True)


# ------------------------------------------------------------------------------------------------
# The sweep


def run(argv: Sequence[str] | None = None) -> Any:
    """Check the flags, set the device count, run the sweep; returns the finished `orchestrate.Sweep`."""
    args = parse_flags(argv)
    parser = args._parser
    from gracias_jax.grid import use_host_devices

    use_host_devices(args.devices)  # before anything starts JAX (importing envs does)
    if args.distributed:
        import jax

        jax.config.update("jax_cpu_collectives_implementation", "gloo")  # CPU hosts; GPUs/TPUs use their own
        jax.distributed.initialize()
    from experiments.orchestrate import Sweep
    from gracias_jax.checkpoint import CheckpointError

    spec = against_folder(parser, build_spec(args))  # before anything in --out is written
    sweep = Sweep(spec)
    try:
        sweep.run()
    except CheckpointError as e:  # exit 2 like a bad flag: the folder's checkpoints cannot be resumed as they are
        parser.exit(2, f"{parser.prog}: error: --resume {spec.out}: {e}\n")
    return sweep


def main(argv: Sequence[str] | None = None) -> int:
    """Run a sweep; exit code 0, 1 if some agent failed (the others' results are written), 2 for bad flags."""
    return run(argv).exit_code


if __name__ == "__main__":
    sys.exit(main())

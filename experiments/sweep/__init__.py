"""Every experiment of the paper in one command: `python -m experiments.sweep [--preset NAME] ...`.

    python -m experiments.sweep                                  # small default grid, minutes on 2 cores
    python -m experiments.sweep --preset incomparable --env bunny_world
    python -m experiments.sweep --preset sensitivity --episodes 500 --seeds 3 --out runs/sens
    python -m experiments.sweep --preset pretrained-one --pretrain-module avoid_collision

    python -m experiments.sweep --env qbert --steps 400000 --agents gracias,ddqn   # Qbert's flags: --env qbert --help

One sweep is four stages, a file each, and the record they pass on:

    flags.py   the command line (or --resume DIR's record) -> a frozen SweepSpec, every flag checked once
    spec.py    the SweepSpec itself: its fields' checks, config.json's "spec" and that record read back
    plan.py    SweepSpec -> SweepPlan: the domain's env and each setting's params built once, every config
    train.py   SweepPlan -> results: the pre-trained modules, then each agent's grid of (setting x seed) runs
    write.py   results -> the run folder (--out): config.json, metrics.csv, summary.md, figures/

They consult tables and tools, not stages: `experiments.presets` (the paper's experiments),
`experiments.host_domains` (the flags of a domain whose games live outside JAX), `experiments.cli` (flag
types), `experiments.progress`, `experiments.agent_views` (weight maps, GIFs), `experiments.report`,
`experiments.figures`, `experiments.front`. Each agent's grid is one compiled call per chunk of epochs, split
over one CPU device per core (`gracias_jax.grids.chunked`); where the games live on the host (Qbert's ALE games,
MO-Gymnasium's) the runs go one after another (`gracias_jax.grids.one_by_one`), through the same code.

A bad flag exits with code 2 before anything compiles or is written; an agent that fails is named in
summary.md and the others go on (exit code 1). `--env` takes a built-in name, a name added by
`envs.register`, any importable module that exports a domain (`docs/own_domain.md`), or `mo:<gym id>`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from experiments.sweep.flags import against_folder, build_parser, build_spec, parse_args, parse_flags
from experiments.sweep.spec import SweepSpec

__all__ = ["SweepSpec", "build_parser", "parse_args", "parse_flags", "build_spec", "run", "main"]


def run(argv: Sequence[str] | None = None) -> Any:
    """The four stages; returns the finished `experiments.sweep.train.Sweep`."""
    args = parse_flags(argv)  # pure Python: nothing has started JAX yet
    parser = args._parser
    from gracias_jax.grids.layout import use_host_devices

    use_host_devices(args.devices)  # before anything starts JAX (importing envs does)
    if args.distributed:
        import jax

        jax.config.update("jax_cpu_collectives_implementation", "gloo")  # CPU hosts; GPUs/TPUs use their own
        jax.distributed.initialize()
    from experiments.sweep.plan import PlanError, make_plan
    from experiments.sweep.train import Sweep
    from gracias_jax.checkpoint import CheckpointError

    spec = against_folder(parser, build_spec(args))  # before anything in --out is written
    try:
        plan = make_plan(spec)
    except PlanError as e:
        parser.error(str(e))
    sweep = Sweep(plan)
    try:
        sweep.run()  # writes the run folder as the agents finish (experiments.sweep.write)
    except CheckpointError as e:  # exit 2 like a bad flag: the folder's checkpoints cannot be resumed as they are
        parser.exit(2, f"{parser.prog}: error: --resume {spec.out}: {e}\n")
    return sweep


def main(argv: Sequence[str] | None = None) -> int:
    """Run a sweep; exit code 0, 1 if some agent failed (the others' results are written), 2 for bad flags."""
    return run(argv).exit_code

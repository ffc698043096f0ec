"""What the NaN/Inf guard and checkpointed chunks cost: the sweep's batched runs with and without them.

Racetrack GRACIAS, 10 runs (5 settings x 2 seeds) on one XLA device, 4 epochs of 1000 env steps,
compiled once per variant, median of `--repeats` timed calls, all in one process, the variants' order rotated from
one repeat to the next (so that none is always the first after compiling):

    python benchmarks/guard_overhead.py
    python benchmarks/guard_overhead.py --record docs/benchmarks/guard_overhead-DATE.json --beside "nothing"

- `unguarded`: every epoch in one call, no finiteness checks (the baseline);
- `guarded`: the same with the guard (per-run check of learners and metrics, and a select that
  freezes a diverged run's state), as the sweep runs it;
- `guarded, chunks of 1 + checkpoint`: the sweep with `--checkpoint-every 1`: one call per epoch
  and an orbax save of the whole state after each (a worst case: the default is every 10 epochs).

Two times per run: the compiled calls alone (`GridResult.run_s`, the first block of lines), and the
loop from the first call to `run_grid`'s return (`on_start` to the end: the calls, the copies of each
chunk's metrics to the host and the checkpoint saves; the second block). Compiling is in neither.

With `--record PATH` the raw numbers (both times of every repeat, per variant) are also written to a
JSON record (benchmarks/record.py), from which docs/benchmarks.md's table is generated.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from anywhere in the repo

import jax  # noqa: E402

import envs  # noqa: E402
from benchmarks import record  # noqa: E402
from gracias_jax.config import make_config  # noqa: E402
from gracias_jax.grids.chunked import flat_inputs, make_runs, run_grid  # noqa: E402

COLUMNS = {
    "variant": "'unguarded', 'guarded' or 'guarded, chunks of 1 + checkpoint' (the module docstring)",
    "guard": "whether the runs check finiteness (make_runs(guard=...))",
    "checkpoint_every": "epochs per call, with an orbax save after each (None: every epoch in one call, no save)",
    "run_s": "seconds of the compiled calls alone (GridResult.run_s), each repeat in order",
    "loop_s": "seconds from the first call to run_grid's return (calls, metric copies, saves), each repeat",
}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--epochs", type=int, default=4)
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    record.add_flags(parser)
    args = record.parse(parser, argv)
    env, _ = envs.make("racetrack")
    params = envs.reward_settings("racetrack")
    config = make_config(agent="gracias", num_epochs=args.epochs, train_steps_per_epoch=1000)
    inputs = flat_inputs(0, args.seeds, params)
    runs = 5 * args.seeds
    steps = runs * args.epochs * config.train_steps_per_epoch
    variants = {
        "unguarded": dict(batch=make_runs(config, env, guard=False)),
        "guarded": dict(batch=make_runs(config, env)),
        "guarded, chunks of 1 + checkpoint": dict(batch=make_runs(config, env), checkpoint_every=1),
    }
    times: dict[str, list[float]] = {name: [] for name in variants}
    loops: dict[str, list[float]] = {name: [] for name in variants}
    names = list(variants)
    for r in range(args.repeats):
        for name in names[r % len(names) :] + names[: r % len(names)]:  # rotated: no variant always runs first
            v = variants[name]
            with tempfile.TemporaryDirectory() as folder:
                every = v.get("checkpoint_every")
                first_call: list[float] = []
                result = run_grid(
                    v["batch"],
                    inputs,
                    5,
                    args.seeds,
                    jax.devices()[:1],
                    on_start=lambda _epoch, out=first_call: out.append(time.perf_counter()),
                    checkpoint_every=every,
                    checkpoint_dir=os.path.join(folder, "ck") if every else None,
                )
                loops[name].append(time.perf_counter() - first_call[0])  # the saves included
            times[name].append(result.run_s)  # compile time excluded; the calls alone
    base = statistics.median(times["unguarded"])
    print(
        f"{runs} runs x {args.epochs} epochs x 1000 steps, 1 device, {args.repeats} repeats; "
        f"{time.strftime('%Y-%m-%d')}, jax {jax.__version__}, {os.cpu_count()} cores"
    )
    for name, ts in times.items():
        med = statistics.median(ts)
        print(
            f"{name:36s} median {med:7.2f} s  {steps / med:7,.0f} env-steps/s  x{med / base:.3f} of unguarded  "
            f"runs: {', '.join(f'{t:.2f}' for t in ts)}"
        )
    base = statistics.median(loops["unguarded"])
    print("from the first call to the return (metric copies and checkpoint saves included):")
    for name, ts in loops.items():
        med = statistics.median(ts)
        print(
            f"{name:36s} median {med:7.2f} s  {steps / med:7,.0f} env-steps/s  x{med / base:.3f} of unguarded  "
            f"runs: {', '.join(f'{t:.2f}' for t in ts)}"
        )
    if args.record:
        rows = [
            {
                "variant": name,
                "guard": name != "unguarded",
                "checkpoint_every": v.get("checkpoint_every"),
                "run_s": times[name],
                "loop_s": loops[name],
            }
            for name, v in variants.items()
        ]
        settings = {k: getattr(args, k) for k in ("epochs", "seeds", "repeats")}
        record.write(
            args.record,
            name="guard_overhead",
            command=sys.argv,
            rows=rows,
            columns=COLUMNS,
            beside=args.beside,
            extra={
                "settings": settings,
                "env": "racetrack",
                "agent": "gracias",
                "runs": runs,
                "train_steps_per_epoch": config.train_steps_per_epoch,
                "env_steps_per_call": steps,
                "devices": 1,
            },
        )


if __name__ == "__main__":
    main()

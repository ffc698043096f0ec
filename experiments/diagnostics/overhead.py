"""Measure what the progress display costs: the same grid compiled with and without its host callback.

    python -m experiments.diagnostics.overhead --agent gmq --epochs 40 --steps-per-epoch 250 --repeats 3

Both programs are compiled first; then they run alternately (A B A B ...) so
that the load of a shared machine falls on both alike, and the median run
times are compared. Short epochs call back more often than the real protocol
(1000-2000 steps per epoch), so this bounds the overhead from above.
"""

from __future__ import annotations

import argparse
import io
import statistics
import sys
import time
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.diagnostics.overhead", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--env", default="racetrack", choices=("racetrack", "bunny_world"))
    parser.add_argument("--agent", default="gmq", choices=("gracias", "gmq", "arbiq", "ddqn"))
    parser.add_argument("--settings", type=int, default=2, help="reward settings 1..N")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--epochs", type=int, default=40)
    parser.add_argument("--steps-per-epoch", type=int, default=250)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--devices", type=int, default=None)
    args = parser.parse_args(argv)

    from gracias_jax.grids.layout import shard_runs, use_host_devices

    use_host_devices(args.devices)
    import jax
    import numpy as np
    from jax.sharding import Mesh

    import envs
    from experiments.progress import Progress
    from gracias_jax.config import make_config
    from gracias_jax.grids.chunked import flat_inputs, make_runs, stack_settings

    env, _ = envs.make(args.env)
    params = stack_settings([envs.reward_settings(args.env, k) for k in range(1, args.settings + 1)])
    config = make_config(
        agent=args.agent,
        num_epochs=args.epochs,
        train_steps_per_epoch=args.steps_per_epoch,
        learning_starts=min(500, args.steps_per_epoch),
    )
    runs = args.settings * args.seeds
    inputs = flat_inputs(0, args.seeds, params)
    devices = jax.devices()[:runs]
    assert runs % len(devices) == 0, "choose settings x seeds divisible by the device count"
    progress = Progress(args.agent, runs, args.epochs, args.steps_per_epoch, stream=io.StringIO(), interval=0.5)

    def compiled(on_epoch):
        batch = make_runs(config, env, None, on_epoch)

        def fn(inputs):  # every epoch in one chunk, from the first
            return batch.chunk(args.epochs)(batch.init(inputs), inputs, jax.numpy.int32(0))

        # the sweep's sharding of the run axis (each device on its own slice; one device: fn itself)
        return jax.jit(shard_runs(fn, Mesh(np.array(devices), ("runs",)))).lower(inputs).compile()

    programs = {"without callback": compiled(None), "with callback": compiled(progress.on_epoch)}
    times: dict[str, list[float]] = {k: [] for k in programs}
    for _ in range(args.repeats):
        for name, program in programs.items():
            progress.reset()
            start = time.perf_counter()
            jax.block_until_ready(program(inputs))
            times[name].append(time.perf_counter() - start)
    steps = runs * args.epochs * args.steps_per_epoch
    base = statistics.median(times["without callback"])
    for name, ts in times.items():
        med = statistics.median(ts)
        print(
            f"{name:17s} median {med:7.2f} s  ({steps / med:,.0f} env-steps/s)  runs: "
            + ", ".join(f"{t:.2f}" for t in ts)
        )
    delta = statistics.median(times["with callback"]) - base
    print(
        f"overhead: {delta:+.2f} s = {100 * delta / base:+.1f}% over {args.epochs} epochs x {runs} runs "
        f"({progress.calls} callbacks in the last run), on {len(devices)} device(s)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

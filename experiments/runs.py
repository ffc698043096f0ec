"""One agent's grid of (reward setting x seed) runs as one compiled call, with progress callbacks.

`gracias_jax.grid.make_grid` takes (keys [R], params [S]); the sweep also
needs per-run data beyond those (the pre-trained module of *that* run's
setting and seed, and a run index for the progress display), so the grid is
flattened here to one run axis, and each run gets a dict of inputs (key, env
params, run id, pre-trained modules). Runs are `jax.vmap`-ped, and split over
the devices with `jax.shard_map` when there are several (see
`gracias_jax.grid` for why one CPU device per core).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec as P

from gracias_jax.config import TrainConfig
from gracias_jax.grid import run_keys
from gracias_jax.train import make_epoch_fns

# Less XLA optimisation: compiles about 2-3x faster here, runs slower; for smoke tests and CI.
FAST_COMPILE = {"xla_backend_optimization_level": 0}

OnEpoch = Callable[[np.ndarray, np.ndarray, np.ndarray], None]  # (run_ids [B], epoch, test_returns [B])


@dataclasses.dataclass
class GridResult:
    """What one agent's compiled grid call returns, reshaped to [S, R, ...]."""

    metrics: dict[str, np.ndarray]  # every leaf [S, R, num_epochs, ...]
    learners: Any  # leaves [S * R, ...] (flat run axis, setting-major)
    compile_s: float
    run_s: float


def stack_settings(settings: list[Any]) -> Any:
    """Stack single-setting env params along a new leading axis."""
    return jax.tree.map(lambda *x: jnp.stack([jnp.asarray(v) for v in x]), *settings)


def flat_inputs(seed: int, num_seeds: int, params: Any, pretrained: dict[int, Any] | None = None) -> dict[str, Any]:
    """Per-run inputs for S settings x R seeds, flattened setting-major to [S * R, ...].

    Seed r gets the same key on every setting (as in `gracias_jax.grid`).
    `pretrained` maps module index -> params already flat [S * R, ...].
    """
    num_settings = jax.tree.leaves(params)[0].shape[0]
    keys = run_keys(seed, num_seeds)
    keys = jnp.tile(keys, (num_settings,) + (1,) * (keys.ndim - 1))
    return dict(
        key=keys,
        params=jax.tree.map(lambda x: jnp.repeat(x, num_seeds, axis=0), params),
        run_id=jnp.arange(num_settings * num_seeds, dtype=jnp.int32),
        pretrained=dict(pretrained or {}),
    )


def make_runs(
    config: TrainConfig, env: Any, template: dict[int, Any] | None = None, on_epoch: OnEpoch | None = None
) -> tuple[Any, Callable[[dict[str, Any]], tuple[Any, dict[str, jax.Array]]]]:
    """(agent, runs(inputs [B, ...]) -> (learners [B, ...], metrics [B, num_epochs, ...])) for a batch of runs.

    The epoch loop is outside the batch (`scan(vmap(epoch))`, the same numbers as
    `vmap(scan(epoch))`), so that `on_epoch(run_ids [B], epoch, test_returns [B])`
    is one host callback per epoch for the whole batch (per device when sharded).
    `template` gives one example of each pre-trained module (it satisfies
    `make_epoch_fns`'s check that frozen modules have parameters); each run's own
    pre-trained parameters come in `inputs["pretrained"]` and replace it.
    """
    agent, init, epoch = make_epoch_fns(config, env, template)

    def init_one(inputs: dict[str, Any]) -> Any:
        runner = init(inputs["key"], inputs["params"])
        modules = runner.learners.modules
        for index, params in inputs["pretrained"].items():
            modules = agent.modules.with_params(modules, index, params)
        return runner.replace(learners=runner.learners.replace(modules=modules))

    def runs(inputs: dict[str, Any]) -> tuple[Any, dict[str, jax.Array]]:
        runners = jax.vmap(init_one)(inputs)

        def body(runners: Any, e: jax.Array) -> tuple[Any, dict[str, jax.Array]]:
            runners, metrics = jax.vmap(epoch, in_axes=(0, 0, None))(runners, inputs["params"], e)
            if on_epoch is not None:
                jax.debug.callback(on_epoch, inputs["run_id"], e, metrics["test_return"])
            return runners, metrics

        runners, metrics = jax.lax.scan(body, runners, jnp.arange(config.num_epochs))
        return runners.learners, jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), metrics)

    return agent, runs


def run_grid(
    runs: Callable[[dict[str, Any]], Any], inputs: dict[str, Any], num_settings: int, num_seeds: int,
    devices: list | None = None, on_start: Callable[[], None] | None = None,
    compiler_options: dict[str, Any] | None = None,
) -> GridResult:
    """Compile and run the batched `runs` over every run of `inputs` in one call; outputs [S, R, ...].

    `on_start` is called between compiling and running (to start a progress clock);
    `compiler_options` go to XLA (e.g. FAST_COMPILE).
    """
    total = num_settings * num_seeds
    devices = list(devices or jax.devices())[: max(1, total)]
    batched = runs
    if len(devices) > 1:
        mesh = Mesh(np.array(devices), ("runs",))
        # check_vma=False (as in gracias_jax.grid): runs never communicate, and the trainer's lax.cond
        # mixes per-run and constant branches, which shard_map's varying-axes check refuses.
        batched = jax.shard_map(batched, mesh=mesh, in_specs=P("runs"), out_specs=P("runs"), check_vma=False)
    pad = -total % len(devices)  # equal slices per device: pad with copies of run 0, run_id -1
    if pad:
        inputs = jax.tree.map(lambda x: jnp.concatenate([x, jnp.repeat(x[:1], pad, axis=0)]), inputs)
        inputs["run_id"] = inputs["run_id"].at[total:].set(-1)
    start = time.perf_counter()
    compiled = jax.jit(batched).lower(inputs).compile(compiler_options)
    compile_s = time.perf_counter() - start
    if on_start is not None:
        on_start()
    start = time.perf_counter()
    learners, metrics = jax.block_until_ready(compiled(inputs))
    run_s = time.perf_counter() - start
    learners = jax.tree.map(lambda x: np.asarray(x[:total]), learners)
    metrics = {k: np.asarray(v[:total]).reshape((num_settings, num_seeds) + v.shape[1:]) for k, v in metrics.items()}
    return GridResult(metrics, learners, compile_s, run_s)


def nonfinite_runs(metrics: dict[str, np.ndarray]) -> list[tuple[int, int, list[str]]]:
    """(setting index, seed index, [metric names]) of runs with NaN/Inf where a number is due.

    `train_return` / `train_length` are NaN by design in epochs where no training
    episode finished, so they are not checked.
    """
    checked = [k for k in metrics if k not in ("train_return", "train_length")]
    num_settings, num_seeds = next(iter(metrics.values())).shape[:2]
    bad = []
    for s in range(num_settings):
        for r in range(num_seeds):
            names = [k for k in checked if not np.all(np.isfinite(metrics[k][s, r]))]
            if names:
                bad.append((s, r, names))
    return bad


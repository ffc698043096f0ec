"""One agent's grid of (reward setting x seed) runs, compiled in chunks of epochs, checkpointed, guarded: what
`python -m experiments.sweep` runs each agent's grid with (`make_runs`, then `run_grid`).

The runs are laid out as `gracias_jax.grids.layout` lays out `make_grid`'s (`flatten_runs`: one run axis,
setting-major; `pad_runs`: equal slices per device; `shard_runs`: each device on its own slice, one CPU
device per core, or several GPUs; with `jax.distributed.initialize`, the devices of every host). A sweep
also needs per-run data beyond (keys, params) (the pre-trained module of *that* run's setting and seed,
and a run index for the progress display), so each run gets a dict of inputs.

`run_grid` drives the epochs from the host in chunks of `checkpoint_every`
epochs (one compiled call each), so that it can save the whole state (learners,
optimiser states, replay buffers, PRNG keys, metrics so far) after each chunk
and pick up from the latest one after a crash. Chunks give the same numbers as
one scan over every epoch: the epoch is the same compiled computation.

A run whose losses, parameters or test results stop being finite is stopped
inside the compiled call: from that epoch on its state is frozen at the last
good one, its metrics are NaN and `diverged_at` records the epoch; the other
runs of the grid are unaffected. Once every run of the grid has stopped, no
further chunk runs (a Qbert run, a grid of one, would otherwise play its
remaining epochs for NaN rows).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from gracias_jax import checkpoint
from gracias_jax.config import TrainConfig
from gracias_jax.families import make_trainer
from gracias_jax.grids.layout import flatten_runs, pad_runs, run_keys, shard_runs, unflatten_runs
from gracias_jax.loop import is_healthy, run_epochs

# Less XLA optimisation: compiles faster, runs slower; for smoke tests and CI.
FAST_COMPILE = {"xla_backend_optimization_level": 0}

OnEpoch = Callable[[np.ndarray, np.ndarray, np.ndarray], None]  # (run_ids [B], epoch, test_returns [B])


class GridMemoryError(MemoryError):
    """The grid will not fit in memory (raised before anything is allocated)."""


@dataclasses.dataclass
class GridResult:
    """What one agent's grid returns, reshaped to [S, R, ...]."""

    metrics: dict[str, np.ndarray]  # every leaf [S, R, num_epochs, ...]; NaN from a run's diverged_at on
    learners: Any  # leaves [S * R, ...] (flat run axis, setting-major)
    diverged_at: np.ndarray  # [S, R]: first epoch with a non-finite loss, parameter or metric; -1 if none
    compile_s: float
    run_s: float
    resumed_at: int = 0  # the epoch a checkpoint resumed it from (0: from the start)


@dataclasses.dataclass(frozen=True)
class Runs:
    """The compiled pieces of one agent's batch of runs (built by `make_runs`). The carry is
    dict(runners=the `Trainer`'s runners [B], diverged_at [B]); its keys are typed inside JAX and raw data (uint32,
    `raw_keys`) on the host and in checkpoints."""

    agent: Any
    init: Callable[[dict[str, Any]], Any]  # inputs [B] -> carry [B]
    chunk: Callable[[int], Callable[[Any, dict[str, Any], jax.Array], tuple[Any, dict[str, jax.Array]]]]
    num_epochs: int
    # (carry, inputs, first_epoch) -> carry with new games: a resumed run of a domain whose games live on the
    # host (their state is not in the checkpoint); None for the vector domains, whose games are in the carry.
    restart: Callable[[Any, dict[str, Any], jax.Array], Any] | None = None


def stack_settings(settings: list[Any]) -> Any:
    """Stack single-setting env params along a new leading axis."""
    return jax.tree.map(lambda *x: jnp.stack([jnp.asarray(v) for v in x]), *settings)


def flat_inputs(seed: int, num_seeds: int, params: Any, pretrained: dict[int, Any] | None = None) -> dict[str, Any]:
    """Per-run inputs for S settings x R seeds, flattened setting-major to [S * R, ...] by
    `gracias_jax.grids.layout.flatten_runs` (seed r gets the same key on every setting).

    Keys are raw key data (uint32), so that they cross hosts and checkpoints as
    plain arrays. `pretrained` maps module index -> params already flat [S * R, ...].
    """
    keys, flat_params = flatten_runs(jax.random.key_data(run_keys(seed, num_seeds)), params)
    return dict(
        key=keys,
        params=flat_params,
        run_id=jnp.arange(keys.shape[0], dtype=jnp.int32),
        pretrained=dict(pretrained or {}),
    )


def _is_key(x: Any) -> bool:
    return jnp.issubdtype(x.dtype, jax.dtypes.prng_key)


def raw_keys(tree: Any) -> Any:
    """`tree` with every typed PRNG key as its raw key data (uint32): what checkpoints and hosts exchange."""
    return jax.tree.map(lambda x: jax.random.key_data(x) if _is_key(x) else x, tree)


def typed_keys(tree: Any, like: Any) -> Any:
    """The inverse of `raw_keys`: the leaves that are typed keys in `like` (arrays or shapes of the typed tree,
    e.g. `jax.eval_shape` of `Runs.init`) wrapped back as keys of that type."""
    return jax.tree.map(lambda x, t: jax.random.wrap_key_data(x, dtype=t.dtype) if _is_key(t) else x, tree, like)


def one_run(f: Callable, in_axes: Any = 0) -> Callable:
    """`jax.vmap(f, in_axes)` for a batch of exactly one run, without vmap: host games (ALE, MO-Gymnasium) step
    through host callbacks, which vmap cannot batch."""

    def call(*args: Any) -> Any:
        axes = in_axes if isinstance(in_axes, tuple) else (in_axes,) * len(args)
        unbatched = [a if ax is None else jax.tree.map(lambda x: x[0], a) for a, ax in zip(args, axes, strict=True)]
        return jax.tree.map(lambda x: x[None], f(*unbatched))

    return call


NewGames = Callable[[Any, Any, jax.Array], Any]  # (runner, env_params, key) -> the runner with new games


def make_runs(
    config: TrainConfig,
    env: Any,
    template: dict[int, Any] | None = None,
    on_epoch: OnEpoch | None = None,
    guard: bool = True,
    test_env: Any = None,
    trainer_options: dict[str, Any] | None = None,
    restart: NewGames | None = None,
) -> Runs:
    """The batched init and chunk functions of a batch of runs with `config` on `env`.

    `init(inputs [B]) -> carry`; `chunk(length)(carry, inputs, first_epoch) ->
    (carry, metrics [B, length, ...])` runs epochs first_epoch .. first_epoch +
    length - 1. The epoch loop is outside the batch (`scan(vmap(epoch))`, the
    same numbers as `vmap(scan(epoch))`), so that `on_epoch(run_ids [B], epoch,
    test_returns [B])` is one host callback per epoch for the whole batch (per
    device when sharded). `template` gives one example of each pre-trained module
    (it satisfies `make_trainer`'s check that frozen modules have parameters);
    each run's own pre-trained parameters come in `inputs["pretrained"]`, given to the trainer's `init`.

    One run is `gracias_jax.make_trainer(config, env, test_env=..., pretrained=template, **trainer_options)`:
    its `init` and `epoch`, the epochs driven by `loop.run_epochs` as `Trainer.train` drives them.
    With `restart` (a host-games domain's new games for a resumed run) the batch is one run, called without
    vmap (`one_run`), and `Runs.restart` is set.
    """
    trainer = make_trainer(config, env, test_env=test_env, pretrained=template, **(trainer_options or {}))
    epoch = trainer.epoch
    batch = jax.vmap if restart is None else one_run

    def init(inputs: dict[str, Any]) -> Any:
        def one(inputs: dict[str, Any]) -> Any:
            return trainer.init(jax.random.wrap_key_data(inputs["key"]), inputs["params"], inputs["pretrained"])

        return dict(runners=batch(one)(inputs), diverged_at=jnp.full(inputs["run_id"].shape, -1, jnp.int32))

    def guarded_epoch(runner: Any, diverged_at: jax.Array, env_params: Any, e: jax.Array) -> tuple[Any, jax.Array, Any]:
        new, metrics = epoch(runner, env_params, e)
        if not guard:  # only for measuring what the guard costs (benchmarks/guard_overhead.py)
            return new, diverged_at, metrics
        healthy = (diverged_at < 0) & is_healthy(new.learners, metrics)
        diverged_at = jnp.where((diverged_at < 0) & ~healthy, e, diverged_at)
        runner = jax.tree.map(lambda n, o: jax.lax.select(healthy, n, o), new, runner)  # stop: keep last good
        metrics = jax.tree.map(lambda m: jnp.where(healthy, m, jnp.nan), metrics)
        return runner, diverged_at, metrics

    def chunk(length: int) -> Callable[..., tuple[dict[str, Any], Any]]:
        def run_chunk(
            carry: dict[str, Any], inputs: dict[str, Any], first_epoch: jax.Array
        ) -> tuple[dict[str, Any], Any]:
            def body(carry, e):
                runners, diverged_at, metrics = batch(guarded_epoch, in_axes=(0, 0, 0, None))(
                    carry["runners"], carry["diverged_at"], inputs["params"], e
                )
                if on_epoch is not None:
                    jax.debug.callback(on_epoch, inputs["run_id"], e, metrics["test_return"])
                return dict(runners=runners, diverged_at=diverged_at), metrics

            carry, metrics = run_epochs(body, carry, first_epoch, length)
            return carry, jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), metrics)

        return run_chunk

    def new_games(carry: dict[str, Any], inputs: dict[str, Any], first_epoch: jax.Array) -> dict[str, Any]:
        if restart is None:  # not reached: new_games is handed to Runs only with a restart (below)
            raise RuntimeError("make_runs: new_games without a restart")

        def one(runner: Any, params: Any, key: jax.Array) -> Any:
            return restart(runner, params, jax.random.fold_in(jax.random.wrap_key_data(key), first_epoch))

        return dict(carry, runners=batch(one)(carry["runners"], inputs["params"], inputs["key"]))

    return Runs(trainer.agent, init, chunk, config.num_epochs, new_games if restart is not None else None)


# ------------------------------------------------------------------------------------------------
# Memory


def tree_bytes(tree: Any) -> int:
    """Bytes of a pytree of arrays or `jax.ShapeDtypeStruct`s."""

    def nbytes(x):
        if jnp.issubdtype(x.dtype, jax.dtypes.prng_key):  # a typed key: its raw uint32 data
            x = jax.eval_shape(jax.random.key_data, x)
        return int(np.prod(x.shape, dtype=np.int64)) * np.dtype(x.dtype).itemsize

    return sum(nbytes(x) for x in jax.tree.leaves(tree))


def available_bytes(device: Any) -> tuple[int, str]:
    """(bytes free, where) for one device: its own memory on a GPU/TPU, the host's available RAM on a CPU."""
    stats = device.memory_stats() if device.platform != "cpu" else None
    if stats and "bytes_limit" in stats:
        return int(stats["bytes_limit"] - stats.get("bytes_in_use", 0)), f"{device.device_kind} {device.id}"
    with open("/proc/meminfo") as f:
        info = {line.split(":")[0]: int(line.split()[1]) * 1024 for line in f}
    return info.get("MemAvailable", info.get("MemFree", 0)), "host RAM"


def check_memory(
    carry: Any,
    metrics: Any,
    num_devices: int,
    temp_per_device: int = 0,
    host_copy: bool = False,
    available: tuple[int, str] | None = None,
    label: str = "grid",
) -> dict[str, int]:
    """Fail with a clear message, before allocating, if the grid's state will not fit; returns the estimate.

    `carry` / `metrics` are shapes (from `jax.eval_shape`) for the whole padded grid;
    `temp_per_device` is the compiled chunk's scratch memory; `host_copy` counts a
    host copy of the state (checkpoints). On a CPU every device shares the host's RAM.
    """
    state, replay = tree_bytes(carry), tree_bytes(carry["runners"].memory)
    runs = int(carry["diverged_at"].shape[0])
    need = state + tree_bytes(metrics) + num_devices * temp_per_device + (state if host_copy else 0)
    free, where = available or available_bytes(jax.devices()[0])
    shared = where == "host RAM"
    need_per = need if shared else -(-need // num_devices)
    estimate = dict(total=need, replay=replay, state=state, temp_per_device=temp_per_device, available=free)
    if need_per > free:
        gib = 2.0**30
        raise GridMemoryError(
            f"{label}: {runs} runs need about {need / gib:.2f} GiB ({replay / gib:.2f} GiB of it replay buffers, "
            f"{replay // max(runs, 1):,} bytes per run) but {free / gib:.2f} GiB is free ({where}"
            f"{'' if shared else f', {num_devices} device(s)'}). Run fewer runs per call (--seeds, --settings), "
            "use a smaller replay buffer (--set buffer_size=...), or add devices."
        )
    return estimate


# ------------------------------------------------------------------------------------------------
# Driving the chunks


def _to_devices(tree: Any, sharding: NamedSharding) -> Any:
    """Host arrays (the same on every process) -> global arrays split over the mesh's run axis."""
    if jax.process_count() == 1:
        return jax.device_put(tree, sharding)
    return jax.tree.map(lambda x: jax.make_array_from_callback(np.shape(x), sharding, lambda i: np.asarray(x)[i]), tree)


def _to_host(tree: Any) -> Any:
    """Global arrays -> numpy on this process (gathered from every host when there are several), keys as raw data."""
    tree = raw_keys(tree)
    if jax.process_count() == 1:
        return jax.tree.map(np.asarray, jax.device_get(tree))
    return jax.tree.map(np.asarray, multihost_utils.process_allgather(tree, tiled=True))


def run_grid(
    runs: Runs,
    inputs: dict[str, Any],
    num_settings: int,
    num_seeds: int,
    devices: list | None = None,
    on_start: Callable[[int], None] | None = None,
    compiler_options: dict[str, Any] | None = None,
    checkpoint_dir: str | None = None,
    checkpoint_every: int | None = None,
    on_checkpoint: Callable[[int], None] | None = None,
    label: str = "grid",
    compiled: dict[Any, Any] | None = None,
    restore_games: Callable[[int], bool] | None = None,
) -> GridResult:
    """Run every epoch of every run of `inputs`, in chunks of `checkpoint_every` epochs; outputs [S, R, ...].

    With `checkpoint_dir`, the state is saved there after every chunk, and a run
    that finds a checkpoint there continues from it (the same numbers as had it
    never stopped). `on_start(first_epoch)` is called between compiling and
    running (to start a progress clock); `on_checkpoint(epoch)` after each save.
    `compiled` keeps the compiled programs for the next call with the same shapes
    (`one_by_one`'s runs, one call each). A resumed run of `runs.restart` gets new games, unless
    `restore_games(epoch)` put back the games of that epoch's checkpoint (and returned True).
    Raises `GridMemoryError` before allocating when the grid will not fit.
    """
    total = num_settings * num_seeds
    devices = list(devices or jax.devices())[: max(1, total)]
    mesh = Mesh(np.array(devices), ("runs",))
    sharding = NamedSharding(mesh, P("runs"))
    inputs, pad = pad_runs(inputs, len(devices))  # equal slices per device: copies of run 0, run_id -1
    if pad:
        inputs["run_id"] = inputs["run_id"].at[total:].set(-1)
    inputs = jax.tree.map(np.asarray, inputs)
    every = min(checkpoint_every or runs.num_epochs, runs.num_epochs)

    replicated = NamedSharding(mesh, P())
    chunks: dict[Any, Any] = {} if compiled is None else compiled
    if "init" not in chunks:
        chunks["init"] = jax.jit(shard_runs(runs.init, mesh), in_shardings=(sharding,), out_shardings=sharding)
    init = chunks["init"]

    def jitted_chunk(length: int) -> Any:  # a jax.jit wrapper
        return jax.jit(
            shard_runs(runs.chunk(length), mesh, replicated_argnums=(2,)),
            in_shardings=(sharding, sharding, replicated),
            out_shardings=sharding,
        )

    inputs_shape = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=sharding), inputs)
    carry_shape = jax.eval_shape(init, inputs_shape)
    _, chunk_metrics = jax.eval_shape(
        jitted_chunk(every), carry_shape, inputs_shape, jax.ShapeDtypeStruct((), jnp.int32)
    )
    metrics_shape = {
        k: jax.ShapeDtypeStruct((v.shape[0], runs.num_epochs) + v.shape[2:], v.dtype) for k, v in chunk_metrics.items()
    }
    host_copy = checkpoint_dir is not None
    check_memory(carry_shape, metrics_shape, len(devices), host_copy=host_copy, label=label)  # before anything

    done, compile_s, run_s, saved = 0, 0.0, 0.0, None
    if checkpoint_dir is not None:
        saved = checkpoint.restore_latest_state(
            checkpoint_dir, dict(carry=carry_shape, metrics=metrics_shape), name=f"run {label}"
        )
    if saved is not None:
        done, state, meta = saved
        carry, metrics = state["carry"], {k: np.array(v) for k, v in state["metrics"].items()}
        compile_s, run_s = meta.get("compile_s", 0.0), meta.get("run_s", 0.0)
    else:
        metrics = {k: np.full(v.shape, np.nan, v.dtype) for k, v in metrics_shape.items()}

    def compiled_chunk(length: int) -> Any:  # a jax.stages.Compiled
        nonlocal compile_s
        if length not in chunks:
            start = time.perf_counter()
            lowered = jitted_chunk(length).lower(carry_shape, inputs_shape, jax.ShapeDtypeStruct((), jnp.int32))
            chunks[length] = lowered.compile(compiler_options)
            compile_s += time.perf_counter() - start
            temp = getattr(chunks[length].memory_analysis(), "temp_size_in_bytes", 0) or 0
            check_memory(carry_shape, metrics_shape, len(devices), temp, host_copy=host_copy, label=label)
        return chunks[length]

    if done < runs.num_epochs:
        compiled_chunk(min(every, runs.num_epochs - done))  # compile (and check memory) before allocating
        device_inputs = _to_devices(inputs, sharding)
        # a restored carry's keys come back typed (`checkpoint` wraps them by the template): on the devices as raw data
        carry = (
            typed_keys(_to_devices(raw_keys(carry), sharding), carry_shape)
            if saved is not None
            else init(device_inputs)
        )
        if saved is not None and runs.restart is not None and not (restore_games and restore_games(done)):
            carry = jax.jit(runs.restart)(carry, device_inputs, np.int32(done))
    resumed_at = done
    if on_start is not None:
        on_start(done)
    while done < runs.num_epochs:
        length = min(every, runs.num_epochs - done)
        begin = time.perf_counter()
        carry, new = jax.block_until_ready(compiled_chunk(length)(carry, device_inputs, np.int32(done)))
        run_s += time.perf_counter() - begin
        for k, v in _to_host(new).items():
            metrics[k][:, done : done + length] = v
        done += length
        if np.all(_to_host(carry["diverged_at"])[:total] >= 0):
            done = runs.num_epochs  # every run was stopped: its later epochs would only be frozen NaN rows
        if checkpoint_dir is not None:
            checkpoint.save_state(
                checkpoint_dir,
                done,
                dict(carry=_to_host(carry), metrics=metrics),
                dict(epoch=done, num_epochs=runs.num_epochs, compile_s=compile_s, run_s=run_s),
            )
            if on_checkpoint is not None:
                on_checkpoint(done)
    carry = _to_host(dict(learners=carry["runners"].learners, diverged_at=carry["diverged_at"]))  # not the replay
    learners = jax.tree.map(lambda x: x[:total], carry["learners"])
    metrics = unflatten_runs(metrics, num_settings, num_seeds)
    diverged_at = unflatten_runs(carry["diverged_at"], num_settings, num_seeds)
    return GridResult(metrics, learners, diverged_at, compile_s, run_s, resumed_at)

"""Run a grid of (reward setting x seed) training runs as one compiled call.

The grid is flattened to one run axis, `jax.vmap`-ped, and, when there is
more than one device, split over the devices with `jax.shard_map` (each
device vmaps over its own slice of runs; no communication). On a CPU, start
Python with `XLA_FLAGS=--xla_force_host_platform_device_count=<cores>` (before
JAX is imported; `use_host_devices` does it) to get one single-threaded
device per core, which is how these small kernels use a multi-core CPU best.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec as P


def use_host_devices(count: int | None = None) -> None:
    """Ask XLA for `count` CPU devices (default: one per core). Must run before JAX initialises."""
    count = count or os.cpu_count() or 1
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={count}".strip()


def run_keys(seed: int, num_seeds: int, impl: str = "threefry2x32") -> jax.Array:
    """One typed PRNG key per seed index; seed s of a grid is the same key whatever the grid size.

    Threefry is the default: its bits under `vmap` equal a run's own, and with its unrolled CPU
    lowering (`gracias_jax.cpu_rng`) it costs little. `impl="rbg"` (XLA's RngBitGenerator) was faster
    before that lowering (docs/benchmarks.md), but its bits under `vmap` differ from a run alone.
    """
    base = jax.random.key(seed, impl=impl)
    return jax.vmap(lambda s: jax.random.fold_in(base, s))(jnp.arange(num_seeds))


def flatten_runs(keys: jax.Array, params: Any) -> tuple[jax.Array, Any]:
    """(keys [R, ...], params [S, ...]) -> both [S * R, ...], setting-major: flat run s * R + r is (setting s,
    seed r), so that seed r has the same key on every setting."""
    num_settings, num_seeds = jax.tree.leaves(params)[0].shape[0], keys.shape[0]
    flat_keys = jnp.tile(keys, (num_settings,) + (1,) * (keys.ndim - 1))
    return flat_keys, jax.tree.map(lambda x: jnp.repeat(x, num_seeds, axis=0), params)


def pad_runs(tree: Any, num_devices: int) -> tuple[Any, int]:
    """Pad the run axis of every leaf to a multiple of `num_devices` with copies of run 0 (shard_map needs
    equal slices); returns (padded tree, how many copies). Callers drop the copies' outputs."""
    total = jax.tree.leaves(tree)[0].shape[0]
    pad = -total % num_devices
    if pad:
        tree = jax.tree.map(lambda x: jnp.concatenate([x, jnp.repeat(x[:1], pad, axis=0)]), tree)
    return tree, pad


def shard_runs(fn: Callable, mesh: Mesh, replicated_argnums: tuple[int, ...] = ()) -> Callable:
    """`fn` over the run axis (axis 0) of its arguments, each device on its own slice of runs; the arguments
    in `replicated_argnums` go whole to every device. One device: `fn` itself."""
    if mesh.size == 1:
        return fn

    def specs(n: int) -> tuple[P, ...]:
        return tuple(P() if i in replicated_argnums else P("runs") for i in range(n))

    # check_vma=False: runs never communicate, and the trainer's lax.cond mixes per-run and constant
    # branches, which shard_map's varying-axes check refuses.
    def sharded(*args: Any) -> Any:
        return jax.shard_map(fn, mesh=mesh, in_specs=specs(len(args)), out_specs=P("runs"), check_vma=False)(*args)

    return sharded


def unflatten_runs(tree: Any, num_settings: int, num_seeds: int) -> Any:
    """The inverse of `flatten_runs` on outputs: leaves [S * R + pad, ...] -> [S, R, ...], the padding dropped."""
    total = num_settings * num_seeds
    return jax.tree.map(lambda x: x[:total].reshape((num_settings, num_seeds) + x.shape[1:]), tree)


def make_grid(train: Callable[[jax.Array, Any], Any], devices: list | None = None) -> Callable[[jax.Array, Any], Any]:
    """`grid(keys [R], params [S, ...]) -> outputs [S, R, ...]`, one jitted call.

    Pair (setting s, seed r) runs `train(keys[r], params[s])`: the same random draws as that run
    alone, but not always the same numbers, since batched and single matmuls round differently and
    an argmax flip then sends the runs apart (on Racetrack from about the second epoch on). What holds:
    the same grid on the same devices gives the same numbers every time.
    """
    devices = list(devices or jax.devices())
    runs = jax.jit(shard_runs(jax.vmap(train), Mesh(np.array(devices), ("runs",))))

    def grid(keys: jax.Array, params: Any) -> Any:
        num_settings, num_seeds = jax.tree.leaves(params)[0].shape[0], keys.shape[0]
        (flat_keys, flat_params), _ = pad_runs(flatten_runs(keys, params), len(devices))
        return unflatten_runs(runs(flat_keys, flat_params), num_settings, num_seeds)

    return grid

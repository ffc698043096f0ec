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
from typing import Any, Callable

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
    lowering (`gracias_jax.cpu_rng`) it costs little. `impl="rbg"` (XLA's RngBitGenerator) was
    measured 1.39x faster before that lowering, but its bits under `vmap` differ from a run alone.
    """
    base = jax.random.key(seed, impl=impl)
    return jax.vmap(lambda s: jax.random.fold_in(base, s))(jnp.arange(num_seeds))


def make_grid(train: Callable[[jax.Array, Any], Any], devices: list | None = None) -> Callable[[jax.Array, Any], Any]:
    """`grid(keys [R], params [S, ...]) -> outputs [S, R, ...]`, one jitted call.

    Pair (setting s, seed r) runs `train(keys[r], params[s])`: the same random draws as that run
    alone, but not always the same numbers, since batched and single matmuls round differently and
    an argmax flip then sends the runs apart (on Racetrack from about the second epoch on; DESIGN.md
    section 5). What holds: the same grid on the same devices gives the same numbers every time.
    """
    devices = list(devices or jax.devices())
    runs = jax.vmap(train)  # over the flattened run axis

    if len(devices) > 1:
        mesh = Mesh(np.array(devices), ("runs",))
        # check_vma=False: runs never communicate, and lax.cond inside would otherwise need pcasts.
        runs = jax.shard_map(runs, mesh=mesh, in_specs=P("runs"), out_specs=P("runs"), check_vma=False)
    runs = jax.jit(runs)

    def grid(keys: jax.Array, params: Any) -> Any:
        num_settings = jax.tree.leaves(params)[0].shape[0]
        num_seeds = keys.shape[0]
        flat_keys = jnp.tile(keys, (num_settings,) + (1,) * (keys.ndim - 1))
        flat_params = jax.tree.map(lambda x: jnp.repeat(x, num_seeds, axis=0), params)
        total = num_settings * num_seeds
        pad = -total % len(devices)  # shard_map needs equal slices: pad with copies of run 0
        if pad:
            flat_keys = jnp.concatenate([flat_keys, jnp.repeat(flat_keys[:1], pad, axis=0)])
            flat_params = jax.tree.map(lambda x: jnp.concatenate([x, jnp.repeat(x[:1], pad, axis=0)]), flat_params)
        out = runs(flat_keys, flat_params)
        return jax.tree.map(lambda x: x[:total].reshape((num_settings, num_seeds) + x.shape[1:]), out)

    return grid

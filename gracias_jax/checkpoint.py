"""Save and load pre-trained modules with orbax-checkpoint.

A module checkpoint is a folder holding one module's Q-network parameters
(orbax) and `module.json` (what it was trained on), so that a module trained
by one person can be composed, frozen, into another's GRACIAS, GM-Q or Arbi-Q
(paper 5.4 and appendix D).
"""

from __future__ import annotations

import json
import os
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

_META = "module.json"


def save_module(path: str, params: Any, **metadata: Any) -> str:
    """Save one module's parameters (leaves [1, ...] or unstacked) and its metadata to `path`."""
    path = os.path.abspath(path)
    params = jax.tree.map(np.asarray, params)
    with ocp.StandardCheckpointer() as checkpointer:
        checkpointer.save(os.path.join(path, "params"), params, force=True)
        checkpointer.wait_until_finished()
    with open(os.path.join(path, _META), "w") as f:
        json.dump(metadata, f, indent=2, sort_keys=True)
    return path


def load_module(path: str) -> tuple[Any, dict[str, Any]]:
    """(params, metadata) of a module saved by `save_module`; a clear error if `path` is not one."""
    path = os.path.abspath(path)
    if not os.path.isfile(os.path.join(path, _META)):
        raise FileNotFoundError(
            f"{path} is not a module checkpoint (no {_META}); train one with "
            "`python -m experiments.pretrain` or gracias_jax.checkpoint.save_module."
        )
    with ocp.StandardCheckpointer() as checkpointer:
        params = checkpointer.restore(os.path.join(path, "params"))
    with open(os.path.join(path, _META)) as f:
        metadata = json.load(f)
    return params, metadata


# ------------------------------------------------------------------------------------------------
# Training-state checkpoints: everything a run needs to continue (parameters, optimiser states,
# replay buffers, PRNG keys) plus the metrics so far, so that a killed sweep can resume.


def _is_key(x: Any) -> bool:
    return hasattr(x, "dtype") and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key)


def _to_savable(tree: Any) -> Any:
    """Host numpy copies; typed PRNG keys as their raw uint32 data (orbax stores plain arrays)."""
    return jax.tree.map(lambda x: np.array(jax.random.key_data(x) if _is_key(x) else x), jax.device_get(tree))


def _savable_template(template: Any) -> Any:
    def leaf(x):
        if _is_key(x):
            x = jax.eval_shape(jax.random.key_data, x)
        return np.zeros(x.shape, x.dtype)

    return jax.tree.map(leaf, template)


def _manager(directory: str) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(max_to_keep=1, enable_async_checkpointing=False)
    return ocp.CheckpointManager(os.path.abspath(directory), options=options)


def save_state(directory: str, step: int, state: Any, metadata: dict[str, Any]) -> None:
    """Save `state` (any pytree, typed keys allowed) as checkpoint `step` under `directory`; keeps the latest only.

    orbax writes to a temporary folder and renames it when complete, so a process
    killed while saving leaves the previous checkpoint intact.
    """
    with _manager(directory) as manager:
        manager.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(_to_savable(state)),
                                                   meta=ocp.args.JsonSave(metadata)))
        manager.wait_until_finished()


def restore_latest_state(directory: str, template: Any) -> tuple[int, Any, dict[str, Any]] | None:
    """(step, state, metadata) of the latest checkpoint under `directory`, or None if there is none.

    `template` (arrays or `jax.ShapeDtypeStruct`s, e.g. from `jax.eval_shape`) gives
    the structure, shapes and dtypes; a checkpoint that does not match it (another
    config) is an error, not a silent restart.
    """
    if not os.path.isdir(directory):
        return None
    with _manager(directory) as manager:
        step = manager.latest_step()
        if step is None:
            return None
        try:
            restored = manager.restore(step, args=ocp.args.Composite(
                state=ocp.args.StandardRestore(_savable_template(template)), meta=ocp.args.JsonRestore()))
        except (ValueError, KeyError) as e:
            raise ValueError(f"the checkpoint {directory} (step {step}) does not match this run's configuration "
                             f"({e}); resume with the config it was written with, or start a new --out") from e
    saved = jax.tree.map(lambda x: (x.shape, str(x.dtype)), restored["state"])
    wanted = jax.tree.map(lambda x: (x.shape, str(x.dtype)), _savable_template(template))
    if saved != wanted:  # orbax would pad or cut an array to the template's shape
        raise ValueError(f"the checkpoint {directory} (step {step}) holds arrays of other shapes than this run's "
                         "configuration; resume with the config it was written with, or start a new --out")
    state = jax.tree.map(lambda t, x: jax.random.wrap_key_data(x, impl=t.dtype) if _is_key(t)
                         else x, template, restored["state"])
    return step, state, restored["meta"]

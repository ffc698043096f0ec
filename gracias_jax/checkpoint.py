"""Save and load pre-trained modules with orbax-checkpoint.

A module checkpoint is a folder holding one module's Q-network parameters
(orbax) and `module.json` (what it was trained on), so that a module trained
by one person can be composed, frozen, into another's GRACIAS, GM-Q or Arbi-Q
(paper 5.4 and appendix D).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import zlib
from collections.abc import Iterator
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
            f"{path} is not a module checkpoint (no {_META}); the sweep's pre-trained presets save one per "
            "setting and seed under OUT/modules/ (`python -m experiments.sweep --preset pretrained-one`), "
            "or write one with gracias_jax.checkpoint.save_module."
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
    def leaf(x: Any) -> Any:
        if _is_key(x):
            x = jax.eval_shape(jax.random.key_data, x)
        return np.zeros(x.shape, x.dtype)

    return jax.tree.map(leaf, template)


def _manager(directory: str) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(max_to_keep=1, enable_async_checkpointing=False)
    return ocp.CheckpointManager(os.path.abspath(directory), options=options)


class CheckpointError(ValueError):
    """A training-state checkpoint that cannot be resumed: unreadable, corrupt, or written by another configuration."""


# Kept in each checkpoint's JSON beside the caller's metadata: every leaf's path, shape and dtype (to
# tell a checkpoint of another configuration from a corrupt one before reading any array) and its
# CRC-32 (orbax reads a file whose bytes were overwritten in place without complaint).
_LAYOUT, _CHECKSUMS = "_layout", "_checksums"


def _layout(tree: Any) -> list[list[Any]]:
    return [
        [jax.tree_util.keystr(path), list(x.shape), str(x.dtype)]
        for path, x in jax.tree_util.tree_leaves_with_path(tree)
    ]


def _checksums(tree: Any) -> list[int]:
    return [zlib.crc32(np.ascontiguousarray(x).view(np.uint8).reshape(-1).data) for x in jax.tree.leaves(tree)]


def save_state(directory: str, step: int, state: Any, metadata: dict[str, Any]) -> None:
    """Save `state` (any pytree, typed keys allowed) as checkpoint `step` under `directory`; keeps the latest only.

    orbax writes to a temporary folder and renames it when complete, so a process
    killed while saving leaves the previous checkpoint intact.
    """
    savable = _to_savable(state)
    metadata = {**metadata, _LAYOUT: _layout(savable), _CHECKSUMS: _checksums(savable)}
    with _manager(directory) as manager:
        manager.save(
            step, args=ocp.args.Composite(state=ocp.args.StandardSave(savable), meta=ocp.args.JsonSave(metadata))
        )
        manager.wait_until_finished()


@contextlib.contextmanager
def _quiet_orbax() -> Iterator[None]:
    """No absl ERROR lines from orbax while a damaged checkpoint is read: the CheckpointError says it once."""
    logger = logging.getLogger("absl")
    level = logger.level
    logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        logger.setLevel(level)


def restore_latest_state(
    directory: str, template: Any, name: str = "this run"
) -> tuple[int, Any, dict[str, Any]] | None:
    """(step, state, metadata) of the latest checkpoint under `directory`, or None if there is none.

    `template` (arrays or `jax.ShapeDtypeStruct`s, e.g. from `jax.eval_shape`) gives
    the structure, shapes and dtypes. A checkpoint that cannot be resumed raises one
    `CheckpointError` naming `name`, what is wrong (unreadable or corrupt, or written
    by another configuration) and what to do (delete `directory` to restart that run),
    never a silent restart and never orbax's own traceback.
    """
    if not os.path.isdir(directory):
        return None
    directory = os.path.abspath(directory)
    restart = f"delete {directory} to restart {name} from its first epoch (nothing else is touched)"
    wanted = _savable_template(template)
    with _quiet_orbax(), _manager(directory) as manager:
        step = manager.latest_step()
        if step is None:
            return None
        where = f"{name}: the checkpoint {directory} (step {step})"
        try:
            meta = manager.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))["meta"]
            if not isinstance(meta, dict):
                raise ValueError(f"its metadata is {type(meta).__name__}, not a dict")
        except Exception as e:  # noqa: BLE001 - orbax and tensorstore raise many kinds; each means unreadable
            raise CheckpointError(f"{where} is unreadable or corrupt ({_first_line(e)}); {restart}") from None
        layout = meta.pop(_LAYOUT, None)
        checksums = meta.pop(_CHECKSUMS, None)
        if layout is not None and layout != _layout(wanted):
            difference = _difference(layout, _layout(wanted))
            raise CheckpointError(
                f"{where} was written by another configuration ({difference}); "
                f"resume with the flags (and the version of the code) it was written with, or {restart}"
            )
        try:
            state = manager.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(wanted)))["state"]
        except Exception as e:  # noqa: BLE001
            raise CheckpointError(f"{where} is unreadable or corrupt ({_first_line(e)}); {restart}") from None
    if _layout(state) != _layout(wanted):  # a checkpoint without a layout record: orbax pads or cuts arrays
        raise CheckpointError(
            f"{where} holds arrays of other shapes than this configuration's; resume with the "
            f"flags it was written with, or {restart}"
        )
    if checksums is not None and checksums != _checksums(state):
        bad = [path for (path, _, _), a, b in zip(_layout(state), checksums, _checksums(state)) if a != b]
        raise CheckpointError(
            f"{where} is corrupt (its data no longer matches the checksums saved with it, e.g. {bad[0]}); {restart}"
        )
    state = jax.tree.map(lambda t, x: jax.random.wrap_key_data(x, impl=t.dtype) if _is_key(t) else x, template, state)
    return step, state, meta


def _first_line(error: BaseException) -> str:
    """The start of an error's first line (tensorstore's errors carry kilobytes of spec JSON)."""
    text = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
    return text if len(text) <= 160 else text[:160] + "..."


def _difference(saved: list, wanted: list) -> str:
    """The first difference of two layouts, by name: arrays only one side holds (a replay's layout changed,
    another agent's learners), else the first array of another shape or dtype."""
    there = {path: (shape, dtype) for path, shape, dtype in saved}
    here = {path: (shape, dtype) for path, shape, dtype in wanted}
    only_there, only_here = [p for p in there if p not in here], [p for p in here if p not in there]
    if only_there or only_here:
        return "; ".join(
            f"{_some(paths)} {side}"
            for paths, side in ((only_there, "there, not here"), (only_here, "here, not there"))
            if paths
        )
    for path, (shape, dtype) in there.items():
        want_shape, want_dtype = here[path]
        if [shape, dtype] != [want_shape, want_dtype]:
            return f"{path} is {dtype}{shape} there, {want_dtype}{want_shape} here"
    return "its arrays are in another order"


def _some(paths: list[str]) -> str:
    """The first two of `paths` (a message stays one short line)."""
    more = f" and {len(paths) - 2} more" if len(paths) > 2 else ""
    return f"{', '.join(paths[:2])}{more} {'are' if len(paths) > 1 else 'is'}"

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

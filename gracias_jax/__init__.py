"""gracias-jax: modular deep RL (GRACIAS, AAMAS 2021) with the whole run in one jitted scan.

`make_trainer(config, env) -> Trainer` (`gracias_jax.families`) is the one trainer of every domain.

Importing the package imports nothing else: the names below and the submodules
(`gracias_jax.families.vector`, `gracias_jax.families.ale`, ...) load on first use, so `envs` can import
`gracias_jax.fields` without the trainer, and no import changes JAX (the CPU Threefry lowering
is switched on when a trainer is built: `gracias_jax/cpu_rng.py`).
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import TYPE_CHECKING, Any

_EXPORTS = {
    "AGENTS": "agents",
    "LOW_LR_PRESET": "config",
    "TrainConfig": "config",
    "make_config": "config",
    "make_trainer": "families",
    "Trainer": "loop",
    "TrainerFamily": "loop",
    "Learners": "agent",
}

__all__ = list(_EXPORTS)

if TYPE_CHECKING:  # the public names' types, for a type checker; at run time they load on first use (below)
    from gracias_jax.agent import Learners as Learners
    from gracias_jax.agents import AGENTS as AGENTS
    from gracias_jax.config import (
        LOW_LR_PRESET as LOW_LR_PRESET,
        TrainConfig as TrainConfig,
        make_config as make_config,
    )
    from gracias_jax.families import make_trainer as make_trainer
    from gracias_jax.loop import Trainer as Trainer, TrainerFamily as TrainerFamily


def __getattr__(name: str) -> Any:
    """`gracias_jax.make_trainer` and `gracias_jax.families.vector` alike, imported on first access."""
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    elif not name.startswith("_") and importlib.util.find_spec(f"{__name__}.{name}") is not None:
        value = importlib.import_module(f"{__name__}.{name}")
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))

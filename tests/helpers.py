"""What several test files share, imported from here (a test file never imports another): numpy
forward passes of the flax networks, tree comparisons, a sweep's tiny flags, a fake grid result,
a stand-in for the sweep's SIGKILL, and a run folder's metrics.csv as rows."""

from __future__ import annotations

import os
from typing import Any

import jax
import numpy as np

GAMMA = 0.9  # the discount of the hand computations


# --- numpy forward passes of the flax MLPs ---------------------------------------------------


def mlp(params: dict, x: np.ndarray) -> np.ndarray:
    """ReLU MLP with a linear last layer, from flax's {'Dense_i': {kernel, bias}}."""
    layers = [params[f"Dense_{i}"] for i in range(len(params))]
    x = np.asarray(x, np.float64)
    for i, layer in enumerate(layers):
        x = x @ np.asarray(layer["kernel"], np.float64) + np.asarray(layer["bias"], np.float64)
        if i < len(layers) - 1:
            x = np.maximum(x, 0.0)
    return x


def actor_w(params: dict, x: np.ndarray) -> np.ndarray:
    return (np.tanh(mlp(params["params"]["MLP_0"], x)) + 1.0) / 2.0


def critic_q(params: dict, x: np.ndarray, w: np.ndarray) -> np.ndarray:
    return mlp(params["params"]["MLP_0"], np.concatenate([x, w], axis=-1))[..., 0]


# --- pytrees ----------------------------------------------------------------------------------


def leaves(tree) -> list[np.ndarray]:
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def assert_trees_close(a, b, **kw) -> None:
    for x, y in zip(leaves(a), leaves(b), strict=True):
        np.testing.assert_allclose(x, y, **kw)


def trees_equal(a, b) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(leaves(a), leaves(b), strict=True))


# --- sweeps -------------------------------------------------------------------------------------

# A Racetrack sweep that compiles fast: 2 epochs of 50 steps, settings 1 and 5, 2 seeds.
TINY_SWEEP = [
    "--env",
    "racetrack",
    "--episodes",
    "20",
    "--steps-per-epoch",
    "50",
    "--test-episodes",
    "2",
    "--seeds",
    "2",
    "--settings",
    "1,5",
    "--map-episodes",
    "2",
    "--gif-frames",
    "4",
    "--set",
    "learning_starts=32",
    "--quiet",
    "--fast-compile",
    "--cache-dir",
    "",
]


def fake_grid_result(num_settings: int, num_seeds: int, num_epochs: int, num_modules: int) -> Any:
    """A `GridResult` with finite metrics of the right shapes, for tests of what the sweep writes."""
    from gracias_jax.grids.chunked import GridResult

    rng = np.random.default_rng(0)
    shape = (num_settings, num_seeds, num_epochs)
    metrics = {
        name: rng.normal(size=shape)
        for name in ("test_return", "test_length", "train_return", "train_length", "epsilon", "arbitrator_loss")
    }
    metrics.update(
        env_steps=np.broadcast_to(np.arange(1.0, num_epochs + 1), shape),
        train_episodes=np.ones(shape),
        module_loss=np.ones(shape + (num_modules,)),
        weights=np.full(shape + (num_modules,), 0.5),
    )
    return GridResult(
        metrics=metrics, learners=None, diverged_at=np.full((num_settings, num_seeds), -1), compile_s=0.0, run_s=1.0
    )


class Killed(BaseException):
    """Stands in for the SIGKILL of --debug-kill-after-checkpoints (not an Exception: the sweep would catch it
    as an agent's failure and go on)."""


def raise_killed(pid, sig):
    """Patched over `os.kill`: the sweep's kill after a checkpoint raises `Killed` instead."""
    raise Killed


def metrics_rows(out: str) -> list[dict[str, Any]]:
    """OUT/metrics.csv as one dict per row: `agent` a str, the integer columns ints, the others floats."""
    from experiments import report

    table = report.read_csv(os.path.join(out, "metrics.csv"))
    return [
        {c: str(v[i]) if c == "agent" else v[i].item() for c, v in table.items()}
        for i in range(len(table.get("agent", ())))
    ]

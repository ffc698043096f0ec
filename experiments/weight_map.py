"""Where does the arbitrator lean on which module? A map of the mean weight w_i over positions.

Each trained run's final greedy policy is rolled out for a few episodes; at
every step the agent's position (`env.agent_position`) and the arbitrator's
weights w are recorded; positions are binned on a 2-D grid and w averaged per
bin, over the steps, episodes and seeds of one (agent, setting). The map's extent and
the walls drawn over it are the domain's `map_layout(params)` (envs/registry.py). For Arbi-Q
(one-hot w) this is the fraction of the time each module is in control.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np


def make_rollout(agent: Any, env: Any, episodes: int, horizon: int) -> Callable[..., tuple[jax.Array, ...]]:
    """rollout(learners, env_params, key) -> (positions [T, n, 2], weights [T, n, K], alive [T, n])."""

    def rollout(learners: Any, env_params: Any, key: jax.Array) -> tuple[jax.Array, ...]:
        k_reset, key = jax.random.split(key)
        obs, states = jax.vmap(env.reset, (0, None))(jax.random.split(k_reset, episodes), env_params)

        def step(carry, key):
            obs, states, alive = carry
            k_act, k_env = jax.random.split(key)
            w, action = jax.vmap(agent.act, (None, 0, None, None))(learners, obs, k_act, 0.0)
            position = jax.vmap(env.agent_position)(states)
            obs, states, _, terminated, truncated, _ = jax.vmap(env.step, (0, 0, 0, None))(
                jax.random.split(k_env, episodes), states, action, env_params
            )
            return (obs, states, alive & ~(terminated | truncated)), (position, w, alive)

        alive = jnp.ones((episodes,), bool)
        _, (positions, weights, alive) = jax.lax.scan(step, (obs, states, alive), jax.random.split(key, horizon))
        return positions, weights, alive

    return rollout


def rollout_runs(
    agent: Any,
    env: Any,
    learners: Any,
    params: Any,
    keys: jax.Array,
    episodes: int,
    horizon: int,
    compiler_options: dict[str, Any] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Greedy rollouts of every run (leading axis of `learners`, `params`, `keys`), one jitted call."""
    rollout = jax.jit(jax.vmap(make_rollout(agent, env, episodes, horizon)), compiler_options=compiler_options)
    positions, weights, alive = rollout(learners, params, keys)
    return np.asarray(positions), np.asarray(weights), np.asarray(alive)


def bin_weights(
    positions: np.ndarray,
    weights: np.ndarray,
    alive: np.ndarray,
    bounds: tuple[float, float, float, float],
    bins: int = 25,
) -> tuple[np.ndarray, np.ndarray]:
    """Mean weight per bin: (mean [K, bins_y, bins_x] with NaN where unvisited, visits [bins_y, bins_x])."""
    x0, x1, y0, y1 = bounds
    mask = alive.reshape(-1).astype(bool)
    xy = positions.reshape(-1, 2)[mask]
    w = weights.reshape(-1, weights.shape[-1])[mask]
    edges = (np.linspace(y0, y1, bins + 1), np.linspace(x0, x1, bins + 1))
    counts, _, _ = np.histogram2d(xy[:, 1], xy[:, 0], bins=edges)
    sums = np.stack([np.histogram2d(xy[:, 1], xy[:, 0], bins=edges, weights=w[:, i])[0] for i in range(w.shape[1])])
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    return mean, counts


def visited_bounds(positions: np.ndarray, alive: np.ndarray) -> tuple[float, float, float, float]:
    """The visited positions' range, padded by 5% (at least 0.5): the extent of a domain without `map_layout`."""
    xy = positions.reshape(-1, 2)[alive.reshape(-1).astype(bool)]
    if len(xy) == 0:
        return (0.0, 1.0, 0.0, 1.0)
    lo, hi = xy.min(0), xy.max(0)
    pad = np.maximum((hi - lo) * 0.05, 0.5)
    return (float(lo[0] - pad[0]), float(hi[0] + pad[0]), float(lo[1] - pad[1]), float(hi[1] + pad[1]))


def plot_weight_map(
    path: str,
    maps: dict[int, np.ndarray],
    module_names: tuple[str, ...],
    bounds: tuple[float, float, float, float],
    title: str,
    walls: list[tuple[float, float, float, float]] = (),
) -> str:
    """One panel per (setting row, module column): the mean weight in [0, 1] over positions."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    settings = sorted(maps)
    rows, cols = len(settings), len(module_names)
    fig, axes = plt.subplots(
        rows, cols, figsize=(3.2 * cols + 0.8, 3.0 * rows + 0.6), squeeze=False, constrained_layout=True
    )
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="white")
    image = None
    for r, setting in enumerate(settings):
        for c, name in enumerate(module_names):
            ax = axes[r, c]
            image = ax.imshow(
                np.ma.masked_invalid(maps[setting][c]),
                origin="lower",
                extent=bounds,
                vmin=0.0,
                vmax=1.0,
                cmap=cmap,
                interpolation="nearest",
            )
            for x0, y0, x1, y1 in walls:
                ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, edgecolor="0.3", lw=0.8))
            ax.set_xlim(bounds[0], bounds[1])
            ax.set_ylim(bounds[2], bounds[3])
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(f"w[{name}]", fontsize=10)
            if c == 0:
                ax.set_ylabel(f"setting {setting}", fontsize=10)
    fig.colorbar(image, ax=axes, shrink=0.8, label="mean arbitrator weight")
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

"""Figures in the paper's style, drawn from the tidy metrics table.

Learning curves (paper section 5.1 and appendix F): x-axis training epochs,
y-axis the greedy test return, solid line the mean over seeds, shaded band
the min and max over seeds, each seed's curve smoothed by a running average
of 15 first.
"""

from __future__ import annotations

import os
import textwrap
from collections.abc import Sequence
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from experiments.report import Table, agents_of, curves, final_returns, settings_of  # noqa: E402
from gracias_jax.agents import AGENTS, label_of  # noqa: E402

SMOOTHING = 15  # the paper's running average
SETTING_COLORS = (
    "tab:red",
    "tab:blue",
    "tab:green",
    "tab:purple",
    "tab:orange",
    "tab:brown",
    "tab:pink",
    "tab:gray",
    "tab:olive",
    "tab:cyan",
)  # cycled past ten settings


def _suptitle(fig: Any, text: str) -> None:
    """A figure title wrapped to the figure's width (a one-panel figure would cut a long one off)."""
    fig.suptitle(textwrap.fill(text, width=int(fig.get_figwidth() * 11)), fontsize=10)


def running_average(values: np.ndarray, window: int = SMOOTHING) -> np.ndarray:
    """Trailing mean over the last `window` points (fewer at the start), along the last axis."""
    values = np.asarray(values, np.float64)
    csum = np.cumsum(np.concatenate([np.zeros(values.shape[:-1] + (1,)), values], axis=-1), axis=-1)
    n = values.shape[-1]
    hi = np.arange(1, n + 1)
    lo = np.maximum(hi - window, 0)
    return (csum[..., hi] - csum[..., lo]) / (hi - lo)


def color_of(agent: str) -> str:
    """The agent's colour (`gracias_jax.agents`); black for a name the table does not know."""
    return AGENTS[agent].color if agent in AGENTS else "k"


def _band(ax: plt.Axes, epochs: np.ndarray, values: np.ndarray, color: str, label: str) -> None:
    if values.size == 0:
        return
    smooth = running_average(values)
    ax.plot(epochs, smooth.mean(0), color=color, lw=1.6, label=label)
    ax.fill_between(epochs, smooth.min(0), smooth.max(0), color=color, alpha=0.18, lw=0)


def _legend(ax: Any) -> None:
    if ax.get_legend_handles_labels()[0]:  # none when every run of the panel diverged (left out)
        ax.legend(fontsize=8)


def _grid(n: int) -> tuple[int, int]:
    cols = min(n, 3)
    return (n + cols - 1) // cols, cols


def _steps_note(table: Table) -> str:
    kept = np.isfinite(table["env_steps"])  # a diverged run's rows are NaN from its epoch on
    if not kept.any():
        return "training epoch"
    steps = int(np.min(table["env_steps"][kept]))  # epoch 1's cumulative env steps = steps per epoch
    episodes = float(np.mean(table["train_episodes"][kept]))
    return f"training epoch ({steps} env steps, {episodes:.1f} episodes on average)"


def _style_curve_panel(ax: Any, title: str, table: Table) -> None:
    """Title, axis labels and grid of one learning-curve panel (test return over training epochs)."""
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(_steps_note(table), fontsize=8)
    ax.set_ylabel("test return")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(alpha=0.3)


def plot_learning_curves(table: Table, path: str, title: str) -> str:
    """One panel per reward setting, one curve per agent (paper figures 3-5, 7, appendix D/F)."""
    settings, agents = settings_of(table), agents_of(table)
    rows, cols = _grid(len(settings))
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.4 * rows), squeeze=False, constrained_layout=True)
    for i, setting in enumerate(settings):
        ax = axes.flat[i]
        for agent in agents:
            epochs, values = curves(table, agent, setting)
            _band(ax, epochs, values, color_of(agent), label_of(agent))
        _style_curve_panel(ax, f"setting {setting}", table)
    for ax in axes.flat[len(settings) :]:
        ax.axis("off")
    _legend(axes.flat[0])
    _suptitle(fig, f"{title}: mean over seeds, min/max band, running average of {SMOOTHING}")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_sensitivity(table: Table, path: str, title: str) -> str:
    """One panel per agent, one curve per reward setting (paper figure 6, appendix C figures 1-3)."""
    settings, agents = settings_of(table), agents_of(table)
    rows, cols = _grid(len(agents))
    fig, axes = plt.subplots(
        rows, cols, figsize=(4.6 * cols, 3.4 * rows), squeeze=False, constrained_layout=True, sharey=True
    )
    for i, agent in enumerate(agents):
        ax = axes.flat[i]
        for j, setting in enumerate(settings):
            epochs, values = curves(table, agent, setting)
            _band(ax, epochs, values, SETTING_COLORS[j % len(SETTING_COLORS)], f"setting {setting}")
        _style_curve_panel(ax, label_of(agent), table)
    for ax in axes.flat[len(agents) :]:
        ax.axis("off")
    _legend(axes.flat[0])
    _suptitle(
        fig,
        f"{title}: each agent across reward settings (mean over seeds, min/max band, running average of {SMOOTHING})",
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_final_returns(table: Table, path: str, title: str) -> str:
    """Grouped bars: final test return per agent and setting, mean over seeds with min/max whiskers."""
    settings, agents = settings_of(table), agents_of(table)
    width = 0.8 / max(len(agents), 1)
    fig, ax = plt.subplots(
        figsize=(max(4.5, 1.3 * len(settings) * max(len(agents), 2) * 0.45 + 2), 3.6), constrained_layout=True
    )
    x = np.arange(len(settings))
    for i, agent in enumerate(agents):
        finals = [final_returns(table, agent, s) for s in settings]
        mean = np.array([f.mean() if f.size else np.nan for f in finals])
        lo = np.array([mean[k] - f.min() if f.size else 0.0 for k, f in enumerate(finals)])
        hi = np.array([f.max() - mean[k] if f.size else 0.0 for k, f in enumerate(finals)])
        ax.bar(
            x + (i - (len(agents) - 1) / 2) * width,
            mean,
            width,
            yerr=[lo, hi],
            capsize=2,
            color=color_of(agent),
            label=label_of(agent),
            alpha=0.85,
        )
    ax.set_xticks(x, [f"setting {s}" for s in settings])
    ax.axhline(0.0, color="0.5", lw=0.6)
    epochs = len(np.unique(table["epoch"]))  # final_returns averages the last SMOOTHING epochs, or all of fewer
    ax.set_ylabel(f"final test return (last {min(SMOOTHING, epochs)} epochs)")
    _legend(ax)
    ax.grid(axis="y", alpha=0.3)
    ax.set_title(title, fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def weight_columns(table: Table) -> list[str]:
    """The w_<module> columns (the arbitrator's mean weight per module in an epoch's test episodes)."""
    return [c for c in table if c.startswith("w_") and c != "w_corner"]


def agents_with_weights(table: Table) -> list[str]:
    """Agents whose w moves (GM-Q's w is the constant 1, DDQN's is NaN)."""
    columns = weight_columns(table)

    def moves(agent: str) -> bool:
        values = np.concatenate([table[c][table["agent"] == agent] for c in columns])
        values = values[np.isfinite(values)]
        return values.size > 0 and bool(np.any(values != 1.0))

    return [a for a in agents_of(table) if moves(a)]


def plot_weights(table: Table, path: str, title: str) -> str:
    """The arbitrator's mean weight per module over training: one panel per (setting, agent), mean over seeds."""
    settings, agents, columns = settings_of(table), agents_with_weights(table), weight_columns(table)
    fig, axes = plt.subplots(
        len(settings),
        len(agents),
        figsize=(max(7.0, 4.6 * len(agents)), 3.0 * len(settings)),
        squeeze=False,
        constrained_layout=True,
        sharey=True,
    )
    for i, setting in enumerate(settings):
        for j, agent in enumerate(agents):
            ax = axes[i, j]
            for k, column in enumerate(columns):
                epochs, values = curves(table, agent, setting, column)
                if values.size:
                    ax.plot(
                        epochs, values.mean(0), color=SETTING_COLORS[k % len(SETTING_COLORS)], lw=1.4, label=column[2:]
                    )
            if "w_corner" in table:  # how saturated w is: the share of test steps at a corner of [0,1]^K
                epochs, values = curves(table, agent, setting, "w_corner")
                if values.size and np.isfinite(values).any():
                    ax.plot(
                        epochs, np.nanmean(values, 0), color="k", lw=1.0, ls="--", label="share of steps at a corner"
                    )
            ax.set_title(f"{label_of(agent)}, setting {setting}", fontsize=10)
            ax.set_xlabel(_steps_note(table), fontsize=8)
            ax.set_ylabel("mean w / share of steps")
            ax.set_ylim(-0.05, 1.05)
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
            ax.grid(alpha=0.3)
    _legend(axes.flat[0])
    _suptitle(
        fig,
        f"{title}: the arbitrator's mean weight per module and the share of greedy steps with w at a "
        "corner of [0,1]^K (every w_i within 0.01 of 0 or 1; mean over seeds)",
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_all(table: Table, run_dir: str, env: str, title: str | None = None) -> list[str]:
    """Every table-based figure of a run folder; returns their paths."""
    out = os.path.join(run_dir, "figures")
    os.makedirs(out, exist_ok=True)
    title = title or env
    if not table or not len(table["agent"]):
        return []
    paths = [
        plot_learning_curves(table, os.path.join(out, "learning_curves.png"), title),
        plot_final_returns(table, os.path.join(out, "final_returns.png"), title + ": final test return"),
    ]
    if len(settings_of(table)) > 1:
        paths.append(plot_sensitivity(table, os.path.join(out, "sensitivity.png"), title))
    if agents_with_weights(table):
        paths.append(plot_weights(table, os.path.join(out, "weights.png"), title))
    return paths


def is_png(path: str) -> bool:
    with open(path, "rb") as f:
        return f.read(8) == b"\x89PNG\r\n\x1a\n"


__all__: Sequence[str] = (
    "running_average",
    "plot_learning_curves",
    "plot_sensitivity",
    "plot_final_returns",
    "plot_weights",
    "plot_all",
    "is_png",
)

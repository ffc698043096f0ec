"""The figure of docs/results.md's "One training for every preference": each agent's points against the front.

    python -m experiments.diagnostics.preference_fronts pc-dst-convex-2200x3 front-dst-g099-200x3 \
        envelope-dst-convex-220k --out docs/img/pc-front-dst-convex.png

One panel per series at the training discount: the conditioned agents and their modules weighed by w = omega (the
conditioned folder), the per-preference GRACIAS (the front folder) and MORL-Baselines' Envelope Q-learning (its
folder of JSON files), all from the committed folders. With two objectives a panel is every (preference, seed)
point against the true front; with more, where a front cannot be drawn flat, it is each seed's utility omega . v
at each preference of the grid against the true front's best utility there.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

import numpy as np


def points(per_setting: dict[str, list]) -> np.ndarray:
    """[preferences, seeds, objectives] vector returns, NaN for a diverged seed's."""
    rows = [per_setting[k] for k in sorted(per_setting, key=int)]
    m = len(next(x for r in rows for x in r if x is not None))
    return np.asarray([[np.full(m, np.nan) if x is None else x for x in r] for r in rows], np.float64)


def _front_panel(
    ax: Any, xy: np.ndarray, true: np.ndarray, record: dict, color: str, left: bool, bottom: bool, front: str
) -> str:
    """Two objectives: every (preference, seed) point against the front (`front` names it)."""
    xy = xy.reshape(-1, 2)
    xy = xy[~np.isnan(xy).any(axis=1)]
    ax.plot(true[:, 0], true[:, 1], "k--", marker="*", markersize=8, zorder=1)
    ax.scatter(xy[:, 0], xy[:, 1], color=color, alpha=0.5, zorder=2)
    names = record["objectives"]
    if left:
        ax.set_ylabel(f"{names[1]}, discounted", fontsize=7)
    if bottom:
        ax.set_xlabel(f"{names[0]}, discounted (gamma {record['discount']:g})", fontsize=7)
    on_front = sum(bool(np.any(np.all(np.abs(true - p) < 1e-3, axis=1))) for p in xy)
    return f"{on_front} of {len(xy)} points on {front}"


def _utility_panel(
    ax: Any, xy: np.ndarray, true: np.ndarray, record: dict, color: str, left: bool, bottom: bool, front: str
) -> str:
    """Any number of objectives: each seed's utility omega . v at each preference, against the front's best (a
    reference front, unlike the true one, can be beaten: those utilities are counted apart)."""
    grid = np.asarray([record["preferences"][k] for k in sorted(record["preferences"], key=int)], np.float64)
    best = (grid @ true.T).max(axis=1)
    mine = np.einsum("pm,psm->ps", grid, xy)
    x = np.arange(1, len(grid) + 1)
    ax.plot(x, best, "k--", marker="*", markersize=6, zorder=1)
    for s in range(mine.shape[1]):
        ax.scatter(x, mine[:, s], color=color, alpha=0.5, s=12, zorder=2)
    if left:
        ax.set_ylabel(f"omega . v, discounted (gamma {record['discount']:g})", fontsize=7)
    if bottom:
        ax.set_xlabel("preference (the front preset's grid, 1-based)", fontsize=7)
    reached = int(np.sum(np.abs(mine - best[:, None]) < 1e-3))
    above = int(np.sum(mine - best[:, None] >= 1e-3))
    text = f"{reached} of {int(np.sum(~np.isnan(mine)))} utilities at {front}'s"
    return text + (f", {above} above it" if above else "")


def draw(conditioned: str, per_preference: str, envelope: str | None, out: str) -> str:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from experiments.front import front_name
    from experiments.published.sections.common import config, meta
    from experiments.published.sections.conditioned import ENVELOPE, envelope_record
    from gracias_jax.agents import label_of

    record = meta(conditioned)["front"]
    series = [(label_of(a), points(v)) for a, v in record["agents_discounted"].items()]
    series.append(
        (
            label_of("gracias") + " (per preference)",
            points(meta(per_preference)["front"]["agents_discounted"]["gracias"]),
        )
    )
    if envelope is not None:
        enveloped = envelope_record(envelope, conditioned)["agents_discounted"][ENVELOPE]
        series.append(("Envelope (MORL-Baselines)", points(enveloped)))
    true = np.asarray(sorted(record["true_front_discounted"]))
    names = record["objectives"]
    panel = _front_panel if len(names) == 2 else _utility_panel
    front = front_name(config(conditioned)["env"])
    cols = 4
    rows = -(-len(series) // cols)
    fig = Figure(figsize=(3.2 * cols, 2.8 * rows), dpi=100)
    FigureCanvasAgg(fig)
    first = None
    for i, (label, xy) in enumerate(series):
        ax = fig.add_subplot(rows, cols, i + 1, sharex=first, sharey=first)  # one scale for every panel
        first = first or ax
        last_row = i >= len(series) - cols
        what = panel(ax, xy, true, record, color=f"C{i}", left=i % cols == 0, bottom=last_row, front=front)
        ax.set_title(f"{label}\n{what}", fontsize=8)
        ax.tick_params(labelsize=7)
    seeds = "every (preference, seed) point" if len(names) == 2 else "every seed's utility at each preference"
    fig.suptitle(f"{conditioned}: {seeds} of the final learners; {front} dashed", fontsize=9)
    fig.tight_layout()
    os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
    fig.savefig(out)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("conditioned", help="a --preset conditioned folder under docs/results/")
    parser.add_argument("per_preference", help="a --preset front folder under docs/results/ (the same map)")
    parser.add_argument(
        "envelope", nargs="?", help="a folder of benchmarks/morl_envelope.py JSON files under docs/results/"
    )
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    print(draw(args.conditioned, args.per_preference, args.envelope, args.out))


if __name__ == "__main__":
    main()

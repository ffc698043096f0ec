"""Learning curves of a long run with its shorter budgets marked, and a shorter run of the same protocol beside.

    python -m experiments.diagnostics.long_curves qbert-ram-comparable-5M --mark 1000000 2520000 \\
        --beside qbert-ram-comparable-1Mx3 --out docs/results/qbert-ram-comparable-5M/figures/long_curves.png

One panel per agent: the mean greedy test return over seeds against training env steps (the band: ± sd), a
dashed line at each marked budget, and the `--beside` folder's mean curve for the same agent (thin), so a reader
sees where the long run's first part stands against the run that stopped there. Folders are under docs/results/.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence

import numpy as np


def _mean_curve(folder: str, agent: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(env steps [E], mean [E], sd [E]) over the folder's seeds of the agent (its first setting)."""
    from experiments import report
    from experiments.published.sections.common import table

    t = table(folder)
    setting = report.settings_of(t)[0]
    epochs, values = report.curves(t, agent, setting)
    rows = (t["agent"] == agent) & (t["setting"] == setting)
    steps = np.asarray([t["env_steps"][rows & (t["epoch"] == e)][0] for e in epochs], np.float64)
    sd = np.nanstd(values, axis=0, ddof=1) if len(values) > 1 else np.zeros(len(epochs))
    return steps, np.nanmean(values, axis=0), sd


def draw(folder: str, marks: Sequence[int], beside: str | None, out: str) -> str:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from experiments import report
    from experiments.published.sections.common import table
    from gracias_jax.agents import label_of

    agents = report.agents_of(table(folder))
    other = set(report.agents_of(table(beside))) if beside else set()
    fig = Figure(figsize=(3.6 * len(agents), 3.0), dpi=100)
    FigureCanvasAgg(fig)
    first = None
    for i, agent in enumerate(agents):
        ax = fig.add_subplot(1, len(agents), i + 1, sharey=first)
        first = first or ax
        steps, mean, sd = _mean_curve(folder, agent)
        ax.plot(steps, mean, color=f"C{i}", label=folder)
        ax.fill_between(steps, mean - sd, mean + sd, color=f"C{i}", alpha=0.2)
        if beside is not None and agent in other:
            s2, m2, _ = _mean_curve(beside, agent)
            ax.plot(s2, m2, color="k", linewidth=0.8, label=beside)
        for m in marks:
            ax.axvline(m, color="grey", linestyle="--", linewidth=0.8)
        ax.set_title(label_of(agent), fontsize=9)
        ax.set_xlabel("training env steps", fontsize=8)
        ax.tick_params(labelsize=7)
        if i == 0:
            ax.set_ylabel("greedy test return (mean ± sd over seeds)", fontsize=8)
            ax.legend(fontsize=6)
    fig.tight_layout()
    os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
    fig.savefig(out)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", help="the long run's folder under docs/results/")
    parser.add_argument("--mark", type=int, nargs="*", default=[], help="budgets (env steps) to mark")
    parser.add_argument("--beside", help="a shorter run's folder under docs/results/ (its mean curves, thin)")
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    print(draw(args.folder, args.mark, args.beside, args.out))


if __name__ == "__main__":
    main()

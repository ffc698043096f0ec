"""docs/results.md: Qbert on RAM at longer budgets (issue 39): what each module was paid for over training.

The Qbert domains count the score's events in the training games of every epoch (metrics.csv `events_*`,
`envs.qbert_rewards.EVENT_COLUMNS`); `qbert_events` sums them over spans of training, seed by seed, and names
the module each event pays (`envs.qbert_rewards.PAYS`). The claims at a budget are `common.claim(...,
env_steps=N)`; the curves with the budgets marked are experiments/diagnostics/long_curves.py.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from envs.qbert_rewards import EVENT_COLUMNS, PAYS
from experiments import report
from experiments.published.core import generator
from experiments.published.sections.common import stat, table
from gracias_jax.agents import label_of


def _steps_words(n: int) -> str:
    return f"{n / 1e6:g}M" if n >= 1_000_000 else f"{n / 1e3:g}k"


def span_events(t: report.Table, agent: str, column: str, start: int, end: int) -> np.ndarray:
    """Per seed: the event summed over the epochs whose training ends in (start, end] env steps, per 1,000 of
    those steps (so spans of different lengths compare)."""
    out = []
    for seed in sorted(set(t["seed"][t["agent"] == agent])):
        mine = (t["agent"] == agent) & (t["seed"] == seed)
        if t["env_steps"][mine].max() < end:
            raise ValueError(f"{agent} seed {seed} does not reach {end:,} env steps")
        if any(b and b not in t["env_steps"][mine] for b in (start, end)):
            raise ValueError(f"{start:,} or {end:,} env steps fall inside an epoch of {agent} seed {seed}")
        rows = mine & (t["env_steps"] > start) & (t["env_steps"] <= end)
        out.append(1000 * np.nansum(t[column][rows]) / (end - start))
    return np.asarray(out, np.float64)


@generator
def qbert_events(folder: str, budgets: Sequence[int], agents: Sequence[str] | None = None) -> str:
    """Per agent and event: the module it pays and its count per 1,000 training env steps in each span between
    the budgets (0 to the first, then each to the next), mean ± sd over seeds."""
    t = table(folder)
    missing = [c for c, _ in EVENT_COLUMNS if c not in t]
    if missing:
        raise ValueError(f"{folder}/metrics.csv has no event columns ({', '.join(missing)}): a run before them")
    agents = list(agents or report.agents_of(t))
    edges = [0, *budgets]
    spans = [f"{_steps_words(a)}-{_steps_words(b)}" if a else f"to {_steps_words(b)}" for a, b in zip(edges, edges[1:])]
    lines = [
        "| agent | event | pays the module | " + " | ".join(spans) + " |",
        "|---|---|---|" + "---|" * len(spans),
    ]
    for agent in agents:
        for column, field in EVENT_COLUMNS:
            cells = [stat(span_events(t, agent, column, a, b), "pm", 2) for a, b in zip(edges, edges[1:])]
            lines.append(f"| {label_of(agent)} | {field} | {PAYS.get(field, '-')} | " + " | ".join(cells) + " |")
    return "\n".join(lines)

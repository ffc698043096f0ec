"""docs/results.md: Qbert on RAM at longer budgets (issue 39): what each module was paid for over training.

The Qbert domains count the score's events in the training games of every epoch (metrics.csv `events_*`,
`envs.qbert_rewards.EVENT_COLUMNS`); `qbert_events` sums them over spans of training, seed by seed, and names
the module each event pays (`envs.qbert_rewards.PAYS`). The claims at a budget are `common.claim(...,
env_steps=N)`; the curves with the budgets marked are experiments/diagnostics/long_curves.py.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence

import numpy as np

from envs.qbert_rewards import EVENT_COLUMNS, PAYS
from experiments import report, verdicts
from experiments.diagnostics import claims as claims_code
from experiments.published.core import generator
from experiments.published.sections.common import RESULTS, config, curve, meta, num, stat, table
from gracias_jax.agents import label_of


def _steps_words(n: int) -> str:
    return f"{n / 1e6:g}M" if n >= 1_000_000 else f"{n / 1e3:g}k"


def span_events(t: report.Table, agent: str, column: str, start: int, end: int, per: int = 1000) -> np.ndarray:
    """Per seed: the event summed over the epochs whose training ends in (start, end] env steps, per `per` of
    those steps (so spans of different lengths compare)."""
    out = []
    for seed in sorted(set(t["seed"][t["agent"] == agent])):
        mine = (t["agent"] == agent) & (t["seed"] == seed)
        if t["env_steps"][mine].max() < end:
            raise ValueError(f"{agent} seed {seed} does not reach {end:,} env steps")
        if any(b and b not in t["env_steps"][mine] for b in (start, end)):
            raise ValueError(f"{start:,} or {end:,} env steps fall inside an epoch of {agent} seed {seed}")
        rows = mine & (t["env_steps"] > start) & (t["env_steps"] <= end)
        out.append(per * np.nansum(t[column][rows]) / (end - start))
    return np.asarray(out, np.float64)


@generator
def qbert_events(folder: str, budgets: Sequence[int], agents: Sequence[str] | None = None, per: int = 100_000) -> str:
    """Per agent and event: the module it pays and its count per `per` training env steps in each span between
    the budgets (0 to the first, then each to the next), mean ± sd over seeds (one decimal: the rare events,
    a level completed, still show)."""
    t = table(folder)
    missing = [c for c, _ in EVENT_COLUMNS if c not in t]
    if missing:
        raise ValueError(f"{folder}/metrics.csv has no event columns ({', '.join(missing)}): a run before them")
    agents = list(agents or report.agents_of(t))
    edges = [0, *budgets]
    spans = [f"{_steps_words(a)}-{_steps_words(b)}" if a else f"to {_steps_words(b)}" for a, b in zip(edges, edges[1:])]
    lines = [
        "| agent | event | pays the module | "
        + " | ".join(f"{s}, per {_steps_words(per)} steps" for s in spans)
        + " |",
        "|---|---|---|" + "---|" * len(spans),
    ]
    for agent in agents:
        for column, field in EVENT_COLUMNS:
            cells = [stat(span_events(t, agent, column, a, b, per), "pm", 1) for a, b in zip(edges, edges[1:])]
            lines.append(f"| {label_of(agent)} | {field} | {PAYS.get(field, '-')} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _at(folder: str, budget: int) -> report.Table:
    """The folder's rows as a run of `budget` env steps would have written them (`report.truncated`)."""
    return report.truncated(table(folder), budget)


def _final_cell(finals: np.ndarray, random: np.ndarray) -> str:
    """'412.0 ± 30.1, learns'; one seed has no SE, so nothing is said of it but its number."""
    if finals.size < 2:
        return stat(finals)
    return f"{stat(finals)}, {'learns' if verdicts.learns(finals, random) else 'does not learn'}"


@generator
def qbert_long_table(folder: str, random_folder: str, budgets: Sequence[int]) -> str:
    """Per agent and budget: the final return as a run of that budget states it (each run's mean test return over
    its last FINAL_WINDOW epochs up to there; mean ± sd over seeds, `stat`) and whether it learns (verdicts.learns
    against the random policy's epochs); then the seeds, the trend over the whole run's last half, and the
    training time per run and rate (config.json's timing)."""
    with open(os.path.join(RESULTS, random_folder, "random_policy.json")) as fp:
        random = np.asarray(json.load(fp)["per_epoch"], float)
    t, timing = table(folder), meta(folder)["timing"]
    setting = report.settings_of(t)[0]
    heads = [f"final return at {_steps_words(b)}" for b in budgets]
    lines = [
        "| agent | seeds | " + " | ".join(heads) + " | last half of the run | training time per run | env-steps/s |",
        "|---|---|" + "---|" * len(budgets) + "---|---|---|",
    ]
    for agent in report.agents_of(t):
        cells = []
        for b in budgets:
            cells.append(_final_cell(report.final_returns(_at(folder, b), agent, setting), random))
        time = timing[agent]
        lines.append(
            f"| {label_of(agent)} | {len(report.final_returns(t, agent, setting))} | " + " | ".join(cells) + " | "
            f"{verdicts.trend(curve(folder, agent))} | {time['run_s'] / time['runs']:,.0f} s | "
            f"{time['steps_per_s']:,.0f} |"
        )
    return "\n".join(lines)


@generator
def qbert_long_claims(folder: str, budgets: Sequence[int]) -> str:
    """The paper's claims the folder tests, one row each, its verdict at each budget (`claim(...,
    env_steps=budget)`: each run's epochs up to there), with the margin it judged."""
    by_budget = [claims_code.folder_claims(os.path.join(RESULTS, folder), b) for b in budgets]
    lines = [
        "| the paper's claim | " + " | ".join(f"at {_steps_words(b)}" for b in budgets) + " |",
        "|---|" + "---|" * len(budgets),
    ]
    for i, c in enumerate(by_budget[0]):
        cells = []
        for claims in by_budget:
            same = claims[i]
            assert (same.key, same.agent) == (c.key, c.agent)  # one run's claims, in one order at every budget
            cells.append(f"{same.verdict} ({', '.join(same.margins)})")
        lines.append(f"| {c.claim} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


@generator
def qbert_long_members(folder: str) -> str:
    """The sweeps merged into the folder (config.json's "members"): one bullet each, its command, start and
    training time."""
    lines = []
    for m in config(folder)["members"]:
        total = sum(t["run_s"] for t in m["timing"].values())
        lines.append(
            f"- `{m['command']}` (started {m['started'].replace('T', ' ')[:16]} UTC, {total:,.0f} s of training)"
        )
    return "\n".join(lines)


@generator
def qbert_long_prefix(folder: str, short: str, agent: str) -> str:
    """Where the long run's seed 0 of `agent` leaves the shorter run's seed 0 (the same key: base seed 0, seed 0),
    epoch by epoch in test return: 'the same test return in every one of its 25 epochs', or from which epoch on it
    differs, with that epoch's two numbers."""
    for f in (folder, short):  # seed 0 of each must be key fold_in(PRNGKey(0), 0), on the same epochs
        record = config(f)
        origin = record["seeds"]["origin"][agent][0] if "origin" in record["seeds"] else None
        key = (origin["base_seed"], origin["seed"]) if origin else (record["seeds"]["base_seed"], 0)
        if key != (0, 0):
            raise ValueError(f"{f}'s {agent} seed 0 is base seed {key[0]} seed {key[1]}, not the other's key")
    if meta(folder)["train_steps_per_epoch"] != meta(short)["train_steps_per_epoch"]:
        raise ValueError(f"{folder} and {short} have epochs of different lengths")
    long_curve, short_curve = curve(folder, agent)[0], curve(short, agent)[0]
    n = short_curve.size
    differ = np.flatnonzero(long_curve[:n] != short_curve)
    if differ.size == 0:
        return f"the same test return in every one of its {n} epochs"
    e = int(differ[0])
    since = "from its first epoch" if e == 0 else f"the same through epoch {e}, then other numbers"
    return f"{since} (epoch {e + 1}: {num(long_curve[e])} here, {num(short_curve[e])} there)"


@generator
def qbert_long_seeds(folder: str) -> str:
    """'GRACIAS 1 seed, GM-Q 1 seed, DDQN 2 seeds': the finished seeds of each agent (metrics.csv)."""
    from experiments.presets import plural

    t = table(folder)
    return ", ".join(
        f"{label_of(a)} {plural(len(set(t['seed'][t['agent'] == a])), 'seed')}" for a in report.agents_of(t)
    )


@generator
def qbert_long_merge(folder: str) -> str:
    """The command that wrote the merged folder, as an indented code line run from the repository root."""
    return "    " + config(folder)["command"]


@generator
def qbert_long_budget(folder: str) -> str:
    """'5,000,000 env steps per run (125 epochs x 40,000), 10 greedy test games per epoch' (no seed count: a
    merged folder's differ by agent, `qbert_long_seeds`)."""
    t = table(folder)
    total, epochs = int(t["env_steps"].max()), int(t["epoch"].max())
    return (
        f"{total:,} env steps per run ({epochs} epochs x {total // epochs:,}), "
        f"{meta(folder)['test_episodes']} greedy test games per epoch"
    )


@generator
def qbert_long_high_epochs(folder: str, agent: str, threshold: float) -> str:
    """'6 test epochs of 2,000 or more, the first at 4,080,000 env steps; the highest 4110.0, at 4,520,000': an
    agent's test epochs (every seed) at or above `threshold`."""
    t = table(folder)
    rows = t["agent"] == agent
    returns, steps = t["test_return"][rows], t["env_steps"][rows]
    high = returns >= threshold
    if not high.any():
        return f"no test epoch of {threshold:,.0f} or more"
    best = int(np.argmax(returns))
    return (
        f"{int(high.sum())} test epochs of {threshold:,.0f} or more, the first at {int(steps[high].min()):,} env "
        f"steps; the highest {num(returns[best])}, at {int(steps[best]):,}"
    )

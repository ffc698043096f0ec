"""Generators every section uses: a committed run folder's tables, numbers, budget and time.

Every function takes the folder's name under docs/results/ first and reads only that folder (metrics.csv,
config.json, or for older folders summary.md), through `experiments.report`, the code that writes summary.md.
Block generators return markdown lines; inline ones return one formatted number or phrase.
"""

from __future__ import annotations

import functools
import json
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from experiments import report, verdicts
from experiments.diagnostics import claims as claims_code
from experiments.published.core import ROOT, generator
from gracias_jax.agents import label_of

RESULTS = os.path.join(ROOT, "docs", "results")


# ---- reading a folder ---------------------------------------------------------------------------------------


@functools.cache
def table(folder: str) -> report.Table:
    """metrics.csv of docs/results/<folder>."""
    return report.read_csv(os.path.join(RESULTS, folder, "metrics.csv"))


@functools.cache
def config(folder: str) -> dict[str, Any]:
    """config.json of docs/results/<folder> ({} for folders written before it existed)."""
    path = os.path.join(RESULTS, folder, "config.json")
    if not os.path.isfile(path):
        return {}
    with open(path) as f:
        return json.load(f)


def meta(folder: str) -> dict[str, Any]:
    """config.json's "summary" (env, episodes, seeds, timing, wall_s, ...); older folders: what summary.md and
    metrics.csv say (env, episodes, seeds)."""
    return config(folder).get("summary") or claims_code.folder_meta(os.path.join(RESULTS, folder))


def _setting(folder: str, setting: int | None) -> int:
    settings = report.settings_of(table(folder))
    if setting is None:
        if len(settings) != 1:
            raise ValueError(f"{folder} has settings {settings}: name one")
        return settings[0]
    if setting not in settings:
        raise ValueError(f"{folder} has no setting {setting} (it has {settings})")
    return setting


def _agent(folder: str, agent: str) -> str:
    agents = report.agents_of(table(folder))
    if agent not in agents:
        raise ValueError(f"{folder} has no agent {agent!r} (it has {agents})")
    return agent


def values(
    folder: str, agent: str, setting: int | None = None, measure: str = "final", epochs: int | None = None
) -> np.ndarray:
    """Per seed: 'final' (the mean test return over the last FINAL_WINDOW epochs, as summary.md) or 'over_run'
    (over the whole run: the speed measure of the claims), of the first `epochs` epochs when given."""
    c = curve(folder, agent, setting)
    if epochs is not None:
        c = c[:, :epochs]
    if measure == "final":
        return c[:, -min(report.FINAL_WINDOW, c.shape[1]) :].mean(axis=1)
    if measure == "over_run":
        return c.mean(axis=1)
    raise ValueError(f"measure {measure!r}: final or over_run")


def finals(folder: str, agent: str, setting: int | None = None) -> np.ndarray:
    """Per seed: the final return (mean test return over the last 15 epochs), as summary.md."""
    return values(folder, agent, setting)


def over_runs(folder: str, agent: str, setting: int | None = None) -> np.ndarray:
    """Per seed: the mean test return over the whole run (the speed measure of the claims)."""
    return values(folder, agent, setting, "over_run")


def curve(folder: str, agent: str, setting: int | None = None, column: str = "test_return") -> np.ndarray:
    """[seeds, epochs] of one column."""
    return report.curves(table(folder), _agent(folder, agent), _setting(folder, setting), column)[1]


# ---- formatting -------------------------------------------------------------------------------------------


def num(x: float, digits: int = 1) -> str:
    """A number as the docs print it: fixed digits, a thousands separator from 10,000 on."""
    if not np.isfinite(x):
        return "nan"
    return f"{x:,.{digits}f}" if abs(x) >= 10_000 else f"{x:.{digits}f}"


def stat(values: np.ndarray, how: str = "pm", digits: int = 1) -> str:
    """'mean', 'sd' (ddof=1), 'pm' (mean ± sd), 'se' (standard error of the mean), 'min', 'max', 'seeds'
    (each seed's value, comma-separated), 'range' ('min-max')."""
    values = np.asarray(values, dtype=float)
    one = values.size == 1  # a sample of one has no spread: say so rather than print 0
    sd = float(values.std(ddof=1)) if not one else float("nan")
    if how == "mean":
        return num(float(values.mean()), digits)
    if how == "sd":
        return "no sd (one seed)" if one else num(sd, digits)
    if how == "pm":
        return (
            f"{num(float(values.mean()), digits)} (one seed)"
            if one
            else f"{num(float(values.mean()), digits)} ± {num(sd, digits)}"
        )
    if how == "se":
        return "no SE (one seed)" if one else num(sd / np.sqrt(values.size), digits)
    if how == "min":
        return num(float(values.min()), digits)
    if how == "max":
        return num(float(values.max()), digits)
    if how == "seeds":
        return ", ".join(num(float(v), digits) for v in values)
    if how == "range":
        return f"{num(float(values.min()), digits)}-{num(float(values.max()), digits)}"
    raise ValueError(f"stat {how!r}: one of mean, sd, pm, se, min, max, seeds, range")


# ---- inline numbers ---------------------------------------------------------------------------------------


@generator
def final(folder: str, agent: str, setting: int | None = None, how: str = "pm", digits: int = 1) -> str:
    """An agent's final return over seeds ('pm': mean ± sd; see `stat`)."""
    return stat(finals(folder, agent, setting), how, digits)


@generator
def over_run(folder: str, agent: str, setting: int | None = None, how: str = "pm", digits: int = 1) -> str:
    """An agent's mean test return over the whole run, over seeds."""
    return stat(over_runs(folder, agent, setting), how, digits)


SIDE_WORDS = {1: "above", -1: "below", 0: "within noise of", None: "not comparable (one seed) with"}


def pair(
    folder: str,
    agent: str,
    other: str,
    setting: int | None = None,
    measure: str = "final",
    other_folder: str | None = None,
    epochs: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The two sides a comparison judges: `agent`'s `values` in `folder`, `other`'s in `other_folder` (default
    `folder`), same setting, measure and epochs (the arguments of `side`, `se_apart` and `vector_a_diff`)."""
    return values(folder, agent, setting, measure, epochs), values(
        other_folder or folder, other, setting, measure, epochs
    )


@generator
def side(
    folder: str,
    agent: str,
    other: str,
    setting: int | None = None,
    measure: str = "final",
    other_folder: str | None = None,
    epochs: int | None = None,
) -> str:
    """'above', 'below' or 'within noise of': agent against other by the claims' rule (experiments.verdicts.side)."""
    return SIDE_WORDS[verdicts.side(*pair(folder, agent, other, setting, measure, other_folder, epochs))]


@generator
def se_apart(
    folder: str,
    agent: str,
    other: str,
    setting: int | None = None,
    measure: str = "final",
    other_folder: str | None = None,
    epochs: int | None = None,
) -> str:
    """'+4.1 SE': agent minus other, in standard errors of the difference (ddof=1), as the claims' rule."""
    return report.in_ses(*pair(folder, agent, other, setting, measure, other_folder, epochs))


@generator
def wall_s(folder: str) -> str:
    """The sweep's total wall time in seconds (config.json)."""
    return f"{meta(folder)['wall_s']:,.0f}"


@generator
def run_s(folder: str, agent: str, per: str = "total") -> str:
    """An agent's training time in seconds: 'total' over its runs, or 'run' (per run)."""
    t = meta(folder)["timing"][agent]
    return f"{t['run_s'] / (t['runs'] if per == 'run' else 1):,.0f}"


@generator
def steps_per_s(folder: str, agent: str) -> str:
    """An agent's env steps per second over its runs (config.json timing)."""
    return f"{meta(folder)['timing'][agent]['steps_per_s']:,.0f}"


@generator
def budget(folder: str) -> str:
    """'1000 episodes (100 epochs x 1,000 env steps) x 3 seeds' (or env steps, for step-budgeted runs)."""
    m = meta(folder)
    t = table(folder)
    epochs = int(t["epoch"].max())
    seeds = len(set(t["seed"]))
    steps = m.get("train_steps_per_epoch") or int(t["env_steps"][t["epoch"] == 1][0])
    what = m["budget"] if "env steps" in m.get("budget", "") else f"{m['episodes']} episodes"
    return f"{what} ({epochs} epochs x {steps:,} env steps) x {seeds} seeds"


@generator
def count(folder: str, what: str) -> str:
    """'runs', 'seeds', 'settings', 'epochs' or 'agents' of the folder."""
    t = table(folder)
    if what == "runs":
        return str(len({(a, s, r) for a, s, r in zip(t["agent"], t["setting"], t["seed"])}))
    if what == "seeds":
        return str(len(set(t["seed"])))
    if what == "settings":
        return str(len(report.settings_of(t)))
    if what == "epochs":
        return str(int(t["epoch"].max()))
    if what == "agents":
        return str(len(report.agents_of(t)))
    raise ValueError(f"count {what!r}: one of runs, seeds, settings, epochs, agents")


@generator
def episodes_per_run(folder: str, agent: str, setting: int | None = None, how: str = "mean") -> str:
    """Training episodes finished per run (the last epoch's running total), over seeds."""
    ends = curve(folder, agent, setting, "train_episodes_total")[:, -1]
    return stat(ends, how, 0)


@generator
def started(folder: str) -> str:
    """When the sweep started (config.json), 'YYYY-MM-DD HH:MM'."""
    return meta(folder)["started"].replace("T", " ")[:16]


# ---- blocks -----------------------------------------------------------------------------------------------


@generator
def final_table(
    folder: str,
    agents: Sequence[str] | None = None,
    settings: Sequence[int] | None = None,
    measure: str = "final",
    bold_best: bool = False,
) -> str:
    """Agents x settings: mean ± sd (ddof=1) over seeds of the final return ('final') or of the mean over the
    run ('over_run'); `bold_best` marks each setting's highest mean."""
    t = table(folder)
    agents = list(agents or report.agents_of(t))
    settings = list(settings or report.settings_of(t))
    pick = finals if measure == "final" else over_runs
    values = {(a, s): pick(folder, a, s) for a in agents for s in settings}
    best = {s: max(agents, key=lambda a: values[(a, s)].mean()) for s in settings}
    lines = ["| agent | " + " | ".join(f"setting {s}" for s in settings) + " |", "|---|" + "---|" * len(settings)]
    for a in agents:
        cells = []
        for s in settings:
            cell = stat(values[(a, s)])
            cells.append(f"**{cell}**" if bold_best and best[s] == a else cell)
        lines.append(f"| {label_of(a)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


@generator
def run_facts(folder: str) -> str:
    """One line: the folder's budget, when it started, its wall time and each agent's training time."""
    m = meta(folder)
    parts = [budget(folder)]
    if m.get("started"):
        parts.append(f"started {started(folder)} UTC")
    if m.get("wall_s"):
        parts.append(f"{wall_s(folder)} s wall")
    timing = m.get("timing") or {}
    if timing:
        parts.append(
            "training "
            + ", ".join(
                f"{label_of(a)} {t['run_s']:,.0f} s ({t['runs']} runs, {t['steps_per_s']:,.0f} env-steps/s)"
                for a, t in timing.items()
            )
        )
    return f"`{folder}`: " + "; ".join(parts) + "."


@generator
def claims_table() -> str:
    """The README's claims table (experiments.diagnostics.claims --readme)."""
    return claims_code.readme_table(RESULTS)


@generator
def rule_words() -> str:
    """The one rule behind every verdict, in words (experiments.report.RULE_WORDS)."""
    return report.RULE_WORDS


@generator
def claim(folder: str, key: str, agent: str = "gracias", part: str = "verdict", env_steps: int | None = None) -> str:
    """One claim of a folder as its summary.md states it: its 'verdict', or what it 'measured'; with `env_steps`,
    as a run of that budget would state it (each run's epochs up to there)."""
    for c in claims_code.folder_claims(os.path.join(RESULTS, folder), env_steps):
        if c.key == key and c.agent == agent:
            return getattr(c, part)
    raise ValueError(f"{folder} tests no claim {key!r} for {agent!r}")


@generator
def verdict_words() -> str:
    """The definitions of the verdict words (experiments.verdicts.WORDS), one bullet each."""
    from experiments.verdicts import WORDS

    return "\n".join(f"- **{word}**: {meaning}." for word, meaning in WORDS.items())


@generator
def trend(folder: str, agent: str, setting: int | None = None) -> str:
    """'still rising', 'flat' or 'falling': the last-half slope rule of experiments.verdicts.trend."""
    from experiments import verdicts

    return verdicts.trend(curve(folder, agent, setting))

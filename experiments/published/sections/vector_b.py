"""docs/results.md: the first Bunny World domain (superseded), and the pre-trained-module runs (Racetrack one
module, Bunny World one module, Bunny World every module).

Every number read from the committed folders under docs/results/ (metrics.csv, config.json, summary.md,
pretrain_metrics.csv). "Passes X" is the first epoch whose trailing 15-epoch running mean of the seed-mean
test-return curve (the mean of epochs e-14..e) is above X.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence

import numpy as np

from experiments import report, verdicts
from experiments.published.core import generator
from experiments.published.sections.common import RESULTS, curve, finals, meta, num, over_runs, stat, table
from gracias_jax.agents import label_of

WINDOW = report.FINAL_WINDOW  # the running mean's width, the final return's window


def _summary(folder: str) -> str:
    with open(os.path.join(RESULTS, folder, "summary.md")) as f:
        return f.read()


def _pick(measure: str):
    if measure not in ("final", "over_run"):
        raise ValueError(f"measure {measure!r}: 'final' or 'over_run'")
    return finals if measure == "final" else over_runs


def _range(values: Sequence[float], digits: int = 1) -> str:
    values = np.asarray(values, float)
    lo, hi = float(values.min()), float(values.max())
    return num(lo, digits) if num(lo, digits) == num(hi, digits) else f"{num(lo, digits)} to {num(hi, digits)}"


def _pass_epoch(folder: str, agent: str, threshold: float, setting: int | None = None) -> int | None:
    m = np.nanmean(curve(folder, agent, setting), axis=0)
    if m.size < WINDOW:
        return None
    running = np.convolve(m, np.ones(WINDOW) / WINDOW, mode="valid")  # running[i]: epochs i+1 .. i+WINDOW
    above = np.nonzero(running > threshold)[0]
    return int(above[0]) + WINDOW if above.size else None


def _corner(folder: str, agent: str, setting: int | None = None) -> float:
    """Mean over seeds of the w_corner share over the final window (NaN: no modules to weigh)."""
    if "w_corner" not in table(folder):
        return float("nan")
    c = curve(folder, agent, setting, "w_corner")[:, -WINDOW:]
    if c.size == 0 or np.all(np.isnan(c)):
        return float("nan")
    return float(np.nanmean(np.nanmean(c, axis=1)))


# ---- the first Bunny World --------------------------------------------------------------------------------


def _food(folder: str, agent: str, setting: int) -> np.ndarray:
    """[seeds, epochs]: food per test episode from return = -length + 10 food - 20 (every episode a capture)."""
    return (curve(folder, agent, setting) + curve(folder, agent, setting, "test_length") + 20) / 10


@generator
def vector_b_bw1_table(folder: str) -> str:
    """First Bunny World: per agent, ranges over the settings (seed means) of epoch 1 and the last 15 epochs."""
    t = table(folder)
    settings = report.settings_of(t)
    lines = [
        f"| agent | test return, epoch 1 | final test return (last {WINDOW} epochs) | test episode length, "
        f"epoch 1 / last {WINDOW} epochs | food per test episode, epoch 1 / last {WINDOW} epochs |",
        "|---|---|---|---|---|",
    ]
    for a in report.agents_of(t):
        ret = [curve(folder, a, s) for s in settings]
        length = [curve(folder, a, s, "test_length") for s in settings]
        food = [_food(folder, a, s) for s in settings]
        first = [_range([c[:, 0].mean() for c in x], d) for x, d in ((ret, 1), (length, 0), (food, 2))]
        last = [_range([c[:, -WINDOW:].mean() for c in x], d) for x, d in ((length, 0), (food, 2))]
        fin = _range([finals(folder, a, s).mean() for s in settings])
        lines.append(f"| {label_of(a)} | {first[0]} | {fin} | {first[1]} / {last[0]} | {first[2]} / {last[1]} |")
    return "\n".join(lines)


@generator
def vector_b_pairs_apart(folder: str, measure: str = "final") -> str:
    """Over every setting and pair of agents, how many pairs are above/below each other (the 2-SE rule)."""
    t = table(folder)
    agents, settings = report.agents_of(t), report.settings_of(t)
    pick = _pick(measure)
    pairs = apart = 0
    for s in settings:
        for i, a in enumerate(agents):
            for b in agents[i + 1 :]:
                pairs += 1
                apart += verdicts.side(pick(folder, a, s), pick(folder, b, s)) not in (0, None)
    if apart == 0:
        return f"every one of the {pairs} pairs of agents in a setting is within noise"
    return f"{apart} of the {pairs} pairs of agents in a setting are apart (the rest within noise)"


@generator
def vector_b_summary_wall(folder: str) -> str:
    """The sweep's total wall time in seconds as summary.md states it (folders without config.json)."""
    m = re.search(r"Total wall time: ([\d,.]+) s", _summary(folder))
    if not m:
        raise ValueError(f"{folder}/summary.md states no total wall time")
    return m.group(1)


@generator
def vector_b_episodes_range(folder: str) -> str:
    """Training episodes finished per run, min to max over every run of the folder."""
    t = table(folder)
    ends = [
        curve(folder, a, s, "train_episodes_total")[:, -1] for a in report.agents_of(t) for s in report.settings_of(t)
    ]
    return _range(np.concatenate(ends), 0)


# ---- the pre-trained runs -----------------------------------------------------------------------------


@generator
def vector_b_pretrained_table(
    folder: str, threshold: float | None = None, se: bool = False, corner: bool = False, notes: dict | None = None
) -> str:
    """Per agent: final mean ± sd (optionally SE), mean over the run ± sd, optionally the first epoch whose
    running mean passes `threshold` and the share of greedy test steps with w at a corner."""
    t = table(folder)
    epochs = int(t["epoch"].max())
    head = [
        "agent",
        f"final (last {WINDOW} epochs), mean ± sd" + (" (SE)" if se else ""),
        f"mean over the run ({epochs} epochs) ± sd",
    ]
    if threshold is not None:
        head.append(f"first epoch whose {WINDOW}-epoch running mean > {threshold:g}")
    if corner:
        head.append("w at a corner")
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for a in report.agents_of(t):
        f = finals(folder, a)
        cells = [
            label_of(a) + (f" ({notes[a]})" if notes and a in notes else ""),
            stat(f) + (f" ({stat(f, 'se')})" if se else ""),
            stat(over_runs(folder, a)),
        ]
        if threshold is not None:
            e = _pass_epoch(folder, a, threshold)
            cells.append("never" if e is None else str(e))
        if corner:
            c = _corner(folder, a)
            cells.append("" if not np.isfinite(c) else f"{100 * c:.0f}%")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


@generator
def vector_b_pass(folder: str, agent: str, threshold: float, setting: int | None = None) -> str:
    """The first epoch whose 15-epoch running mean of the seed-mean curve is above `threshold` ('never')."""
    e = _pass_epoch(folder, agent, threshold, setting)
    return "never" if e is None else str(e)


@generator
def vector_b_pass_gap(folder: str, agent: str, other: str, threshold: float) -> str:
    """'passes 250 10 epochs earlier (22 vs 32)': when agent's running mean passes `threshold` against other's."""
    a, b = _pass_epoch(folder, agent, threshold), _pass_epoch(folder, other, threshold)
    if a is None or b is None:
        return (
            f"passes {threshold:g} at epoch {a if a is not None else 'never'} against {b if b is not None else 'never'}"
        )
    if a == b:
        return f"passes {threshold:g} at the same epoch ({a})"
    return f"passes {threshold:g} {abs(b - a)} epochs {'earlier' if a < b else 'later'} ({a} vs {b})"


@generator
def vector_b_side(
    folder: str,
    agent: str,
    other: str,
    measure: str = "final",
    other_folder: str | None = None,
    setting: int | None = None,
) -> str:
    """'above', 'below' or 'within noise of': agent against other by the 2-SE rule (verdicts.side)."""
    pick = _pick(measure)
    s = verdicts.side(pick(folder, agent, setting), pick(other_folder or folder, other, setting))
    return {1: "above", -1: "below", 0: "within noise of", None: "not comparable (one seed) with"}[s]


@generator
def vector_b_diff(folder: str, agent: str, other: str, measure: str = "final", digits: int = 1) -> str:
    """Agent's seed mean minus other's (final or over the run)."""
    pick = _pick(measure)
    return num(float(pick(folder, agent).mean() - pick(folder, other).mean()), digits)


@generator
def vector_b_lowest(folder: str, agent: str, measure: str = "final") -> str:
    """'below every other agent', or which agents it is within noise of (the 2-SE rule)."""
    pick = _pick(measure)
    mine = pick(folder, agent)
    others = [a for a in report.agents_of(table(folder)) if a != agent]
    lower = [a for a in others if pick(folder, a).mean() < mine.mean()]
    if lower:
        return "not the lowest (" + ", ".join(label_of(a) for a in lower) + " lower)"
    close = [a for a in others if verdicts.side(mine, pick(folder, a)) != -1]
    if not close:
        return "below every other agent"
    return "the lowest, but within noise of " + ", ".join(label_of(a) for a in close)


@generator
def vector_b_best(folder: str, agent: str, measure: str = "final") -> str:
    """'the best' / 'tied for the best' (verdicts.best) when agent has the highest mean; else 'not the best'."""
    pick = _pick(measure)
    top, word = verdicts.best({a: pick(folder, a) for a in report.agents_of(table(folder))})
    return word if top == agent else f"not the best ({label_of(top)} is higher)"


@generator
def vector_b_same_runs(
    folder: str,
    other_folder: str,
    agents: Sequence[str],
    other_agents: Sequence[str] | None = None,
    setting: int | None = None,
) -> str:
    """'to the last digit' when each agent's per-epoch test and train returns equal other_folder's other agent's."""
    same = all(
        np.array_equal(curve(folder, a, setting, c), curve(other_folder, b, setting, c), equal_nan=True)
        for a, b in zip(agents, other_agents or agents)
        for c in ("test_return", "train_return")
    )
    return "to the last digit" if same else "not to the last digit"


@generator
def vector_b_module_alone(folder: str, module: str) -> str:
    """A pre-trained module acting alone: final return mean ± sd over seeds (pretrain_metrics.csv, or summary.md's
    pre-trained modules table for older folders)."""
    path = os.path.join(RESULTS, folder, "pretrain_metrics.csv")
    name = f"pretrain:{module}"
    if os.path.isfile(path):
        t = report.read_csv(path)
        (setting,) = report.settings_of(t)
        return stat(report.final_returns(t, name, setting))
    m = re.search(rf"^\| {re.escape(name)} \| ([^|]+?) \|$", _summary(folder), re.MULTILINE)
    if not m:
        raise ValueError(f"{folder} has no pre-trained {module!r}")
    return m.group(1)


@generator
def vector_b_pretrain_episodes(folder: str) -> str:
    """How many episodes each module was pre-trained for (config.json's or summary.md's pre-training line)."""
    line = meta(folder).get("pretrain")
    if not line:
        m = re.search(r"^- pre-training: (.*)$", _summary(folder), re.MULTILINE)
        line = m.group(1) if m else ""
    m = re.search(r"(\d+) episodes", line)
    if not m:
        raise ValueError(f"{folder} names no pre-training episodes")
    return m.group(1)


@generator
def vector_b_curve_point(folder: str, agent: str, what: str, setting: int | None = None) -> str:
    """On the seed-mean test-return curve: 'first' (epoch 1), 'min' (its lowest value), 'argmin' (that epoch)."""
    m = np.nanmean(curve(folder, agent, setting), axis=0)
    if what == "first":
        return num(float(m[0]))
    if what == "min":
        return num(float(m.min()))
    if what == "argmin":
        return str(int(np.argmin(m)) + 1)
    raise ValueError(f"what {what!r}: first, min or argmin")


@generator
def vector_b_bw1_shorter(folder: str, rule: bool = False) -> str:
    """'13 of the 15': (agent, setting) pairs whose final-window test episodes are shorter than epoch 1's and
    whose final return is higher than epoch 1's (seed means); with `rule`, only those where both differences
    are beyond noise by verdicts.side (seeds as samples)."""
    t = table(folder)
    cells = [(a, s) for a in report.agents_of(t) for s in report.settings_of(t)]
    both = 0
    for a, s in cells:
        length, ret, final = curve(folder, a, s, "test_length"), curve(folder, a, s), finals(folder, a, s)
        end_length = length[:, -WINDOW:].mean(axis=1)
        if rule:
            both += verdicts.side(end_length, length[:, 0]) == -1 and verdicts.side(final, ret[:, 0]) == 1
        else:
            both += bool(end_length.mean() < length[:, 0].mean() and final.mean() > ret[:, 0].mean())
    return f"{both} of the {len(cells)}"


@generator
def vector_b_bw1_food_max(folder: str) -> str:
    """The most food per test episode (seed mean over the final window) of any agent in any setting."""
    t = table(folder)
    return num(
        max(float(_food(folder, a, s)[:, -WINDOW:].mean()) for a in report.agents_of(t) for s in report.settings_of(t)),
        2,
    )

"""docs/results.md, its start: the status table, Racetrack's five settings, Bunny World at 4000 episodes, what
limits the modular agents, and Bunny World's five settings and comparable / incomparable scales at 500 episodes.

Everything is read from committed folders under docs/results/ (metrics.csv, config.json, summary.md, limits.md)
through the helpers of `common`; verdict words come from experiments.verdicts.
"""

from __future__ import annotations

import functools
import itertools
import json
import os
import re
from collections.abc import Sequence

import numpy as np

from experiments import report, verdicts
from experiments.published.core import generator
from experiments.published.sections.common import (
    RESULTS,
    SIDE_WORDS,
    config,
    curve,
    meta,
    num,
    pair,
    stat,
    table,
    values,
)
from gracias_jax.agents import label_of

# ---- reading -----------------------------------------------------------------------------------------------


def _summary_md(folder: str) -> str:
    with open(os.path.join(RESULTS, folder, "summary.md")) as f:
        return f.read()


def _from_summary_md(folder: str, pattern: str, what: str) -> str:
    """The first group of `pattern` in an older folder's summary.md (its config.json lacks the field)."""
    found = re.search(pattern, _summary_md(folder))
    if not found:
        raise ValueError(f"{folder}: no {what} in config.json or summary.md")
    return found.group(1)


def _wall(folder: str) -> float:
    """The sweep's wall time: config.json's, or the 'Total wall time' of an older folder's summary.md."""
    m = config(folder).get("summary") or {}
    if m.get("wall_s"):
        return float(m["wall_s"])
    return float(_from_summary_md(folder, r"Total wall time: ([\d.,]+) s", "wall time").replace(",", ""))


def _started(folder: str) -> str:
    m = config(folder).get("summary") or {}
    if m.get("started"):
        return m["started"]
    found = re.search(r"started: (\S+?);", _summary_md(folder))
    if not found:
        raise ValueError(f"{folder}: no start time")
    return found.group(1)


def _agents_config(folder: str) -> dict:
    c = config(folder)
    agents = c.get("agents")
    return agents if isinstance(agents, dict) else c.get("config") or {}


def _settings(folder: str) -> list[int]:
    return report.settings_of(table(folder))


def _agents(folder: str) -> list[str]:
    return report.agents_of(table(folder))


def _settings_words(settings: Sequence[int]) -> str:
    settings = sorted(settings)
    if len(settings) == 1:
        return f"setting {settings[0]}"
    if settings == list(range(settings[0], settings[-1] + 1)) and len(settings) > 2:
        return f"settings {settings[0]}-{settings[-1]}"
    return "settings " + ", ".join(str(s) for s in settings[:-1]) + f" and {settings[-1]}"


# ---- the status table ----------------------------------------------------------------------------------------


@generator
def vector_a_budget(folder: str, unit: str = "episodes", settings: bool = True) -> str:
    """A folder's budget from metrics.csv and config: episodes (or env steps) with epochs x steps, seeds, settings."""
    t = table(folder)
    m = meta(folder)
    epochs = int(t["epoch"].max())
    steps = int(m.get("train_steps_per_epoch") or t["env_steps"][t["epoch"] == 1][0])
    seeds = len(set(t["seed"]))
    if unit == "episodes":
        what = f"{m['episodes']} episodes ({epochs} epochs x {steps:,} env steps)"
    elif unit == "steps":
        what = f"{epochs * steps:,} env steps ({epochs} epochs x {steps:,})"
    else:
        raise ValueError(f"unit {unit!r}: episodes or steps")
    out = f"{what}, {seeds} seeds"
    if settings:
        out += ", " + _settings_words(_settings(folder))
    return out


@generator
def vector_a_walls(folders: Sequence[str]) -> str:
    """The wall times of one or more sweeps, in seconds: '2,322 + 1,532 + 590 s'."""
    return " + ".join(f"{_wall(f):,.0f}" for f in folders) + " s"


@generator
def vector_a_run_range(folder: str) -> str:
    """For a folder assembled from separate sweeps: the range of the agents' mean training time per run."""
    per_run = [t["run_s"] / t["runs"] for t in meta(folder)["timing"].values()]
    return f"{min(per_run):,.0f}-{max(per_run):,.0f} s per run, by agent"


@generator
def vector_a_episodes(folder: str) -> str:
    """A sweep's nominal training episodes per run (config.json)."""
    return str(meta(folder)["episodes"])


@generator
def vector_a_date(folder: str) -> str:
    """The day a sweep started, YYYY-MM-DD."""
    return _started(folder)[:10]


@generator
def vector_a_gamma(folders: Sequence[str]) -> str:
    """The discount every agent of these folders trained with (module_gamma = arbitrator_gamma), e.g. '0.9'."""
    gammas = set()
    for f in folders:
        for cfg in _agents_config(f).values():
            gammas |= {cfg[k] for k in ("module_gamma", "arbitrator_gamma") if k in cfg}
    if len(gammas) != 1:
        raise ValueError(f"{folders}: discounts {sorted(gammas)}, not one")
    return f"{gammas.pop():g}"


@generator
def vector_a_paper_share(folder: str) -> str:
    """A run's episodes as a share of the paper's budget for its domain (config.json), e.g. '12.5%'."""
    c = config(folder)
    proto = c.get("protocol", {})
    paper = proto.get("paper_episodes") or (proto.get("budget_episodes") if proto.get("budget_from_paper") else None)
    if not paper:
        raise ValueError(f"{folder}: config.json names no paper budget")
    return f"{100 * meta(folder)['episodes'] / paper:g}%"


@generator
def vector_a_learns_all(folder: str, random_folder: str) -> str:
    """Which agents learn (final return above the random policy's per-epoch returns by more than 2 SE)."""
    with open(os.path.join(RESULTS, random_folder, "random_policy.json")) as f:
        random = np.asarray(json.load(f)["per_epoch"], float)
    agents = _agents(folder)
    ok = [a for a in agents if verdicts.learns(values(folder, a), random)]
    if len(ok) == len(agents):
        return "every agent learns (its final return above the random policy's)"
    return (
        "learns: "
        + (", ".join(label_of(a) for a in ok) or "none")
        + "; not shown to learn: "
        + ", ".join(label_of(a) for a in agents if a not in ok)
    )


@generator
def vector_a_pairs(folder: str, measure: str = "final", setting: int | None = None) -> str:
    """Every pair of agents by the above / below rule: the pairs that differ, then 'every other pair within noise'."""
    found = []
    for a, b in itertools.combinations(_agents(folder), 2):
        s = verdicts.side(values(folder, a, setting, measure), values(folder, b, setting, measure))
        if s:
            hi, lo = (a, b) if s > 0 else (b, a)
            found.append(f"{label_of(hi)} above {label_of(lo)}")
    if not found:
        return "every pair within noise"
    return "; ".join(found) + "; every other pair within noise"


@generator
def vector_a_pair_folders(folders_a: Sequence[str], folders_b: Sequence[str], agent: str) -> str:
    """One agent in two sets of folders (a change against its baseline), every setting: the verdict and the
    largest gap in SE, e.g. 'within noise in every setting and seed count (at most 0.9 SE apart)'."""
    sides, ses = [], []
    for fa, fb in zip(folders_a, folders_b):
        for s in _settings(fa):
            a, b = values(fa, agent, s), values(fb, agent, s)
            d, se = verdicts.difference(a, b)
            sides.append(verdicts.side(a, b))
            ses.append(abs(d / se))
    word = "within noise" if all(s == 0 for s in sides) else "not within noise"
    return f"{word} in every setting and seed count (at most {max(ses):.1f} SE apart)"


# ---- verdicts and differences --------------------------------------------------------------------------------


@generator
def vector_a_side_all(folders: Sequence[str], agent: str, measures: Sequence[str] = ("final", "over_run")) -> str:
    """'above' when `agent` is above every other agent of every folder on every measure; else which are not."""
    misses = []
    for f in folders:
        for other in _agents(f):
            if other == agent:
                continue
            for m in measures:
                if verdicts.side(values(f, agent, None, m), values(f, other, None, m)) != 1:
                    misses.append(f"{label_of(other)} ({f}, {m})")
    return "above" if not misses else "not above " + ", ".join(misses)


@generator
def vector_a_diff(
    folder: str,
    agent: str,
    other: str,
    setting: int | None = None,
    measure: str = "final",
    other_folder: str | None = None,
    epochs: int | None = None,
    digits: int = 0,
) -> str:
    """The difference of the seed means, agent minus other."""
    a, b = pair(folder, agent, other, setting, measure, other_folder, epochs)
    return num(float(a.mean() - b.mean()), digits)


@generator
def vector_a_best(folder: str, agents: Sequence[str] | None = None) -> str:
    """Per setting, the agent with the highest final mean and whether it is 'the best' or 'tied for the best'."""
    agents = list(agents or _agents(folder))
    groups: dict[tuple[str, str], list[int]] = {}
    for s in _settings(folder):
        top, word = verdicts.best({a: values(folder, a, s) for a in agents})
        groups.setdefault((top, word), []).append(s)
    return "; ".join(f"{label_of(a)} {w} in {_settings_words(ss)}" for (a, w), ss in groups.items())


@generator
def vector_a_trends(folder: str, agent: str) -> str:
    """The last-half trend rule per setting, grouped: 'flat in settings 1, 3 and 4; still rising in 2'."""
    groups: dict[str, list[int]] = {}
    for s in _settings(folder):
        groups.setdefault(verdicts.trend(curve(folder, agent, s)), []).append(s)
    if len(groups) == 1 and len(_settings(folder)) > 1:
        return f"{next(iter(groups))} in every setting"
    return "; ".join(f"{w} in {_settings_words(ss)}" for w, ss in groups.items())


@generator
def vector_a_trend(folder: str, agent: str, setting: int | None = None, start: int = 0) -> str:
    """The last-half trend rule ('still rising', 'flat', 'falling'), of epochs from `start` + 1 on."""
    return verdicts.trend(curve(folder, agent, setting)[:, start:])


# ---- Racetrack ----------------------------------------------------------------------------------------------


@generator
def vector_a_first_pass(folder: str, threshold: float, agents: Sequence[str] | None = None) -> str:
    """Table: per agent and setting, the first epoch at which the running mean over the final window of the
    seed-mean test-return curve passes `threshold` ('never' if it does not)."""
    agents = list(agents or _agents(folder))
    settings = _settings(folder)
    w = report.FINAL_WINDOW
    lines = [
        f"| first epoch the {w}-epoch running mean passes {threshold:g} | "
        + " | ".join(f"setting {s}" for s in settings)
        + " |",
        "|---|" + "---|" * len(settings),
    ]
    for a in agents:
        cells = []
        for s in settings:
            mean = np.nanmean(curve(folder, a, s), axis=0)
            running = np.convolve(mean, np.ones(w) / w, "valid")
            hit = np.nonzero(running > threshold)[0]
            cells.append(str(int(hit[0]) + w) if hit.size else "never")
        lines.append(f"| {label_of(a)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


@generator
def vector_a_worst_seed(folder: str, agent: str, setting: int | None = None) -> str:
    """The agent's lowest seed: its final return and its mean over the window of epochs before the final one."""
    c = curve(folder, agent, setting)
    w = report.FINAL_WINDOW
    final = c[:, -w:].mean(axis=1)
    i = int(np.argmin(final))
    seed = int(np.unique(table(folder)["seed"])[i])
    return (
        f"seed {seed}: {num(float(final[i]))} over the last {w} epochs, "
        f"{num(float(c[i, -2 * w : -w].mean()))} over the {w} before them"
    )


@generator
def vector_a_seeds_except_worst(folder: str, agent: str, setting: int | None = None) -> str:
    """The range of the agent's final returns over every seed but its lowest."""
    final = np.sort(values(folder, agent, setting))
    return f"{num(float(final[1]))} to {num(float(final[-1]))}"


# ---- Bunny World at the paper's budget ----------------------------------------------------------------------


def _blocks(folder: str, agent: str, block: int, setting: int | None = None, epochs: int | None = None) -> np.ndarray:
    """[seeds, blocks]: mean test return of consecutive `block`-epoch blocks."""
    c = curve(folder, agent, setting)
    if epochs is not None:
        c = c[:, :epochs]
    n = c.shape[1] // block
    return c[:, : n * block].reshape(c.shape[0], n, block).mean(axis=2)


def _corner(folder: str, agent: str, first: int | None = None) -> np.ndarray:
    """Per seed: the mean of w_corner over the last FINAL_WINDOW epochs, or over the first `first` epochs."""
    c = curve(folder, agent, None, "w_corner")
    return c[:, :first].mean(axis=1) if first else c[:, -report.FINAL_WINDOW :].mean(axis=1)


@generator
def vector_a_long_table(folder: str, block: int = 50, agents: Sequence[str] | None = None) -> str:
    """Table: per agent, final return, mean over the run, the seed-mean of each `block`-epoch block, and (for
    arbitrators that log it) the share of greedy test steps with w at a corner."""
    agents = list(agents or _agents(folder))
    finals = {a: values(folder, a) for a in agents}
    runs = {a: values(folder, a, measure="over_run") for a in agents}
    best_f = max(agents, key=lambda a: finals[a].mean())
    best_r = max(agents, key=lambda a: runs[a].mean())
    n = _blocks(folder, agents[0], block).shape[1]
    lines = [
        f"| agent | final (last {report.FINAL_WINDOW} epochs) | mean over the run | {block}-epoch means, "
        f"epochs 1-{block} ... {(n - 1) * block + 1}-{n * block} | w at a corner |",
        "|---|---|---|---|---|",
    ]
    for a in agents:
        f, r = stat(finals[a]), stat(runs[a])
        f = f"**{f}**" if a == best_f else f
        r = f"**{r}**" if a == best_r else r
        blocks = ", ".join(f"{v:.0f}" for v in _blocks(folder, a, block).mean(axis=0))
        corner = ""
        if not np.all(np.isnan(curve(folder, a, None, "w_corner"))):
            last, early = _corner(folder, a), _corner(folder, a, block)
            corner = (
                f"{100 * last.mean():.0f}% (per seed "
                + " / ".join(f"{100 * v:.0f}%" for v in last)
                + f"; {100 * early.mean():.0f}% over epochs 1-{block})"
            )
        lines.append(f"| {label_of(a)} | {f} | {r} | {blocks} | {corner} |")
    return "\n".join(lines)


@generator
def vector_a_block_range(folder: str, agent: str, block: int = 50, start: int = 1) -> str:
    """The range of an agent's `block`-epoch means from block `start` (0-based) on: seed means, then per seed."""
    b = _blocks(folder, agent, block)[:, start:]
    first, last = start * block + 1, (start + b.shape[1]) * block
    return (
        f"epochs {first}-{last}: {b.mean(axis=0).min():.0f}-{b.mean(axis=0).max():.0f} over seeds, "
        f"{b.min():.0f}-{b.max():.0f} per seed"
    )


@generator
def vector_a_blocks_higher(folder: str, agent: str, other: str, block: int = 50) -> str:
    """In how many `block`-epoch blocks the agent's seed-mean is higher than the other's."""
    a = _blocks(folder, agent, block).mean(axis=0)
    b = _blocks(folder, other, block).mean(axis=0)
    k = int(np.sum(a > b))
    return f"in every one of the {a.size} blocks" if k == a.size else f"in {k} of the {a.size} blocks"


@generator
def vector_a_window_table(rows: Sequence[Sequence[str]], epochs: int, block: int = 50) -> str:
    """Table over the first `epochs` epochs of each (folder, agent, label) row: final window, mean over them,
    `block`-epoch means; the highest mean of each column in bold."""
    w = report.FINAL_WINDOW
    vals = [(values(f, a, epochs=epochs), values(f, a, measure="over_run", epochs=epochs)) for f, a, _ in rows]
    best_f = int(np.argmax([v[0].mean() for v in vals]))
    best_r = int(np.argmax([v[1].mean() for v in vals]))
    lines = [
        f"| agent (epochs 1-{epochs}) | final (epochs {epochs - w + 1}-{epochs}) | mean over epochs 1-{epochs} "
        f"| {block}-epoch means |",
        "|---|---|---|---|",
    ]
    for i, ((f, a, label), (fin, run)) in enumerate(zip(rows, vals)):
        fc, rc = stat(fin), stat(run)
        fc = f"**{fc}**" if i == best_f else fc
        rc = f"**{rc}**" if i == best_r else rc
        blocks = ", ".join(f"{v:.0f}" for v in _blocks(f, a, block, epochs=epochs).mean(axis=0))
        lines.append(f"| {label} | {fc} | {rc} | {blocks} |")
    return "\n".join(lines)


@generator
def vector_a_corner(folder: str, agent: str = "gracias", first: int | None = None) -> str:
    """'78% over the last 15 epochs' (or '21% over epochs 1-50' with `first`): the share of greedy test steps
    with w at a corner (the w_corner metric), mean over seeds."""
    where = f"over epochs 1-{first}" if first else f"over the last {report.FINAL_WINDOW} epochs"
    return f"{100 * _corner(folder, agent, first).mean():.0f}% {where}"


@generator
def vector_a_test_sd(folder: str, agent: str) -> str:
    """The range over seeds of the epoch-to-epoch sd (ddof=1) of the test return over the last FINAL_WINDOW epochs."""
    sd = curve(folder, agent, None)[:, -report.FINAL_WINDOW :].std(axis=1, ddof=1)
    return f"{sd.min():.0f}-{sd.max():.0f}"


@generator
def vector_a_episodes_range(folder: str) -> str:
    """Training episodes finished per run over every run of the folder: 'min-max'."""
    ends = np.concatenate(
        [curve(folder, a, s, "train_episodes_total")[:, -1] for a in _agents(folder) for s in _settings(folder)]
    )
    return f"{ends.min():.0f}-{ends.max():.0f}"


@generator
def vector_a_episodes_means(folder: str) -> str:
    """Per agent, the mean over its runs of the training episodes finished: 'GRACIAS 441, GM-Q 420, ...'."""
    out = []
    for a in _agents(folder):
        ends = np.concatenate([curve(folder, a, s, "train_episodes_total")[:, -1] for s in _settings(folder)])
        out.append(f"{label_of(a)} {ends.mean():.0f}")
    return ", ".join(out)


# ---- limits.md ------------------------------------------------------------------------------------------------

_LIMIT_ROW = re.compile(
    r"^\| (?P<label>[^|]+?) \| (?P<mean>-?[\d.]+) \+- (?P<sd>[\d.]+) \| (?P<seeds>[^|]+?) \| "
    r"(?P<corner>[^|]*?) ?\|$"
)


@functools.cache
def _limits(folder: str) -> dict[str, dict]:
    """limits.md's rows keyed 'ddqn', 'gracias', 'gracias:alone:collect_food', 'gracias:constant:3.16228',
    'gracias:rule:2', each {mean, sd, seeds (array), corner (list of str)}."""
    labels = {}
    for name in ("gracias", "gmq", "arbiq", "ddqn"):
        labels[label_of(name)] = name
    rows: dict[str, dict] = {}
    with open(os.path.join(RESULTS, folder, "limits.md")) as f:
        for line in f:
            m = _LIMIT_ROW.match(line.strip())
            if not m:
                continue
            label = m.group("label")
            if label.endswith(" (learnt)"):
                key = labels[label[: -len(" (learnt)")]]
            else:
                owner, rest = label.split(" modules: ", 1)
                owner = labels[owner]
                if rest.endswith(" alone"):
                    key = f"{owner}:alone:{rest[: -len(' alone')]}"
                elif rest.startswith("constant w_pred/w_food = "):
                    key = f"{owner}:constant:{rest.split('= ')[1]}"
                elif rest.startswith("rule: avoid_predator within "):
                    key = f"{owner}:rule:{rest.split('within ')[1].split(',')[0]}"
                else:
                    raise ValueError(f"{folder}/limits.md: unknown row {label!r}")
            rows[key] = dict(
                mean=float(m.group("mean")),
                sd=float(m.group("sd")),
                seeds=np.asarray([float(v) for v in m.group("seeds").split(" / ")]),
                corner=[c.strip() for c in m.group("corner").split(" / ") if c.strip()],
            )
    if not rows:
        raise ValueError(f"{folder}/limits.md: no rows")
    return rows


def _limit_key(folder: str, key: str) -> str:
    """Resolve 'gracias:constant:best' to the constant weighting with the highest mean."""
    if key.endswith(":constant:best"):
        owner = key.split(":")[0]
        rows = _limits(folder)
        return max((k for k in rows if k.startswith(f"{owner}:constant:")), key=lambda k: rows[k]["mean"])
    if key not in _limits(folder):
        raise ValueError(f"{folder}/limits.md has no row {key!r}")
    return key


def _ratio(key: str) -> str:
    return f"{float(key.split(':')[-1]):.3g}"


@generator
def vector_a_limit(folder: str, key: str, how: str = "pm") -> str:
    """One row of limits.md: 'pm' (mean ± sd over seeds), 'mean', 'seeds', 'seed0' (the first seed), 'ratio' (a
    constant weighting's w_pred / w_food), 'corner' (per seed share of steps with w at a corner)."""
    k = _limit_key(folder, key)
    row = _limits(folder)[k]
    if how == "pm":
        return f"{row['mean']:.0f} ± {row['sd']:.0f}"
    if how == "mean":
        return f"{row['mean']:.0f}"
    if how == "seeds":
        return " / ".join(f"{v:.0f}" for v in row["seeds"])
    if how == "seed0":
        return f"{row['seeds'][0]:.0f}"
    if how == "ratio":
        return _ratio(k)
    if how == "corner":
        return " / ".join(row["corner"])
    if how == "corner0":
        return row["corner"][0]
    raise ValueError(f"how {how!r}: pm, mean, seeds, seed0, ratio, corner, corner0")


@generator
def vector_a_limit_side(folder: str, key: str, other: str, other_folder: str | None = None) -> str:
    """'above' / 'below' / 'within noise of' between two rows of limits.md, by their per-seed returns."""
    a = _limits(folder)[_limit_key(folder, key)]["seeds"]
    of = other_folder or folder
    b = _limits(of)[_limit_key(of, other)]["seeds"]
    return SIDE_WORDS[verdicts.side(a, b)]


@generator
def vector_a_limit_gap(folder: str, key: str, other: str) -> str:
    """The difference of two rows' means in limits.md (as printed there)."""
    rows = _limits(folder)
    return f"{rows[_limit_key(folder, key)]['mean'] - rows[_limit_key(folder, other)]['mean']:.0f}"


@generator
def vector_a_limit_seed_best(folder: str, owner: str = "gracias", seed: int = 0) -> str:
    """One seed's best constant weighting of `owner`'s modules: 'ratio: return'."""
    rows = _limits(folder)
    keys = [k for k in rows if k.startswith(f"{owner}:constant:")]
    k = max(keys, key=lambda k: rows[k]["seeds"][seed])
    return f"{rows[k]['seeds'][seed]:.0f}, at w_pred / w_food = {_ratio(k)}"


@generator
def vector_a_limits_table(folder: str, owner: str = "gracias") -> str:
    """The limits table on `owner`'s learnt modules: DDQN, the learnt arbitrator, every constant weighting, the
    distance rules and each module alone (mean ± sd over seeds, per seed)."""
    rows = _limits(folder)
    lines = [
        f"| policy on {label_of(owner)}'s learnt modules | return (mean ± sd over seeds) | per seed |",
        "|---|---|---|",
    ]
    best = _limit_key(folder, f"{owner}:constant:best")
    top = max(rows[k]["mean"] for k in rows)

    def add(label: str, key: str, extra: str = "") -> None:
        r = rows[key]
        cell = f"{r['mean']:.0f} ± {r['sd']:.0f}"
        cell = f"**{cell}**" if r["mean"] == top else cell
        lines.append(f"| {label} | {cell}{extra} | " + " / ".join(f"{v:.0f}" for v in r["seeds"]) + " |")

    if "ddqn" in rows:
        add("DDQN (its own network)", "ddqn")
    corner = rows[owner]["corner"]
    add(
        f"{label_of(owner)}'s learnt arbitrator",
        owner,
        f" (w at a corner in {' / '.join(corner)} of the steps, per seed)" if corner else "",
    )
    for k in sorted((k for k in rows if k.startswith(f"{owner}:constant:")), key=lambda k: float(k.split(":")[-1])):
        add(f"constant weighting, w_pred / w_food = {_ratio(k)}" + (" (the highest mean)" if k == best else ""), k)
    for k in sorted((k for k in rows if k.startswith(f"{owner}:rule:")), key=lambda k: float(k.split(":")[-1])):
        add(f"rule: avoid_predator within {k.split(':')[-1]}, else collect_food", k)
    for k in (k for k in rows if k.startswith(f"{owner}:alone:")):
        add(f"{k.split(':')[-1]} alone", k)
    return "\n".join(lines)


# ---- Bunny World's five settings and two scales at 500 episodes ---------------------------------------------


@generator
def vector_a_sens_table(folder: str, measure: str = "final", spread: bool = True, bold_best: bool = False) -> str:
    """Agents x settings, mean ± sd over seeds; `spread`: the range of the seed means over settings."""
    agents, settings = _agents(folder), _settings(folder)
    vals = {(a, s): values(folder, a, s, measure) for a in agents for s in settings}
    best = {s: max(agents, key=lambda a: vals[(a, s)].mean()) for s in settings}
    head = (
        "| agent | " + " | ".join(f"setting {s}" for s in settings) + (" | spread over settings |" if spread else " |")
    )
    lines = [head, "|---|" + "---|" * (len(settings) + bool(spread))]
    for a in agents:
        cells = [stat(vals[(a, s)]) for s in settings]
        cells = [f"**{c}**" if bold_best and best[s] == a else c for c, s in zip(cells, settings)]
        if spread:
            means = [vals[(a, s)].mean() for s in settings]
            cells.append(num(max(means) - min(means)))
        lines.append(f"| {label_of(a)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


@generator
def vector_a_behaviour_table(folder: str) -> str:
    """Per agent and setting, over the last FINAL_WINDOW epochs (seed means): test episode length, and each
    arbitrator's mean weights (collect_food / avoid_predator; Arbi-Q's: the share of steps it picks each)."""
    settings = _settings(folder)
    w = report.FINAL_WINDOW
    lines = [
        f"| last {w} epochs, seed means | " + " | ".join(f"setting {s}" for s in settings) + " |",
        "|---|" + "---|" * len(settings),
    ]

    def last(a: str, s: int, col: str) -> float:
        return float(np.nanmean(curve(folder, a, s, col)[:, -w:]))

    for a in _agents(folder):
        lines.append(
            f"| {label_of(a)}: test episode length | "
            + " | ".join(f"{last(a, s, 'test_length'):.0f}" for s in settings)
            + " |"
        )
    for a in _agents(folder):
        if a == "gmq":  # every weight fixed
            continue
        lines.append(
            f"| {label_of(a)}: w collect_food / avoid_predator | "
            + " | ".join(f"{last(a, s, 'w_collect_food'):.2f} / {last(a, s, 'w_avoid_predator'):.2f}" for s in settings)
            + " |"
        )
    return "\n".join(lines)


@generator
def vector_a_top_settings(folder: str, agent: str, k: int = 2, column: str = "final", lowest: bool = False) -> str:
    """The `k` settings with the agent's highest (or `lowest`) seed mean of the final return ('final') or of a
    metrics column over the last FINAL_WINDOW epochs ('test_length', 'w_avoid_predator', ...)."""
    settings = _settings(folder)
    if column == "final":
        score = {s: float(values(folder, agent, s).mean()) for s in settings}
    else:
        score = {s: float(np.nanmean(curve(folder, agent, s, column)[:, -report.FINAL_WINDOW :])) for s in settings}
    order = sorted(settings, key=lambda s: score[s] if lowest else -score[s])
    return _settings_words(order[:k])


@generator
def vector_a_column_range(folder: str, agent: str, column: str, digits: int = 2) -> str:
    """The range over settings of the seed mean of a metrics column over the last FINAL_WINDOW epochs."""
    vals = [float(np.nanmean(curve(folder, agent, s, column)[:, -report.FINAL_WINDOW :])) for s in _settings(folder)]
    return f"{num(min(vals), digits)}-{num(max(vals), digits)}"


@generator
def vector_a_env_param(folder: str, field: str, settings: Sequence[int] | None = None) -> str:
    """A Bunny World field as config.json's env_params record it: '`field=value`' (per setting when given)."""
    params = config(folder)["env_params"]
    if settings is None:
        values = {json.dumps(p[field]) for p in params.values()}
        if len(values) != 1:
            raise ValueError(f"{folder}: {field} differs between settings")
        return f"`{field}={values.pop()}`"
    return " / ".join(f"`{params[f'setting {s}'][field]}`" for s in settings)


@generator
def vector_a_rows_equal(folder: str, other: str, agents: Sequence[str], setting: int, other_setting: int) -> str:
    """Whether every metrics.csv row (every shared column but the setting) of these agents equals the other
    folder's: 'N of N per agent' or the count that differ."""
    ta, tb = table(folder), table(other)
    cols = [c for c in ta if c in tb and c != "setting"]
    counts = []
    for a in agents:
        ma = (ta["agent"] == a) & (ta["setting"] == setting)
        mb = (tb["agent"] == a) & (tb["setting"] == other_setting)
        ia = np.nonzero(ma)[0][np.lexsort((ta["epoch"][ma], ta["seed"][ma]))]
        ib = np.nonzero(mb)[0][np.lexsort((tb["epoch"][mb], tb["seed"][mb]))]
        if ia.size != ib.size:
            counts.append((0, max(ia.size, ib.size)))
            continue
        same = np.ones(ia.size, bool)
        for c in cols:
            x, y = ta[c][ia], tb[c][ib]
            if x.dtype.kind == "f":
                same &= (x == y) | (np.isnan(x) & np.isnan(y))
            else:
                same &= x == y
        counts.append((int(same.sum()), ia.size))
    if len({c for c in counts}) == 1:
        k, n = counts[0]
        return f"{k} of {n} rows per agent"
    return ", ".join(f"{label_of(a)} {k} of {n}" for a, (k, n) in zip(agents, counts)) + " rows"


@generator
def vector_a_two_settings_table(folder: str, other: str) -> str:
    """Every agent in two single-setting folders: final and mean over the run in each; each column's highest
    mean in bold."""
    (sa,), (sb,) = _settings(folder), _settings(other)  # a folder of several settings cannot be a column
    agents = _agents(folder)
    cols = [(folder, "final"), (folder, "over_run"), (other, "final"), (other, "over_run")]
    vals = {(a, i): values(f, a, None, m) for a in agents for i, (f, m) in enumerate(cols)}
    best = {i: max(agents, key=lambda a: vals[(a, i)].mean()) for i in range(len(cols))}
    lines = [
        f"| agent | setting {sa}: final (last {report.FINAL_WINDOW} epochs) | setting {sa}: mean over the run "
        f"| setting {sb}: final | setting {sb}: mean over the run |",
        "|---|---|---|---|---|",
    ]
    for a in agents:
        cells = [stat(vals[(a, i)]) for i in range(len(cols))]
        cells = [f"**{c}**" if best[i] == a else c for i, c in enumerate(cells)]
        lines.append(f"| {label_of(a)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


@generator
def vector_a_stays_over(folder: str, agent: str, threshold: float, setting: int | None = None) -> str:
    """'over 250 from epoch 9 on': the first epoch from which the seed-mean curve stays over `threshold`."""
    mean = np.nanmean(curve(folder, agent, setting), axis=0)
    above = mean > threshold
    for i in range(mean.size):
        if above[i:].all():
            return f"over {threshold:g} from epoch {i + 1} on"
    return f"not over {threshold:g} to the end"


@generator
def vector_a_block_means(folder: str, agent: str, block: int = 5, n: int = 4, setting: int | None = None) -> str:
    """The first `n` `block`-epoch means of the seed-mean curve: '87, 262, 362, 421, ...'."""
    b = _blocks(folder, agent, block, setting).mean(axis=0)
    return f"{block}-epoch means: " + ", ".join(f"{v:.0f}" for v in b[:n]) + (", ..." if b.size > n else "")


@generator
def vector_a_final_range(folders: Sequence[str], agents: Sequence[str]) -> str:
    """The range of these agents' final seed means over the folders: 'min-max'."""
    means = [values(f, a).mean() for f in folders for a in agents]
    return f"{min(means):.0f}-{max(means):.0f}"


@generator
def vector_a_trends_folders(folders: Sequence[str], agents: Sequence[str]) -> str:
    """Per agent, the last-half trend rule in each single-setting folder: 'GRACIAS flat / still rising, ...'."""
    return ", ".join(label_of(a) + " " + " / ".join(verdicts.trend(curve(f, a, None)) for f in folders) for a in agents)


@generator
def vector_a_sides(
    rows: Sequence[Sequence[str]], other: Sequence[str], epochs: int | None = None, measure: str = "final"
) -> str:
    """The one verdict word every (folder, agent) row gets against `other` (folder, agent), or each row's."""
    ref = values(other[0], other[1], None, measure, epochs)
    words = [SIDE_WORDS[verdicts.side(values(f, a, None, measure, epochs), ref)] for f, a in rows]
    if len(set(words)) == 1:
        return words[0]
    return ", ".join(f"{label_of(a)} {w}" for (f, a), w in zip(rows, words))


@generator
def vector_a_window() -> str:
    """The final window's length in epochs (experiments.report.FINAL_WINDOW)."""
    return str(report.FINAL_WINDOW)


@generator
def vector_a_test_episodes(folder: str) -> str:
    """Greedy test episodes per epoch: config.json's protocol, or an older folder's summary.md."""
    proto = config(folder).get("protocol") or {}
    if proto.get("test_episodes"):
        return str(proto["test_episodes"])
    return _from_summary_md(folder, r"(\d+) greedy test episodes per epoch", "test episodes")


@generator
def vector_a_summary_run_s(folder: str, agent: str) -> str:
    """An agent's training time in seconds: config.json's timing, or the Time table of an older summary.md."""
    timing = (config(folder).get("summary") or {}).get("timing") or {}
    if agent in timing:
        return f"{timing[agent]['run_s']:,.0f}"
    found = re.search(rf"^\| {re.escape(label_of(agent))} \| \d+ \| [\d.]+ \| ([\d.]+) \|", _summary_md(folder), re.M)
    if not found:
        raise ValueError(f"{folder}: no time for {agent}")
    return f"{float(found.group(1)):,.0f}"


@generator
def vector_a_limits_episodes(folder: str) -> str:
    """The greedy episodes per row and seed that limits.md says it ran."""
    with open(os.path.join(RESULTS, folder, "limits.md")) as f:
        found = re.search(r"(\d+) greedy episodes per row and seed", f.read())
    if not found:
        raise ValueError(f"{folder}/limits.md: no episode count")
    return found.group(1)


@generator
def vector_a_limit_sides(folder: str, prefixes: Sequence[str], other: str) -> str:
    """The one verdict word every limits.md row starting with one of `prefixes` gets against row `other`, or
    the rows that differ from the most common word."""
    rows = _limits(folder)
    ref = rows[_limit_key(folder, other)]["seeds"]
    words = {k: SIDE_WORDS[verdicts.side(rows[k]["seeds"], ref)] for k in rows if k.startswith(tuple(prefixes))}
    common_word = max(set(words.values()), key=list(words.values()).count)
    odd = [k for k, w in words.items() if w != common_word]
    return common_word if not odd else common_word + " (except " + ", ".join(f"{k}: {words[k]}" for k in odd) + ")"

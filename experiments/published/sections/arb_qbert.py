"""docs/results.md: the arbitrators (DDPG, TD3, SAC) on Racetrack and Bunny World, SAC's target entropy, what
limits the modular agents at 500 episodes (limits.md), and Qbert on RAM against the random policy.

A row spec names one agent of one folder: [folder, agent, label] (label optional: the agent's label). A pair
spec: [label, folder_a, agent_a, folder_b, agent_b] (a minus b). Shares of greedy test steps with w at a corner
(`w_corner`) and mean weights are over each run's final window (report.FINAL_WINDOW epochs), as compare_runs.
"""

from __future__ import annotations

import json
import os
import re
import warnings
from collections.abc import Sequence

import numpy as np

from experiments import report, verdicts
from experiments.diagnostics import compare_runs
from experiments.presets import plural
from experiments.published.core import generator
from experiments.published.sections.common import (
    RESULTS,
    SIDE_WORDS,
    config,
    curve,
    finals,
    meta,
    num,
    over_runs,
    stat,
    table,
    values,
)
from gracias_jax.agents import label_of

W = report.FINAL_WINDOW


# ---- helpers ------------------------------------------------------------------------------------------------


def _settings(folder: str, settings: Sequence[int] | None) -> list[int]:
    return list(settings) if settings else report.settings_of(table(folder))


def _label(label: str, folder: str) -> str:
    """A row's label with '{seeds}' replaced by the folder's seed count."""
    return label.replace("{seeds}", str(len(set(table(folder)["seed"]))))


def _row(spec: Sequence) -> tuple[str, str, str]:
    folder, agent = spec[0], spec[1]
    return folder, agent, _label(spec[2], folder) if len(spec) > 2 else label_of(agent)


def _has(folder: str, agent: str, setting: int) -> bool:
    t = table(folder)
    return bool(((t["agent"] == agent) & (t["setting"] == setting)).any())


def _corner(folder: str, agent: str, setting: int | None = None) -> float:
    """The mean over seeds of each run's w_corner over its final window (NaN: no modules to weigh)."""
    c = curve(folder, agent, setting, "w_corner")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(np.nanmean(np.nanmean(c[:, -W:], axis=1)))


def _pct(x: float) -> str:
    return "" if not np.isfinite(x) else f"{100 * x:.1f}%"


def _only(folder: str, setting: int | None) -> int:
    if setting is not None:
        return setting
    settings = report.settings_of(table(folder))
    if len(settings) != 1:
        raise ValueError(f"{folder} has settings {settings}: name one")
    return settings[0]


def _mean_w(folder: str, agent: str, setting: int | None = None) -> np.ndarray:
    return compare_runs.mean_weights(table(folder), agent, _only(folder, setting))


def _map_w(folder: str, agent: str, setting: int | None = None) -> np.ndarray:
    return compare_runs.map_distance(os.path.join(RESULTS, folder), agent, _only(folder, setting))


def _mean_se(values: np.ndarray, digits: int = 1) -> str:
    values = np.asarray(values, float)
    return f"{num(values.mean(), digits)} ± {num(values.std(ddof=1) / np.sqrt(values.size), digits)}"


def _compare(a: np.ndarray, b: np.ndarray) -> tuple[float, str, str]:
    """(mean a - mean b, '+0.6 SE', 'above' / 'below' / 'within noise of')."""
    d, _ = verdicts.difference(a, b)
    return d, report.in_ses(a, b), SIDE_WORDS[verdicts.side(a, b)]


def _random(random_folder: str) -> dict:
    with open(os.path.join(RESULTS, random_folder, "random_policy.json")) as f:
        return json.load(f)


def _and(words: Sequence[str]) -> str:
    words = list(words)
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]


# ---- run tables -------------------------------------------------------------------------------------------


@generator
def arb_qbert_table(rows: Sequence[Sequence], settings: Sequence[int], se: bool = False) -> str:
    """Rows of [folder, agent, label] ('{seeds}' in a label: the seed count): per setting the final return, the
    mean over the run (mean ± sd, or ± SE with `se`), the w_corner share, and with `se` the mean w per module and
    the weight map's |w - 0.5|."""
    cols = ["final", "mean over the run", "w at a corner"] + (["mean w", "map abs(w - 0.5)"] if se else [])
    head = " | ".join(f"setting {s}: {c}" for s in settings for c in cols)
    lines = [f"| agent | {head} |", "|---" * (1 + len(cols) * len(settings)) + "|"]
    for spec in rows:
        folder, agent, label = _row(spec)
        cells = []
        for s in settings:
            if not _has(folder, agent, s):
                cells += [""] * len(cols)
                continue
            spread = _mean_se if se else (lambda v: stat(v))
            cells += [
                spread(finals(folder, agent, s)),
                spread(over_runs(folder, agent, s)),
                _pct(_corner(folder, agent, s)),
            ]
            if se:
                for x in (_mean_w(folder, agent, s), _map_w(folder, agent, s)):
                    cells.append("" if np.all(np.isnan(x)) else " / ".join(f"{y:.2f}" for y in x))
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


@generator
def arb_qbert_diff_table(
    rows: Sequence[Sequence], settings: Sequence[int], measures: Sequence[str] = ("final", "over_run")
) -> str:
    """Rows of [label, folder_a, agent_a, folder_b, agent_b] ('{seeds}': folder_a's seed count): per measure and
    setting, a minus b, in SE of the difference, and the verdict word (above / below / within noise)."""
    names = {"final": "final", "over_run": "mean over the run"}
    head = " | ".join(f"setting {s}: {names[m]}" for m in measures for s in settings)
    lines = [f"| a minus b | {head} |", "|---" * (1 + len(measures) * len(settings)) + "|"]
    for label, fa, aa, fb, ab in rows:
        cells = []
        for m in measures:
            for s in settings:
                d, ses, word = _compare(values(fa, aa, s, m), values(fb, ab, s, m))
                cells.append(f"{d:+.1f} ({ses}): {'within noise' if word == 'within noise of' else word}")
        lines.append(f"| {_label(label, fa)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


@generator
def arb_qbert_diff_count(
    rows: Sequence[Sequence], settings: Sequence[int], measures: Sequence[str] = ("final", "over_run")
) -> str:
    """The verdict words of `arb_qbert_diff_table`'s cells, counted: 'below in 7 of the 8 cells, within noise in 1'."""
    words = [
        _compare(values(fa, aa, s, m), values(fb, ab, s, m))[2].replace("within noise of", "within noise")
        for _, fa, aa, fb, ab in rows
        for m in measures
        for s in settings
    ]
    counts = sorted(((words.count(w), w) for w in set(words)), reverse=True)
    first_n, first = counts[0]
    rest = [f"{w} in {n}" for n, w in counts[1:]]
    return ", ".join([f"{first} in {first_n} of the {len(words)} cells", *rest])


# ---- inline comparisons -----------------------------------------------------------------------------------


@generator
def arb_qbert_gap(
    folder: str,
    agent: str,
    other: str,
    setting: int | None = None,
    other_folder: str | None = None,
    measure: str = "final",
) -> str:
    """'+7.1 (+0.6 SE)': agent's seed mean minus other's, and that in standard errors of the difference."""
    d, ses, _ = _compare(
        values(folder, agent, setting, measure), values(other_folder or folder, other, setting, measure)
    )
    return f"{d:+.1f} ({ses})"


@generator
def arb_qbert_repeat(folder: str, other_folder: str, setting: int | None = None, measure: str = "final") -> str:
    """Each agent both folders ran, this folder minus the other (a repeat): 'GRACIAS +66.5 (+2.4 SE: above),
    ...', then how many differ beyond noise by the two-SE rule."""
    common = [a for a in report.agents_of(table(folder)) if a in report.agents_of(table(other_folder))]
    parts, beyond, untested = [], 0, 0
    for a in common:
        x, y = values(folder, a, setting, measure), values(other_folder, a, setting, measure)
        d, ses, word = _compare(x, y)
        side = verdicts.side(x, y)
        beyond += side in (1, -1)
        untested += side is None  # one seed: no SE, so neither within nor beyond noise
        parts.append(f"{label_of(a)} {d:+.1f} ({ses}: {'within noise' if word == 'within noise of' else word})")
    tail = f"; {beyond} of the {len(common)} beyond noise"
    return ", ".join(parts) + tail + (f" ({untested} untested: one seed)" if untested else "")


@generator
def arb_qbert_against(
    rows: Sequence[Sequence], other: Sequence, setting: int | None = None, measure: str = "final"
) -> str:
    """Each row ([folder, agent, label]) against one other row: 'DDPG below (-3.2 SE), TD3 below (-5.0 SE), ...'."""
    of, oa, _ = _row(other)
    b = values(of, oa, setting, measure)
    out = []
    for spec in rows:
        f, a, label = _row(spec)
        _, ses, word = _compare(values(f, a, setting, measure), b)
        out.append(f"{label} {'within noise' if word == 'within noise of' else word} ({ses})")
    return ", ".join(out)


@generator
def arb_qbert_pairs(rows: Sequence[Sequence], setting: int | None = None, measure: str = "final") -> str:
    """Every pair of the rows ([folder, agent, label]) that differs by the two-SE rule, the higher first, then
    how many pairs are within noise."""
    specs = [_row(r) for r in rows]
    vals = [(label, values(f, a, setting, measure)) for f, a, label in specs]
    differ, same, untested = [], 0, 0
    for i in range(len(vals)):
        for j in range(i + 1, len(vals)):
            (la, a), (lb, b) = vals[i], vals[j]
            if a.mean() < b.mean():
                (la, a), (lb, b) = (lb, b), (la, a)
            d, ses, _ = _compare(a, b)
            side = verdicts.side(a, b)
            if side == 1:
                differ.append(f"{la} above {lb} ({d:+.1f}, {ses})")
            elif side is None:  # no SE: a pair with one seed is not "within noise", it is not tested
                untested += 1
            else:
                same += 1
    if untested:
        if untested == len(vals) * (len(vals) - 1) // 2:
            return f"no pair tested: one seed, no SE ({plural(untested, 'pair')})"
        same_words = [f"{plural(same, 'pair')} within noise"] if same else []
        return "; ".join([*differ, *same_words, f"{plural(untested, 'pair')} untested (one seed)"])
    if not differ:
        return f"every pair within noise ({same} pairs)"
    rest = f"; the other {same} pairs within noise" if same else ""
    return "; ".join(differ) + rest


@generator
def arb_qbert_corners(folder: str, agent: str, settings: Sequence[int] | None = None) -> str:
    """'7.7% / 9.6%': the w_corner share of the agent's greedy test steps, per setting."""
    return " / ".join(_pct(_corner(folder, agent, s)) for s in _settings(folder, settings))


@generator
def arb_qbert_mean_w(folder: str, agent: str, setting: int | None = None, sep: str = " / ") -> str:
    """The mean greedy w per module over the final window and the seeds, e.g. '0.50 / 0.45'."""
    return sep.join(f"{w:.2f}" for w in _mean_w(folder, agent, setting))


@generator
def arb_qbert_map_w(folder: str, agent: str, setting: int | None = None) -> str:
    """Per module: the final weight map's visit-weighted |w - 0.5| (compare_runs.map_distance), e.g. '0.19 / 0.14'."""
    return " / ".join(f"{w:.2f}" for w in _map_w(folder, agent, setting))


@generator
def arb_qbert_range(rows: Sequence[Sequence], settings: Sequence[int], what: str) -> str:
    """'min-max' over the rows and settings of 'corner' (the w_corner share), 'map' (the weight map's
    |w - 0.5|) or 'off_middle' (the largest |mean w - 0.5| of a module)."""
    xs = []
    for spec in rows:
        folder, agent, _ = _row(spec)
        for s in settings:
            if what == "corner":
                xs.append(_corner(folder, agent, s))
            elif what == "map":
                xs += list(_map_w(folder, agent, s))
            elif what == "off_middle":
                xs.append(float(np.max(np.abs(_mean_w(folder, agent, s) - 0.5))))
            else:
                raise ValueError(f"range {what!r}: corner, map or off_middle")
    lo, hi = min(xs), max(xs)
    if what == "corner":
        return f"{100 * lo:.1f}-{100 * hi:.1f}%"
    if what == "off_middle":
        return f"{hi:.2f}"
    return f"{lo:.2f}-{hi:.2f}"


@generator
def arb_qbert_capped(folders: Sequence[str], agent: str, share: float = 0.95) -> str:
    """How many runs of the folders end (final window) with a mean test length of at least `share` of the step
    cap (env_params max_steps_in_episode), and the range of those runs' final returns."""
    n = hit = 0
    ends: list[float] = []
    cap = None
    for folder in folders:
        for s in report.settings_of(table(folder)):
            cap = config(folder)["env_params"][f"setting {s}"]["max_steps_in_episode"]
            lengths = curve(folder, agent, s, "test_length")[:, -W:].mean(axis=1)
            fin = finals(folder, agent, s)
            n += lengths.size
            at = lengths >= share * cap
            hit += int(at.sum())
            ends += list(fin[at])
    return (
        f"{hit} of the {n} runs end with a mean test length of at least {share:.0%} of the {cap}-step cap "
        f"over their last {W} epochs (their finals {num(min(ends))} to {num(max(ends))})"
    )


@generator
def arb_qbert_paper_share(folder: str) -> str:
    """'25% of the paper's 2000 episodes' (config.json's budget)."""
    m = meta(folder)
    paper = m.get("budget_episodes", m.get("paper_episodes"))
    return f"{100 * m['episodes'] / paper:.3g}% of the paper's {paper} episodes"


# ---- bunny_limits (limits.md) -----------------------------------------------------------------------------


def _limits(folder: str) -> dict[str, tuple[str, np.ndarray]]:
    """limits.md's rows: policy -> (its 'mean +- std' cell, per-seed returns)."""
    out = {}
    with open(os.path.join(RESULTS, folder, "limits.md")) as f:
        for line in f:
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if len(cells) >= 3 and "+-" in cells[1]:
                out[cells[0]] = (cells[1].replace("+-", "±"), np.array([float(x) for x in cells[2].split("/")]))
    return out


def _limit_rows(folder: str, agent: str, kind: str) -> list[str]:
    prefix = {"constant": f"{agent} modules: constant ", "rule": f"{agent} modules: rule: "}[kind]
    return [p for p in _limits(folder) if p.startswith(prefix)]


def _resolve(folder: str, policy: str) -> str:
    """A limits.md policy, or 'AGENT best constant' / 'AGENT best rule' (the row of highest mean)."""
    m = re.fullmatch(r"(.+) best (constant|rule)", policy)
    if not m:
        if policy not in _limits(folder):
            raise ValueError(f"{folder}/limits.md has no policy {policy!r}")
        return policy
    rows = _limit_rows(folder, m.group(1), m.group(2))
    return max(rows, key=lambda p: _limits(folder)[p][1].mean())


def _policy_words(policy: str) -> str:
    return policy.split(": ", 1)[1].replace("constant ", "").replace("rule: ", "")


@generator
def arb_qbert_limit(folder: str, policy: str, name: bool = False) -> str:
    """A limits.md row's return (mean ± std over seeds), e.g. '364 ± 62'; `name`: with the policy, in code."""
    p = _resolve(folder, policy)
    value = _limits(folder)[p][0]
    return f"`{_policy_words(p)}`: {value}" if name else value


@generator
def arb_qbert_limit_side(folder: str, policy: str, other: str) -> str:
    """'above', 'below' or 'within noise of' (two-SE rule on limits.md's per-seed returns), with the SE."""
    a, b = _limits(folder)[_resolve(folder, policy)][1], _limits(folder)[_resolve(folder, other)][1]
    _, ses, word = _compare(a, b)
    return f"{word} ({ses})"


@generator
def arb_qbert_limit_episodes(folder: str) -> str:
    """The greedy episodes per row and seed of limits.md."""
    with open(os.path.join(RESULTS, folder, "limits.md")) as f:
        return re.search(r"(\d+) greedy episodes per row and seed", f.read()).group(1)


# ---- claims -----------------------------------------------------------------------------------------------


@generator
def arb_qbert_claim_tally(folder: str) -> str:
    """How the folder's claims come out (experiments.diagnostics.claims): 'every one of the 6 claims tested
    here is unclear', or the count per verdict."""
    from experiments.diagnostics import claims as claims_code

    found = claims_code.folder_claims(os.path.join(RESULTS, folder))
    counts: dict[str, int] = {}
    for c in found:
        counts[c.verdict] = counts.get(c.verdict, 0) + 1
    if len(counts) == 1:
        return f"every one of the {len(found)} claims tested here is {next(iter(counts))}"
    return _and([f"{n} {v}" for v, n in counts.items()]) + f" of the {len(found)} claims tested here"


# ---- Qbert ------------------------------------------------------------------------------------------------


@generator
def arb_qbert_steps(folder: str) -> str:
    """A step-budgeted run: '1,000,000 env steps per run (25 epochs x 40,000), 3 seeds, 10 greedy test games per
    epoch' (metrics.csv and config.json)."""
    t = table(folder)
    total = int(t["env_steps"].max())
    epochs = int(t["epoch"].max())
    return (
        f"{total:,} env steps per run ({epochs} epochs x {total // epochs:,}), {plural(len(set(t['seed'])), 'seed')}, "
        f"{meta(folder)['test_episodes']} greedy test games per epoch"
    )


@generator
def arb_qbert_random(random_folder: str, how: str = "pm") -> str:
    """The random policy's test return: 'pm' (mean ± SE over its epochs), 'mean', 'epochs' or 'games'."""
    r = _random(random_folder)
    if how == "pm":
        return f"{num(r['test_return_mean'])} ± {num(r['test_return_se'])}"
    if how == "mean":
        return num(r["test_return_mean"])
    if how == "epochs":
        return str(r["epochs"])
    if how == "games":
        return str(r["games_per_epoch"])
    raise ValueError(f"random {how!r}: pm, mean, epochs or games")


@generator
def arb_qbert_qbert_table(folder: str, random_folder: str) -> str:
    """Qbert: per agent the final return (mean ± sd) and per seed, the mean over the run, the mean greedy w per
    module and the w_corner share (final window), the test games' length (final window), training time per run
    and env-steps/s; then the random policy's return (mean ± SE over its epochs)."""
    m = meta(folder)
    modules = [c[2:] for c in compare_runs.weight_columns(table(folder))]
    lines = [
        f"| agent | final return | per seed | mean over the run | w over the last {W} epochs "
        f"({', '.join(modules)}) | w at a corner | test game length | training time per run | env-steps/s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for a in report.agents_of(table(folder)):
        w = _mean_w(folder, a)
        wcell = "-" if np.all(np.isnan(w)) else ", ".join(f"{x:.2f}" for x in w)
        corner = _pct(_corner(folder, a)) or "-"
        length = float(np.mean(curve(folder, a, None, "test_length")[:, -W:]))
        t = m["timing"][a]
        lines.append(
            f"| {label_of(a)} | {stat(finals(folder, a))} | {stat(finals(folder, a), 'seeds')} | "
            f"{stat(over_runs(folder, a), 'mean')} | {wcell} | {corner} | {length:.0f} | "
            f"{num(t['run_s'] / t['runs'])} s | {t['steps_per_s']:,.0f} |"
        )
    lines.append(f"| random policy | {arb_qbert_random(random_folder)} (SE) | | | | | | | |")
    return "\n".join(lines)


@generator
def arb_qbert_learners(folder: str, random_folder: str, agent: str | None = None) -> str:
    """'every agent learns', or which do and which do not (verdicts.learns against the random policy's epochs);
    with `agent`, 'GM-Q learns' or 'GM-Q does not learn'."""
    rand = np.asarray(_random(random_folder)["per_epoch"], float)
    if agent is not None:
        if finals(folder, agent).size < 2:  # no SE: it neither learns nor does not, by the rule
            return f"{label_of(agent)} untested (one seed)"
        return f"{label_of(agent)} {'learns' if verdicts.learns(finals(folder, agent), rand) else 'does not learn'}"
    agents = report.agents_of(table(folder))
    one = [label_of(a) for a in agents if finals(folder, a).size < 2]
    yes = [label_of(a) for a in agents if verdicts.learns(finals(folder, a), rand)]
    no = [label_of(a) for a in agents if label_of(a) not in yes + one]
    if one == [label_of(a) for a in agents]:
        return "no agent tested: one seed each, no SE"
    if not one:
        if not no:
            return "every agent learns"
        return (f"{_and(yes)} learn" if yes else "none learns") + f"; {_and(no)} not"
    words = [f"{_and(yes)} learn{'s' if len(yes) == 1 else ''}"] if yes else []
    words += [f"{_and(no)} {'does' if len(no) == 1 else 'do'} not"] if no else []
    return "; ".join([*words, f"{_and(one)} untested (one seed)"])


@generator
def arb_qbert_learn_margins(folder: str, random_folder: str) -> str:
    """Each agent's final return minus the random policy's, in SE of the difference: 'GRACIAS +2.3 SE, ...'."""
    rand = np.asarray(_random(random_folder)["per_epoch"], float)
    return ", ".join(f"{label_of(a)} {report.in_ses(finals(folder, a), rand)}" for a in report.agents_of(table(folder)))


@generator
def arb_qbert_seeds_above(folder: str, random_folder: str) -> str:
    """verdicts.every_seed_above against the random policy's mean: which agents have every seed above it, and
    each seed that is not (its window mean and how many window SEs above)."""
    threshold = _random(random_folder)["test_return_mean"]
    good, bad = [], []
    for a in report.agents_of(table(folder)):
        windows = curve(folder, a)[:, -W:]
        ok = verdicts.every_seed_above(windows, threshold)
        if all(ok):
            good.append(label_of(a))
        for seed, (row, fine) in enumerate(zip(windows, ok)):
            if not fine:
                se = row.std(ddof=1) / np.sqrt(row.size)
                z = (row.mean() - threshold) / se
                bad.append(
                    f"{label_of(a)}'s seed {seed} ({num(row.mean())} ± {num(se)}, mean ± SE of its window: "
                    f"{abs(z):.1f} SE {'above' if z >= 0 else 'below'} {num(threshold)})"
                )
    if not bad:
        return "every seed of every agent is above it"
    return (f"every seed of {_and(good)} is above it; " if good else "") + _and(bad) + " is not"


@generator
def arb_qbert_low_epochs(folder: str, agent: str, seed: int, at_most: float) -> str:
    """'125 or less in 9 of its last 15 epochs': how often one seed's test return is at most `at_most`."""
    row = curve(folder, agent)[seed, -W:]
    return f"{num(at_most, 0)} or less in {int((row <= at_most).sum())} of its last {W} epochs"


@generator
def arb_qbert_trends(folder: str, setting: int | None = None) -> str:
    """Each agent's trend word (verdicts.trend): 'GRACIAS still rising, GM-Q flat, ...'."""
    return ", ".join(
        f"{label_of(a)} {verdicts.trend(curve(folder, a, setting))}" for a in report.agents_of(table(folder))
    )


@generator
def arb_qbert_epoch1(folder: str, agent: str, how: str = "mean") -> str:
    """The first test epoch's return of an agent over seeds ('mean', 'range'; see common.stat), no decimals."""
    return stat(curve(folder, agent)[:, 0], how, 0)


@generator
def arb_qbert_noise(folder: str, agent: str, other: str, measure: str = "final") -> str:
    """Two standard errors of the difference agent - other: how large a difference must be to count."""
    _, se = verdicts.difference(values(folder, agent, None, measure), values(folder, other, None, measure))
    return f"{verdicts.NOISE_SE * se:.0f}"


@generator
def arb_qbert_best(folder: str, setting: int | None = None) -> str:
    """'Arbi-Q (tied for the best)': the highest final seed mean and its word (verdicts.best)."""
    samples = {a: finals(folder, a, setting) for a in report.agents_of(table(folder))}
    top, word = verdicts.best(samples)
    return f"{label_of(top)} ({word})"


@generator
def arb_qbert_w_range(folder: str, agent: str, setting: int | None = None) -> str:
    """'0.56-0.64': the range over modules of the mean greedy w."""
    w = _mean_w(folder, agent, setting)
    return f"{w.min():.2f}-{w.max():.2f}"


@generator
def arb_qbert_train_total(folder: str) -> str:
    """'12 runs, 16,978 s of training in all': the runs and the sum of their training times (config.json)."""
    timing = meta(folder)["timing"]
    return (
        f"{sum(t['runs'] for t in timing.values())} runs, "
        f"{sum(t['run_s'] for t in timing.values()):,.0f} s of training in all"
    )


@generator
def arb_qbert_projection(folder: str, steps: int, cores: int = 2) -> str:
    """The training time, at the folder's measured rate, of the same grid at `steps` env steps per run, spread
    over `cores` cores: '2,000,000 env steps per run would take about 4.7 h of 2 cores'."""
    timing = meta(folder)["timing"]
    done = int(table(folder)["env_steps"].max())
    hours = sum(t["run_s"] for t in timing.values()) * steps / done / cores / 3600
    return f"{steps:,} env steps per run would take about {hours:.1f} h of {cores} cores"


@generator
def arb_qbert_window() -> str:
    """The final window's length in epochs (report.FINAL_WINDOW)."""
    return str(W)

"""Generators of docs/results.md's MO-Gymnasium sections (Deep Sea Treasure, the preference front, resource-
gathering, minecart, four-room) and of its claims part (the vector domains across issue 22, the paper's claims).

Everything is read from committed folders under docs/results/ (metrics.csv, config.json) through
sections/common.py; the discounted Deep Sea Treasure front is computed from the true front the front folder
records (its treasures and their distances), with the discount the runs trained at (config.json), no JAX.
"""

from __future__ import annotations

import collections
from collections.abc import Sequence
from typing import Any

import numpy as np

from experiments import report, verdicts
from experiments.front import hypervolume
from experiments.published.core import generator
from experiments.published.sections.common import claims_code, config, curve, finals, meta, num, over_runs, stat, table
from gracias_jax.agents import label_of

FRONT = "front-dst-200x3"  # the folder whose config.json records Deep Sea Treasure's (convex) true front
TOL = 1e-4  # two returns count as equal below this (float32 sums of one-decimal rewards)


# ---- reading ----------------------------------------------------------------------------------------------


def _agents(folder: str) -> list[str]:
    return report.agents_of(table(folder))


def _agent_configs(folder: str) -> dict[str, dict[str, Any]]:
    """Per agent: its training config (config.json's "agents"; the older folders keep it under "config")."""
    c = config(folder)
    agents = c.get("agents")
    return agents if isinstance(agents, dict) else c["config"]


def _gamma(folders: Sequence[str]) -> float:
    values = {(a["module_gamma"], a["arbitrator_gamma"]) for f in folders for a in _agent_configs(f).values()}
    if len(values) != 1 or len(set(next(iter(values)))) != 1:
        raise ValueError(f"{folders}: the runs trained at different discounts {sorted(values)}")
    return float(next(iter(values))[0])


def _optimum(folder: str, setting: int = 1) -> float:
    return float(meta(folder)["optimum"][str(setting)])


def _front(folder: str = FRONT) -> dict[str, Any]:
    return meta(folder)["front"]


def _true_front(folder: str = FRONT) -> np.ndarray:
    return np.asarray(_front(folder)["true_front"], float)  # [(treasure, -steps)]


def _treasures(values: Sequence[float]) -> str:
    return ", ".join(num(v) for v in sorted(values))


def _and(words: Sequence[str]) -> str:
    words = list(words)
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]


def _discounted_front(gamma: float) -> np.ndarray:
    """The true front's points whose discounted vector return is optimal for some linear preference (the
    convex coverage set at discount `gamma`): treasure T reached at step t pays gamma^(t-1) T, and the time
    objective's -1 a step sums to -(1 - gamma^t) / (1 - gamma)."""
    front = _true_front()
    steps = -front[:, 1]
    vectors = np.stack([gamma ** (steps - 1) * front[:, 0], -(1 - gamma**steps) / (1 - gamma)], axis=1)
    keep = set()
    for w in np.linspace(0.0, 1.0, 10_001):  # every preference (w, 1 - w), finely
        keep.add(int(np.argmax(vectors @ np.array([w, 1 - w]))))
    return front[sorted(keep)]


def _point_label(point: Sequence[float] | None, folder: str) -> str:
    """'treasure T' for a point on the true front, 'none' for a game that never arrives, 'off' otherwise."""
    if point is None:
        return "diverged"
    front = _true_front(folder)
    hit = np.nonzero(np.all(np.abs(front - np.asarray(point)) < TOL, axis=1))[0]
    if len(hit):
        return num(front[hit[0], 0])
    return (
        "none"
        if abs(point[0]) < TOL and point[1] <= -config(folder)["env_params"]["setting 1"]["max_steps_in_episode"] + TOL
        else "off"
    )


def _points(folder: str, agent: str) -> list[list[Any]]:
    """[seed][preference] points of one agent."""
    pts = _front(folder)["agents"][agent]
    keys = sorted(pts, key=int)
    return [[pts[k][s] for k in keys] for s in range(len(pts[keys[0]]))]


def _hypervolumes(folder: str, agent: str) -> np.ndarray:
    ref = np.asarray(_front(folder)["reference_point"], float)
    return np.array([hypervolume(np.array([p for p in seed if p is not None]), ref) for seed in _points(folder, agent)])


# ---- the discount these runs trained at -------------------------------------------------------------------


@generator
def mo_claims_gamma(folders: Sequence[str]) -> str:
    """The one discount (module_gamma = arbitrator_gamma) every agent of these folders trained at."""
    return f"{_gamma(folders):g}"


@generator
def mo_claims_discounted(what: str, folders: Sequence[str] = (FRONT,), weights: Sequence[float] = (1.0, 1.0)) -> str:
    """Deep Sea Treasure's convex map at the folders' training discount: 'treasures' of its discounted
    convex front, their 'count', the 'dropped' treasures, the undiscounted 'hypervolume' of its points, or the
    'best' treasure for the global reward `weights` and its undiscounted 'best_return'."""
    gamma = _gamma(folders)
    kept = _discounted_front(gamma)
    front = _true_front()
    if what == "treasures":
        return _and([num(t) for t in sorted(kept[:, 0])])
    if what == "count":
        return str(len(kept))
    if what == "dropped":
        return _treasures([t for t in front[:, 0] if t not in kept[:, 0]])
    if what == "hypervolume":
        return num(hypervolume(kept, np.asarray(_front()["reference_point"], float)))
    steps = -front[:, 1]
    discounted = (gamma ** (steps - 1) * front[:, 0]) * weights[0] - (1 - gamma**steps) / (1 - gamma) * weights[1]
    best = front[int(np.argmax(discounted))]
    if what == "best":
        return num(best[0])
    if what == "best_return":
        return num(best @ np.asarray(weights))
    raise ValueError(f"mo_claims_discounted {what!r}: treasures, count, dropped, hypervolume, best, best_return")


# ---- one folder's numbers ---------------------------------------------------------------------------------


@generator
def mo_claims_optimum(folder: str, setting: int = 1) -> str:
    """The best undiscounted global return the folder's config.json records for a setting."""
    return f"{_optimum(folder, setting):g}"


def _range(values: np.ndarray, digits: int = 1) -> str:
    """'0.6-1.4', '-20.5 to -16.5' (a negative end), or one number when both ends agree."""
    lo, hi = num(float(np.min(values)), digits), num(float(np.max(values)), digits)
    if lo == hi:
        return lo
    return f"{lo} to {hi}" if float(np.min(values)) < 0 else f"{lo}-{hi}"


def _trend(curves: np.ndarray) -> str:
    """verdicts.trend, except that a curve constant over its last half (every slope 0 but for float noise,
    whose standard error is 0 too) is 'flat'."""
    if np.all(np.abs(verdicts.last_half_slopes(curves)) < 1e-9):
        return "flat"
    return verdicts.trend(curves)


def _slope(folder: str, agent: str, digits: int) -> str:
    slopes = verdicts.last_half_slopes(curve(folder, agent))
    se = slopes.std(ddof=1) / np.sqrt(slopes.size)
    return f"{slopes.mean():+.{digits}f} ± {se:.{digits}f}"


def _last_half(folder: str) -> int:
    epochs = int(table(folder)["epoch"].max())
    return epochs - epochs // 2


def _column(folder: str, agent: str, spec: str) -> tuple[str, str]:
    """(header, cell) of one column of `mo_claims_table`."""
    key, _, arg = spec.partition(":")
    if key == "final":
        return "final", stat(finals(folder, agent))
    if key == "share":
        opt, mean = _optimum(folder), finals(folder, agent).mean()
        share = f" ({mean / opt:.0%})" if mean >= 0 < opt else ""
        return f"final (share of {opt:g})", stat(finals(folder, agent)) + share
    if key == "seeds":
        return "final, per seed", stat(finals(folder, agent), "seeds", int(arg or 2))
    if key == "over_run":
        return "mean over the run", stat(over_runs(folder, agent))
    if key == "slope":
        return "slope, last half (per 100 epochs)", _slope(folder, agent, int(arg or 1))
    if key == "trend":
        return "trend", _trend(curve(folder, agent))
    if key == "steps_per_s":
        return "env-steps/s", f"{meta(folder)['timing'][agent]['steps_per_s']:,.0f}"
    if key == "run_s":
        t = meta(folder)["timing"][agent]
        return "run (s) per run", f"{t['run_s'] / t['runs']:,.0f}"
    if key == "test_length":
        lengths = curve(folder, agent, column="test_length")
        if np.all(lengths == lengths.flat[0]):
            return "test game length", f"{lengths.flat[0]:.0f} in every epoch"
        return "test game length (final window, per seed)", _range(lengths[:, -report.FINAL_WINDOW :].mean(axis=1), 0)
    if key == "train_last":
        return "training return, last epoch", _range(curve(folder, agent, column="train_return")[:, -1])
    if key == "train_length_last":
        return "training game length, last epoch", _range(curve(folder, agent, column="train_length")[:, -1], 0)
    if key == "best":
        return "best epoch of a seed", _range(curve(folder, agent).max(axis=1))
    if key == "above":
        half = _last_half(folder)
        counts = (curve(folder, agent)[:, -half:] > float(arg)).sum(axis=1)
        return f"epochs above {arg} in the last {half} (per seed)", ", ".join(str(int(c)) for c in counts)
    raise ValueError(f"mo_claims_table column {spec!r}")


@generator
def mo_claims_table(folders: Sequence[Any], columns: Sequence[str], agents: Sequence[str] | None = None) -> str:
    """Agents x columns of one or more folders (each folder a name or [name, label]); columns: final, share,
    seeds[:digits], over_run, slope[:digits], trend, steps_per_s, run_s, test_length, train_last,
    train_length_last, best, above:<value>."""
    named = [(f, "") if isinstance(f, str) else (f[0], f[1]) for f in folders]
    agents = list(agents or _agents(named[0][0]))
    headers, rows = [], {a: [] for a in agents}
    for folder, label in named:
        for spec in columns:
            for a in agents:
                head, cell = _column(folder, a, spec)
                rows[a].append(cell)
            headers.append(f"{label}: {head}" if label else head)
    lines = ["| agent | " + " | ".join(headers) + " |", "|---|" + "---|" * len(headers)]
    lines += [f"| {label_of(a)} | " + " | ".join(rows[a]) + " |" for a in agents]
    return "\n".join(lines)


@generator
def mo_claims_at_optimum(folder: str, setting: int = 1) -> str:
    """'8 (GRACIAS 2, Arbi-Q 5, DDQN 1)': test epochs whose mean test return equals the optimum, per agent."""
    opt = _optimum(folder, setting)
    hits = {a: int(np.sum(np.abs(curve(folder, a, setting) - opt) < TOL)) for a in _agents(folder)}
    total = sum(hits.values())
    shown = ", ".join(f"{label_of(a)} {n}" for a, n in hits.items() if n)
    return f"{total} ({shown})" if shown else "0"


@generator
def mo_claims_kept_optimum(folder: str, setting: int = 1) -> str:
    """How many runs hold the optimum in every epoch of their final window."""
    opt = _optimum(folder, setting)
    return str(
        sum(
            int(np.sum(np.all(np.abs(curve(folder, a, setting)[:, -report.FINAL_WINDOW :] - opt) < TOL, axis=1)))
            for a in _agents(folder)
        )
    )


@generator
def mo_claims_held(folder: str, agent: str, column: str = "test_return", digits: int = 1) -> str:
    """'5.2 in every epoch of every seed from epoch 3 on': the value every seed ends at and the first epoch
    from which every seed holds it (an error if the seeds end apart)."""
    values = curve(folder, agent, column=column)
    last = values[:, -1]
    if np.any(np.abs(last - last[0]) > TOL):
        raise ValueError(f"{folder} {agent}: the seeds end at different {column} {last}")
    held = np.all(np.abs(values - last[0]) < TOL, axis=0)
    off = np.nonzero(~held)[0]
    start = int(off[-1]) + 2 if len(off) else 1
    value = f"{last[0]:.{digits}f}"
    return f"{value} in every epoch of every seed" + (f" from epoch {start} on" if start > 1 else "")


@generator
def mo_claims_epochs_equal(folder: str, agent: str, column: str, value: float, last: int | None = None) -> str:
    """'69-78 of 100': per seed, the epochs (of the last `last`, default all) whose column equals `value`."""
    values = curve(folder, agent, column=column)
    values = values[:, -last:] if last else values
    counts = np.sum(np.abs(values - value) < TOL, axis=1)
    lo, hi = int(counts.min()), int(counts.max())
    return f"{lo}-{hi} of {values.shape[1]}" if lo != hi else f"{lo} of {values.shape[1]}"


@generator
def mo_claims_window_range(folder: str, agent: str, column: str, digits: int = 0, setting: int | None = None) -> str:
    """The range over seeds of a column's mean over the final window (e.g. the greedy games' lengths)."""
    values = curve(folder, agent, setting, column=column)[:, -report.FINAL_WINDOW :].mean(axis=1)
    return _range(values, digits)


@generator
def mo_claims_window_max(folder: str, agents: Sequence[str], column: str, digits: int = 0) -> str:
    """The highest epoch value of a column over the final window, over the named agents and their seeds."""
    return num(max(float(curve(folder, a, column=column)[:, -report.FINAL_WINDOW :].max()) for a in agents), digits)


@generator
def mo_claims_window_mean(folder: str, agent: str, column: str, setting: int | None = None, digits: int = 0) -> str:
    """A column's mean over the final window and the seeds (e.g. GM-Q's test episode length)."""
    return num(float(curve(folder, agent, setting, column=column)[:, -report.FINAL_WINDOW :].mean()), digits)


@generator
def mo_claims_mode(folder: str, column: str = "test_return", digits: int = 1) -> str:
    """The most common value of a column over every row of the folder."""
    values = np.round(table(folder)[column].astype(float), 3)
    return num(float(collections.Counter(values.tolist()).most_common(1)[0][0]), digits)


@generator
def mo_claims_off_mode(folder: str, column: str = "test_return") -> str:
    """'5 of 600 (GRACIAS 2, DDQN 3)': the epochs whose column differs from its most common value."""
    t = table(folder)
    values = np.round(t[column].astype(float), 3)
    mode = collections.Counter(values.tolist()).most_common(1)[0][0]
    off = np.abs(values - mode) > 1e-3
    per = collections.Counter(t["agent"][off].tolist())
    shown = ", ".join(f"{label_of(a)} {n}" for a, n in per.items())
    where = {bool(x) for x in values[off] < mode}
    side = {frozenset([True]): ", every one below it", frozenset([False]): ", every one above it"}.get(
        frozenset(where), ", on both sides of it" if where else ""
    )
    return f"{int(off.sum())} of {len(values)}" + (f" ({shown}{side})" if shown else "")


@generator
def mo_claims_last_epoch_range(folder: str, column: str = "train_return", digits: int = 2) -> str:
    """The range over every agent and seed of a column at the last epoch."""
    values = np.concatenate([curve(folder, a, column=column)[:, -1] for a in _agents(folder)])
    return _range(values, digits)


@generator
def mo_claims_wall_s(folder: str) -> str:
    """The folder's recorded wall time in seconds (config.json), whatever its keys' layout."""
    return f"{meta(folder)['wall_s']:,.0f}"


# ---- the preference front ---------------------------------------------------------------------------------


@generator
def mo_claims_front_true_hv(folder: str = FRONT) -> str:
    """The hypervolume of the env's true front, at the folder's reference point."""
    return num(hypervolume(_true_front(folder), np.asarray(_front(folder)["reference_point"], float)))


@generator
def mo_claims_front_reference(folder: str = FRONT) -> str:
    """The folder's hypervolume reference point, '(0, -25)'."""
    return "(" + ", ".join(f"{x:g}" for x in _front(folder)["reference_point"]) + ")"


@generator
def mo_claims_front_table(rows: Sequence[Any]) -> str:
    """Per [folder, agent, label]: hypervolume mean ± sd over seeds, share of the true front's, the treasures
    its final policies take, those off the discounted front of its training discount, and runs with none."""
    lines = [
        "| agent | hypervolume (mean ± sd over seeds) | share of the true front's | treasures its policies take "
        "| of them, off the discounted front | runs that take none |",
        "|---|---|---|---|---|---|",
    ]
    for folder, agent, label in rows:
        hv = _hypervolumes(folder, agent)
        true = hypervolume(_true_front(folder), np.asarray(_front(folder)["reference_point"], float))
        labels = [_point_label(p, folder) for seed in _points(folder, agent) for p in seed]
        if "off" in labels or "diverged" in labels:
            raise ValueError(f"{folder} {agent}: a point off the true front or a diverged run")
        taken = sorted({float(x) for x in labels if x != "none"})
        kept = set(_discounted_front(_gamma([folder]))[:, 0].round(1))
        beyond = [t for t in taken if round(t, 1) not in kept]
        lines.append(
            f"| {label or label_of(agent)} | {stat(hv)} | {hv.mean() / true:.0%} | "
            f"{_treasures(taken) or 'none'} | {_treasures(beyond) or 'none'} | "
            f"{labels.count('none')} of {len(labels)} |"
        )
    return "\n".join(lines)


@generator
def mo_claims_front_untaken(folders: Sequence[str]) -> str:
    """The true front's treasures that no final policy of any agent in these folders takes."""
    taken = {_point_label(p, f) for f in folders for a in _front(f)["agents"] for seed in _points(f, a) for p in seed}
    return _treasures([t for t in _true_front(folders[0])[:, 0] if num(t) not in taken])


@generator
def mo_claims_front_rising(folder: str) -> str:
    """'GM-Q 11 of 11, DDQN 4, ...': per agent, the preferences whose curve is still rising (verdicts.trend)."""
    settings = report.settings_of(table(folder))
    counts = {a: sum(_trend(curve(folder, a, k)) == "still rising" for k in settings) for a in _agents(folder)}
    order = sorted(counts, key=lambda a: -counts[a])
    return f"{label_of(order[0])} {counts[order[0]]} of {len(settings)}, " + ", ".join(
        f"{label_of(a)} {counts[a]}" for a in order[1:]
    )


@generator
def mo_claims_front_mean(folder: str, agent: str, epochs: str = "last", n: int = 5) -> str:
    """The test return averaged over every preference and seed over the first or last `n` epochs."""
    c = np.mean([curve(folder, agent, k) for k in report.settings_of(table(folder))], axis=0)
    return num(float((c[:, :n] if epochs == "first" else c[:, -n:]).mean()), 2)


# ---- the claims -------------------------------------------------------------------------------------------


def _claim(folder: str, key: str, agent: str) -> report.Claim:
    import os

    from experiments.published.sections.common import RESULTS

    for c in claims_code.folder_claims(os.path.join(RESULTS, folder)):
        if c.key == key and c.agent == agent:
            return c
    raise ValueError(f"{folder} tests no claim {key!r} for {agent!r}")


@generator
def mo_claims_margins(folder: str, key: str, agent: str = "gracias", settings: Sequence[int] | None = None) -> str:
    """A claim's per-setting margins as the claims table gives them ('1: -0.3 SE (bound 64.1 vs margin 48.7)')."""
    c = _claim(folder, key, agent)
    return "; ".join(f"{k}: {m}" for k, m in zip(c.settings, c.margins) if settings is None or k in settings)


@generator
def mo_claims_setting_verdicts(folder: str, key: str, agent: str = "gracias") -> str:
    """A claim's verdict per setting, as the rule tallies it ('unclear in 1; confirmed in 2, 3, 4, 5')."""
    return _claim(folder, key, agent).verdict


@generator
def mo_claims_ses(folder: str, key: str, agent: str = "gracias", settings: Sequence[int] | None = None) -> str:
    """The range of a claim's margins in SE over the named settings ('+2.2 to +6.4 SE'; one: '+1.2 SE')."""
    c = _claim(folder, key, agent)
    values = [float(m.split(" SE")[0]) for k, m in zip(c.settings, c.margins) if settings is None or k in settings]
    lo, hi = min(values), max(values)
    return f"{lo:+.1f} SE" if lo == hi else f"{lo:+.1f} to {hi:+.1f} SE"


@generator
def mo_claims_best(folder: str, settings: Sequence[int] | None = None, agents: Sequence[str] | None = None) -> str:
    """Per setting: the agent with the highest final mean and whether it is 'the best' or 'tied for the best'
    (experiments.verdicts.best); settings that agree are grouped."""
    t = table(folder)
    settings = list(settings or report.settings_of(t))
    agents = list(agents or _agents(folder))
    groups: dict[tuple[str, str], list[int]] = {}
    for k in settings:
        top, word = verdicts.best({a: finals(folder, a, k) for a in agents})
        groups.setdefault((label_of(top), word), []).append(k)
    out = []
    for (who, word), ks in groups.items():
        where = f"setting {ks[0]}" if len(ks) == 1 else "settings " + ", ".join(str(k) for k in ks)
        out.append(f"{who} {word} in {where}")
    return "; ".join(out)


@generator
def mo_claims_spread(folder: str, agent: str) -> str:
    """The spread (max - min) of an agent's final seed-mean return over the folder's settings."""
    means = [finals(folder, agent, k).mean() for k in report.settings_of(table(folder))]
    return num(float(np.ptp(means)))


@generator
def mo_claims_setting_range(folder: str, agent: str) -> str:
    """'-125.0 to -104.0': the lowest and highest final seed-mean return of an agent over the settings."""
    means = [finals(folder, agent, k).mean() for k in report.settings_of(table(folder))]
    return f"{num(min(means))} to {num(max(means))}"


@generator
def mo_claims_reached(folder: str, agents: Sequence[str], value: float, setting: int | None = None) -> str:
    """'-100 reached at epoch 21 vs 91': per agent, the first epoch at which the rolling final-window mean of
    the seed-mean test-return curve reaches `value` ('never' if it does not)."""
    w = report.FINAL_WINDOW
    epochs = []
    for a in agents:
        rolling = np.convolve(curve(folder, a, setting).mean(axis=0), np.ones(w) / w, mode="valid")
        hit = np.nonzero(rolling >= value)[0]
        epochs.append(str(int(hit[0]) + w) if len(hit) else "never")
    return f"{value:g} reached at epoch " + " vs ".join(epochs)


@generator
def mo_claims_episodes_per_epoch(folder: str) -> str:
    """Training episodes finished per epoch, mean over every run and epoch of the folder."""
    return num(float(np.mean(table(folder)["train_episodes"])))


@generator
def mo_claims_epoch_steps(folder: str) -> str:
    """The env steps of one epoch (metrics.csv: the first epoch's env_steps)."""
    t = table(folder)
    return f"{int(t['env_steps'][t['epoch'] == 1][0]):,}"


@generator
def mo_claims_trend(folder: str, agent: str, setting: int | None = None) -> str:
    """'still rising', 'flat' or 'falling' by the last-half slope rule (a constant curve: 'flat')."""
    return _trend(curve(folder, agent, setting))


@generator
def mo_claims_window_words(folder: str) -> str:
    """What the final return averages, in words ('its last 15 epochs'), as summary.md says it."""
    return report.final_window_words(table(folder))


@generator
def mo_claims_means(folder: str, agent: str, settings: Sequence[int]) -> str:
    """An agent's final seed-mean return in each named setting, comma-separated."""
    return ", ".join(num(float(finals(folder, agent, k).mean())) for k in settings)


@generator
def mo_claims_side_best(folder: str, agent: str = "gracias", settings: Sequence[int] | None = None) -> str:
    """Per setting, agent against the other agent with the highest final mean: 'within noise of the highest in
    every setting', or per setting 'above' / 'below' / 'within noise of' (experiments.verdicts.side)."""
    settings = list(settings or report.settings_of(table(folder)))
    words = {1: "above", -1: "below", 0: "within noise of", None: "not comparable with"}
    found = []
    for k in settings:
        rivals = [a for a in _agents(folder) if a != agent]
        top = max(rivals, key=lambda a: finals(folder, a, k).mean())
        found.append(words[verdicts.side(finals(folder, agent, k), finals(folder, top, k))])
    if len(set(found)) == 1:
        return f"{found[0]} the highest other agent in every setting"
    return "; ".join(f"setting {k}: {w} the highest other agent" for k, w in zip(settings, found))


@generator
def mo_claims_constant_all(folder: str, column: str = "test_return", digits: int = 1) -> str:
    """'0.0 in every epoch of every run': a column that is one value over the whole folder (else an error)."""
    values = table(folder)[column].astype(float)
    if np.any(np.abs(values - values[0]) > TOL):
        raise ValueError(f"{folder}: {column} is not one value")
    return f"{values[0]:.{digits}f} in every epoch of every run"

"""The numbers of README.md and docs/deviations.md.

README: the default sweep's protocol (experiments.presets and the domain's `PROTOCOL`). docs/deviations.md: the
solo-module measurements (docs/results/solo_modules-2026-12-15.txt), SAC's target entropy (the sac-entropy-*
folders), Qbert on RAM's presentation and speed, and which multi-objective folders trained at which discount.
"""

from __future__ import annotations

import functools
import json
import os
import re
from collections.abc import Sequence
from fractions import Fraction
from typing import Any

import numpy as np

from experiments import presets, report, verdicts
from experiments.diagnostics import compare_runs
from experiments.published.core import generator
from experiments.published.sections.common import RESULTS, config, curve, finals, meta, num, over_runs, table

# ---- README: which docs the check covers --------------------------------------------------------------------


@generator
def checked_docs() -> str:
    """The docs `python -m experiments.published --check` covers (core.DOCS), as a phrase: 'A, B and C'."""
    from experiments.published.core import DOCS

    names = ["this README" if d == "README.md" else d for d in DOCS]
    return ", ".join(names[:-1]) + " and " + names[-1]


# ---- README: the default sweep ------------------------------------------------------------------------------


def _num_settings(env: str) -> int:
    """How many reward settings the domain defines (its REWARD_SETTINGS; imports the domain, and JAX)."""
    import importlib

    return len(importlib.import_module(f"envs.{env}").REWARD_SETTINGS)


@generator
def readme_deviations_default_grid(env: str = "racetrack") -> str:
    """'5 reward settings x 3 seeds': the default preset's grid on the default domain."""
    p = presets.PRESETS["default"]
    if p.settings != "all":
        raise ValueError("the default preset no longer runs every reward setting")
    return f"{_num_settings(env)} reward settings x {presets.plural(p.seeds, 'seed')}"


_FRACTION_WORDS = {2: "half", 3: "third", 4: "quarter", 5: "fifth", 10: "tenth"}


@generator
def readme_deviations_default_episodes(env: str = "racetrack") -> str:
    """'400 episodes each: a fifth of the paper's budget' (the default preset's budget against the domain's)."""
    protocol = presets.protocol(env)
    quick, full = protocol.quick_episodes, protocol.episodes
    share = Fraction(quick, full)
    words = (
        f"a {_FRACTION_WORDS[share.denominator]}"
        if share.numerator == 1 and share.denominator in _FRACTION_WORDS
        else f"{share.numerator}/{share.denominator}"
    )
    whose = "the paper's" if protocol.from_paper else "the domain's full"
    return f"{quick} episodes each: {words} of {whose} budget"


# ---- docs/deviations.md: solo modules (docs/results/solo_modules-2026-12-15.txt) ------------------------------

SOLO_FILE = "solo_modules-2026-12-15.txt"
# The bar a module trained alone must clear (issue 12), against the file's heuristic policies.
TOWARD_BAR = 0.8  # CollectFood's greedy action points at the closest food in at least this share of states
HEURISTIC_SHARE = 0.5  # and eats / survives at least this share of its heuristic's food per step / length
_VARIANTS = ("lr_3e-4", "lr_1e-3", "paper_lr")  # the module rates of the 100k-step table
_LABELS = {"lr_3e-4": "`3e-4` (chosen)", "lr_1e-3": "`1e-3`", "paper_lr": "`1e-2` (paper)"}
_COLUMNS = ("toward", "actions", "dead", "food", "length")
_DIGITS = {"toward": 2, "actions": 0, "food": 3, "length": 0, "dead": 0}
_MODULES = {"collect_food": "CollectFood", "avoid_predator": "AvoidPredator"}


@functools.cache
def _solo() -> tuple[list[dict[str, Any]], dict[str, dict[str, float]]]:
    """(runs in file order: variant, module, seeds, steps, rows per seed; heuristic rows by policy)."""
    with open(os.path.join(RESULTS, SOLO_FILE)) as f:
        lines = f.read().splitlines()
    runs, heuristics, pending = [], {}, []
    for line in lines:
        summary = re.match(r"\((\S+), (\S+): (\d+) seeds x (\S+) steps trained in", line)
        if summary:
            variant, module, seeds, steps = summary.groups()
            rows = [r for r in pending if r["variant"] == variant and r["module"] == module]
            if len(rows) != int(seeds):
                raise ValueError(f"{SOLO_FILE}: {variant} {module} has {len(rows)} rows for {seeds} seeds")
            runs.append(dict(variant=variant, module=module, seeds=int(seeds), steps=steps, rows=rows))
            pending = []
            continue
        cells = [c.strip() for c in line.split("|")]
        if len(cells) != 8 or line.startswith("#") or cells[0] == "variant":
            continue
        policy = re.fullmatch(r"\((\w+) policy\)", cells[1])
        if policy:
            heuristics.setdefault(policy.group(1), dict(food=float(cells[6]), length=float(cells[7])))
            continue
        pending.append(
            dict(
                variant=cells[0],
                module=cells[1],
                seed=int(cells[2]),
                toward=float(cells[3]),
                actions=int(cells[4]),
                dead=tuple(int(x) for x in cells[5].rstrip("%").split("%/")),
                food=float(cells[6]),
                length=float(cells[7]),
            )
        )
    return runs, heuristics


def _solo_run(variant: str, module: str, steps: str = "100k", nth: int = 0) -> dict[str, Any]:
    found = [r for r in _solo()[0] if (r["variant"], r["module"], r["steps"]) == (variant, module, steps)]
    if len(found) <= nth:
        raise ValueError(f"{SOLO_FILE} has {len(found)} runs of {variant} {module} at {steps} steps, not {nth + 1}")
    return found[nth]


def _values(
    variant: str, module: str, column: str, steps: str = "100k", layers: Sequence[int] | None = None, nth: int = 0
) -> np.ndarray:
    rows = _solo_run(variant, module, steps, nth)["rows"]
    if column == "dead":
        return np.array([r["dead"][i - 1] for r in rows for i in (layers or (1, 2, 3))], float)
    return np.array([r[column] for r in rows], float)


def _heuristic(policy: str, column: str) -> float:
    return _solo()[1][policy][column]


def _fmt(values: np.ndarray, column: str, how: str) -> str:
    d = _DIGITS[column]
    unit = "%" if column == "dead" else ""
    if how == "seeds":
        return ", ".join(num(v, d) + unit for v in values)
    if how == "range":
        lo, hi = num(values.min(), d), num(values.max(), d)
        return (lo if lo == hi else f"{lo}-{hi}") + unit
    if how in ("min", "max", "mean"):
        return num(float(getattr(values, how)()), d) + unit
    raise ValueError(f"how {how!r}: seeds, range, min, max or mean")


def _fails(variant: str, module: str, steps: str = "100k") -> dict[str, np.ndarray]:
    """Per column of the bar: which seeds fall short of it."""
    if module == "collect_food":
        return dict(
            toward=_values(variant, module, "toward", steps) < TOWARD_BAR,
            food=_values(variant, module, "food", steps) < HEURISTIC_SHARE * _heuristic("closest_food", "food"),
        )
    return dict(length=_values(variant, module, "length", steps) < HEURISTIC_SHARE * _heuristic("flee", "length"))


@generator
def readme_deviations_solo(
    variant: str,
    module: str,
    column: str,
    how: str = "seeds",
    steps: str = "100k",
    layers: Sequence[int] | None = None,
    nth: int = 0,
) -> str:
    """One column of a solo-module run, per seed ('seeds'), or its 'range' / 'min' / 'max' / 'mean'."""
    if column not in _COLUMNS:
        raise ValueError(f"column {column!r}: one of {_COLUMNS}")
    return _fmt(_values(variant, module, column, steps, layers, nth), column, how)


@generator
def readme_deviations_heuristic(policy: str, column: str, share: float = 1.0) -> str:
    """A heuristic policy's food per step or mean episode length (times `share`) in the solo-module file."""
    return num(share * _heuristic(policy, column), _DIGITS[column])


@generator
def readme_deviations_solo_budget(steps: str = "100k") -> str:
    """'3 seeds x 100k steps': the solo-module runs' budget per module at that length."""
    seeds = {r["seeds"] for r in _solo()[0] if r["steps"] == steps}
    if len(seeds) != 1:
        raise ValueError(f"{SOLO_FILE}: runs of {steps} steps have seeds {sorted(seeds)}")
    return f"{seeds.pop()} seeds x {steps} steps"


@generator
def readme_deviations_solo_table(variants: Sequence[str] = _VARIANTS, steps: str = "100k") -> str:
    """Module rate x the bar's columns, per seed; bold: a seed short of the bar."""

    def cells(variant: str, module: str, column: str) -> str:
        values = _values(variant, module, column, steps)
        short = _fails(variant, module, steps)[column]
        shown = [num(v, _DIGITS[column]) for v in values]
        return ", ".join(f"**{v}**" if s else v for v, s in zip(shown, short))

    lines = [
        "| module rate | CollectFood: greedy = toward food | CollectFood: food per step | AvoidPredator: mean "
        "episode length | dead ReLUs (CollectFood), layers 1 / 2 / 3 |",
        "|---|---|---|---|---|",
    ]
    for v in variants:
        dead = " / ".join(_fmt(_values(v, "collect_food", "dead", steps, [i]), "dead", "range") for i in (1, 2, 3))
        lines.append(
            f"| {_LABELS.get(v, v)} | {cells(v, 'collect_food', 'toward')} "
            f"| {cells(v, 'collect_food', 'food')} "
            f"| {cells(v, 'avoid_predator', 'length')} | {dead} |"
        )
    return "\n".join(lines)


@generator
def readme_deviations_solo_passing(variants: Sequence[str] = _VARIANTS, steps: str = "100k") -> str:
    """The module rates at which both modules clear the bar on each seed, as code."""
    ok = [v for v in variants if not any(f.any() for m in _MODULES for f in _fails(v, m, steps).values())]
    rate = {"lr_3e-4": "3e-4", "lr_1e-3": "1e-3", "paper_lr": "1e-2"}
    return " and ".join(f"`module_lr={rate.get(v, v)}`" for v in ok) or "none of them"


@generator
def readme_deviations_solo_short(variant: str, module: str, column: str, steps: str = "100k") -> str:
    """'on each of its 3 seeds' / 'on 1 of its 3 seeds': how many seeds fall short of the bar in that column."""
    short = _fails(variant, module, steps)[column]
    n = int(short.sum())
    return f"on each of its {short.size} seeds" if n == short.size else f"on {n} of its {short.size} seeds"


@generator
def readme_deviations_solo_short_seeds(variant: str, module: str, column: str, steps: str = "100k") -> str:
    """The values of the seeds short of the bar in that column, comma-separated."""
    short = _fails(variant, module, steps)[column]
    values = _values(variant, module, column, steps)[short]
    return ", ".join(num(v, _DIGITS[column]) for v in values) or "none"


@generator
def readme_deviations_solo_rerun(variant: str, module: str, steps: str = "100k") -> str:
    """'reproduce bit for bit' when the file's two runs of one variant and module agree in every cell."""
    a, b = _solo_run(variant, module, steps, 0), _solo_run(variant, module, steps, 1)
    keys = ("seed",) + _COLUMNS
    same = [tuple(r[k] for k in keys) for r in a["rows"]] == [tuple(r[k] for k in keys) for r in b["rows"]]
    return "reproduce bit for bit" if same else "differ"


@generator
def readme_deviations_heuristic_table() -> str:
    """The solo-module file's heuristic policies: food per step and mean episode length."""
    names = {
        "random": "random",
        "flee": "flee (greedy away from the predator)",
        "closest_food": "closest food (greedy)",
    }
    lines = ["| policy | food per step | mean episode length |", "|---|---|---|"]
    for key, name in names.items():
        lines.append(f"| {name} | {num(_heuristic(key, 'food'), 3)} | {num(_heuristic(key, 'length'), 0)} |")
    return "\n".join(lines)


# ---- docs/deviations.md: SAC's target entropy and the arbitrators ---------------------------------------------


@generator
def readme_deviations_final_se(folder: str, agent: str, setting: int | None = None, measure: str = "final") -> str:
    """'-165.2 ± 43.0': mean ± standard error (ddof=1) over seeds of the final return (or 'over_run')."""
    values = (finals if measure == "final" else over_runs)(folder, agent, setting)
    return compare_runs.plus_minus_se(np.asarray(values, float))


def _pair_ses(pairs: Sequence[Sequence[str]], agent: str) -> list[tuple[int, float, int | None]]:
    out = []
    for a, b in pairs:
        for s in report.settings_of(table(a)):
            x, y = finals(a, agent, s), finals(b, agent, s)
            d, se = verdicts.difference(x, y)
            out.append((s, d / se, verdicts.side(x, y)))
    return out


@generator
def readme_deviations_pairs(pairs: Sequence[Sequence[str]], agent: str = "gracias_sac") -> str:
    """How far apart each pair of folders' final returns are, every setting: the verdict and the largest gap."""
    found = _pair_ses(pairs, agent)
    sides = {side for _, _, side in found}
    largest = max(abs(z) for _, z, _ in found)
    if sides == {0}:
        return f"within noise of each other in every comparison (at most {largest:.1f} SE apart)"
    return f"apart in some comparisons (up to {largest:.1f} SE)"


def _corner(folder: str, agent: str, setting: int) -> float:
    _, c = report.curves(table(folder), agent, setting, "w_corner")
    return float(np.nanmean(np.nanmean(c[:, -report.FINAL_WINDOW :], axis=1)))


@generator
def readme_deviations_corner_range(folders: Sequence[str], agent: str = "gracias_sac") -> str:
    """'0.0-0.2%': the greedy w's corner share over the last 15 epochs (mean over seeds), over folders and settings."""
    shares = [100 * _corner(f, agent, s) for f in folders for s in report.settings_of(table(f))]
    return f"{min(shares):.1f}-{max(shares):.1f}%"


@generator
def readme_deviations_mean_w_off(folders: Sequence[str], agent: str = "gracias_sac") -> str:
    """The largest |mean greedy w - 0.5| over modules, settings and folders (last 15 epochs, mean over seeds)."""
    off = [
        np.nanmax(np.abs(compare_runs.mean_weights(table(f), agent, s) - 0.5))
        for f in folders
        for s in report.settings_of(table(f))
    ]
    return f"{max(off):.2f}"


@generator
def readme_deviations_map_range(folders: Sequence[str], agent: str = "gracias_sac") -> str:
    """'0.13-0.25': the weight maps' visit-weighted |w - 0.5| per module, over settings and folders."""
    values = np.concatenate(
        [
            compare_runs.map_distance(os.path.join(RESULTS, f), agent, s)
            for f in folders
            for s in report.settings_of(table(f))
        ]
    )
    return f"{np.nanmin(values):.2f}-{np.nanmax(values):.2f}"


@generator
def readme_deviations_sides(folder: str, agent: str, other_folder: str, other: str, name: str) -> str:
    """Per setting, the agent's final return against another folder's agent: 'below NAME's in setting 5
    (-3.2 SE), within noise of it in setting 1 (-1.4 SE)'."""
    words = {1: "above", -1: "below", 0: "within noise of", None: "without a standard error against"}
    parts = []
    for i, s in enumerate(report.settings_of(table(folder))):
        a, b = finals(folder, agent, s), finals(other_folder, other, s)
        whom = f"{name}'s" if i == 0 else "it"
        parts.append(f"{words[verdicts.side(a, b)]} {whom} in setting {s} ({report.in_ses(a, b)})")
    return ", ".join(parts)


# ---- docs/deviations.md: Qbert on RAM -------------------------------------------------------------------------


@generator
def readme_deviations_steps_per_s_range(folder: str) -> str:
    """'562-998': the lowest and highest agent's env steps per second of a sweep (config.json timing)."""
    rates = [t["steps_per_s"] for t in meta(folder)["timing"].values()]
    return f"{min(rates):,.0f}-{max(rates):,.0f}"


@generator
def readme_deviations_devices(folder: str) -> str:
    """'one device' / 'N devices': the devices a sweep ran on (config.json)."""
    n = int(meta(folder)["devices"])
    return "one device" if n == 1 else f"{n} devices"


@generator
def readme_deviations_step_budget(folder: str) -> str:
    """'6 epochs x 25,000 env steps x 2 seeds': a step-budgeted run's budget from its metrics.csv."""
    t = table(folder)
    epochs, seeds = int(t["epoch"].max()), len(set(t["seed"]))
    steps = int(t["env_steps"][t["epoch"] == 1][0])
    return f"{epochs} epochs x {steps:,} env steps x {seeds} seeds"


@generator
def readme_deviations_epoch_sd(folders: Sequence[str], agent: str) -> str:
    """'59-109': the per-seed sd (ddof=1) of the epochs' test returns, lowest and highest over seeds and folders."""
    sds = np.concatenate([curve(f, agent).std(axis=1, ddof=1) for f in folders])
    return f"{sds.min():.0f}-{sds.max():.0f}"


@generator
def readme_deviations_side_over_run(folder: str, agent: str, other_folder: str, other: str) -> str:
    """'above' / 'below' / 'within noise of': one folder's agent's mean test return over the run against another's."""
    side = verdicts.side(over_runs(folder, agent), over_runs(other_folder, other))
    return {1: "above", -1: "below", 0: "within noise of", None: "without a standard error against"}[side]


@generator
def readme_deviations_random_return(folder: str = "qbert-ram-random") -> str:
    """The random policy's mean test return (random_policy.json)."""
    with open(os.path.join(RESULTS, folder, "random_policy.json")) as f:
        return f"{json.load(f)['test_return_mean']:.0f}"


# ---- docs/deviations.md: the multi-objective domains' discount ------------------------------------------------


def _gammas(folder: str) -> set[float]:
    c = config(folder)
    per_agent = c.get("agents") if isinstance(c.get("agents"), dict) else c.get("config") or {}
    return {
        float(v[k])
        for v in per_agent.values()
        if isinstance(v, dict)
        for k in ("module_gamma", "arbitrator_gamma")
        if k in v
    }


@generator
def readme_deviations_mo_folders(gamma: float) -> str:
    """The committed multi-objective run folders (MO-Gymnasium ids and Deep Sea Treasure) trained at `gamma`."""
    found = []
    for name in sorted(os.listdir(RESULTS)):
        env = str(config(name).get("env", "")) if os.path.isdir(os.path.join(RESULTS, name)) else ""
        if (env.startswith("mo:") or env == "deep_sea_treasure") and _gammas(name) == {gamma}:
            found.append(f"`{name}`")
    return ", ".join(found) or "none"

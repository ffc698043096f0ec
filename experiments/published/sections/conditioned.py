"""One training for every preference (issue 38): the preference-conditioned agents against the per-preference
front, the w = omega baseline on their own modules, and MORL-Baselines' Envelope Q-learning.

Every number from the folders: a conditioned sweep's config.json (its front record: every seed's points at every
preference, and their hypervolume, EUM and MUL at the training discount), the front preset's folder (the
per-preference trainings), and an Envelope folder of `benchmarks/morl_envelope.py`'s JSON files, one per seed,
scored here by the same code (`experiments.mo_metrics.front_numbers`) against the conditioned folder's true front
and reference point. On resource-gathering the exact optimum (envs/resource_gathering_exact.py) is computed here
too, beside MO-Gymnasium's reference front, which a policy can beat.
"""

from __future__ import annotations

import functools
import glob
import json
import os
from typing import Any

import numpy as np

from envs import resource_gathering_exact
from experiments import mo_metrics, verdicts
from experiments.diagnostics.preference_fronts import points
from experiments.published.core import generator
from experiments.published.sections.common import RESULTS, config, meta, num, stat
from experiments.report.claims import in_ses
from gracias_jax.agents import label_of

ENVELOPE = "envelope"  # the Envelope rows' agent name in a record built here
MEASURES = {"hypervolume": "HV", "eum": "EUM", "mul": "MUL"}
GPI_DEFAULT_GRADIENT_UPDATES = 20  # GPIPD's default in morl-baselines 1.3.0 (benchmarks/morl_gpils_cost.py)


def _front(folder: str) -> dict[str, Any]:
    return meta(folder)["front"]


def _front_name(folder: str) -> str:
    """'the true front' or 'the reference front' (`experiments.front.front_name`) of the folder's env."""
    from experiments.front import front_name

    return front_name(config(folder)["env"])


@functools.cache
def envelope_runs(folder: str) -> list[dict[str, Any]]:
    """The JSON files of docs/results/<folder> (one per seed), by seed."""
    runs = []
    for path in sorted(glob.glob(os.path.join(RESULTS, folder, "*.json"))):
        with open(path) as f:
            runs.append(json.load(f))
    if not runs:
        raise ValueError(f"docs/results/{folder} holds no JSON file of benchmarks/morl_envelope.py")
    return sorted(runs, key=lambda r: r["seed"])


def envelope_record(folder: str, like: str) -> dict[str, Any]:
    """A front record (the conditioned preset's layout) of the Envelope runs of `folder`, on the grid, discount, true
    fronts and reference point of the conditioned folder `like`; refuses runs on another grid or discount."""
    base, runs = _front(like), envelope_runs(folder)
    grid = [list(p) for p in base["preferences"].values()]
    for run in runs:
        if [list(p) for p in run["preferences"]] != grid:
            raise ValueError(f"{folder} seed {run['seed']}: its preferences are not {like}'s grid")
        if run["gamma"] != base["discount"]:
            raise ValueError(f"{folder} seed {run['seed']}: gamma {run['gamma']}, {like} trains at {base['discount']}")
    record = {k: base[k] for k in ("objectives", "preferences", "discount", "true_front", "true_front_discounted")}
    record.update(reference_point=base["reference_point"], agents={}, agents_discounted={})
    for key, field in (("agents", "returns"), ("agents_discounted", "discounted_returns")):
        record[key][ENVELOPE] = {str(i + 1): [list(map(float, r[field][i])) for r in runs] for i in range(len(grid))}
    record["numbers"] = mo_metrics.front_numbers(record)
    return record


def _per_seed(numbers: dict[str, Any], agent: str, measure: str, kind: str = "discounted") -> np.ndarray:
    return np.asarray([s[measure] for s in numbers[kind][agent] if s[measure] is not None], float)


def _label(agent: str) -> str:
    return "Envelope (MORL-Baselines)" if agent == ENVELOPE else label_of(agent)


def _steps(folder: str) -> int:
    """Training env steps per seed: every setting's run (the front preset: one per preference)."""
    p = config(folder)["protocol"]
    return p["num_epochs"] * p["train_steps_per_epoch"] * len(meta(folder)["settings"])


def _rows(folder: str, suffix: str = "") -> list[tuple[str, tuple[dict[str, Any], str], int, int, float | None]]:
    """(label, (front numbers, agent), trainings per seed, env steps per seed, training wall s or None for a view of
    another agent's learners) per agent of a sweep folder."""
    numbers = _front(folder)["numbers"]
    timing, trainings = meta(folder)["timing"], len(meta(folder)["settings"])
    out = []
    for a in numbers["discounted"]:
        base = a.split(":")[0]
        wall = timing[base]["run_s"] if ":" not in a else None  # a view of another agent's learners: no training
        out.append((_label(a) + suffix, (numbers, a), trainings, _steps(folder), wall))
    return out


@generator
def pc_table(conditioned: str, per_preference: str, envelope: str | None = None, no_relabel: str | None = None) -> str:
    """Per agent: trainings and env steps per seed, HV (share of the true front's), EUM and MUL at the training
    discount (mean ± sd over seeds), and its training time summed over seeds."""
    gamma, front = _front(conditioned)["discount"], _front_name(conditioned)
    lines = [
        f"| agent | trainings per seed | env steps per seed | seeds scored | HV (share of {front}'s) | EUM | "
        "MUL | training wall s, all seeds |",
        "|---|---|---|---|---|---|---|---|",
    ]
    true = _front(conditioned)["numbers"]["true"]["discounted"]
    lines.append(f"| {front} (gamma {gamma:g}) | | | | {num(true['hypervolume'], 1)} | {num(true['eum'], 3)} | 0 | |")
    rows = _rows(per_preference, " (one training per preference)") + _rows(conditioned)
    if no_relabel is not None:
        rows += _rows(no_relabel, ", no relabelling")
    if envelope is not None:
        rows.append(_envelope_row(envelope, conditioned))
    for label, (numbers, a), trainings, steps, wall in rows:
        hv = _per_seed(numbers, a, "hypervolume")
        cells = [
            f"{stat(hv, 'pm', 1)} ({hv.mean() / true['hypervolume']:.0%})",
            stat(_per_seed(numbers, a, "eum"), "pm", 3),
            stat(_per_seed(numbers, a, "mul"), "pm", 3),
        ]
        scored = f"{hv.size} of {len(numbers['discounted'][a])}"  # a diverged run's points are left out
        wall_text = "-" if wall is None else num(wall, 0)
        lines.append(f"| {label} | {trainings} | {steps:,} | {scored} | " + " | ".join(cells) + f" | {wall_text} |")
    return "\n".join(lines)


def _envelope_row(envelope: str, like: str) -> tuple[str, tuple[dict[str, Any], str], int, int, float]:
    runs = envelope_runs(envelope)
    numbers = envelope_record(envelope, like)["numbers"]
    return _label(ENVELOPE), (numbers, ENVELOPE), 1, int(runs[0]["steps"]), float(sum(r["train_seconds"] for r in runs))


def _numbers(folder: str, like: str) -> dict[str, Any]:
    """A sweep folder's front numbers; an Envelope folder's (no config.json) scored on `like`'s grid."""
    if os.path.isfile(os.path.join(RESULTS, folder, "config.json")):
        return _front(folder)["numbers"]
    return envelope_record(folder, like)["numbers"]


@generator
def pc_side(folder: str, agent: str, other_folder: str, other: str, measure: str = "eum", like: str = "") -> str:
    """'above (+3.1 SE)': `agent` of `folder` against `other` of `other_folder` on a front measure at the training
    discount, by the rule (seeds as samples); for MUL, lower is better, and the words say so ('better', 'worse')."""
    like = like or folder
    a = _per_seed(_numbers(folder, like), agent, measure)
    b = _per_seed(_numbers(other_folder, like), other, measure)
    side = verdicts.side(a, b)
    if side is None:  # a side with one seed: no standard error, no verdict
        return f"not judged: one seed on a side ({num(float(a.mean()), 3)} against {num(float(b.mean()), 3)})"
    if measure == "mul":
        word = {1: "worse (higher)", -1: "better (lower)", 0: "within noise", None: "no SE"}[side]
    else:
        word = {1: "above", -1: "below", 0: "within noise", None: "no SE"}[side]
    return f"{word} ({in_ses(a, b)})"


@generator
def pc_gap(folder: str, agent: str) -> str:
    """How much of the EUM gap between the agent's own modules weighed by w = omega and the front (`_front_name`) its
    learnt arbitrator closes: '31% of the gap (EUM 4.10 against 3.54, the true front's 5.56)'; a negative share says
    it widens it."""
    numbers = _front(folder)["numbers"]
    mine_seeds, base_seeds = _per_seed(numbers, agent, "eum"), _per_seed(numbers, agent + ":w=omega", "eum")
    mine, base = mine_seeds.mean(), base_seeds.mean()
    true, front = numbers["true"]["discounted"]["eum"], _front_name(folder)
    numbers_text = f"EUM {num(mine, 3)} against w = omega's {num(base, 3)}, {front}'s {num(true, 3)}"
    if true - base <= 1e-6 * max(1.0, abs(true)):  # w = omega already reaches the front: no gap to close
        where = "reaches it too" if true - mine <= 1e-6 * max(1.0, abs(true)) else "its mean is lower"
        return f"has no gap to close, since w = omega already reaches {front}'s EUM, and {where} ({numbers_text})"
    share = (mine - base) / (true - base)
    if share >= 0:
        return f"closes {share:.0%} of the gap between w = omega and {front} ({numbers_text})"
    lower = {  # "below" only where the rule says so (mine < base here, so never +1)
        -1: "it falls below w = omega",
        0: "its mean is lower than w = omega's, within noise",
        None: "its mean is lower than w = omega's (no standard error to judge it by)",
    }[verdicts.side(mine_seeds, base_seeds)]
    return f"closes none of the gap between w = omega and {front}: {lower} ({numbers_text})"


@generator
def pc_envelope_facts(folder: str) -> str:
    """'3 seeds of 220,000 env steps, 72 env-steps/s (median), MORL-Baselines 1.3.0 on torch ...'."""
    runs = envelope_runs(folder)
    rates = np.median([r["env_steps_per_second"] for r in runs])
    v = runs[0]["versions"]
    return (
        f"{len(runs)} seed{'s' if len(runs) > 1 else ''} of {int(runs[0]['steps']):,} env steps, "
        f"{num(float(rates), 0)} env-steps/s (median over seeds), morl-baselines {v['morl_baselines']}, "
        f"torch {v['torch']}, mo-gymnasium {v['mo_gymnasium']}"
    )


def _conditioned_steps(env: str) -> int:
    """Training env steps per seed of `--preset conditioned` on `env` (the front preset's sum over its grid)."""
    from envs.protocol import EPISODES_PER_EPOCH
    from experiments.presets import PRESETS, protocol

    return PRESETS["conditioned"].budget(env) // EPISODES_PER_EPOCH * protocol(env).steps_per_epoch


@generator
def pc_budget_of(env: str) -> str:
    """'4,200 episodes (4,200,000 env steps) per seed': the conditioned preset's budget on `env`, run or not."""
    from experiments.presets import PRESETS

    return f"{PRESETS['conditioned'].budget(env):,} episodes ({_conditioned_steps(env):,} env steps) per seed"


@generator
def pc_envelope_hours(env: str, envelope: str, seeds: int = 3, like: str | None = None) -> str:
    """'about 11 hours of one core (3 seeds of 420,000 env steps at 32 env-steps/s)': what Envelope would cost on
    `env` at the conditioned preset's budget (or at the env steps per seed of the conditioned folder `like`), at the
    median rate its runs of `envelope` had here (a projection, said so)."""
    rate = float(np.median([r["env_steps_per_second"] for r in envelope_runs(envelope)]))
    steps = _conditioned_steps(env) if like is None else _steps(like)
    hours = seeds * steps / rate / 3600
    return (
        f"about {hours:.0f} hours of one core ({seeds} seeds of {steps:,} env steps at the "
        f"{num(rate, 0)} env-steps/s it ran at on {envelope}, if its rate there held)"
    )


@generator
def pc_budget_share(folder: str) -> str:
    """'a tenth of the conditioned preset's default of 4,200 episodes (4,200,000 env steps) per seed': a conditioned
    folder's env steps per seed against the preset's budget on its env."""
    env = config(folder)["env"]
    share = _steps(folder) / _conditioned_steps(env)
    words = {1.0: "the whole", 0.5: "half", 0.25: "a quarter", 0.2: "a fifth", 0.1: "a tenth", 0.05: "a twentieth"}
    text = next((w for v, w in words.items() if abs(share - v) < 1e-9), f"{share:.1%}")
    return f"{text} of the conditioned preset's default of {pc_budget_of(env)}"


@generator
def pc_objective_reached(folders: list[str], objectives: list[int]) -> str:
    """'no final policy of any agent of these sweeps reaches a nonzero discounted return on objective_0 or
    objective_1', or the most each of `objectives` reaches among the final greedy policies of `folders` (discounted,
    seed by seed) and whose it is."""
    names = _front(folders[0])["objectives"]
    returns = [  # (agent, [preferences, seeds, objectives] with NaN for a diverged seed) over every folder
        (_label(agent), points(per_setting))
        for folder in folders
        for agent, per_setting in _front(folder)["agents_discounted"].items()
    ]
    best: dict[int, tuple[float, str]] = {}
    for k in objectives:
        found = ((float(v), who) for who, xs in returns for v in xs[..., k].ravel() if not np.isnan(v))
        value, who = max(found, key=lambda t: abs(t[0]), default=(0.0, ""))  # the first of equals, as read
        best[k] = (value, who if value != 0.0 else "")
    if all(value == 0.0 for value, _ in best.values()):
        listed = " or ".join(f"`{names[k]}`" for k in objectives)
        return f"no final policy of any agent of these sweeps reaches a nonzero discounted return on {listed}"
    return "; ".join(
        f"`{names[k]}`: {num(value, 3)} ({who})" if who else f"`{names[k]}`: 0 (every policy)"
        for k, (value, who) in best.items()
    )


def _best_row(conditioned: str, per_preference: str) -> tuple[str, float]:
    """(label, seed-mean EUM) of the row of our agents (both folders) with the highest EUM at the training discount."""
    rows = [(_label(a), _per_seed(n, a, "eum").mean()) for _, (n, a), *_ in _rows(per_preference) + _rows(conditioned)]
    return max(rows, key=lambda r: r[1])


@generator
def pc_best(conditioned: str, per_preference: str) -> str:
    """ "Arbi-Q-PC's, EUM 0.067: 13% of the true front's 0.526": the highest seed-mean EUM (at the training discount)
    of any agent of the two folders, and its share of the true front's."""
    label, best = _best_row(conditioned, per_preference)
    true, front = _front(conditioned)["numbers"]["true"]["discounted"]["eum"], _front_name(conditioned)
    if best < 0 < true:  # a share of a positive EUM means nothing for a negative one
        return f"{label}'s, EUM {num(best, 3)}: below zero, where {front}'s is {num(true, 3)}"
    return f"{label}'s, EUM {num(best, 3)}: {best / true:.0%} of {front}'s {num(true, 3)}"


@generator
def pc_envelope_seeds(folders: list[str]) -> str:
    """'seeds 0, 1 on envelope-dst-convex-220k; 0 on envelope-dst-concave-220k': which Envelope seeds each folder
    holds."""
    return "; ".join(
        f"seed{'s' if len(runs) > 1 else ''} {', '.join(str(r['seed']) for r in runs)} on {folder}"
        for folder, runs in ((f, envelope_runs(f)) for f in folders)
    )


@generator
def gpils_cost(stem: str, envelope: str) -> str:
    """What GPI-LS's training costs against Envelope's, from a record of benchmarks/morl_gpils_cost.py: per variant the
    ratio of median window seconds to Envelope's in the same process, and what the Envelope runs of `envelope` would
    have taken at the dearest ratio (a projection, said so)."""
    from experiments.published.sections.benchmark_records import record

    rec = record(stem)
    rows = rec["rows"]
    (base,) = [r for r in rows if r["agent"] == "envelope"]
    ratios = {
        r["gradient_updates"]: float(np.median(r["seconds"]) / np.median(base["seconds"]))
        for r in rows
        if r["agent"] == "gpi-ls"
    }
    runs, g = envelope_runs(envelope), GPI_DEFAULT_GRADIENT_UPDATES
    hours = sum(r["train_seconds"] for r in runs) / 3600
    first, *rest = sorted(ratios, reverse=True)
    variants = f"{ratios[first]:.1f} times as long as one of Envelope's with `gradient_updates={first}`" + "".join(
        f" and {ratios[k]:.1f} times with `gradient_updates={k}`" for k in rest
    )
    windows = f"{len(base['seconds'])} windows of {base['timed_steps']:,} env steps each"
    return (
        f"one env step of GPI-LS's training took {variants} (medians of {windows}, "
        f"after {base['warm_steps']:,} env steps of warm-up, all in one process on {rec['extra']['env']}); "
        f"at the ratio of the library's default, `gradient_updates={g}`, the {len(runs)} Envelope runs of "
        f"{envelope} ({int(runs[0]['steps']):,} env steps each, {hours:.1f} hours of one core in all) would have "
        f"taken about {hours * ratios[g]:.0f} hours, "
        f"if the ratio held over a whole run"
    )


@generator
def pc_reference_beaten(like: str, envelope: str) -> str:
    """Whether the Envelope runs of `envelope` beat the reference front of the conditioned folder `like` (a front
    MO-Gymnasium approximates, as on minecart): per seed, at how many of the metric's weights the best utility of
    its final points (discounted) is above the best of the front's, and by how much at most."""
    rec = envelope_record(envelope, like)
    weights = mo_metrics.weight_grid(len(rec["objectives"]))
    ref = mo_metrics.best_utilities(rec["true_front_discounted"], weights)
    per_seed = []
    for s, run in enumerate(envelope_runs(envelope)):
        seed_best = mo_metrics.best_utilities(mo_metrics.seed_points(rec["agents_discounted"][ENVELOPE], s), weights)
        above = seed_best > ref + 1e-9
        per_seed.append((run["seed"], int(above.sum()), float((seed_best - ref).max())))
    if not any(n for _, n, _ in per_seed):
        return f"at no weight of the metric's {len(weights)} does any Envelope seed beat the reference front"
    parts = [f"seed {seed}: {n} of {len(weights)} weights, by up to {num(d, 3)}" for seed, n, d in per_seed]
    return "the Envelope runs' final points beat the reference front's best utility at some weights (" + (
        "; ".join(parts) + "), so that front is not the optimum here and shares of it are not shares of an optimum"
    )


@functools.cache
def _exact_utilities(env: str, num_objectives: int, gamma: float) -> np.ndarray:
    """The exact optimum's utility at every weight of the metric's grid (resource-gathering only)."""
    resource_gathering_exact.check_env(env)
    utilities, _ = resource_gathering_exact.solve(mo_metrics.weight_grid(num_objectives), gamma)
    return utilities


def _exact(conditioned: str) -> np.ndarray:
    record = _front(conditioned)
    return _exact_utilities(config(conditioned)["env"], len(record["objectives"]), record["discount"])


@generator
def pc_exact_optimum(conditioned: str, per_preference: str, envelope: str) -> str:
    """For resource-gathering: the EUM of the exact optimum (every weight of the metric's grid at its best utility,
    by dynamic programming: envs/resource_gathering_exact.py) at the training discount, and what share of it the
    reference front, the Envelope runs and the best of our agents' rows reach; refuses another env."""
    utilities = _exact(conditioned)
    exact = float(utilities.mean())
    reference = _front(conditioned)["numbers"]["true"]["discounted"]["eum"]
    env_eum = _per_seed(envelope_record(envelope, conditioned)["numbers"], ENVELOPE, "eum")
    label, best = _best_row(conditioned, per_preference)
    return (
        f"the exact optimum's EUM is {num(exact, 3)} (each of the {len(utilities)} weights at its best expected "
        f"utility, by dynamic programming over the env's states: `envs/resource_gathering_exact.py`); the reference "
        f"front's {num(reference, 3)} is {reference / exact:.1%} of it, Envelope's {stat(env_eum, 'pm', 3)} is "
        f"{env_eum.mean() / exact:.1%} of it, and the best of our rows, {label}'s {num(best, 3)}, {best / exact:.1%}"
    )


@generator
def pc_exact_table(conditioned: str, per_preference: str, envelope: str) -> str:
    """For resource-gathering, per agent of the pc_table: EUM as a share of the exact optimum's, and the maximum
    utility loss against the exact optimum (not against the reference front), mean ± sd over seeds."""
    utilities = _exact(conditioned)
    weights = mo_metrics.weight_grid(len(_front(conditioned)["objectives"]))
    sources = [(per_preference, " (one training per preference)"), (conditioned, "")]
    records = [(_front(folder), suffix) for folder, suffix in sources]
    records.append((envelope_record(envelope, conditioned), ""))
    reference = mo_metrics.best_utilities(_front(conditioned)["true_front_discounted"], weights)
    lines = [
        "| agent | EUM, share of the exact optimum's | MUL against the exact optimum |",
        "|---|---|---|",
        f"| the reference front | {reference.mean() / utilities.mean():.1%} | "
        f"{num(float((utilities - reference).max()), 3)} |",
    ]
    for record, suffix in records:
        for agent, per_setting in record["agents_discounted"].items():
            seeds = [mo_metrics.seed_points(per_setting, s) for s in range(len(next(iter(per_setting.values()))))]
            best = [mo_metrics.best_utilities(points, weights) for points in seeds if points.size]  # diverged: none
            share = np.asarray([b.mean() for b in best]) / utilities.mean()
            loss = np.asarray([(utilities - b).max() for b in best])
            share_text = (
                f"{share[0]:.1%} (one seed)" if share.size == 1 else f"{share.mean():.1%} ± {share.std(ddof=1):.1%}"
            )
            lines.append(f"| {_label(agent)}{suffix} | {share_text} | {stat(loss, 'pm', 3)} |")
    return "\n".join(lines)


@generator
def pc_summary_table(domains: list[list[str]]) -> str:
    """The README's view of issue 38, one row per [name, conditioned folder, per-preference folder, Envelope folder]:
    EUM at the training discount (mean ± sd over seeds) of the reference front, GRACIAS trained once per preference,
    GRACIAS-PC, its w = omega baseline, DDQN-PC and Envelope, and GRACIAS-PC against Envelope by the rule."""
    columns = [
        ("GRACIAS, one training per preference", "per_preference", "gracias"),
        ("GRACIAS-PC", "conditioned", "gracias_pc"),
        ("GRACIAS-PC, w = omega", "conditioned", "gracias_pc:w=omega"),
        ("DDQN-PC", "conditioned", "ddqn_pc"),
        ("Envelope (MORL-Baselines)", "envelope", ENVELOPE),
    ]
    lines = [
        "| domain | the known front | " + " | ".join(c[0] for c in columns) + " | GRACIAS-PC against Envelope |",
        "|---" * (len(columns) + 3) + "|",
    ]
    for name, conditioned, per_preference, envelope in domains:
        folders = dict(conditioned=conditioned, per_preference=per_preference, envelope=envelope)
        reference = _front(conditioned)["numbers"]["true"]["discounted"]["eum"]
        cells = [stat(_per_seed(_numbers(folders[f], conditioned), a, "eum"), "pm", 3) for _, f, a in columns]
        verdict = pc_side(conditioned, "gracias_pc", envelope, ENVELOPE)
        lines.append(f"| {name} | {num(reference, 3)} | " + " | ".join(cells) + f" | {verdict} |")
    return "\n".join(lines)

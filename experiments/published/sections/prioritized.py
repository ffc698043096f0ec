"""docs/results.md, "Prioritised replay against uniform (issue 37)": the same sweep with `--set replay=prioritized`
and without, per domain, agent and setting.

Every number from the two folders' metrics.csv and config.json (docs/results/); the verdict words from
experiments.verdicts (`side`: above / below / within noise, by two standard errors of the difference).
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence

from experiments import report, verdicts
from experiments.published.core import generator
from experiments.published.sections.common import RESULTS, config, finals, meta, over_runs, stat, table
from gracias_jax.agents import label_of

_WORDS = {1: "above", -1: "below", 0: "within noise of", None: "not comparable (one seed) with"}


def _replay(folder: str) -> str:
    """The replay the folder's agents trained with (every agent's config.json record must agree)."""
    seen = {a.get("replay", "uniform") for a in config(folder)["agents"].values()}
    if len(seen) != 1:
        raise ValueError(f"{folder}: its agents trained with replays {sorted(seen)}")
    return seen.pop()


def _pair(prioritized: str, uniform: str) -> None:
    """Refuse a pair that is not prioritised against uniform on one domain, budget and seed set."""
    if (_replay(prioritized), _replay(uniform)) != ("prioritized", "uniform"):
        raise ValueError(f"{prioritized} / {uniform} trained with {_replay(prioritized)} / {_replay(uniform)} replay")
    a, b = config(prioritized), config(uniform)
    for key in ("env", "protocol", "seeds", "env_params"):
        if a[key] != b[key]:
            raise ValueError(f"{prioritized} and {uniform} differ in {key}: not one comparison")


@generator
def per_table(prioritized: str, uniform: str, measure: str = "final") -> str:
    """Per agent and setting: prioritised and uniform (mean ± sd over seeds) of the final return (`final`: the
    mean test return over the last 15 epochs) or the mean over the whole run (`over_run`), their difference in
    standard errors, where prioritised stands (`verdicts.side`), and the runs that diverged."""
    _pair(prioritized, uniform)
    pick = finals if measure == "final" else over_runs
    head = "final return" if measure == "final" else "mean return over the run"
    lines = [
        f"| agent | setting | {head}, prioritised | uniform | prioritised - uniform | prioritised is | "
        "runs diverged, prioritised / uniform |",
        "|---|---|---|---|---|---|---|",
    ]
    for agent in report.agents_of(table(prioritized)):
        for s in report.settings_of(table(prioritized)):
            p, u = pick(prioritized, agent, s), pick(uniform, agent, s)
            lines.append(
                f"| {label_of(agent)} | {s} | {stat(p)} | {stat(u)} | {report.in_ses(p, u)} | "
                f"{_WORDS[verdicts.side(p, u)]} uniform | {_diverged(prioritized, agent, s)} / "
                f"{_diverged(uniform, agent, s)} |"
            )
    return "\n".join(lines) + "\n\n(mean ± sd over the seeds that did not diverge.)"


def _diverged(folder: str, agent: str, setting: int) -> int:
    t = table(folder)
    sel = (t["agent"] == agent) & (t["setting"] == setting) & (t["diverged"] != 0)
    return len(set(t["seed"][sel]))


def _comparisons(prioritized: str, uniform: str, measure: str) -> list[tuple[str, object, object]]:
    """(agent, prioritised per seed, uniform per seed) for every agent and setting; an agent trained once per seed
    and reported on every setting (DDQN) counts once."""
    pick = finals if measure == "final" else over_runs
    out, seen = [], set()
    for agent in report.agents_of(table(prioritized)):
        for s in report.settings_of(table(prioritized)):
            p, u = pick(prioritized, agent, s), pick(uniform, agent, s)
            key = (agent, tuple(p.tolist()), tuple(u.tolist()))
            if key not in seen:
                seen.add(key)
                out.append((agent, p, u))
    return out


@generator
def per_count(pairs: Sequence[Sequence[str]], measure: str = "final") -> str:
    """'14 comparisons (...): 2 above, 1 below, 11 within noise': prioritised against uniform (`verdicts.side`)
    over every pair of folders."""
    sides = []
    for prioritized, uniform in pairs:
        _pair(prioritized, uniform)
        sides += [verdicts.side(p, u) for _, p, u in _comparisons(prioritized, uniform, measure)]
    counts = ", ".join(f"{sides.count(k)} {w}" for k, w in ((1, "above"), (-1, "below"), (0, "within noise")))
    return f"{len(sides)} comparisons (agent and setting; DDQN, trained once per seed, once per domain): {counts}"


@generator
def per_speed(prioritized: str, uniform: str) -> str:
    """Per agent, env steps per second prioritised / uniform (config.json timing), and the sweeps' wall times."""
    _pair(prioritized, uniform)
    tp, tu = meta(prioritized)["timing"], meta(uniform)["timing"]
    parts = [f"{label_of(a)} {tp[a]['steps_per_s']:,.0f} / {tu[a]['steps_per_s']:,.0f}" for a in tp if a in tu]
    return (
        f"env steps per second, prioritised / uniform: {', '.join(parts)}; wall time "
        f"{meta(prioritized)['wall_s']:,.0f} s / {meta(uniform)['wall_s']:,.0f} s"
    )


@generator
def per_settings(prioritized: str) -> str:
    """What the prioritised folder's agents trained with: its priority fields, from config.json."""
    agent = next(iter(config(prioritized)["agents"].values()))
    return ", ".join(f"`{k}={agent[k]:g}`" for k in ("priority_alpha", "priority_beta_start", "priority_epsilon"))


@generator
def per_cost(folder: str = "per-step-cost") -> str:
    """'Racetrack, GRACIAS: 0.26 s uniform, 0.76 s prioritised (2.9x); ...': one run's epoch, median of the
    interleaved timings benchmarks/prioritized_replay_cost.py wrote to docs/results/<folder>/cost.json."""
    with open(os.path.join(RESULTS, folder, "cost.json")) as f:
        rows = json.load(f)["rows"]
    names = {"racetrack": "Racetrack", "bunny_world": "Bunny World"}
    return "; ".join(
        f"{names.get(r['env'], r['env'])}, {label_of(r['agent'])}: {r['uniform_s']:.2f} s uniform, "
        f"{r['prioritized_s']:.2f} s prioritised ({r['ratio']:.1f}x) per epoch of "
        f"{r['env_steps_per_epoch']:,} env steps"
        for r in rows
    )


@generator
def per_added_share(folder: str = "per-step-cost") -> str:
    """'56-76%': the range over cost.json's rows of the time prioritised replay adds to an epoch, as a share of
    the prioritised epoch ((prioritised - uniform) / prioritised)."""
    with open(os.path.join(RESULTS, folder, "cost.json")) as f:
        rows = json.load(f)["rows"]
    shares = [100 * (r["prioritized_s"] - r["uniform_s"]) / r["prioritized_s"] for r in rows]
    lo, hi = min(shares), max(shares)
    return f"{lo:.0f}%" if round(lo) == round(hi) else f"{lo:.0f}-{hi:.0f}%"

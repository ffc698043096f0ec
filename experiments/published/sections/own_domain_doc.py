"""docs/own_domain.md: the two example sweeps ("Run the sweep": examples.treasure_grid; "A simulator in plain
Python": examples.forage).

Every number read from the committed folders docs/results/example-treasure-grid-200x2 and
docs/results/example-forage-200x2 (metrics.csv and config.json). A run's value over "final" epochs is its mean
over the last `report.FINAL_WINDOW` epochs, the window of the final return; "first" and "last" are one epoch.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from experiments import report
from experiments.published.core import generator
from experiments.published.sections.common import curve, finals, meta, num, stat, table
from gracias_jax.agents import label_of

WINDOW = report.FINAL_WINDOW


def _per_run(folder: str, agent: str, setting: int, column: str, epochs: str) -> np.ndarray:
    """Per seed: `column` over the `epochs` ('first', 'last' or 'final') of one (agent, setting)."""
    c = curve(folder, agent, setting, column)
    if epochs == "first":
        return c[:, 0]
    if epochs == "last":
        return c[:, -1]
    if epochs == "final":
        return c[:, -min(WINDOW, c.shape[1]) :].mean(axis=1)
    raise ValueError(f"epochs {epochs!r}: 'first', 'last' or 'final'")


def _runs(
    folder: str, column: str, epochs: str, agents: Sequence[str] | None, settings: Sequence[int] | None
) -> np.ndarray:
    t = table(folder)
    agents = list(agents or report.agents_of(t))
    settings = list(settings or report.settings_of(t))
    return np.concatenate([_per_run(folder, a, s, column, epochs) for a in agents for s in settings])


@generator
def own_domain_table(folder: str) -> str:
    """Agents x settings, each cell the final test return (mean ± sd over seeds, as summary.md), then the mean
    greedy test episode length over the same epochs (mean over seeds)."""
    t = table(folder)
    settings = report.settings_of(t)
    lines = [
        "| agent | " + " | ".join(f"setting {s}" for s in settings) + " |",
        "|---|" + "---|" * len(settings),
    ]
    for a in report.agents_of(t):
        lengths = [float(_per_run(folder, a, s, "test_length", "final").mean()) for s in settings]
        cells = [f"{stat(finals(folder, a, s))}, {num(n, 0)} steps" for s, n in zip(settings, lengths)]
        lines.append(f"| {label_of(a)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


@generator
def own_domain_runs(
    folder: str,
    column: str = "test_length",
    epochs: str = "final",
    agents: Sequence[str] | None = None,
    settings: Sequence[int] | None = None,
    how: str = "range",
    digits: int = 0,
) -> str:
    """One column's per-run values (each run's mean over `epochs`) over the named agents and settings (default:
    all): 'range' ('16 to 39', one number where they agree), else through `stat` ('min', 'max', 'mean', ...)."""
    values = _runs(folder, column, epochs, agents, settings)
    if how == "range":
        lo, hi = num(float(values.min()), digits), num(float(values.max()), digits)
        return lo if lo == hi else f"{lo} to {hi}"
    return stat(values, how, digits)


@generator
def own_domain_time(folder: str) -> str:
    """'114 s wall, 62 s of it compiling and 17 s training': config.json's wall time and its agents' compile and
    run times, summed over the agents."""
    m = meta(folder)
    timing = m["timing"].values()
    compile_s = sum(t["compile_s"] for t in timing)
    run_s = sum(t["run_s"] for t in timing)
    return f"{m['wall_s']:,.0f} s wall, {compile_s:,.0f} s of it compiling and {run_s:,.0f} s training"


@generator
def own_domain_rates(folder: str) -> str:
    """The agents' training rates, slowest to fastest: '2,887 (GRACIAS) to 9,328 (GM-Q) env-steps/s'."""
    timing = meta(folder)["timing"]
    lo = min(timing, key=lambda a: timing[a]["steps_per_s"])
    hi = max(timing, key=lambda a: timing[a]["steps_per_s"])
    return (
        f"{timing[lo]['steps_per_s']:,.0f} ({label_of(lo)}) to {timing[hi]['steps_per_s']:,.0f} ({label_of(hi)}) "
        "env-steps/s"
    )


@generator
def own_domain_env_steps(folder: str) -> str:
    """Training env steps per run: epochs x train_steps_per_epoch (config.json), e.g. '4,000'."""
    m = meta(folder)
    return f"{m['num_epochs'] * m['train_steps_per_epoch']:,}"


@generator
def own_domain_epsilon(folder: str) -> str:
    """The exploration epsilon of the last epoch (metrics.csv; the same in every run), e.g. '0.62'."""
    t = table(folder)
    last = t["epsilon"][t["epoch"] == t["epoch"].max()]
    if not np.allclose(last, last[0]):
        raise ValueError(f"{folder}: the runs end at different epsilons {sorted(set(last))}")
    return f"{float(last[0]):.2f}"


@generator
def own_domain_once(folder: str) -> str:
    """The agents trained once per seed and reported on every setting (config.json), e.g. 'DDQN'."""
    once = meta(folder).get("once_per_seed") or []
    return " and ".join(label_of(a) for a in once) or "none"


def _settings_words(settings: Sequence[int]) -> str:
    s = [str(k) for k in settings]
    return f"setting {s[0]}" if len(s) == 1 else f"settings {', '.join(s[:-1])} and {s[-1]}"


@generator
def own_domain_devices(folder: str) -> str:
    """The CPU devices the sweep split its runs over (config.json), e.g. '2 devices'."""
    d = int(meta(folder)["devices"])
    return f"{d} device" + ("" if d == 1 else "s")


@generator
def own_domain_leaders(folder: str, agents: Sequence[str] | None = None) -> str:
    """Per setting the agent with the highest seed-mean final return, settings grouped by agent: 'DDQN on
    settings 1 and 3, GM-Q on setting 2'."""
    t = table(folder)
    agents = list(agents or report.agents_of(t))
    lead: dict[str, list[int]] = {}
    for s in report.settings_of(t):
        best = max(agents, key=lambda a: float(finals(folder, a, s).mean()))
        lead.setdefault(best, []).append(s)
    return ", ".join(f"{label_of(a)} on {_settings_words(ss)}" for a, ss in lead.items())


@generator
def own_domain_shortest(folder: str, column: str = "test_length") -> str:
    """The (agent, setting) whose greedy test episodes are shortest over the final epochs (seed mean): "GM-Q's on
    setting 2 (10 steps)"."""
    t = table(folder)
    runs = [
        (float(_per_run(folder, a, s, column, "final").mean()), a, s)
        for a in report.agents_of(t)
        for s in report.settings_of(t)
    ]
    value, a, s = min(runs)
    return f"{label_of(a)}'s on setting {s} ({num(value, 0)} steps)"


@generator
def own_domain_shift(folder: str, setting: int, base: int = 1, agents: Sequence[str] | None = None) -> str:
    """Each agent's seed-mean final return on `base`, then on `setting`, and whether every one is lower, higher
    or not all the same way: 'lower for each: GRACIAS -5.0 to -7.3, GM-Q -3.5 to -6.1'."""
    agents = list(agents or report.agents_of(table(folder)))
    pairs = [(float(finals(folder, a, base).mean()), float(finals(folder, a, setting).mean())) for a in agents]
    if all(b < a for a, b in pairs):
        word = "lower for each"
    elif all(b > a for a, b in pairs):
        word = "higher for each"
    else:
        word = "not the same way for each"
    return f"{word}: " + ", ".join(f"{label_of(x)} {num(a)} to {num(b)}" for x, (a, b) in zip(agents, pairs))


@generator
def own_domain_spread(folder: str, setting: int, agents: Sequence[str] | None = None) -> str:
    """One setting's seed-mean final returns from the highest to the lowest agent: '-3.5 (GM-Q) to -5.3 (DDQN)'."""
    agents = list(agents or report.agents_of(table(folder)))
    means = {a: float(finals(folder, a, setting).mean()) for a in agents}
    hi, lo = max(means, key=means.get), min(means, key=means.get)
    return f"{num(means[hi])} ({label_of(hi)}) to {num(means[lo])} ({label_of(lo)})"

"""The multi-objective runs at the discount they train with (issue 36): Deep Sea Treasure against its optimum,
the preference fronts, resource-gathering and minecart.

Every number from the run's own folder: metrics.csv's discounted test returns (`test_dreturn`, `test_dvec_*`)
and undiscounted ones (`test_return`, `test_vec_*`), config.json's protocol (discount, exploration) and
summary (the optimum at the discount and undiscounted, the front's hypervolume, EUM and MUL).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from envs import resource_gathering_exact
from experiments import report, verdicts
from experiments.published.core import generator
from experiments.published.sections.common import _agent, _setting, config, meta, num, stat, table
from gracias_jax.agents import label_of


def _final(folder: str, agent: str, column: str, setting: int | None = None) -> np.ndarray:
    """Per seed (diverged runs left out): the mean of `column` over the final window."""
    return report.final_returns(table(folder), _agent(folder, agent), _setting(folder, setting), column=column)


def _diverged(folder: str, agent: str) -> int:
    t = table(folder)
    sel = (t["agent"] == agent) & (t["diverged"] != 0)
    return len(set(t["seed"][sel]))


@generator
def mo_d_protocol(folder: str) -> str:
    """'discount 0.99 (modules and arbitrator), epsilon from 1.0 to 0.05 over the first 10,000 env steps (a
    tenth of the run)': what the run trained with, from its config.json."""
    c = config(folder)
    domain = c["protocol"]["domain_config"]
    agent = next(iter(c["agents"].values()))
    total = c["protocol"]["num_epochs"] * c["protocol"]["train_steps_per_epoch"]
    share = agent["epsilon_decay_steps"] / total
    return (
        f"discount {domain['module_gamma']:g} (`module_gamma`) and {domain['arbitrator_gamma']:g} "
        f"(`arbitrator_gamma`); epsilon from {agent['epsilon_start']:g} to {agent['epsilon_end']:g} over the first "
        f"{agent['epsilon_decay_steps']:,} of {total:,} training env steps per run ({share:.0%})"
    )


@generator
def mo_d_optimum(folder: str, discounted: bool = True) -> str:
    """The optimum of the global reward the run records, at its training discount or undiscounted."""
    m = meta(folder)
    value = m["optimum_discounted"] if discounted else m["optimum"]
    (only,) = value.values()
    return f"{only:.4g}"


@generator
def mo_d_exact_optimum(folder: str) -> str:
    """For a resource-gathering run: the exact optimum of its setting-1 global reward at its discount (dynamic
    programming, envs/resource_gathering_exact.py) against the reference optimum its table is a share of."""
    c = config(folder)
    resource_gathering_exact.check_env(c["env"])
    weights = np.asarray(c["env_params"]["setting 1"]["weights"])
    (exact,), _ = resource_gathering_exact.solve(weights[None], meta(folder)["discount"])
    (reference,) = meta(folder)["optimum_discounted"].values()
    return (
        f"the exact optimum of that global reward at the discount, by dynamic programming over the env's states "
        f"(`envs/resource_gathering_exact.py`), is {exact:.4g}; the table's {reference:.4g} is "
        f"{reference / exact:.0%} of it"
    )


@generator
def mo_d_optimum_table(folder: str) -> str:
    """Per agent: the final return at the training discount and its share of that optimum, the undiscounted final
    return and its share, the discounted vector return, the trend of the discounted curve, diverged runs."""
    m = meta(folder)
    (best_d,) = m["optimum_discounted"].values()
    best = next(iter((m.get("optimum") or {}).values()), None)  # None: no undiscounted front known (MO-Gymnasium's)
    objectives = [c[len("test_dvec_") :] for c in table(folder) if c.startswith("test_dvec_")]
    gamma = m["discount"]
    shown = f"share of {best:.4g}" if best is not None else "no undiscounted optimum known"
    lines = [
        f"| agent | final, discounted (share of {best_d:.4g}) | final, undiscounted ({shown}) | "
        f"discounted vector return ({', '.join(objectives)}) | discounted curve, last half | seeds diverged |",
        "|---|---|---|---|---|---|",
    ]
    for a in report.agents_of(table(folder)):
        d, u = _final(folder, a, "test_dreturn"), _final(folder, a, "test_return")
        share = lambda x, b: f" ({x.mean() / b:.0%})" if x.size and b and b > 0 and x.mean() > 0 else ""  # noqa: E731
        vec = ", ".join(num(float(_final(folder, a, f"test_dvec_{o}").mean()), 2) for o in objectives)
        curves = report.curves(table(folder), a, _setting(folder, None), "test_dreturn")[1]
        lines.append(
            f"| {label_of(a)} | {stat(d, 'pm', 2)}{share(d, best_d)} | {stat(u)}{share(u, best)} | ({vec}) | "
            f"{verdicts.trend(curves)} | {_diverged(folder, a)} |"
        )
    return "\n".join(lines) + f"\n\n(gamma {gamma:g}; mean ± sd over the seeds that did not diverge.)"


@generator
def mo_d_ranking(folder: str, column: str = "test_dreturn") -> str:
    """Who is the best by the rule on the final discounted return, and how each other agent stands to it."""
    samples = {a: _final(folder, a, column) for a in report.agents_of(table(folder))}
    samples = {a: v for a, v in samples.items() if v.size}
    top, word = verdicts.best(samples)
    others = []
    for a, v in samples.items():
        if a == top:
            continue
        where = {1: "above", -1: "below", 0: "within noise of", None: "(one seed) beside"}[
            verdicts.side(v, samples[top])
        ]
        others.append(f"{label_of(a)} {where} it")
    return f"{label_of(top)} {word}; " + ", ".join(others)


@generator
def mo_d_seeds_at_optimum(folder: str, agent: str, tolerance: float = 0.01) -> str:
    """'2 of 3 seeds': the seeds whose final undiscounted return is within `tolerance` of the optimum."""
    (best,) = meta(folder)["optimum"].values()
    t = table(folder)
    seeds = sorted(set(t["seed"][t["agent"] == agent]))
    final = _final(folder, agent, "test_return")
    return f"{int(np.sum(np.abs(final - best) <= tolerance))} of {len(seeds)} seeds"


@generator
def mo_d_wall(folders: Sequence[str]) -> str:
    """'443 + 412 s': the sweeps' wall times."""
    return " + ".join(f"{meta(f)['wall_s']:,.0f}" for f in folders) + " s"


@generator
def mo_d_against(folder: str, old_folder: str, column: str = "test_return") -> str:
    """Per agent, its final return in `folder` against `old_folder`'s by the rule: 'GRACIAS below (-2.8 SE), ...'."""
    parts = []
    for a in report.agents_of(table(folder)):
        new, old = _final(folder, a, column), _final(old_folder, a, column)
        where = {1: "above", -1: "below", 0: "within noise", None: "no SE"}[verdicts.side(new, old)]
        parts.append(f"{label_of(a)} {where} ({report.in_ses(new, old)})")
    return ", ".join(parts)


def _scores(folder: str) -> dict:
    return meta(folder)["front"]["numbers"]


def _cell(values: list, digits: int = 2, share_of: float | None = None) -> str:
    kept = np.asarray([v for v in values if v is not None], float)
    if not kept.size:
        return "-"
    text = stat(kept, "pm" if kept.size > 1 else "mean", digits)
    return text + (f" ({kept.mean() / share_of:.0%})" if share_of else "")


@generator
def mo_d_front_table(folders: Sequence[str], labels: Sequence[str]) -> str:
    """Per folder and agent: hypervolume (share of the true front's), EUM and MUL of each seed's points over the
    preferences, at the training discount and undiscounted, mean ± sd over seeds; first the true front's own."""
    lines = [
        "| agent | HV, discounted | EUM, discounted | MUL, discounted | HV, undiscounted | EUM, undiscounted | "
        "MUL, undiscounted |",
        "|---|---|---|---|---|---|---|",
    ]
    true = _scores(folders[0])["true"]
    lines.append(
        "| the true front | "
        + " | ".join(
            num(true[kind][m], 2) for kind in ("discounted", "undiscounted") for m in ("hypervolume", "eum", "mul")
        )
        + " |"
    )
    for folder, label in zip(folders, labels):
        numbers = _scores(folder)
        for a in numbers["discounted"]:
            cells = []
            for kind in ("discounted", "undiscounted"):
                per_seed = numbers[kind][a]
                cells += [
                    _cell([s["hypervolume"] for s in per_seed], share_of=numbers["true"][kind]["hypervolume"]),
                    _cell([s["eum"] for s in per_seed]),
                    _cell([s["mul"] for s in per_seed]),
                ]
            lines.append(f"| {label_of(a)}{label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


@generator
def mo_d_front_facts(folder: str) -> str:
    """'11 preferences from (1, 0) to (0, 1); reference point (0, -25); EUM and MUL over 101 weights'."""
    f = meta(folder)["front"]
    prefs = list(f["preferences"].values())
    show = lambda p: "(" + ", ".join(f"{x:g}" for x in p) + ")"  # noqa: E731
    return (
        f"{len(prefs)} preferences from {show(prefs[0])} to {show(prefs[-1])}; hypervolume reference point "
        f"{show(f['reference_point'])}; EUM and MUL over {f['numbers']['weights']}"
    )


@generator
def mo_d_front_rank(folder: str, kind: str = "discounted", measure: str = "hypervolume") -> str:
    """The agents by a front measure with the rule (seeds as samples): 'DDQN the best; ...'."""
    numbers = _scores(folder)[kind]
    samples = {a: np.asarray([s[measure] for s in v if s[measure] is not None], float) for a, v in numbers.items()}
    top, word = verdicts.best(samples)
    relation = {1: "above", -1: "below", 0: "within noise of", None: "beside"}
    others = [f"{label_of(a)} {relation[verdicts.side(v, samples[top])]} it" for a, v in samples.items() if a != top]
    return f"{label_of(top)} {word}; " + ", ".join(others)


@generator
def mo_d_protocol_all(folders: Sequence[str]) -> str:
    """What every one of `folders` trained with, if they agree (else an error naming the one that differs):
    the discount and the share of each run's training env steps over which epsilon decays."""
    seen = {}
    for folder in folders:
        c = config(folder)
        agent = next(iter(c["agents"].values()))
        total = c["protocol"]["num_epochs"] * c["protocol"]["train_steps_per_epoch"]
        seen[folder] = (
            c["protocol"]["domain_config"]["module_gamma"],
            c["protocol"]["domain_config"]["arbitrator_gamma"],
            agent["epsilon_start"],
            agent["epsilon_end"],
            round(agent["epsilon_decay_steps"] / total, 6),
        )
    first = next(iter(seen.values()))
    for folder, value in seen.items():
        if value != first:
            raise ValueError(f"{folder} trained with {value}, {folders[0]} with {first}: say them apart")
    module, arbitrator, start, end, share = first
    return (
        f"discount {module:g} (`module_gamma`) and {arbitrator:g} (`arbitrator_gamma`); epsilon from {start:g} "
        f"to {end:g} over the first {share:.0%} of each run's training env steps"
    )


@generator
def mo_d_front_against(folder: str, other_folder: str, kind: str = "discounted", measure: str = "hypervolume") -> str:
    """Per agent, a front measure in `folder` against the same agent's in `other_folder`, by the rule (seeds as
    samples): 'GRACIAS below (-2.1 SE), ...'."""
    mine, theirs = _scores(folder)[kind], _scores(other_folder)[kind]
    parts = []
    for a in mine:
        x = np.asarray([s[measure] for s in mine[a] if s[measure] is not None], float)
        y = np.asarray([s[measure] for s in theirs[a] if s[measure] is not None], float)
        where = {1: "above", -1: "below", 0: "within noise", None: "no SE"}[verdicts.side(x, y)]
        parts.append(f"{label_of(a)} {where} ({report.in_ses(x, y)})")
    return ", ".join(parts)

"""summary.md, the reproduction report of a run folder: what ran, the final-return table, the optimum where
the domain knows one, the claims section (experiments.report.claims), the budget, time, problems, figures."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from experiments.presets import plural, seeds_words
from experiments.report.claims import claims_section
from experiments.report.table import Table, agents_of, final_returns, final_window_words, settings_of
from gracias_jax.agents import label_of


def plus_minus(values: np.ndarray) -> str:
    """'12.3 ± 4.5': the mean ± std (ddof=1) of per-seed numbers, for the tables' cells; '-' for none."""
    if values.size == 0:
        return "-"
    std = values.std(ddof=1) if values.size > 1 else 0.0
    return f"{values.mean():.1f} ± {std:.1f}"


def final_table_markdown(table: Table) -> str:
    agents, settings = agents_of(table), settings_of(table)
    lines = ["| agent | " + " | ".join(f"setting {s}" for s in settings) + " |", "|---|" + "---|" * len(settings)]
    for a in agents:
        cells = [plus_minus(final_returns(table, a, s)) for s in settings]
        lines.append(f"| {label_of(a)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def budget_markdown(meta: dict[str, Any]) -> list[str]:
    """'## Budget' for a sweep shorter than the domain's budget (the paper's, for the paper's domains): what it
    trained, what the full budget would cost at this sweep's measured speed, and what longer runs of the
    domain have shown."""
    episodes = meta.get("episodes")
    paper = meta.get("budget_episodes", meta.get("paper_episodes"))  # paper_episodes: folders written before
    if not episodes or not paper or episodes >= paper:
        return []
    whose = "the paper's" if meta.get("budget_from_paper", "paper_episodes" in meta) else "the domain's default"
    text = f"This sweep trained {episodes} of {whose} {paper} episodes per run ({episodes / paper:.0%})."
    run_s = sum(t["run_s"] for t in meta.get("timing", {}).values())
    if run_s > 0:
        text += (
            f" At its measured speed {whose} budget for the same grid would take about "
            f"{run_s * paper / episodes / 60:.0f} min of training here ({plural(meta['devices'], 'device')})."
        )
    return ["## Budget", "", " ".join(filter(None, [text, meta.get("budget_note", "")])), ""]


def optimum_markdown(table: Table, optimum: dict[str, float]) -> list[str]:
    """'## Against the optimum': per setting with a known optimum (meta["optimum"], keyed by the setting as text),
    the best undiscounted return any policy reaches, each agent's final return beside it and as a share of it."""
    settings = [s for s in settings_of(table) if str(s) in optimum]
    if not settings:
        return []
    lines = [
        "## Against the optimum",
        "",
        "The best undiscounted return of the global reward any policy reaches (from the env's known Pareto "
        "front), and each agent's final test return as a share of it (shown where the optimum is above 0). "
        "A test return above the optimum would be a bug.",
        "",
        "| agent | " + " | ".join(f"setting {s}" for s in settings) + " |",
        "|---|" + "---|" * len(settings),
        "| optimum | " + " | ".join(f"{optimum[str(s)]:.4g}" for s in settings) + " |",
    ]
    for a in agents_of(table):
        cells = []
        for s in settings:
            final, best = final_returns(table, a, s), optimum[str(s)]
            share = f" ({final.mean() / best:.0%})" if final.size and best > 0 else ""
            cells.append(plus_minus(final) + share)
        lines.append(f"| {label_of(a)} | " + " | ".join(cells) + " |")
    return lines + [""]


def discounted_optimum_markdown(table: Table, meta: dict[str, Any]) -> list[str]:
    """The same at the training discount (meta["discount"]; the MO domains train at 0.99): per setting with a known
    discounted optimum (meta["optimum_discounted"]), each agent's final discounted test return (`test_dreturn`),
    its share of the optimum, and its final discounted vector return (`test_dvec_<objective>`), from
    `experiments.mo_metrics.against_optimum` (what config.json's summary records as "against_optimum")."""
    from experiments import mo_metrics

    discounted = meta.get("optimum_discounted") or {}
    if not discounted or "test_dreturn" not in table or meta.get("discount") is None:
        return []
    record = mo_metrics.against_optimum(table, meta)
    settings = [k for k, row in record["settings"].items() if row["optimum_discounted"] is not None]
    if not settings:
        return []
    vec = lambda x: "(" + ", ".join("-" if v is None else f"{v:.3g}" for v in x) + ")"  # noqa: E731
    undiscounted = meta.get("optimum") or {}
    lines = [] if any(str(s) in undiscounted for s in settings_of(table)) else ["## Against the optimum", ""]
    lines += [
        f"At the training discount, gamma {meta['discount']:g}: the best return of the global reward "
        "discounted so (sum_t gamma^t r_t; from the env's known front at that discount), each agent's final "
        "discounted test return and its share of it (where the optimum is above 0), then its final "
        f"discounted vector return over ({', '.join(record['objectives'])}), mean over seeds. This is the "
        "objective the agents were trained on.",
        "",
        "| agent | " + " | ".join(f"setting {k}" for k in settings) + " |",
        "|---|" + "---|" * len(settings),
        "| optimum (discounted) | "
        + " | ".join(f"{record['settings'][k]['optimum_discounted']:.4g}" for k in settings)
        + " |",
    ]
    for a in agents_of(table):
        cells = []
        for k in settings:
            entry = record["settings"][k]["agents"][a]
            share = "" if entry["share_discounted"] is None else f" ({entry['share_discounted']:.0%})"
            cells.append(plus_minus(np.asarray(entry["final_discounted"])) + share)
        lines.append(f"| {label_of(a)} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "| agent | " + " | ".join(f"setting {k}: discounted vector return" for k in settings) + " |",
        "|---|" + "---|" * len(settings),
    ]
    for a in agents_of(table):
        lines.append(
            f"| {label_of(a)} | "
            + " | ".join(vec(record["settings"][k]["agents"][a]["final_vector_discounted"]) for k in settings)
            + " |"
        )
    return lines + [""]


def write_summary(path: str, table: Table, meta: dict[str, Any]) -> str:
    """summary.md: what ran, the final-return table, the paper's claims, failures and figures."""
    lines = [meta.get("title") or f"# Sweep `{meta['preset']}` on {meta['env']}", ""]
    if meta.get("description"):
        lines += [meta["description"], ""]
    budget = (
        meta.get("budget") or f"{meta['episodes']} training episodes"
    )  # folders of the former Qbert command: in env steps
    seeds = seeds_words(meta.get("seeds_per_agent") or meta["seeds"])  # per agent in a merged folder
    lines += [
        f"- command: `{meta['command']}`",
        f"- started: {meta['started']}; devices: {meta['devices']}",
        f"- budget: {budget} = {meta['num_epochs']} epochs x {meta['train_steps_per_epoch']} env steps, "
        f"{meta['test_episodes']} greedy test episodes per epoch; {seeds}; settings "
        f"{', '.join(map(str, meta['settings']))}",
    ]
    if meta.get("pretrain"):
        lines.append(f"- pre-training: {meta['pretrain']}")
    lines.append("")
    if table:
        lines += [
            "## Final test return",
            "",
            f"Mean ± std (ddof=1) over seeds of each run's mean test return over {final_window_words(table)} "
            "(greedy policy, mean of the epoch's test episodes). Diverged runs are left out.",
            "",
            final_table_markdown(table),
            "",
            "Training episodes finished per run (mean over runs): "
            + ", ".join(f"{label_of(a)} {_episodes(table, a):.0f}" for a in agents_of(table))
            + ".",
            "",
        ]
        lines += optimum_markdown(table, meta.get("optimum") or {})
        lines += discounted_optimum_markdown(table, meta)
        if meta.get("front"):  # --preset front (experiments/front.py): its section instead of the paper's claims
            from experiments import front

            lines += front.markdown(meta["front"])
        if "ddqn" in agents_of(table) and len(settings_of(table)) > 1 and not meta.get("front"):
            if "ddqn" in meta.get("once_per_seed", ()):
                lines += [
                    "DDQN learns from the global reward only, which no reward setting changes, and every "
                    "setting gets the same seed keys: so it was trained once per seed and those runs are "
                    "reported on every setting (its rows, figures and table entries repeat them).",
                    "",
                ]
            elif "once_per_seed" in meta:  # this domain's settings differ beyond the module rewards
                lines += [
                    "DDQN trained on each setting: this domain's reward settings differ beyond the module rewards.",
                    "",
                ]
            else:  # folders written before once_per_seed was recorded (the paper's domains)
                lines += [
                    "DDQN learns from the global reward only, which no reward setting changes, and every "
                    "setting gets the same seed keys: its runs are the same on every setting.",
                    "",
                ]
        lines += [] if meta.get("front") else claims_section(table, meta)
    lines += budget_markdown(meta)
    if meta.get("pretrain_table"):
        lines += ["## Pre-trained modules", "", meta["pretrain_table"], ""]
    timing = meta.get("timing", {})
    if timing:
        lines += ["## Time", "", "| agent | runs | compile (s) | run (s) | env-steps/s |", "|---|---|---|---|---|"]
        for a, t in timing.items():
            lines.append(
                f"| {label_of(a)} | {t['runs']} | {_seconds(t.get('compile_s'))} | {t['run_s']:.1f} | "
                f"{t['steps_per_s']:,.0f} |"
            )
        if meta.get("rollouts"):
            lines.append(f"| rollout GIFs | {len(meta['rollouts'])} | | {meta.get('rollout_s', float('nan')):.1f} | |")
        wall = meta.get("wall_words") or f"Total wall time: {meta.get('wall_s', float('nan')):.0f} s."
        lines += ["", wall, ""]
    problems = meta.get("problems", [])
    lines += ["## Problems", ""]
    lines += [f"- {p}" for p in problems] if problems else ["None: every run finished with finite numbers."]
    lines.append("")
    figures = meta.get("figures", [])
    if figures or meta.get("views_notes"):
        lines += ["## Figures", ""]
        lines += [f"- {note}" for note in meta.get("views_notes", [])]  # what the domain could not show, and why
        lines += [""] if meta.get("views_notes") else []
        lines += [f"![{os.path.basename(f)}]({f})" for f in figures]
        lines.append("")
    rollouts = meta.get("rollouts", [])
    if rollouts:
        lines += [
            "## Watch a trained agent",
            "",
            f"One greedy test episode per agent ({meta.get('rollout_note', '')}): the world, and beside it "
            "the weights w that chose each action (GRACIAS: the arbitrator's weights; Arbi-Q: the module it "
            "picked, one-hot; GM-Q and DDQN have no arbitrator: w = 1).",
            "",
        ]
        lines += [f"![{os.path.basename(f)}]({f})" for f in rollouts]
        lines.append("")
    with open(path, "w") as f:
        f.write("\n".join(lines))
    return path


def _episodes(table: Table, agent: str) -> float:
    sel = table["agent"] == agent
    last = sel & (table["epoch"] == table["epoch"][sel].max())
    return float(table["train_episodes_total"][last].mean())


def _seconds(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"  # None: not measured apart (Qbert compiles in its first epoch)

"""The tidy metrics table (metrics.csv) and the reproduction report (summary.md).

A table is a dict of equal-length numpy columns, one row per (agent, setting,
seed, epoch). It is built from the trainer's metrics, written to and read back
from CSV with the standard library, so figures and reports can be redrawn
from a finished run folder alone (`python -m experiments.run_folder RUN_DIR`).
"""

from __future__ import annotations

import csv
import os
from typing import Any, Sequence

import numpy as np

from experiments.presets import GRACIAS_AGENTS, LABELS

Table = dict[str, np.ndarray]
KEY_COLUMNS = ("agent", "setting", "seed", "epoch")
FINAL_WINDOW = 15  # final return = mean test return of the last 15 epochs (the paper's running average)


# Columns written when the trainer reports them: `updates` (learning updates in the epoch; every trainer
# now) and `test_finished` (share of test games that finished; trainers with a test-step cap:
# Qbert, MO-Gymnasium). Folders written before either existed lack them.
OPTIONAL_COLUMNS = ("test_finished", "updates")


def metrics_table(agent: str, settings: Sequence[int], metrics: dict[str, np.ndarray],
                  module_names: Sequence[str], diverged: set[tuple[int, int]] = frozenset(),
                  solo_module: int | None = None) -> Table:
    """Rows for one agent from its metrics (leaves [S, R, E, ...]); setting numbers are the paper's."""
    num_settings, num_seeds, num_epochs = metrics["test_return"].shape
    s, r, e = np.meshgrid(np.arange(num_settings), np.arange(num_seeds), np.arange(num_epochs), indexing="ij")
    flat = lambda x: np.asarray(x, np.float64).reshape(-1)
    table: Table = {
        "agent": np.full(s.size, agent, dtype=object),
        "setting": np.asarray(settings)[s].reshape(-1),
        "seed": r.reshape(-1),
        "epoch": e.reshape(-1) + 1,
        "env_steps": flat(metrics["env_steps"]),
        "train_episodes": flat(metrics["train_episodes"]),
        "train_episodes_total": flat(np.cumsum(metrics["train_episodes"], axis=2)),
    }
    for name in ("test_return", "test_length", "train_return", "train_length", "epsilon"):
        table[name] = flat(metrics[name])
    table["loss_arbitrator"] = flat(metrics["arbitrator_loss"])
    loss, weights = metrics["module_loss"], metrics["weights"]  # [S, R, E, K]
    nan = np.full(s.size, np.nan)
    single = loss.shape[-1] == 1 and len(module_names) != 1
    for i, name in enumerate(module_names):
        if single:  # ddqn (one monolithic net) or a solo module
            table[f"loss_{name}"] = flat(loss[..., 0]) if solo_module == i else nan
        else:
            table[f"loss_{name}"] = flat(loss[..., i])
    table["loss_monolithic"] = flat(loss[..., 0]) if single and solo_module is None else nan
    for i, name in enumerate(module_names):
        table[f"w_{name}"] = nan if single else flat(weights[..., i])
    table.update(saturation_columns(metrics, module_names, single, flat))
    for name in OPTIONAL_COLUMNS:
        if name in metrics:
            table[name] = flat(metrics[name])
    bad = np.array([(si, ri) in diverged for si, ri in zip(s.reshape(-1), r.reshape(-1))], bool)
    table["diverged"] = bad.astype(np.int64)
    return table


def saturation_columns(metrics: dict[str, np.ndarray], module_names: Sequence[str], single: bool,
                       flat: Any) -> Table:
    """w_corner (share of greedy test steps whose w has every w_i within 0.01 of 0 or 1), w0_<module> and
    w1_<module> (w_i at 0, at 1); NaN for agents without modules to weigh (DDQN, a solo module)."""
    nan = np.full(flat(metrics["test_return"]).size, np.nan)
    if "w_corner" not in metrics:  # a run recorded before these metrics existed
        return {}
    out = {"w_corner": nan if single else flat(metrics["w_corner"])}
    for i, name in enumerate(module_names):
        out[f"w0_{name}"] = nan if single else flat(metrics["w_at0"][..., i])
        out[f"w1_{name}"] = nan if single else flat(metrics["w_at1"][..., i])
    return out


def concat(tables: Sequence[Table]) -> Table:
    tables = [t for t in tables if t]
    if not tables:
        return {}
    columns = list(tables[0])
    for t in tables[1:]:
        columns += [c for c in t if c not in columns]
    out = {}
    for c in columns:
        parts = [t[c] if c in t else np.full(len(t["agent"]), np.nan) for t in tables]
        out[c] = np.concatenate(parts)
    return out


def write_csv(table: Table, path: str) -> str:
    columns = list(table)
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for row in zip(*(table[c] for c in columns)):
            writer.writerow(_cell(v) for v in row)
    return path


def _cell(v: Any) -> str:
    if isinstance(v, (float, np.floating)):
        return "nan" if np.isnan(v) else ("inf" if v > 0 else "-inf") if np.isinf(v) else f"{float(v):.6g}"
    return str(v)


INT_COLUMNS = ("setting", "seed", "epoch", "diverged")


def table_from_rows(rows: Sequence[dict[str, Any]]) -> Table:
    """A table from one dict per row (e.g. rows read back from metrics.csv); columns in first-row order."""
    if not rows:
        return {}
    columns = list(rows[0])
    columns += [c for row in rows[1:] for c in row if c not in columns]
    table: Table = {}
    for c in columns:
        values = [row.get(c, np.nan) for row in rows]
        dtype = object if c == "agent" else np.int64 if c in INT_COLUMNS else np.float64
        table[c] = np.asarray(values, dtype=dtype)
    return table


def rows_of(table: Table) -> list[dict[str, Any]]:
    """The inverse of `table_from_rows`: one dict of Python numbers per row."""
    if not table:
        return []
    return [{c: table[c][i].item() if c != "agent" else str(table[c][i]) for c in table}
            for i in range(len(table["agent"]))]


def read_csv(path: str) -> Table:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    table: Table = {}
    for i, name in enumerate(header):
        values = [row[i] for row in body]
        if name == "agent":
            table[name] = np.asarray(values, dtype=object)
        elif name in INT_COLUMNS:
            table[name] = np.asarray(values, dtype=np.int64)
        else:
            table[name] = np.asarray(values, dtype=np.float64)
    return table


def agents_of(table: Table) -> list[str]:
    return list(dict.fromkeys(table["agent"])) if table else []


def settings_of(table: Table) -> list[int]:
    return sorted(set(int(s) for s in table["setting"])) if table else []


def curves(table: Table, agent: str, setting: int, column: str = "test_return",
           include_diverged: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(epochs [E], values [R, E]) of one (agent, setting), one row per seed."""
    sel = (table["agent"] == agent) & (table["setting"] == setting)
    if not include_diverged:  # the whole run: the sweep marks all its rows, the former Qbert command only its last one
        bad_seeds = np.unique(table["seed"][sel & (table["diverged"] != 0)])
        sel &= ~np.isin(table["seed"], bad_seeds)
    seeds = np.unique(table["seed"][sel])
    epochs = np.unique(table["epoch"][sel])
    values = np.full((len(seeds), len(epochs)), np.nan)
    si = np.searchsorted(seeds, table["seed"][sel])
    ei = np.searchsorted(epochs, table["epoch"][sel])
    values[si, ei] = table[column][sel]
    return epochs, values


def final_returns(table: Table, agent: str, setting: int, window: int = FINAL_WINDOW) -> np.ndarray:
    """Per seed: the mean test return over the last `window` epochs (fewer if the run is shorter)."""
    _, values = curves(table, agent, setting)
    if values.size == 0:
        return values.reshape(0)
    return values[:, -min(window, values.shape[1]):].mean(axis=1)


def mean_returns(table: Table, agent: str, setting: int) -> np.ndarray:
    """Per seed: the mean test return over all epochs (the area under the learning curve, per epoch)."""
    _, values = curves(table, agent, setting)
    return values.mean(axis=1) if values.size else values.reshape(0)


def _mean(values: np.ndarray) -> float:
    return float(np.mean(values)) if values.size else float("nan")


def verdict(higher: np.ndarray, lower: np.ndarray) -> str:
    """Is `higher` above `lower`? 'yes' / 'no', or 'unclear' within 2 standard errors of seed noise."""
    if not higher.size or not lower.size:
        return "-"
    diff = higher.mean() - lower.mean()
    var = lambda x: x.var(ddof=1) / x.size if x.size > 1 else 0.0
    se = float(np.sqrt(var(higher) + var(lower)))
    if abs(diff) <= 2 * se:
        return "unclear (within seed noise)"
    return "yes" if diff > 0 else "no"


def plus_minus(values: np.ndarray) -> str:
    if values.size == 0:
        return "-"
    std = values.std(ddof=1) if values.size > 1 else 0.0
    return f"{values.mean():.1f} ± {std:.1f}"


def final_table_markdown(table: Table) -> str:
    agents, settings = agents_of(table), settings_of(table)
    lines = ["| agent | " + " | ".join(f"setting {s}" for s in settings) + " |",
             "|---|" + "---|" * len(settings)]
    for a in agents:
        cells = [plus_minus(final_returns(table, a, s)) for s in settings]
        lines.append(f"| {LABELS.get(a, a)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def claims_markdown(table: Table, env: str, comparable: int | None = None, incomparable: int | None = None) -> str:
    """The paper's qualitative claims (DESIGN section 4), with what this run measured for each.

    `comparable` / `incomparable`: the domain's settings of paper 5.3 / 5.2 (its PROTOCOL); None reads
    them from the domain (which imports it)."""
    agents, settings = set(agents_of(table)), settings_of(table)
    fin = lambda a, s: final_returns(table, a, s)
    auc = lambda a, s: mean_returns(table, a, s)
    rows = []
    # Every GRACIAS present (the paper's DDPG arbitrator, TD3, SAC) is checked against the baselines on its own.
    variants = [a for a in GRACIAS_AGENTS if a in agents]
    baselines = [a for a in ("gmq", "arbiq") if a in agents]
    if len(settings) > 1 and baselines:
        for g in variants:
            spread = {a: max(_mean(fin(a, s)) for s in settings) - min(_mean(fin(a, s)) for s in settings)
                      for a in [g] + baselines}
            text = ", ".join(f"{LABELS[a]} {v:.1f}" for a, v in spread.items())
            holds = "yes" if all(spread[g] <= v for v in spread.values()) else "no"
            rows.append((f"{LABELS[g]} is robust across reward settings (smallest spread of the mean final return "
                         "over settings)", text, holds))
    comp, incomp = comparable, incomparable
    if comp is None or incomp is None:
        from experiments.presets import num_settings, protocol  # imports the domain (and JAX)

        p = protocol(env)
        comp, incomp = p.comparable, p.incomparable_setting(num_settings(env))
    if "gmq" in agents and comp in settings and incomp in settings:
        text = (f"final GM-Q, setting {comp}: {_mean(fin('gmq', comp)):.1f}; "
                f"setting {incomp}: {_mean(fin('gmq', incomp)):.1f}")
        rows.append((f"GM-Q degrades under incomparable scales (setting {incomp} below setting {comp})", text,
                     verdict(fin("gmq", comp), fin("gmq", incomp))))
    pairs = (("arbiq", "Arbi-Q is suboptimal (final return below {g})", fin, False),
             ("arbiq", "Arbi-Q is slower (mean return over the run below {g})", auc, False),
             ("ddqn", "DDQN is slower (mean return over the run below {g})", auc, False),
             ("ddqn", "DDQN is eventually comparable (final return not clearly below {g})", fin, True))
    if env == "qbert":
        pairs += (("gmq", "GM-Q does not learn a good policy on Qbert, even with comparable rewards (final return "
                   "below {g}; paper 5.3)", fin, False),)
    checks = [(g, other, claim.format(g=LABELS[g]), measure, inverted)
              for g in variants for other, claim, measure, inverted in pairs]
    checks.append(("gracias", "gracias_lfs", "Pre-trained modules speed GRACIAS up (mean return over the run above "
                   "GRACIAS-LFS)", auc, False))
    for g, other, claim, measure, inverted in checks:
        if not {g, other} <= agents:
            continue
        texts, verdicts = [], []
        for s in settings:
            mine, o = measure(g, s), measure(other, s)
            texts.append(f"{s}: {_mean(o):.1f} vs {_mean(mine):.1f}")
            v = verdict(mine, o)
            verdicts.append(("no" if v == "yes" else "yes") if inverted else v)
        text = f"setting: {LABELS[other]} vs {LABELS[g]}: " + "; ".join(texts)
        rows.append((claim, text, _tally(settings, verdicts)))
    if not rows:
        return "_No claim of the paper is testable with these agents and settings._"
    lines = ["| the paper's claim | measured here | holds here? |", "|---|---|---|"]
    lines += [f"| {c} | {t} | {h} |" for c, t, h in rows]
    return "\n".join(lines)


def _tally(settings: Sequence[int], verdicts: Sequence[str]) -> str:
    """'yes' / 'no' / 'unclear' when every setting agrees, else which settings say what."""
    words = [v.split(" ")[0] for v in verdicts]
    if len(set(words)) == 1:
        return verdicts[0]
    return "; ".join(f"{w} in {', '.join(str(s) for s, x in zip(settings, words) if x == w)}"
                     for w in dict.fromkeys(words))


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
        text += (f" At its measured speed {whose} budget for the same grid would take about "
                 f"{run_s * paper / episodes / 60:.0f} min of training here ({meta['devices']} devices).")
    return ["## Budget", "", " ".join(filter(None, [text, meta.get("budget_note", "")])), ""]


def optimum_markdown(table: Table, optimum: dict[str, float]) -> list[str]:
    """'## Against the optimum': per setting with a known optimum (meta["optimum"], keyed by the setting as text),
    the best undiscounted return any policy reaches, each agent's final return beside it and as a share of it."""
    settings = [s for s in settings_of(table) if str(s) in optimum]
    if not settings:
        return []
    lines = ["## Against the optimum", "",
             "The best undiscounted return of the global reward any policy reaches (from the env's known Pareto "
             "front), and each agent's final test return as a share of it (shown where the optimum is above 0). "
             "A test return above the optimum would be a bug.", "",
             "| agent | " + " | ".join(f"setting {s}" for s in settings) + " |", "|---|" + "---|" * len(settings),
             "| optimum | " + " | ".join(f"{optimum[str(s)]:.4g}" for s in settings) + " |"]
    for a in agents_of(table):
        cells = []
        for s in settings:
            final, best = final_returns(table, a, s), optimum[str(s)]
            share = f" ({final.mean() / best:.0%})" if final.size and best > 0 else ""
            cells.append(plus_minus(final) + share)
        lines.append(f"| {LABELS.get(a, a)} | " + " | ".join(cells) + " |")
    return lines + [""]


def write_summary(path: str, table: Table, meta: dict[str, Any]) -> str:
    """summary.md: what ran, the final-return table, the paper's claims, failures and figures."""
    lines = [meta.get("title") or f"# Sweep `{meta['preset']}` on {meta['env']}", ""]
    if meta.get("description"):
        lines += [meta["description"], ""]
    budget = meta.get("budget") or f"{meta['episodes']} training episodes"  # folders of the former Qbert command: in env steps
    lines += [
        f"- command: `{meta['command']}`",
        f"- started: {meta['started']}; devices: {meta['devices']}",
        f"- budget: {budget} = {meta['num_epochs']} epochs x {meta['train_steps_per_epoch']} env steps, "
        f"{meta['test_episodes']} greedy test episodes per epoch; {meta['seeds']} seeds; settings "
        f"{', '.join(map(str, meta['settings']))}",
    ]
    if meta.get("pretrain"):
        lines.append(f"- pre-training: {meta['pretrain']}")
    lines.append("")
    if table:
        lines += [
            "## Final test return",
            "",
            f"Mean ± std over seeds of each run's mean test return over its last {FINAL_WINDOW} epochs "
            "(greedy policy, mean of the epoch's test episodes). Diverged runs are left out.",
            "",
            final_table_markdown(table),
            "",
            "Training episodes finished per run (mean over runs): "
            + ", ".join(f"{LABELS.get(a, a)} {_episodes(table, a):.0f}" for a in agents_of(table)) + ".",
            "",
        ]
        lines += optimum_markdown(table, meta.get("optimum") or {})
        if meta.get("front"):  # --preset front (experiments/front.py): its section instead of the paper's claims
            from experiments import front

            lines += front.markdown(meta["front"], LABELS)
        if "ddqn" in agents_of(table) and len(settings_of(table)) > 1 and not meta.get("front"):
            how = ("so it was trained once per seed and those runs are reported on every setting (its rows, "
                   "figures and table entries repeat them)" if "ddqn" in meta.get("once_per_seed", ())
                   else "its runs are the same on every setting")
            lines += ["DDQN learns from the global reward only, which no reward setting changes, and every setting "
                      f"gets the same seed keys: {how}.", ""]
        lines += [] if meta.get("front") else [
            "## The paper's claims at this budget",
            "",
            "Means over seeds; 'unclear' where the difference is within two standard errors of the "
            "seed-to-seed noise. At small budgets these say little.",
            "",
            claims_markdown(table, meta["env"], meta.get("comparable"), meta.get("incomparable")),
            "",
        ]
    lines += budget_markdown(meta)
    if meta.get("pretrain_table"):
        lines += ["## Pre-trained modules", "", meta["pretrain_table"], ""]
    timing = meta.get("timing", {})
    if timing:
        lines += ["## Time", "", "| agent | runs | compile (s) | run (s) | env-steps/s |", "|---|---|---|---|---|"]
        for a, t in timing.items():
            lines.append(f"| {LABELS.get(a, a)} | {t['runs']} | {_seconds(t.get('compile_s'))} | {t['run_s']:.1f} | "
                         f"{t['steps_per_s']:,.0f} |")
        if meta.get("rollouts"):
            lines.append(f"| rollout GIFs | {len(meta['rollouts'])} | | {meta.get('rollout_s', float('nan')):.1f} | |")
        lines += ["", f"Total wall time: {meta.get('wall_s', float('nan')):.0f} s.", ""]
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
        lines += ["## Watch a trained agent", "",
                  f"One greedy test episode per agent ({meta.get('rollout_note', '')}): the world, and beside it "
                  "the weights w that chose each action (GRACIAS: the arbitrator's weights; Arbi-Q: the module it "
                  "picked, one-hot; GM-Q and DDQN have no arbitrator: w = 1).", ""]
        lines += [f"![{os.path.basename(f)}]({f})" for f in rollouts]
        lines.append("")
    with open(path, "w") as f:
        f.write("\n".join(lines))
    return path


def _episodes(table: Table, agent: str) -> float:
    sel = (table["agent"] == agent)
    last = sel & (table["epoch"] == table["epoch"][sel].max())
    return float(table["train_episodes_total"][last].mean())


def _seconds(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"  # None: not measured apart (Qbert compiles in its first epoch)

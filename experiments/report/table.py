"""The tidy metrics table (metrics.csv) and the reproduction report (summary.md).

A table is a dict of equal-length numpy columns, one row per (agent, setting,
seed, epoch). It is built from the trainer's metrics, written to and read back
from CSV with the standard library, so figures and reports can be redrawn
from a finished run folder alone (`python -m experiments.sweep.write RUN_DIR`).
"""

from __future__ import annotations

import csv
import dataclasses
import os
from typing import Any, Sequence

import numpy as np

from experiments.presets import plural
from gracias_jax.agents import AGENTS, label_of

Table = dict[str, np.ndarray]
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
    table.update(vector_columns(metrics, module_names, flat))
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


def vector_columns(metrics: dict[str, np.ndarray], objectives: Sequence[str], flat: Any) -> Table:
    """The MO domains' test columns (the trainer reports them for an env with a vector reward): `test_dreturn`,
    the global test return discounted at the modules' training discount, and per objective `test_vec_<name>`
    (its undiscounted test return) and `test_dvec_<name>` (discounted); {} for the other domains."""
    if "test_vec" not in metrics:
        return {}
    table: Table = {"test_dreturn": flat(metrics["test_dreturn"])}
    for key in ("test_vec", "test_dvec"):
        for i, name in enumerate(objectives):
            table[f"{key}_{name}"] = flat(metrics[key][..., i])
    return table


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


def final_window_words(table: Table) -> str:
    """What `final_returns` averaged, in words: 'its last 15 epochs', or all of a shorter run's epochs."""
    epochs = len(np.unique(table["epoch"])) if table else 0
    if epochs >= FINAL_WINDOW:
        return f"its last {FINAL_WINDOW} epochs"
    return f"all its {plural(epochs, 'epoch')} (the run is shorter than the {FINAL_WINDOW}-epoch window)"


def final_returns(table: Table, agent: str, setting: int, window: int = FINAL_WINDOW,
                  column: str = "test_return") -> np.ndarray:
    """Per seed: the mean test return (or another column's value) over the last `window` epochs (fewer if the
    run is shorter)."""
    _, values = curves(table, agent, setting, column)
    if values.size == 0:
        return values.reshape(0)
    return values[:, -min(window, values.shape[1]):].mean(axis=1)


def mean_returns(table: Table, agent: str, setting: int) -> np.ndarray:
    """Per seed: the mean test return over all epochs (the area under the learning curve, per epoch)."""
    _, values = curves(table, agent, setting)
    return values.mean(axis=1) if values.size else values.reshape(0)


def _mean(values: np.ndarray) -> float:
    return float(np.mean(values)) if values.size else float("nan")


# The one rule behind every verdict (summary.md, docs/results.md, the README's claims table via
# experiments/diagnostics/claims.py): experiments/verdicts.py, stated in words in docs/results.md.
from experiments.verdicts import (CONFIRMED, NOISE_SE, NOT_CONFIRMED, UNCLEAR, above,  # noqa: E402,F401
                                  as_good_as, difference, equivalence_margin, side)

RULE_WORDS = (
    "Each claim is a comparison of per-seed numbers (final return: each run's mean test return over its last 15 "
    "epochs, or all of a shorter run's; "
    "speed: the mean test return over the whole run, the area under the learning curve per epoch) between two "
    "agents or settings, judged per reward setting. 'A above B' (A is better, B is slower or suboptimal, GM-Q "
    "degrades) is confirmed when the difference of the seed means exceeds two standard errors of the difference "
    "(sqrt(sd_a^2 / n_a + sd_b^2 / n_b), sample sd, ddof=1), not confirmed when A is below by more than two, "
    "unclear in between. 'A as good as B' (GRACIAS is good in every setting: as good as the best modular agent "
    "there; DDQN eventually comparable) is a test of equivalence, not the absence of a difference: confirmed when "
    "B's lead over A plus two standard errors is below the margin, a tenth of the setting's return range (the "
    "span of every agent's seed-mean test-return curve in that setting), so the difference is shown to be small; "
    "not confirmed when A is below B by more than two standard errors; unclear otherwise (few seeds give wide "
    "errors, and then the verdict says so). A claim over several settings is confirmed when every setting "
    "confirms it; otherwise the verdict says which settings say what.")


def in_ses(a: np.ndarray, b: np.ndarray) -> str:
    """'+1.3 SE': the difference a - b in standard errors, for the tables' text."""
    d, se = difference(a, b)
    if not np.isfinite(se):
        return "no SE"
    return "0.0 SE" if se == 0 and d == 0 else f"{d / se:+.1f} SE" if se > 0 else ("+inf SE" if d > 0 else "-inf SE")


def equivalence_bound(a: np.ndarray, b: np.ndarray, margin: float) -> str:
    """' (bound 45.1 vs margin 30.2)': b's lead over a plus two standard errors, against the margin of
    `as_good_as` (the claim is confirmed when the bound is below the margin)."""
    d, se = difference(b, a)
    if not np.isfinite(se):
        return ""
    return f" (bound {d + NOISE_SE * se:.1f} vs margin {margin:.1f})"


def verdict(higher: np.ndarray, lower: np.ndarray) -> str:
    """Is `higher` above `lower`? The rule's verdict on that claim (`above`)."""
    if not higher.size or not lower.size:
        return "-"
    return above(higher, lower)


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
        lines.append(f"| {label_of(a)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


@dataclasses.dataclass(frozen=True)
class Claim:
    """One of the paper's claims as this run tests it, judged by the rule (`above` / `as_good_as`)."""

    key: str  # which claim: good, gmq_degrades, arbiq_suboptimal, arbiq_slower, ddqn_slower, ddqn_comparable, ...
    agent: str  # the GRACIAS it is about (gracias, gracias_td3, gracias_sac)
    claim: str  # the paper's words
    measured: str  # the numbers per setting, with the difference in standard errors
    verdict: str  # confirmed / not confirmed / unclear, or which settings say what
    settings: tuple[int, ...] = ()
    verdicts: tuple[str, ...] = ()  # per setting
    margins: tuple[str, ...] = ()  # per setting: the difference the verdict judged, in SE ("best": GRACIAS is)


# "good": as good as the best of the agents built from the env's modules (not GRACIAS-LFS, DDQN)
MODULAR_RIVALS = tuple(n for n, a in AGENTS.items() if a.takes_pretrained)
GRACIAS_VARIANTS = tuple(n for n in MODULAR_RIVALS if AGENTS[n].trains_as == "gracias")  # GRACIAS, each arbitrator


def _protocol(env: str) -> Any:
    from experiments.presets import protocol  # imports the domain (and JAX)

    return protocol(env)


def claims(table: Table, env: str, comparable: int | None = None) -> list[Claim]:
    """The paper's qualitative claims (its sections 5.2-5.4) that this run's agents and settings can test.

    `comparable`: the domain's setting of paper 5.3 (its PROTOCOL); None reads it from the domain (which
    imports it). GM-Q's degradation is tested on every other setting of the run."""
    agents, settings = set(agents_of(table)), settings_of(table)
    fin = lambda a, k: final_returns(table, a, k)
    auc = lambda a, k: mean_returns(table, a, k)
    margin = {k: equivalence_margin([np.nanmean(curves(table, a, k)[1], axis=0) for a in agents
                                     if (table["agent"] == a).any()]) for k in settings}
    out: list[Claim] = []
    variants = [a for a in GRACIAS_VARIANTS if a in agents]  # each GRACIAS present is judged on its own
    for g in variants:  # GRACIAS is good in every setting: as good as the best modular agent there
        rivals = [a for a in MODULAR_RIVALS if a in agents and a != g]
        if not rivals:
            continue
        texts, verdicts, margins = [], [], []
        for k in settings:
            best = max([g] + rivals, key=lambda a: _mean(fin(a, k)))
            if best == g:
                texts.append(f"{k}: {_mean(fin(g, k)):.1f}, the best")
                verdicts.append(CONFIRMED)
                margins.append("best")
            else:
                margins.append(in_ses(fin(g, k), fin(best, k)) + equivalence_bound(fin(g, k), fin(best, k), margin[k]))
                texts.append(f"{k}: {_mean(fin(g, k)):.1f} vs {label_of(best)} {_mean(fin(best, k)):.1f} "
                             f"({margins[-1]})")
                verdicts.append(as_good_as(fin(g, k), fin(best, k), margin[k]))
        out.append(Claim("good", g, f"{label_of(g)} is good in every reward setting (final return as good as the best "
                         f"of {', '.join(label_of(a) for a in [g] + rivals)} in each)",
                         "setting: " + "; ".join(texts), tally(settings, verdicts), tuple(settings), tuple(verdicts),
                         tuple(margins)))
    comp = comparable
    if comp is None and "gmq" in agents:
        comp = _protocol(env).comparable
    others = [k for k in settings if k != comp]
    if "gmq" in agents and comp in settings and others:
        texts = [f"{comp}: {_mean(fin('gmq', comp)):.1f}"]
        texts += [f"{k}: {_mean(fin('gmq', k)):.1f} ({in_ses(fin('gmq', comp), fin('gmq', k))})" for k in others]
        verdicts = [above(fin("gmq", comp), fin("gmq", k)) for k in others]
        margins = [in_ses(fin("gmq", comp), fin("gmq", k)) for k in others]
        out.append(Claim("gmq_degrades", "gmq", f"GM-Q degrades under incomparable scales (final return below its "
                         f"setting {comp}'s)", "final GM-Q, setting " + "; ".join(texts), tally(others, verdicts),
                         tuple(others), tuple(verdicts), tuple(margins)))
    # (key, rival, words, measure, kind): kind "above": GRACIAS above the rival; "as_good": the rival as good.
    pairs = [("arbiq_suboptimal", "arbiq", "Arbi-Q is suboptimal (final return below {g}'s)", fin, "above"),
             ("arbiq_slower", "arbiq", "Arbi-Q is slower (mean return over the run below {g}'s)", auc, "above"),
             ("ddqn_slower", "ddqn", "DDQN is slower (mean return over the run below {g}'s)", auc, "above"),
             ("ddqn_comparable", "ddqn", "DDQN is eventually comparable (final return as good as {g}'s)", fin,
              "as_good")]
    if "gmq" in agents and variants and "gmq_qbert" in _protocol(env).paper_claims:  # the domain says it is Qbert
        pairs.append(("gmq_qbert", "gmq", "GM-Q does not learn a good policy on Qbert, even with comparable rewards "
                      "(final return below {g}'s; paper 5.3)", fin, "above"))
    checks = [(key, g, other, words, measure, kind) for g in variants for key, other, words, measure, kind in pairs]
    checks.append(("pretrained_faster", "gracias", "gracias_lfs", "Pre-trained modules speed GRACIAS up (mean return "
                   "over the run above GRACIAS-LFS's)", auc, "above"))
    for key, variant, other, words, measure, kind in checks:
        g = variant
        if key.startswith("ddqn") and g == "gracias" and "gracias_lfs" in agents:
            g = "gracias_lfs"  # DDQN learns from scratch: against GRACIAS from scratch, not a pre-trained one
        if not {g, other} <= agents:
            continue
        texts, verdicts, margins = [], [], []
        for k in settings:
            mine, theirs = measure(g, k), measure(other, k)
            if kind == "above":  # GRACIAS above the rival
                margins.append(in_ses(mine, theirs))
                verdicts.append(above(mine, theirs))
            else:  # the rival as good as GRACIAS
                margins.append(in_ses(theirs, mine) + equivalence_bound(theirs, mine, margin[k]))
                verdicts.append(as_good_as(theirs, mine, margin[k]))
            texts.append(f"{k}: {_mean(theirs):.1f} vs {_mean(mine):.1f} ({margins[-1]})")
        out.append(Claim(key, variant, words.format(g=label_of(g)),
                         f"setting: {label_of(other)} vs {label_of(g)}: " + "; ".join(texts), tally(settings, verdicts),
                         tuple(settings), tuple(verdicts), tuple(margins)))
    return out


def claims_markdown(table: Table, env: str, comparable: int | None = None) -> str:
    """summary.md's table of `claims`: the paper's words, what this run measured, the rule's verdict."""
    rows = claims(table, env, comparable)
    if not rows:
        return "_No claim of the paper is testable with these agents and settings._"
    lines = ["| the paper's claim | measured here | verdict |", "|---|---|---|"]
    lines += [f"| {c.claim} | {c.measured} | {c.verdict} |" for c in rows]
    return "\n".join(lines)


def tally(settings: Sequence[int], verdicts: Sequence[str]) -> str:
    """One verdict when every setting agrees, else which settings say what ('confirmed in 2, 3; unclear in 1')."""
    if not verdicts:
        return "-"
    if len(set(verdicts)) == 1:
        return verdicts[0]
    return "; ".join(f"{w} in {', '.join(str(k) for k, x in zip(settings, verdicts) if x == w)}"
                     for w in dict.fromkeys(verdicts))


CLAIMS_HEADING = "## The paper's claims at this budget"


def claims_section(table: Table, meta: dict[str, Any]) -> list[str]:
    """summary.md's claims section (also rewritten into published folders by experiments.diagnostics.claims)."""
    return [CLAIMS_HEADING, "", RULE_WORDS + " At small budgets and few seeds these say little.", "",
            claims_markdown(table, meta["env"], meta.get("comparable")), ""]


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
                 f"{run_s * paper / episodes / 60:.0f} min of training here ({plural(meta['devices'], 'device')}).")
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
    lines += [f"At the training discount, gamma {meta['discount']:g}: the best return of the global reward "
             "discounted so (sum_t gamma^t r_t; from the env's known front at that discount), each agent's final "
             "discounted test return and its share of it (where the optimum is above 0), then its final "
             f"discounted vector return over ({', '.join(record['objectives'])}), mean over seeds. This is the "
             "objective the agents were trained on.", "",
             "| agent | " + " | ".join(f"setting {k}" for k in settings) + " |", "|---|" + "---|" * len(settings),
             "| optimum (discounted) | " + " | ".join(f"{record['settings'][k]['optimum_discounted']:.4g}"
                                                     for k in settings) + " |"]
    for a in agents_of(table):
        cells = []
        for k in settings:
            entry = record["settings"][k]["agents"][a]
            share = "" if entry["share_discounted"] is None else f" ({entry['share_discounted']:.0%})"
            cells.append(plus_minus(np.asarray(entry["final_discounted"])) + share)
        lines.append(f"| {label_of(a)} | " + " | ".join(cells) + " |")
    lines += ["", "| agent | " + " | ".join(f"setting {k}: discounted vector return" for k in settings) + " |",
              "|---|" + "---|" * len(settings)]
    for a in agents_of(table):
        lines.append(f"| {label_of(a)} | " + " | ".join(
            vec(record["settings"][k]["agents"][a]["final_vector_discounted"]) for k in settings) + " |")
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
        f"{meta['test_episodes']} greedy test episodes per epoch; {plural(meta['seeds'], 'seed')}; settings "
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
            + ", ".join(f"{label_of(a)} {_episodes(table, a):.0f}" for a in agents_of(table)) + ".",
            "",
        ]
        lines += optimum_markdown(table, meta.get("optimum") or {})
        lines += discounted_optimum_markdown(table, meta)
        if meta.get("front"):  # --preset front (experiments/front.py): its section instead of the paper's claims
            from experiments import front

            lines += front.markdown(meta["front"])
        if "ddqn" in agents_of(table) and len(settings_of(table)) > 1 and not meta.get("front"):
            if "ddqn" in meta.get("once_per_seed", ()):
                lines += ["DDQN learns from the global reward only, which no reward setting changes, and every "
                          "setting gets the same seed keys: so it was trained once per seed and those runs are "
                          "reported on every setting (its rows, figures and table entries repeat them).", ""]
            elif "once_per_seed" in meta:  # this domain's settings differ beyond the module rewards
                lines += ["DDQN trained on each setting: this domain's reward settings differ beyond the module "
                          "rewards.", ""]
            else:  # folders written before once_per_seed was recorded (the paper's domains)
                lines += ["DDQN learns from the global reward only, which no reward setting changes, and every "
                          "setting gets the same seed keys: its runs are the same on every setting.", ""]
        lines += [] if meta.get("front") else claims_section(table, meta)
    lines += budget_markdown(meta)
    if meta.get("pretrain_table"):
        lines += ["## Pre-trained modules", "", meta["pretrain_table"], ""]
    timing = meta.get("timing", {})
    if timing:
        lines += ["## Time", "", "| agent | runs | compile (s) | run (s) | env-steps/s |", "|---|---|---|---|---|"]
        for a, t in timing.items():
            lines.append(f"| {label_of(a)} | {t['runs']} | {_seconds(t.get('compile_s'))} | {t['run_s']:.1f} | "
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

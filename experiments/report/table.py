"""The tidy metrics table (metrics.csv): its columns, CSV written and read back, and the per-seed numbers the
claims and the summary read from it (curves, final returns).

A table is a dict of equal-length numpy columns, one row per (agent, setting,
seed, epoch). It is built from the trainer's metrics, written to and read back
from CSV with the standard library, so figures and reports can be redrawn
from a finished run folder alone (`python -m experiments.sweep.write RUN_DIR`).
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from typing import Any

import numpy as np

from experiments.presets import plural

Table = dict[str, np.ndarray]
FINAL_WINDOW = 15  # final return = mean test return of the last 15 epochs (the paper's running average)


# Columns written when the trainer reports them: `updates` (learning updates in the epoch; every trainer
# now) and `test_finished` (share of test games that finished; trainers with a test-step cap:
# Qbert, MO-Gymnasium). Folders written before either existed lack them.
OPTIONAL_COLUMNS = ("test_finished", "updates")


def metrics_table(
    agent: str,
    settings: Sequence[int],
    metrics: dict[str, np.ndarray],
    module_names: Sequence[str],
    diverged: set[tuple[int, int]] = frozenset(),
    solo_module: int | None = None,
) -> Table:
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


def saturation_columns(metrics: dict[str, np.ndarray], module_names: Sequence[str], single: bool, flat: Any) -> Table:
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


def truncated(table: Table, env_steps: int) -> Table:
    """The rows a run of `env_steps` training env steps would have written: each run's epochs up to there (so the
    final window and the claims are that budget's). Refuses a budget some run does not reach or that falls inside
    an epoch, since the last epoch would then mean something else."""
    steps = np.asarray(table["env_steps"], np.float64)
    for run in sorted({(a, k, r) for a, k, r in zip(table["agent"], table["setting"], table["seed"])}):
        mine = steps[(table["agent"] == run[0]) & (table["setting"] == run[1]) & (table["seed"] == run[2])]
        if mine.max() < env_steps:
            raise ValueError(f"run {run} reaches {mine.max():,.0f} env steps, short of {env_steps:,}")
        if env_steps not in mine:
            raise ValueError(f"{env_steps:,} env steps fall inside an epoch of run {run} (epochs end at {mine[:3]}...)")
    keep = steps <= env_steps
    return {c: v[keep] for c, v in table.items()}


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


def curves(
    table: Table, agent: str, setting: int, column: str = "test_return", include_diverged: bool = False
) -> tuple[np.ndarray, np.ndarray]:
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


def final_returns(
    table: Table, agent: str, setting: int, window: int = FINAL_WINDOW, column: str = "test_return"
) -> np.ndarray:
    """Per seed: the mean test return (or another column's value) over the last `window` epochs (fewer if the
    run is shorter)."""
    _, values = curves(table, agent, setting, column)
    if values.size == 0:
        return values.reshape(0)
    return values[:, -min(window, values.shape[1]) :].mean(axis=1)


def mean_returns(table: Table, agent: str, setting: int) -> np.ndarray:
    """Per seed: the mean test return over all epochs (the area under the learning curve, per epoch)."""
    _, values = curves(table, agent, setting)
    return values.mean(axis=1) if values.size else values.reshape(0)

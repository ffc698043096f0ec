"""One table over several sweep folders: each agent's final and mean-over-the-run test return and how often
its w sits at a corner of [0,1]^N, per reward setting (mean +- std over seeds).

    python -m experiments.diagnostics.compare_runs [--se] RUN_DIR [RUN_DIR=NAME ...]

`RUN_DIR=NAME` shows that folder's agent as NAME (its agents as "<label>, NAME" if it has several), e.g. a
run made with `--set actor_preactivation_l2=0.01`.
Final: each run's mean test return over its last 15 epochs; w at a corner: the `w_corner` metric (share of
greedy test steps with every w_i within 0.01 of 0 or 1) over the same epochs, for agents that weigh modules.
`--se`: mean ± standard error (ddof=1) instead of mean ± std, the corner share to 0.1%, and two columns of
the greedy w per module: its mean (the `w_<module>` metric over the same epochs, mean over seeds) and how far
it is from 0.5 state by state (`|w - 0.5|` of the final greedy policy's weight map, weight_maps.npz: each
position's mean w, averaged over positions weighted by visits; blank without a map).
"""

from __future__ import annotations

import json
import os
import sys
import warnings
from collections.abc import Sequence

import numpy as np

from experiments import report
from gracias_jax.agents import label_of


def weight_columns(table: report.Table) -> list[str]:
    """The per-module mean-w columns (w_<module>), not w_corner."""
    return [c for c in table if c.startswith("w_") and c != "w_corner"]


def mean_weights(table: report.Table, agent: str, setting: int) -> np.ndarray:
    """Per module: the mean greedy w over the last 15 epochs and the seeds (NaN: no modules to weigh)."""
    out = []
    for c in weight_columns(table):
        _, w = report.curves(table, agent, setting, c)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            out.append(np.nanmean(w[:, -report.FINAL_WINDOW :]) if w.size else np.nan)
    return np.asarray(out)


def map_distance(path: str, agent: str, setting: int) -> np.ndarray:
    """Per module: the visit-weighted mean over positions of |mean w there - 0.5| in the run's weight map
    (the final greedy policy); NaN without a map for this agent."""
    maps = os.path.join(path, "weight_maps.npz")
    if not os.path.isfile(maps):
        return np.array([np.nan])
    with np.load(maps) as z:
        if f"{agent}_mean_weight" not in z.files:
            return np.array([np.nan])
        weights, visits = z[f"{agent}_mean_weight"], z[f"{agent}_visits"]  # [S, K, H, W], [S, H, W]
    with open(os.path.join(path, "config.json")) as f:
        order = list(json.load(f)["summary"]["settings"])  # the maps' setting order
    w, n = weights[order.index(setting)], visits[order.index(setting)]
    seen = n > 0
    return (np.abs(w[:, seen] - 0.5) * n[seen]).sum(axis=1) / n[seen].sum()


def plus_minus_se(values: np.ndarray) -> str:
    """'mean ± SE' with the sample standard deviation (ddof=1)."""
    if values.size < 2:
        return report.plus_minus(values)
    return f"{values.mean():.1f} ± {values.std(ddof=1) / np.sqrt(values.size):.1f}"


def table_rows(specs: Sequence[str]) -> tuple[list[int], dict[str, dict[int, tuple[np.ndarray, ...]]]]:
    rows: dict[str, dict[int, tuple[np.ndarray, ...]]] = {}
    for spec in specs:
        path, _, rename = spec.partition("=")
        table = report.read_csv(os.path.join(path, "metrics.csv"))
        agents = report.agents_of(table)
        for agent in agents:
            label = label_of(agent)
            name = label if not rename else rename if len(agents) == 1 else f"{label}, {rename}"
            for s in report.settings_of(table):
                final, mean = report.final_returns(table, agent, s), report.mean_returns(table, agent, s)
                corner = np.array([np.nan])
                if "w_corner" in table:
                    _, c = report.curves(table, agent, s, "w_corner")
                    with warnings.catch_warnings():  # all-NaN for DDQN: no modules to weigh
                        warnings.simplefilter("ignore", RuntimeWarning)
                        corner = np.nanmean(c[:, -report.FINAL_WINDOW :], axis=1) if c.size else corner
                rows.setdefault(name, {})[s] = (
                    final,
                    mean,
                    corner,
                    mean_weights(table, agent, s),
                    map_distance(path, agent, s),
                )
    return sorted({s for v in rows.values() for s in v}), rows


def markdown(specs: Sequence[str], se: bool = False) -> str:
    settings, rows = table_rows(specs)
    spread = plus_minus_se if se else report.plus_minus
    extra = [" | setting {s}: mean w", " | setting {s}: map abs(w - 0.5)"] if se else []
    lines = [
        "| agent | "
        + " | ".join(
            f"setting {s}: final | setting {s}: mean over the run | setting {s}: "
            "w at a corner" + "".join(e.format(s=s) for e in extra)
            for s in settings
        )
        + " |",
        "|---" * (1 + (3 + len(extra)) * len(settings)) + "|",
    ]
    for name, v in rows.items():
        cells = []
        for s in settings:
            if s not in v:
                cells += [""] * (3 + len(extra))
                continue
            final, mean, corner, w, far = v[s]
            share = "" if np.all(np.isnan(corner)) else f"{100 * np.nanmean(corner):.{1 if se else 0}f}%"
            cells += [spread(final), spread(mean), share]
            if se:
                cells += ["" if np.all(np.isnan(x)) else " / ".join(f"{y:.2f}" for y in x) for x in (w, far)]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if argv else 2
    se = "--se" in argv
    print(markdown([a for a in argv if a != "--se"], se=se))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""One table over several sweep folders: each agent's final and mean-over-the-run test return and how often
its w sits at a corner of [0,1]^N, per reward setting (mean +- std over seeds).

    python -m experiments.diagnostics.compare_runs RUN_DIR [RUN_DIR=NAME ...]

`RUN_DIR=NAME` shows that folder's agent as NAME (its agents as "<label>, NAME" if it has several), e.g. a
run made with `--set actor_preactivation_l2=0.01`.
Final: each run's mean test return over its last 15 epochs; w at a corner: the `w_corner` metric (share of
greedy test steps with every w_i within 0.01 of 0 or 1) over the same epochs, for agents that weigh modules.
"""

from __future__ import annotations

import os
import sys
import warnings
from typing import Sequence

import numpy as np

from experiments import report
from experiments.presets import LABELS


def table_rows(specs: Sequence[str]) -> tuple[list[int], dict[str, dict[int, tuple[np.ndarray, ...]]]]:
    rows: dict[str, dict[int, tuple[np.ndarray, ...]]] = {}
    for spec in specs:
        path, _, rename = spec.partition("=")
        table = report.read_csv(os.path.join(path, "metrics.csv"))
        agents = report.agents_of(table)
        for agent in agents:
            label = LABELS.get(agent, agent)
            name = label if not rename else rename if len(agents) == 1 else f"{label}, {rename}"
            for s in report.settings_of(table):
                final, mean = report.final_returns(table, agent, s), report.mean_returns(table, agent, s)
                corner = np.array([np.nan])
                if "w_corner" in table:
                    _, c = report.curves(table, agent, s, "w_corner")
                    with warnings.catch_warnings():  # all-NaN for DDQN: no modules to weigh
                        warnings.simplefilter("ignore", RuntimeWarning)
                        corner = np.nanmean(c[:, -report.FINAL_WINDOW:], axis=1) if c.size else corner
                rows.setdefault(name, {})[s] = (final, mean, corner)
    return sorted({s for v in rows.values() for s in v}), rows


def markdown(specs: Sequence[str]) -> str:
    settings, rows = table_rows(specs)
    lines = ["| agent | " + " | ".join(f"setting {s}: final | setting {s}: mean over the run | setting {s}: "
                                       "w at a corner" for s in settings) + " |",
             "|---" * (1 + 3 * len(settings)) + "|"]
    for name, v in rows.items():
        cells = []
        for s in settings:
            if s not in v:
                cells += ["", "", ""]
                continue
            final, mean, corner = v[s]
            cells += [report.plus_minus(final), report.plus_minus(mean), "" if np.all(np.isnan(corner)) else f"{100 * np.nanmean(corner):.0f}%"]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if argv else 2
    print(markdown(argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())

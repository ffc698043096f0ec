"""What every run folder holds, for every domain: config.json, metrics.csv, summary.md, figures/.

The sweep writes every domain's folder through here (Racetrack, Bunny World, Qbert, MO-Gymnasium), so a
Qbert folder has the same files as a Racetrack one. A finished folder can be redrawn from its
metrics.csv and config.json alone:

    python -m experiments.run_folder RUN_DIR     # figures/*.png and summary.md again
"""

from __future__ import annotations

import json
import os
import sys
from typing import Any, Callable, Sequence

from experiments import figures, report
from experiments.report import Table


def write_config(out: str, record: dict[str, Any], default: Callable[[Any], Any] | None = None) -> str:
    """config.json: the resolved plan (flags, configs, versions); `meta` under "summary" redraws summary.md."""
    path = os.path.join(out, "config.json")
    with open(path, "w") as f:
        json.dump(record, f, indent=2, default=default)
    return path


def write_metrics(out: str, table: Table) -> str | None:
    """metrics.csv, atomically (a reader, or a kill, never sees half a file); nothing for an empty table."""
    if not table:
        return None
    path = os.path.join(out, "metrics.csv")
    report.write_csv(table, path + ".tmp")
    os.replace(path + ".tmp", path)
    return path


def write_summary(out: str, table: Table, meta: dict[str, Any]) -> str:
    return report.write_summary(os.path.join(out, "summary.md"), table, meta)


def draw_figures(out: str, table: Table, env: str, title: str) -> list[str]:
    """figures/*.png from the table; their paths relative to the run folder."""
    return [os.path.relpath(p, out) for p in figures.plot_all(table, out, env, title)]


def figure_title(meta: dict[str, Any]) -> str:
    """'sensitivity (racetrack)'; just the env where the preset has its name (folders of the former Qbert command)."""
    return meta["env"] if meta["preset"] == meta["env"] else f"{meta['preset']} ({meta['env']})"


def redraw(run_dir: str) -> str:
    """Figures and summary.md of a finished run folder again, from metrics.csv and config.json."""
    table = report.read_csv(os.path.join(run_dir, "metrics.csv"))
    with open(os.path.join(run_dir, "config.json")) as f:
        meta = json.load(f)["summary"]
    kept = [f for f in meta.get("figures", []) if "weight_map" in f or f.endswith("front.png")]  # not from the table
    meta["figures"] = draw_figures(run_dir, table, meta["env"], figure_title(meta)) + kept
    return write_summary(run_dir, table, meta)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) != 1 or not os.path.isfile(os.path.join(argv[0], "metrics.csv")):
        print("usage: python -m experiments.run_folder RUN_DIR (a folder with metrics.csv and config.json)",
              file=sys.stderr)
        return 2
    print(redraw(argv[0]))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""`--tensorboard DIR`: each run's per-epoch scalars as TensorBoard event files, for `tensorboard --logdir DIR`.

One run (agent, setting, seed) is one folder, DIR/<agent>/setting<k>/seed<r> (a pre-trained module's runs under
DIR/pretrain-<module>/), written from that run's rows of the metrics table that metrics.csv is written from
(`experiments.report.metrics_table`): the compiled grids and the runs stepped on the host (Qbert, MO-Gymnasium)
fill the same table, so one code path serves both. The step of a point is the run's env steps at the end of
the epoch. Every number column of the table is a scalar, tagged by its name with the first "_" as "/"
(test_return -> test/return, loss_arbitrator -> loss/arbitrator, w_finish_race -> w/finish_race), so that
TensorBoard groups them; NaN points (an agent without an arbitrator's w, a run after the NaN guard stopped it)
are left out. The table holds no per-epoch time, so the agent's grid throughput (the env steps of all its runs
over their run time, summary.md's env-steps/s) is one scalar, time/grid_env_steps_per_s, at the run's last step.

A run's folder is rewritten whole each time (its old event files removed first): a resumed sweep writes
every run again from its table, and TensorBoard would show two files' points twice. Needs tensorboardX
(`pip install -e ".[tensorboard]"`).
"""

from __future__ import annotations

import glob
import os
from typing import Any

import numpy as np

from experiments.report import Table

NOT_SCALARS = ("agent", "setting", "seed", "epoch", "env_steps", "diverged")  # which run and when, not a value
THROUGHPUT_TAG = "time/grid_env_steps_per_s"
INSTALL = 'pip install -e ".[tensorboard]"'


def available() -> bool:
    """Whether tensorboardX can be imported (the `tensorboard` extra)."""
    import importlib.util

    return importlib.util.find_spec("tensorboardX") is not None


def tag(column: str) -> str:
    """A metrics.csv column's TensorBoard tag: its first "_" as "/" (TensorBoard's group), e.g. test/return."""
    return column.replace("_", "/", 1)


def run_folder(root: str, agent: str, setting: int, seed: int) -> str:
    """DIR/<agent>/setting<k>/seed<r>; a label's ":" as "-" (pretrain:avoid_collision, as under checkpoints/)."""
    return os.path.join(root, agent.replace(":", "-"), f"setting{int(setting)}", f"seed{int(seed)}")


def scalar_columns(table: Table) -> list[str]:
    """The table's number columns that are values of a run, in the table's order."""
    return [c for c, v in table.items() if c not in NOT_SCALARS and np.asarray(v).dtype.kind in "fiub"]


def write_table(root: str, table: Table, steps_per_s: float | None = None) -> list[str]:
    """Every run of `table` (one agent's or more) as an event-file folder under `root`; returns the folders.
    `steps_per_s`: the grid's env steps per second, written as THROUGHPUT_TAG (None: not written)."""
    from tensorboardX import FileWriter

    if not table:
        return []
    columns = scalar_columns(table)
    tags = [tag(c) for c in columns]
    values = np.stack([np.asarray(table[c], np.float64) for c in columns], axis=1)  # [rows, columns]
    runs = dict.fromkeys(zip(table["agent"], table["setting"], table["seed"]))  # each run once, in table order
    folders = []
    for agent, setting, seed in runs:
        rows = np.flatnonzero((table["agent"] == agent) & (table["setting"] == setting) & (table["seed"] == seed))
        rows = rows[np.argsort(table["epoch"][rows], kind="stable")]
        steps = np.asarray(table["env_steps"], np.float64)[rows].astype(np.int64)
        folder = run_folder(root, agent, setting, seed)
        for old in glob.glob(os.path.join(folder, "events.out.tfevents.*")):
            os.remove(old)
        writer = FileWriter(folder, max_queue=len(rows) + 2)  # flushed (fsync) once, at close
        try:  # one event per epoch holding all its scalars: TensorBoard reads each value as its tag's point
            for row, step in zip(rows, steps):
                writer.add_summary(_summary(tags, values[row]), int(step))
            if steps_per_s is not None and len(steps):
                writer.add_summary(_summary([THROUGHPUT_TAG], np.array([steps_per_s])), int(steps[-1]))
        finally:
            writer.close()
        folders.append(folder)
    return folders


def _summary(tags: list[str], values: np.ndarray) -> Any:
    from tensorboardX.proto.summary_pb2 import Summary

    return Summary(value=[Summary.Value(tag=t, simple_value=float(v)) for t, v in zip(tags, values) if not np.isnan(v)])

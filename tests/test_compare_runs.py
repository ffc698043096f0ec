"""experiments.diagnostics.compare_runs: one table over several run folders (no JAX)."""

from __future__ import annotations

import os

from experiments import report
from experiments.diagnostics import compare_runs


def write_folder(path: str, agent: str, returns: dict[int, list[list[float]]], corner: float) -> str:
    os.makedirs(path, exist_ok=True)
    rows = [dict(agent=agent, setting=s, seed=seed, epoch=e + 1, test_return=r, env_steps=100.0 * (e + 1),
                 train_episodes=1.0, diverged=0, w_corner=corner)
            for s, seeds in returns.items() for seed, curve in enumerate(seeds) for e, r in enumerate(curve)]
    report.write_csv(report.table_from_rows(rows), os.path.join(path, "metrics.csv"))
    return path


def test_final_mean_and_corner_share_per_setting_and_a_renamed_folder(tmp_path):
    # 20 epochs: the final return is the mean of the last 15, the mean over the run of all 20
    a = write_folder(str(tmp_path / "a"), "gracias", {1: [[0.0] * 5 + [10.0] * 15, [0.0] * 5 + [20.0] * 15]}, 0.25)
    b = write_folder(str(tmp_path / "b"), "gracias", {1: [[4.0] * 20, [8.0] * 20]}, 1.0)
    text = compare_runs.markdown([a, b + "=GRACIAS, l2 1e-2"])
    lines = text.splitlines()
    assert lines[0].startswith("| agent | setting 1: final | setting 1: mean over the run | setting 1: w at a corner")
    assert lines[2] == "| GRACIAS | 15.0 ± 7.1 | 11.2 ± 5.3 | 25% |"
    assert lines[3] == "| GRACIAS, l2 1e-2 | 6.0 ± 2.8 | 6.0 ± 2.8 | 100% |"

"""experiments.diagnostics.compare_runs: one table over several run folders (no JAX)."""

from __future__ import annotations

import os

from experiments import report
from experiments.diagnostics import compare_runs


def write_folder(path: str, agent: str, returns: dict[int, list[list[float]]], corner: float) -> str:
    os.makedirs(path, exist_ok=True)
    rows = [
        dict(
            agent=agent,
            setting=s,
            seed=seed,
            epoch=e + 1,
            test_return=r,
            env_steps=100.0 * (e + 1),
            train_episodes=1.0,
            diverged=0,
            w_corner=corner,
        )
        for s, seeds in returns.items()
        for seed, curve in enumerate(seeds)
        for e, r in enumerate(curve)
    ]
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


def test_se_gives_standard_errors_and_the_mean_w_per_module(tmp_path):
    import numpy as np

    a = write_folder(str(tmp_path / "a"), "gracias", {1: [[10.0] * 15, [20.0] * 15, [30.0] * 15]}, 0.5)
    table = report.read_csv(os.path.join(a, "metrics.csv"))
    table["w_finish"] = np.full(len(table["agent"]), 0.25)
    report.write_csv(table, os.path.join(a, "metrics.csv"))
    lines = compare_runs.markdown([a], se=True).splitlines()
    assert lines[0].endswith("| setting 1: w at a corner | setting 1: mean w | setting 1: map abs(w - 0.5) |")
    assert lines[2] == "| GRACIAS | 20.0 ± 5.8 | 20.0 ± 5.8 | 50.0% | 0.25 |  |"  # std 10 (ddof=1) / sqrt(3); no map
    # a weight map: setting 1's two visited positions, w (0.5, 1.0) seen 3 times and (0.0, 0.5) once
    w = np.full((1, 2, 1, 3), 0.5)
    w[0, :, 0, 0], w[0, :, 0, 1] = (0.5, 1.0), (0.0, 0.5)
    np.savez(os.path.join(a, "weight_maps.npz"), gracias_mean_weight=w, gracias_visits=np.array([[[3.0, 1.0, 0.0]]]))
    with open(os.path.join(a, "config.json"), "w") as f:
        f.write('{"summary": {"settings": [1]}}')
    assert compare_runs.markdown([a], se=True).splitlines()[2].endswith("| 0.25 | 0.12 / 0.38 |")

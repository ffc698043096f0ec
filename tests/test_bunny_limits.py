"""`python -m experiments.diagnostics.bunny_limits` on a tiny Bunny World run folder: every row is written, and
the rows are played from the same start states. GM-Q's own policy is w = 1, so its learnt row must equal its
modules under the constant ratio w_pred / w_food = 1, seed by seed; a row drawn from other start states or
other env noise would differ."""

from __future__ import annotations

import os

from experiments import sweep
from experiments.diagnostics import bunny_limits
from experiments.figures import is_png


def per_seed(table: str, label: str) -> list[str]:
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells[0] == label:
            return cells[2].split(" / ")
    raise AssertionError(f"no row {label!r} in:\n{table}")


def test_every_row_is_written_and_played_from_the_same_start_states(tmp_path, monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", os.environ.get("XLA_FLAGS", ""))  # the sweep's device count stays in it
    out = tmp_path / "run"
    assert sweep.main(["--env", "bunny_world", "--agents", "gmq", "--episodes", "10", "--seeds", "2", "--settings", "1",
                       "--steps-per-epoch", "100", "--test-episodes", "2", "--map-episodes", "0", "--gif-frames", "0",
                       "--set", "learning_starts=32", "--quiet", "--fast-compile", "--cache-dir", "",
                       "--out", str(out)]) == 0
    assert bunny_limits.main([str(out), "--episodes", "8", "--ratios", "3", "--distances", "3"]) == 0

    table = (out / "limits.md").read_text()
    labels = [line.split("|")[1].strip() for line in table.splitlines() if line.startswith("| GM-Q")]
    assert labels == ["GM-Q (learnt)", "GM-Q modules: collect_food alone", "GM-Q modules: avoid_predator alone",
                      "GM-Q modules: constant w_pred/w_food = 0.01", "GM-Q modules: constant w_pred/w_food = 1",
                      "GM-Q modules: constant w_pred/w_food = 100",
                      "GM-Q modules: rule: avoid_predator within 3, else collect_food"]
    learnt = per_seed(table, "GM-Q (learnt)")
    assert len(learnt) == 2 and learnt == per_seed(table, "GM-Q modules: constant w_pred/w_food = 1")
    assert is_png(str(out / "figures" / "limits.png"))

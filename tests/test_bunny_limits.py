"""`python -m experiments.diagnostics.bunny_limits` on a tiny Bunny World run folder: every row is written, and
the rows are played from the same start states. GM-Q's own policy is w = 1, so its learnt row must equal its
modules under the constant ratio w_pred / w_food = 1, seed by seed; a row drawn from other start states or
other env noise would differ."""

from __future__ import annotations

import os

from experiments import sweep
from experiments.diagnostics import bunny_limits
from experiments.figures import is_png


def table_rows(table: str) -> dict[str, list[str]]:
    """limits.md's rows: label -> per-seed returns, in the table's order."""
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in table.splitlines() if line.startswith("| ")]
    return {c[0]: c[2].split(" / ") for c in cells[1:]}  # after the header (the |---| line is left out above)


def test_every_row_is_written_and_played_from_the_same_start_states(tmp_path, monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", os.environ.get("XLA_FLAGS", ""))  # the sweep's device count stays in it
    out = tmp_path / "run"
    assert (
        sweep.main(
            [
                "--env",
                "bunny_world",
                "--agents",
                "gmq",
                "--episodes",
                "10",
                "--seeds",
                "2",
                "--settings",
                "1",
                "--steps-per-epoch",
                "100",
                "--test-episodes",
                "2",
                "--map-episodes",
                "0",
                "--gif-frames",
                "0",
                "--set",
                "learning_starts=32",
                "--quiet",
                "--fast-compile",
                "--cache-dir",
                "",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert bunny_limits.main([str(out), "--episodes", "8", "--ratios", "3", "--distances", "3"]) == 0

    rows = table_rows((out / "limits.md").read_text())
    assert [label for label in rows if label.startswith("GM-Q")] == [
        "GM-Q (learnt)",
        "GM-Q modules: collect_food alone",
        "GM-Q modules: avoid_predator alone",
        "GM-Q modules: constant w_pred/w_food = 0.01",
        "GM-Q modules: constant w_pred/w_food = 1",
        "GM-Q modules: constant w_pred/w_food = 100",
        "GM-Q modules: rule: avoid_predator within 3, else collect_food",
    ]
    learnt = rows["GM-Q (learnt)"]
    assert len(learnt) == 2 and learnt == rows["GM-Q modules: constant w_pred/w_food = 1"]
    assert is_png(str(out / "figures" / "limits.png"))

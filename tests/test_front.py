"""`--preset front` (experiments/front.py): preference vectors as settings, the final policies' vector returns,
their hypervolume against the true front; a tiny sweep on the pure-JAX Deep Sea Treasure, and the refusals."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from experiments import figures, front, sweep
from tests.helpers import metrics_rows


def test_preferences_span_the_simplex_and_hypervolume_is_exact():
    two = front.preferences(2)
    assert len(two) == 11 and two[0] == (1.0, 0.0) and two[5] == (0.5, 0.5) and two[-1] == (0.0, 1.0)
    three = front.preferences(3)
    assert len(three) == 21 and all(abs(sum(w) - 1) < 1e-9 for w in three) and len(set(three)) == 21
    true = [
        (0.7, -1),
        (8.2, -3),
        (11.5, -5),
        (14.0, -7),
        (15.1, -8),
        (16.1, -9),
        (19.6, -13),
        (20.3, -14),
        (22.4, -17),
        (23.7, -19),
    ]  # Deep Sea Treasure's convex front: 401.8 above (0, -25), summed by hand
    assert front.hypervolume(np.array(true), np.array([0.0, -25.0])) == pytest.approx(401.8)
    # a dominated point and one below the reference add nothing
    assert front.hypervolume(np.array(true + [(5, -20), (30, -30)]), np.array([0.0, -25.0])) == pytest.approx(401.8)
    # three objectives: the mirror of a minimisation case (points (1,2,3), (2,3,1), (3,1,2), reference 4: 13)
    mirrored = 4 - np.array([[1, 2, 3], [2, 3, 1], [3, 1, 2]], float)
    assert front.hypervolume(mirrored, np.zeros(3)) == pytest.approx(13.0)


def test_front_sweep_records_vector_returns_that_score_the_test_return(tmp_path):
    out = str(tmp_path / "front")
    argv = [
        "--preset",
        "front",
        "--env",
        "deep_sea_treasure",
        "--agents",
        "gmq",
        "--settings",
        "1,6,11",
        "--seeds",
        "1",
        "--episodes",
        "10",
        "--steps-per-epoch",
        "100",
        "--test-episodes",
        "1",
        "--set",
        "batch_size=8",
        "--fast-compile",
        "--quiet",
        "--checkpoint-every",
        "0",
        "--out",
        out,
    ]
    assert sweep.main(argv) == 0
    with open(os.path.join(out, "config.json")) as f:
        record = json.load(f)["summary"]["front"]
    assert record["preferences"] == {"1": [1.0, 0.0], "6": [0.5, 0.5], "11": [0.0, 1.0]}
    assert record["reference_point"] == [0.0, -25.0] and len(record["true_front"]) == 10
    rows = metrics_rows(out)
    last = {r["setting"]: r["test_return"] for r in rows if r["epoch"] == 1}
    discounted = {r["setting"]: r["test_dreturn"] for r in rows if r["epoch"] == 1}
    weights = {r["setting"]: (r["w_treasure"], r["w_time"]) for r in rows if r["epoch"] == 1}
    assert record["discount"] == 0.99 and len(record["true_front_discounted"]) == 10
    for k, w in record["preferences"].items():  # DST is deterministic: the same final policy, the same episode
        (vector,) = record["agents"]["gmq"][k]
        assert vector[1] <= -1 and np.dot(w, vector) == pytest.approx(last[int(k)], abs=1e-4), (k, vector)
        (dvector,) = record["agents_discounted"]["gmq"][k]  # at the training discount, as the test games'
        assert np.dot(w, dvector) == pytest.approx(discounted[int(k)], abs=1e-4), (k, dvector)
        assert weights[int(k)] == pytest.approx(w)  # GM-Q weighs its modules by the preference
    numbers = record["numbers"]
    assert numbers["true"]["discounted"]["mul"] == 0 and numbers["true"]["undiscounted"][
        "hypervolume"
    ] == pytest.approx(401.8)
    assert set(numbers["discounted"]["gmq"][0]) == {"hypervolume", "eum", "mul"}
    with open(os.path.join(out, "summary.md")) as f:
        summary = f.read()
    assert "## Preference front" in summary and "reference point (0, -25)" in summary
    assert "The true front's: 401.8." in summary and "paper's claims" not in summary
    assert "| true front | 360.4 | " in summary and "optimum (discounted)" in summary  # the front's HV at 0.99
    assert figures.is_png(os.path.join(out, "figures", "front.png"))
    assert figures.is_png(os.path.join(out, "figures", "front_discounted.png"))


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--env", "racetrack"], "needs a domain whose global reward is weights @ r"),
        (["--env", "deep_sea_treasure", "--env-set", "weights=(1, 1)"], "drop --env-set weights"),
        (
            ["--env", "deep_sea_treasure", "--settings", "12"],
            "has settings 1..11 (preference vectors of --preset front)",
        ),
    ],
)
def test_front_refusals_exit_2_in_one_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        sweep.main(["--preset", "front"] + argv + ["--out", "/nonexistent/never-written"])
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err.strip().splitlines()[-1]

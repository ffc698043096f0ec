"""`python -m experiments.sweep --env mo:<id>`: a tiny sweep writes the run folder, resuming a finished one reruns
nothing, and ids or flags it cannot run exit with code 2 before anything compiles."""

from __future__ import annotations

import json
import os

import pytest

from tests.optional import require

require("mo_gymnasium", 'pip install -e ".[mo]"')

from experiments import figures, sweep  # noqa: E402
from tests.helpers import metrics_rows  # noqa: E402

TINY = [
    "--env",
    "mo:deep-sea-treasure-v0",
    "--agents",
    "gmq",
    "--settings",
    "1,2",
    "--seeds",
    "1",
    "--episodes",
    "20",
    "--num-envs",
    "2",
    "--steps-per-epoch",
    "40",
    "--test-episodes",
    "2",
    "--set",
    "buffer_size=100",
    "--set",
    "batch_size=4",
    "--set",
    "learning_starts=20",
    "--env-set",
    "weights=(1, 0.5)",
    "--set",
    "epsilon_decay_steps=10000",
]  # epsilon ~1 throughout (over the PROTOCOL's tenth of the run)


def test_tiny_sweep_writes_the_run_folder_and_resumes(tmp_path):
    out = str(tmp_path / "run")
    assert sweep.main(TINY + ["--out", out]) == 0
    for name in ("config.json", "metrics.csv", "summary.md"):
        assert os.path.isfile(os.path.join(out, name)), name
    for name in ("learning_curves.png", "final_returns.png", "sensitivity.png"):
        assert figures.is_png(os.path.join(out, "figures", name)), name
    with open(os.path.join(out, "config.json")) as f:
        record = json.load(f)
    assert record["env"] == "mo:deep-sea-treasure-v0" and record["env_params"]["setting 1"]["weights"] == [1.0, 0.5]
    assert record["module_names"] == ["objective_0", "objective_1"] and record["spec"]["domain_set"] == {"num_envs": 2}
    rows = metrics_rows(out)
    assert [(r["setting"], r["epoch"], r["env_steps"]) for r in rows] == [
        (1, 1, 40),
        (1, 2, 80),
        (2, 1, 40),
        (2, 2, 80),
    ]
    # setting 2 scales objective 0's module reward by 10: the same trajectory (same keys, epsilon ~1), larger losses
    by = {(r["setting"], r["epoch"]): r for r in rows}
    assert by[2, 2]["loss_objective_0"] > 10 * by[1, 2]["loss_objective_0"]
    assert by[2, 2]["loss_objective_1"] == pytest.approx(by[1, 2]["loss_objective_1"], rel=1e-5)
    # the known optimum of weights (1, 0.5): 23.7 - 0.5 * 19 = 14.2 on both settings (the global reward is the same);
    # no test game's return may exceed it (each test game counts its first episode only)
    assert record["summary"]["optimum"] == {"1": pytest.approx(14.2), "2": pytest.approx(14.2)}
    assert max(r["test_return"] for r in rows) <= 14.2 + 1e-4
    # at the training discount (0.99, the MO PROTOCOL's) the best is the 20.3 treasure, 14 steps away:
    # 20.3 g^13 - 0.5 sum_{t<14} g^t = 11.25 (23.7's is 11.09, 22.4's 11.22)
    best = 20.3 * 0.99**13 - 0.5 * sum(0.99**t for t in range(14))
    summary_record = record["summary"]
    assert summary_record["discount"] == 0.99 and record["agents"]["gmq"]["module_gamma"] == 0.99
    assert summary_record["optimum_discounted"] == {"1": pytest.approx(best), "2": pytest.approx(best)}
    against = summary_record["against_optimum"]["settings"]["1"]["agents"]["gmq"]
    assert len(against["final_discounted"]) == 1 and len(against["final_vector_discounted"]) == 2
    assert max(r["test_dreturn"] for r in rows) <= best + 1e-4
    assert all(
        r["test_dreturn"] == pytest.approx(r["test_dvec_objective_0"] + 0.5 * r["test_dvec_objective_1"], abs=1e-4)
        for r in rows
    )
    with open(os.path.join(out, "summary.md")) as f:
        summary = f.read()
    assert "on mo:deep-sea-treasure-v0" in summary and "| optimum | 14.2 | 14.2 |" in summary
    before = open(os.path.join(out, "metrics.csv")).read()
    assert sweep.main(["--resume", out]) == 0  # finished: nothing reruns
    assert open(os.path.join(out, "metrics.csv")).read() == before


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--env", "mo:mo-mountaincarcontinuous-v0"], "has continuous (Box) actions"),
        (["--env", "mo:minecart-rgb-v0"], "has image observations"),
        (["--env=mo:breakable-bottles-v0"], "has non-flat observations (Dict)"),
        (["--env", "mo:deep-sea-treasure-v0", "--settings", "4"], "has settings 1..3"),
        (["--env", "mo:deep-sea-treasure-v0", "--env-set", "weights=(1, 1, 1)"], "weights has 3 entries"),
        (
            ["--env", "mo:deep-sea-treasure-v0", "--num-envs", "3", "--steps-per-epoch", "100"],
            "multiple of --num-envs 3",
        ),
        (["--env", "mo:deep-sea-treasure-v0", "--env-set", "num_envs=3"], "use --num-envs"),
        (["--env", "mo:deep-sea-treasure-v0", "--preset", "pretrained-one"], "pre-trained presets do not run"),
    ],
)
def test_unsupported_ids_and_bad_flags_exit_2_in_one_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        sweep.main(argv + ["--out", "/nonexistent/never-written"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert message in err[-1], err

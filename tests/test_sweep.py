"""experiments.sweep: flags fail fast; a tiny sweep writes every output; tables, reports and figures.

The two end-to-end sweeps compile three programs each (compiling is the cost
here: --fast-compile and few distinct shapes keep it to about a minute each
on a loaded 2-core CPU).
"""

from __future__ import annotations

import io
import json
import os
import time

import numpy as np
import pytest

from experiments import report, sweep, tensorboard_events
from experiments.diagnostics import claims
from experiments.figures import is_png, running_average
from experiments.progress import Progress
from experiments.sweep import write
from tests.helpers import TINY_SWEEP, fake_grid_result

TINY = TINY_SWEEP


@pytest.fixture(autouse=True)
def _keep_xla_flags(monkeypatch):
    """The sweep asks for one CPU device per core via XLA_FLAGS; don't leak that into other tests."""
    monkeypatch.setenv("XLA_FLAGS", os.environ.get("XLA_FLAGS", ""))


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--agents", "gracias,sarsa"], "unknown agent(s) sarsa"),
        (["--settings", "1,0"], "out of range"),
        (["--seeds", "0"], "--seeds must be >= 1"),
        (["--preset", "everything"], "invalid choice: 'everything'"),
        (["--episodes", "15"], "multiple of 10"),
        (["--set", "not_a_field=1"], "Unknown config key"),
        (["--set", "module_lr=-1"], "module_lr must be positive"),
        (["--set", "agent=ddqn"], "decided by the sweep"),
        (["--agents", "gracias_lfs"], "pretrained-one and pretrained-all"),
        (["--pretrain-module", "0"], "pretrained-one only"),
    ],
)
def test_bad_flags_fail_fast_with_a_clear_message(flags, message, capsys, monkeypatch):
    import gracias_jax.grids.layout

    def started(*args, **kwargs):
        raise AssertionError("the sweep got past its flag checks and started JAX")

    monkeypatch.setattr(gracias_jax.grids.layout, "use_host_devices", started)
    start = time.perf_counter()
    with pytest.raises(SystemExit) as exit_info:
        sweep.main(flags + ["--out", "/nonexistent/never-written"])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert time.perf_counter() - start < 30.0  # importing jax may be slow on a loaded machine; no compile
    assert not os.path.exists("/nonexistent/never-written")


def test_a_bad_module_name_fails_before_any_compile(capsys, monkeypatch):
    import jax.stages  # importing does not start JAX

    def compiled(*args, **kwargs):
        raise AssertionError("compiled despite a bad flag")

    monkeypatch.setattr(jax.stages.Lowered, "compile", compiled)
    with pytest.raises(SystemExit) as exit_info:
        sweep.main(TINY + ["--preset", "pretrained-one", "--pretrain-module", "wings", "--out", "/nonexistent/x"])
    assert exit_info.value.code == 2
    assert "'wings' is not a module of racetrack: 0=finish_race, 1=avoid_collision" in capsys.readouterr().err


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--settings", "7"], "reward setting(s) [7] out of range: racetrack has settings 1..5"),
        (["--env", "mars"], "--env mars: Unknown environment 'mars'"),
        (["--env", "no_such_package.domain"], "no module 'no_such_package.domain' can be imported"),
        (["--env-set", "num_pellets=3"], "--env-set: Unknown racetrack override(s) ['num_pellets']"),
        (
            ["--env", "bunny_world", "--env-set", "food_module_time_penalty=0"],
            "--env-set: bunny_world: food_module_time_penalty is fixed by the paper's reward settings",
        ),
        (["--preset", "pretrained-one", "--pretrain-module", "7"], "pretrain module 7 (--pretrain-module, or the"),
    ],
)
def test_bad_env_overrides_fail_before_any_compile(flags, message, capsys, monkeypatch):
    import jax.stages

    monkeypatch.setattr(jax.stages.Lowered, "compile", lambda *a, **k: pytest.fail("compiled despite a bad flag"))
    with pytest.raises(SystemExit) as exit_info:
        sweep.main(TINY + flags + ["--out", "/nonexistent/x"])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_parse_and_plan_type_env_set_once_and_build_each_setting_once(monkeypatch):
    import envs
    from experiments.sweep.plan import make_plan

    made, typed = [], []
    make, parse_overrides = envs.make, envs.parse_overrides
    monkeypatch.setattr(envs, "make", lambda name, **kw: made.append(name) or make(name, **kw))
    monkeypatch.setattr(
        envs, "parse_overrides", lambda name, texts: typed.append(texts) or parse_overrides(name, texts)
    )
    plan = make_plan(sweep.parse_args(TINY + ["--env-set", "max_steps_in_episode=150", "--out", "/nonexistent/x"]))
    assert typed == [{"max_steps_in_episode": "150"}]
    assert made == ["racetrack"] * (1 + 2)  # the env, and each of the two settings' params
    assert [int(p.max_steps_in_episode) for p in plan.setting_params] == [150, 150]


@pytest.mark.slow
def test_summary_is_written_from_the_metrics_csv_it_follows(tmp_path, monkeypatch):
    # summary.md must be what the folder's files give: its numbers from metrics.csv's rounded cells, not from
    # the unrounded float32 metrics (a claim's bound once differed by 0.1 between the two).
    seen = {}
    monkeypatch.setattr(write, "write_summary", lambda out, table, meta: seen.setdefault("table", table))
    table = report.table_from_rows(
        [dict(agent="gracias", setting=1, seed=0, epoch=1, test_return=-73.7499999, diverged=0)]
    )
    write.write_metrics_and_summary(str(tmp_path), table, {})
    assert seen["table"]["test_return"][0] == report.read_csv(str(tmp_path / "metrics.csv"))["test_return"][0]
    assert seen["table"]["test_return"][0] == -73.75  # the CSV's six significant digits


def test_tiny_default_sweep_writes_every_output(tmp_path):
    out = tmp_path / "run"
    assert (
        sweep.main(TINY + ["--agents", "gracias,ddqn", "--out", str(out), "--env-set", "max_steps_in_episode=150"]) == 0
    )

    for name in (
        "config.json",
        "metrics.csv",
        "summary.md",
        "weight_maps.npz",
        "figures/learning_curves.png",
        "figures/final_returns.png",
        "figures/sensitivity.png",
        "figures/weight_map_gracias.png",
    ):
        assert (out / name).is_file(), name
    for png in (out / "figures").glob("*.png"):
        assert is_png(str(png)), png
    assert sorted(p.name for p in (out / "figures").glob("*.gif")) == ["rollout_ddqn.gif", "rollout_gracias.gif"]
    assert not (out / "figures/weight_map_ddqn.png").exists()  # no arbitrator, no map

    table = report.read_csv(str(out / "metrics.csv"))
    keys = list(zip(table["agent"], table["setting"], table["seed"], table["epoch"]))
    assert len(keys) == len(set(keys)) == 2 * 2 * 2 * 2  # agents x settings x seeds x epochs
    assert set(table["agent"]) == {"gracias", "ddqn"} and set(table["setting"]) == {1, 5}
    assert set(table["epoch"]) == {1, 2} and set(table["env_steps"]) == {50.0, 100.0}
    assert np.all(np.isfinite(table["test_return"])) and not table["diverged"].any()
    gracias = table["agent"] == "gracias"
    assert np.all((table["w_finish_race"][gracias] >= 0) & (table["w_finish_race"][gracias] <= 1))
    assert np.all(np.isnan(table["w_finish_race"][~gracias]))  # DDQN has no modules
    assert np.all(np.isfinite(table["loss_monolithic"][~gracias]))
    assert np.all(np.isnan(table["loss_monolithic"][gracias]))

    config = json.loads((out / "config.json").read_text())
    assert config["protocol"]["num_epochs"] == 2 and config["protocol"]["train_steps_per_epoch"] == 50
    assert config["agents"]["gracias"]["learning_starts"] == 32 and config["agents"]["ddqn"]["agent"] == "ddqn"
    assert set(config["env_params"]) == {"setting 1", "setting 5"}
    assert config["env_params"]["setting 5"]["collision_module_collision_penalty"] == -30.0  # paper Table 1, row 5
    assert config["env_params"]["setting 1"]["max_steps_in_episode"] == 150  # --env-set, on every setting
    assert config["env_params"]["setting 5"]["max_steps_in_episode"] == 150
    assert table["test_length"].max() == 150  # the default cap is 200; untrained cars never finish

    summary = (out / "summary.md").read_text()
    assert "| GRACIAS |" in summary and "| DDQN |" in summary and "setting 5" in summary
    assert "figures/weight_map_gracias.png" in summary and "None: every run finished" in summary
    assert "![rollout_gracias.gif](figures/rollout_gracias.gif)" in summary and "rollout_ddqn.gif" in summary
    assert "![weights.png](figures/weights.png)" in summary  # GRACIAS's w over training; DDQN has none
    assert not claims.rewrite_claims(str(out))  # its claims are what metrics.csv gives (written from the CSV)

    (out / "summary.md").unlink()
    (out / "figures/learning_curves.png").unlink()
    assert write.main([str(out)]) == 0  # redrawn from metrics.csv and config.json alone
    assert is_png(str(out / "figures/learning_curves.png"))
    assert (out / "summary.md").read_text().split("## Time")[0] == summary.split("## Time")[0]


@pytest.mark.slow
def test_pretrained_one_freezes_the_saved_module(tmp_path):
    from gracias_jax import checkpoint

    out = tmp_path / "pre"
    done = sweep.run(TINY + ["--preset", "pretrained-one", "--agents", "gracias", "--out", str(out)])
    assert done.exit_code == 0, done.problems
    assert done.configs["gracias"].frozen_modules == (False, True)  # avoid_collision
    assert (out / "pretrain_metrics.csv").is_file()
    frozen = done.results["gracias"].learners.modules.params  # leaves [runs, K, ...]
    for run, (setting, seed) in enumerate((k, r) for k in (1, 5) for r in range(2)):
        saved, meta = checkpoint.load_module(str(out / "modules" / "avoid_collision" / f"setting{setting}_seed{seed}"))
        assert meta["setting"] == setting and meta["seed"] == seed and meta["module"] == "avoid_collision"
        for got, want in zip(jax_leaves(frozen), jax_leaves(saved)):
            np.testing.assert_array_equal(np.asarray(got)[run, 1], np.asarray(want)[0])  # untouched by training


def jax_leaves(tree):
    import jax

    return jax.tree.leaves(tree)


def test_metrics_table_csv_round_trip_and_final_returns(tmp_path):
    s, r, e = 2, 3, 4
    metrics = {
        k: np.random.default_rng(0).normal(size=(s, r, e))
        for k in ("test_return", "test_length", "train_return", "train_length", "epsilon", "arbitrator_loss")
    }
    metrics.update(
        env_steps=np.broadcast_to(np.arange(1, e + 1) * 10.0, (s, r, e)),
        train_episodes=np.ones((s, r, e)),
        module_loss=np.ones((s, r, e, 2)),
        weights=np.full((s, r, e, 2), 0.5),
    )
    metrics["test_return"][1, 2, 3] = np.nan
    table = report.metrics_table("gmq", (1, 5), metrics, ("a", "b"), diverged={(1, 2)})
    path = report.write_csv(table, str(tmp_path / "m.csv"))
    back = report.read_csv(path)
    assert len(back["agent"]) == s * r * e and list(back) == list(table)
    np.testing.assert_allclose(back["train_episodes_total"][:e], [1, 2, 3, 4])
    assert back["diverged"].sum() == e  # setting 5, seed 2
    finals = report.final_returns(back, "gmq", 5, window=2)
    assert finals.shape == (2,)  # the diverged seed is left out
    np.testing.assert_allclose(finals, metrics["test_return"][1, :2, -2:].mean(-1), rtol=1e-5)
    assert "± " in report.final_table_markdown(back)


def _qbert_rows(finals: dict[tuple[str, int], list[float]]) -> list[dict]:
    """Rows as a Qbert run writes them: one per epoch, 2 epochs, one test return per (agent, setting) and seed."""
    return [
        dict(
            agent=a,
            setting=k,
            seed=r,
            epoch=e,
            env_steps=1000.0 * e,
            train_episodes=1.0,
            train_episodes_total=float(e),
            test_return=value,
            w_life=0.5,
            diverged=0,
        )
        for (a, k), values in finals.items()
        for r, value in enumerate(values)
        for e in (1, 2)
    ]


def test_qbert_rows_become_a_table_and_a_diverged_run_is_left_out_whole():
    rows = _qbert_rows({("gracias", 1): [10.0, 20.0]})
    rows[3]["diverged"] = 1  # seed 1's last epoch (a Qbert run marks only the epoch that diverged)
    rows[3]["test_return"] = float("nan")
    table = report.table_from_rows(rows)
    assert table["seed"].dtype == np.int64 and table["agent"].dtype == object
    assert table["epoch"].tolist() == [1, 2, 1, 2] and {c: table[c][0] for c in rows[0]} == rows[0]
    assert np.isnan(table["test_return"][3])
    _, values = report.curves(table, "gracias", 1)
    np.testing.assert_array_equal(values, [[10.0, 10.0]])  # seed 1 out entirely, its finite epoch 1 too
    assert report.curves(table, "gracias", 1, include_diverged=True)[1].shape == (2, 2)


def test_qbert_summary_tests_the_papers_qbert_claims():
    """Paper 5.2/5.3 on Qbert: GM-Q fails even with comparable rewards (setting 1) and degrades in setting 2."""
    finals = {
        ("gracias", 1): [100.0, 110.0, 120.0],
        ("gracias", 2): [100.0, 110.0, 120.0],
        ("gmq", 1): [50.0, 55.0, 60.0],
        ("gmq", 2): [10.0, 12.0, 14.0],
    }
    claims = report.claims_markdown(report.table_from_rows(_qbert_rows(finals)), "qbert")
    gmq_fails = next(line for line in claims.splitlines() if "GM-Q does not learn a good policy on Qbert" in line)
    assert gmq_fails.endswith("| confirmed |") and "1: 55.0 vs 110.0 (+8.5 SE); 2: 12.0 vs 110.0" in gmq_fails
    degrades = next(line for line in claims.splitlines() if "incomparable scales" in line)
    assert "(final return below its setting 1's)" in degrades and degrades.endswith("| confirmed |")
    assert "GM-Q does not learn a good policy on Qbert" not in report.claims_markdown(
        report.table_from_rows(_qbert_rows(finals)), "racetrack"
    )


def test_running_average_is_a_trailing_mean_of_15():
    x = np.arange(20.0)
    smooth = running_average(x)
    assert smooth[0] == 0 and smooth[2] == 1.0 and smooth[19] == np.mean(x[5:20])


def test_verdict_says_unclear_within_seed_noise():
    assert report.verdict(np.array([10.0, 11, 12]), np.array([0.0, 1, 2])) == "confirmed"
    assert report.verdict(np.array([0.0, 1, 2]), np.array([10.0, 11, 12])) == "not confirmed"
    assert report.verdict(np.array([0.0, 10, 5]), np.array([1.0, 9, 6])) == "unclear"


def test_progress_counts_epochs_of_all_runs_and_ignores_padding():
    stream = io.StringIO()
    progress = Progress("gracias", num_runs=3, num_epochs=4, steps_per_epoch=100, stream=stream, interval=0.0)
    progress.on_epoch(np.array([0, 1]), np.int32(0), np.array([-10.0, -20.0]))
    progress.on_epoch(np.array([2, -1]), np.int32(0), np.array([-30.0, 99.0]))  # -1: a padding copy
    progress.finish()
    line = stream.getvalue().strip().splitlines()[-1]
    assert "epoch 1/4" in line and "3/12" in line and "test return -20.0" in line and "env-steps/s" in line


def test_progress_of_runs_one_after_another_shows_the_run_in_progress():
    """Host-stepped grids train run 0, then run 1: the line follows run 1, not the runs still at epoch 0."""
    stream = io.StringIO()
    progress = Progress("gracias", num_runs=3, num_epochs=4, steps_per_epoch=100, stream=stream, interval=0.0)
    for e in range(4):
        progress.on_epoch(np.array([0]), np.int32(e), np.array([10.0 * e]))
    progress.on_epoch(np.array([1]), np.int32(0), np.array([50.0]))
    progress.on_epoch(np.array([1]), np.int32(1), np.array([70.0]))
    line = stream.getvalue().strip().splitlines()[-1]
    assert "epoch 2/4" in line and "6/12" in line, line
    assert "test return 32.5" in line, line  # epochs 0-1 of runs 0 and 1: (0 + 10 + 50 + 70) / 4


def test_progress_resumed_one_after_another_counts_each_runs_own_epochs():
    """A host-stepped grid resumes run 1 at its checkpoint with run 0 finished and run 2 not begun: the count is
    theirs (4 + 2 + 0), not every run at run 1's epoch (which once showed a 5M Qbert sweep at 94% for 33%)."""
    stream = io.StringIO()
    progress = Progress("gracias", num_runs=3, num_epochs=4, steps_per_epoch=100, stream=stream, interval=0.0)
    progress.reset([4, 2, 0])
    progress.on_epoch(np.array([1]), np.int32(2), np.array([5.0]))
    line = stream.getvalue().strip().splitlines()[-1]
    assert "epoch 3/4" in line and "runs x epochs 7/12" in line, line
    with pytest.raises(ValueError, match="2 runs' epochs given for a grid of 3"):
        progress.reset([4, 2])


def test_a_failing_agent_is_reported_and_the_rest_still_written(tmp_path, monkeypatch):
    import gracias_jax.grids.chunked

    def boom(*args, **kwargs):
        raise RuntimeError("out of memory (simulated)")

    monkeypatch.setattr(gracias_jax.grids.chunked, "run_grid", boom)  # nothing compiles
    out = tmp_path / "fail"
    assert sweep.main(TINY + ["--agents", "gmq,ddqn", "--out", str(out)]) == 1
    summary = (out / "summary.md").read_text()
    assert "gmq: failed with RuntimeError: out of memory (simulated)" in summary
    assert "ddqn: failed with RuntimeError" in summary
    assert json.loads((out / "config.json").read_text())["agents"]["ddqn"]["agent"] == "ddqn"


def test_env_qbert_is_a_domain_of_the_sweep_with_its_own_flags_in_its_record():
    from experiments.sweep.spec import RUNTIME, from_record
    from tests.optional import require

    require("ale_py", "pip install '.[atari]'")
    spec = sweep.parse_args(
        [
            "--env",
            "qbert",
            "--steps",
            "2000",
            "--epoch-steps",
            "1000",
            "--agents",
            "gracias",
            "--buffer-size",
            "500",
            "--settings",
            "1",
            "--out",
            "/nonexistent/never-written",
        ]
    )
    assert (spec.env, spec.num_epochs, spec.steps_per_epoch, spec.test_episodes) == ("qbert", 2, 1000, 20)
    assert dict(spec.set)["buffer_size"] == 500 and spec.domain_flags["num_envs"] == 4
    assert spec.overrides["learning_starts"] == 50_000  # the domain's defaults (its PROTOCOL.config)
    runtime = {k: getattr(spec, k) for k in RUNTIME}
    assert from_record(spec.record(), **runtime) == spec  # what --resume rebuilds
    assert sweep.parse_args(["--env", "racetrack", "--out", "/nonexistent/never-written"]).domain_set == ()


def test_summary_says_what_a_budget_below_the_papers_cannot_show(tmp_path):
    from experiments import presets

    timing = {
        "gracias": dict(runs=15, compile_s=10.0, run_s=60.0, steps_per_s=1.0),
        "gmq": dict(runs=15, compile_s=5.0, run_s=36.0, steps_per_s=1.0),
    }
    meta = dict(
        preset="default",
        env="racetrack",
        command="c",
        started="s",
        devices=2,
        episodes=400,
        num_epochs=40,
        train_steps_per_epoch=1000,
        test_episodes=10,
        seeds=3,
        settings=[1, 5],
        timing=timing,
        budget_episodes=2000,
        budget_from_paper=True,
        budget_note=presets.protocol("racetrack").budget_note,
    )
    text = open(report.write_summary(str(tmp_path / "summary.md"), {}, meta)).read()
    old = {k: v for k, v in meta.items() if not k.startswith("budget_e") and k != "budget_from_paper"}
    old_folder = open(report.write_summary(str(tmp_path / "old.md"), {}, dict(old, paper_episodes=2000))).read()
    assert old_folder == text  # a folder written before domains declared their budget redraws the same
    assert "## Budget" in text and "trained 400 of the paper's 2000 episodes per run (20%)" in text
    assert "would take about 8 min of training here (2 devices)" in text  # (60 + 36) s x 2000 / 400
    assert "docs/results/sensitivity-racetrack: a short run shows less" in text  # the domain's budget note
    full = open(report.write_summary(str(tmp_path / "full.md"), {}, dict(meta, episodes=2000))).read()
    assert "## Budget" not in full


def test_ddqn_trains_once_per_seed_and_is_reported_on_every_setting(tmp_path, monkeypatch):
    import gracias_jax.grids.chunked

    grids = []

    def record(runs, inputs, num_settings, num_seeds, *args, label="grid", **kwargs):  # nothing compiles
        grids.append((label, num_settings, len(inputs["run_id"])))
        return fake_grid_result(num_settings, num_seeds, runs.num_epochs, 2)

    monkeypatch.setattr(gracias_jax.grids.chunked, "run_grid", record)
    out, logs = tmp_path / "once", tmp_path / "tensorboard"
    tb = ["--tensorboard", str(logs)] if tensorboard_events.available() else []  # test_tensorboard.py requires it
    assert (
        sweep.main(
            TINY + ["--agents", "gracias,ddqn", "--map-episodes", "0", "--gif-frames", "0", "--out", str(out), *tb]
        )
        == 0
    )
    assert grids == [("gracias", 2, 4), ("ddqn", 1, 2)]  # settings, runs: DDQN's 2 seeds stand for both settings
    table = report.read_csv(str(out / "metrics.csv"))
    ddqn = table["agent"] == "ddqn"
    assert set(table["setting"][ddqn]) == {1, 5}
    on = {k: table["test_return"][ddqn & (table["setting"] == k)] for k in (1, 5)}
    np.testing.assert_array_equal(on[1], on[5])
    summary = (out / "summary.md").read_text()
    assert "trained once per seed and those runs are reported on every setting" in summary
    assert "| DDQN | 2 |" in summary.split("## Time")[1]  # the Time table counts the runs that trained
    if tb:  # one event-file folder per run of metrics.csv, DDQN's on both settings too
        written = {str(p.parent.relative_to(logs)) for p in logs.glob("*/*/*/events.out.tfevents.*")}
        assert written == {f"{a}/setting{k}/seed{r}" for a in ("gracias", "ddqn") for k in (1, 5) for r in (0, 1)}


def test_settings_that_differ_beyond_module_rewards_train_ddqn_on_each():
    from types import SimpleNamespace

    import envs
    from experiments.sweep.train import GridRunner
    from gracias_jax.config import make_config

    settings = [envs.reward_settings("bunny_world", k) for k in (1, 5)]
    ddqn, gracias = make_config(agent="ddqn"), make_config(agent="gracias")
    paper = GridRunner(SimpleNamespace(setting_params=settings), [])
    assert paper.once_per_seed(ddqn) and not paper.once_per_seed(gracias)
    assert not GridRunner(SimpleNamespace(setting_params=settings[:1]), []).once_per_seed(ddqn)  # one setting
    other_global = [settings[0], settings[1].replace(death_penalty=-50.0)]  # the global reward differs
    assert not GridRunner(SimpleNamespace(setting_params=other_global), []).once_per_seed(ddqn)


def test_every_domain_trains_ddqn_once_per_seed_where_the_field_names_said_it_did():
    """The fields' declarations (`envs.core.module_reward`) decide as the names did before them (every field
    that differs between the settings has "_module_" in its name), on every registered domain's settings."""
    import importlib.util

    import envs
    from experiments.sweep.train import differing_fields, module_rewards_only_differ

    names = [*envs.names(), "examples.treasure_grid"]
    names += ["mo:deep-sea-treasure-v0"] if importlib.util.find_spec("mo_gymnasium") else []
    once = {}
    for name in names:
        params = [envs.reward_settings(name, k) for k in range(1, len(envs.domain(name).REWARD_SETTINGS) + 1)]
        once[name] = module_rewards_only_differ(params)
        assert once[name] == all("_module_" in f for f in differing_fields(params)), name
    assert [n for n in names if once[n]] == ["bunny_world", "racetrack", "examples.treasure_grid"]


def test_recorded_commands_name_paths_relative_to_the_repository_root():
    from experiments import cli

    root = cli.REPO_ROOT
    line = cli.command_line(
        "python -m experiments.sweep",
        [
            "--out",
            os.path.join(root, "runs", "a b"),
            f"--resume={os.path.join(root, 'runs', 'x')}",
            "--cache-dir",
            "",
            "--set",
            "module_lr=1e-3",
            "--env",
            "racetrack",
        ],
    )
    assert line == (
        "python -m experiments.sweep --out 'runs/a b' --resume=runs/x --cache-dir '' "
        "--set module_lr=1e-3 --env racetrack"
    )
    # outside the repository: as the user typed it, not ../elsewhere/r (nor ../../x/run1 from a user's own folder)
    assert cli.command_line("p", ["--out", "/elsewhere/r"], root="/repo") == "p --out /elsewhere/r"
    assert cli.command_line("p", ["--out=/elsewhere/r"], root="/repo") == "p --out=/elsewhere/r"
    assert cli.command_line("p", ["--out", "/repo/runs/r"], root="/repo") == "p --out runs/r"
    outside = os.path.relpath(os.path.join(os.path.dirname(root), "x", "run1"))
    assert cli.command_line("p", ["--out", outside]) == f"p --out {outside}"
    assert cli.command_line("p", ["--cache-dir", "~/.cache/x"]) == "p --cache-dir '~/.cache/x'"


def test_summary_describes_its_own_run_on_a_users_domain(tmp_path):
    """Every sentence is true of the run: no word of Racetrack on another domain, what the final return
    averaged when the run is shorter than 15 epochs, '1 seed', and the description from the run's own grid."""
    from experiments import presets

    rows = [
        dict(
            agent=a,
            setting=1,
            seed=0,
            epoch=e,
            env_steps=50.0 * e,
            train_episodes=1.0,
            train_episodes_total=float(e),
            test_return=float(e),
            diverged=0,
        )
        for a in ("gracias", "ddqn")
        for e in (1, 2, 3)
    ]
    table = report.table_from_rows(rows)
    for preset, env in (("default", "examples.treasure_grid"), ("comparable", "mo:deep-sea-treasure-v0")):
        description = presets.run_description(preset, env, ["gracias", "ddqn"], [1], 1, 3, 50)
        meta = dict(
            preset=preset,
            env=env,
            description=description,
            command="c",
            started="s",
            devices=1,
            episodes=30,
            num_epochs=3,
            train_steps_per_epoch=50,
            test_episodes=2,
            seeds=1,
            settings=[1],
            comparable=1,
            incomparable=1,
            budget_episodes=30,
            budget_from_paper=False,
            budget_note="",
        )
        text = open(report.write_summary(str(tmp_path / "summary.md"), table, meta)).read()
        assert "racetrack" not in text.lower() and "minutes on a two-core" not in text
        assert f"on setting 1 of {env}, 1 seed, 3 epochs of 50 training env steps per run." in text
        assert "; 1 seed; settings 1" in text and "1 seeds" not in text
        assert "over all its 3 epochs (the run is shorter than the 15-epoch window)" in text
        assert "over its last 15 epochs (greedy" not in text
        np.testing.assert_allclose(report.final_returns(table, "gracias", 1), [2.0])  # what that sentence says
    many = report.table_from_rows([dict(r, epoch=e) for r in rows[:1] for e in range(1, 21)])
    assert report.final_window_words(many) == "its last 15 epochs"
    assert presets.plural(1, "seed") == "1 seed" and presets.plural(2, "seed") == "2 seeds"

"""The sweep's typed record (experiments/sweep/spec.py): built once from the command line
(experiments/sweep/flags.py), written to config.json, read back by `--resume DIR`, and compared with the record
of a folder a sweep writes into.

One tiny GM-Q sweep (a module-scoped fixture: one compile) is the folder every refusal below is tried on.
"""

from __future__ import annotations

import dataclasses
import glob
import hashlib
import json
import os
import shlex
import shutil

import pytest

from experiments import sweep
from experiments.sweep.spec import SweepSpec, differences, from_record
from gracias_jax.config import FLAT_NAMES, make_config

TINY = [
    "--env",
    "racetrack",
    "--episodes",
    "20",
    "--steps-per-epoch",
    "50",
    "--test-episodes",
    "2",
    "--seeds",
    "2",
    "--settings",
    "1,5",
    "--agents",
    "gmq",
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
]


@pytest.fixture(autouse=True)
def _keep_xla_flags(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", os.environ.get("XLA_FLAGS", ""))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> str:
    """A finished tiny GM-Q sweep's folder (config.json, metrics.csv, checkpoints/, ...)."""
    out = str(tmp_path_factory.mktemp("spec") / "gmq")
    xla = os.environ.get("XLA_FLAGS", "")
    try:
        assert sweep.main(TINY + ["--out", out]) == 0
    finally:
        os.environ["XLA_FLAGS"] = xla
    return out


def _hashes(folder: str) -> dict[str, str]:
    """relative path -> sha256 of every file under `folder`, and each folder's name (empty ones count)."""
    out = {}
    for root, dirs, files in os.walk(folder):
        for d in dirs:
            out[os.path.relpath(os.path.join(root, d), folder) + "/"] = ""
        for f in files:
            path = os.path.join(root, f)
            with open(path, "rb") as fh:
                out[os.path.relpath(path, folder)] = hashlib.sha256(fh.read()).hexdigest()
    return out


def _refused(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as exit_info:
        sweep.main(argv)
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and "Traceback" not in err, err
    return err.strip().splitlines()[-1]


def test_the_spec_is_frozen_and_its_record_round_trips():
    spec = sweep.parse_args(
        [
            *TINY,
            "--set",
            "module_hidden=(8,)",
            "--set",
            "module_lr=1e-3",
            "--env-set",
            "max_steps_in_episode=150",
            "--out",
            "/nonexistent/x",
        ]
    )
    assert isinstance(spec, SweepSpec)
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.seeds = 3  # type: ignore[misc]
    record = json.loads(json.dumps(spec.record()))  # as config.json holds it
    assert record["set"] == {"learning_starts": 32, "module_hidden": [8], "module_lr": 0.001}
    assert record["env_set"] == {"max_steps_in_episode": "150"} and record["settings"] == [1, 5]
    assert from_record(record) == spec
    assert spec.env_overrides == {"max_steps_in_episode": 150} and spec.num_epochs == 2
    same = sweep.parse_args(
        [
            *TINY,
            "--set",
            "module_lr=0.001",
            "--set",
            "module_hidden=(8,)",
            "--env-set",
            "max_steps_in_episode=150",
            "--out",
            "/elsewhere",
            "--devices",
            "1",
        ]
    )
    assert differences(spec, same) == []  # the same numbers, however spelt; out and devices may differ


def test_the_same_command_into_its_own_folder_resumes(tiny, capsys):
    with open(os.path.join(tiny, "metrics.csv")) as f:
        metrics = f.read()
    argv = [a for a in TINY if a != "--quiet"] + ["--out", tiny]  # --quiet does not change the numbers
    assert sweep.main(argv) == 0
    assert "[gmq] resuming at epoch 2/2 from its checkpoint" in capsys.readouterr().err
    with open(os.path.join(tiny, "metrics.csv")) as f:
        assert f.read() == metrics


@pytest.mark.parametrize(
    "flags, named",
    [
        (["--set", "module_lr=0.001"], "set.module_lr (unset there, 0.001 here)"),  # same grid shape: once "resumed"
        (["--seeds", "1"], "seeds (2 there, 1 here)"),  # another grid shape: once refused after rewriting config.json
        (
            ["--episodes", "30", "--agents", "gmq,ddqn"],
            "agents (gmq there, gmq,ddqn here); episodes (20 there, 30 here); pretrain_episodes (20 there, 30 here)",
        ),
        (["--env-set", "max_steps_in_episode=150"], "env_set.max_steps_in_episode (unset there, 150 here)"),
    ],
)
def test_another_sweep_into_the_folder_is_refused_and_writes_nothing(tiny, flags, named, capsys, monkeypatch):
    import jax.stages

    monkeypatch.setattr(jax.stages.Lowered, "compile", lambda *a, **k: pytest.fail("compiled before the refusal"))
    before = _hashes(tiny)
    last = _refused(TINY + flags + ["--out", tiny], capsys)
    assert f"--out {tiny} already holds another sweep: {named} differ" in last, last
    assert _hashes(tiny) == before


def _copy_record(tiny: str, tmp_path, change) -> str:
    """A folder holding `tiny`'s config.json with `change(record["spec"])` applied."""
    folder = str(tmp_path / "copy")
    os.makedirs(folder)
    with open(os.path.join(tiny, "config.json")) as f:
        record = json.load(f)
    change(record["spec"])
    with open(os.path.join(folder, "config.json"), "w") as f:
        json.dump(record, f)
    return folder


@pytest.mark.parametrize(
    "change, named",
    [
        (lambda s: s.update(episodes="twenty"), "spec.episodes must be an integer >= 10, got 'twenty' (str)."),
        (lambda s: s.update(episodes=25), "spec.episodes: --episodes must be a positive multiple of 10"),
        (lambda s: s.pop("seeds"), "spec.seeds is missing."),
        (lambda s: s.update(agents=["gmq", "sarsa"]), "spec.agents must be a non-empty tuple of names"),
        (
            lambda s: s["set"].update(module_lr=-1),
            "spec.set.module_lr must be positive and finite, got -1 (paper: 0.01).",
        ),
    ],
)
def test_resume_refuses_a_record_that_does_not_parse_naming_the_field(tiny, tmp_path, change, named, capsys):
    folder = _copy_record(tiny, tmp_path, change)
    before = _hashes(folder)
    last = _refused(["--resume", folder], capsys)
    assert f"--resume {folder}: its sweep record (config.json) does not parse: {named}" in last, last
    assert _hashes(folder) == before


def test_a_folder_without_a_sweep_record_is_refused_as_out(tmp_path, capsys):
    folder = tmp_path / "qbert"
    folder.mkdir()
    (folder / "config.json").write_text(json.dumps({"env": "qbert", "argv": ["--steps", "100"]}))
    last = _refused(TINY + ["--out", str(folder)], capsys)
    assert f"--out {folder} already holds a run folder whose config.json is no sweep record" in last, last
    assert "spec is missing" in last
    assert sorted(os.listdir(folder)) == ["config.json"]


def test_resume_rebuilds_the_run_from_the_record_not_from_argv(tiny, tmp_path, capsys):
    """The record alone says what runs: a copy of the folder whose recorded command line is nonsense resumes."""
    folder = str(tmp_path / "moved")
    shutil.copytree(tiny, folder)
    with open(os.path.join(folder, "config.json")) as f:
        record = json.load(f)
    record["command"] = record["spec"]["command"] = "python -m experiments.sweep --seeds 99"
    with open(os.path.join(folder, "config.json"), "w") as f:
        json.dump(record, f)
    with open(os.path.join(folder, "metrics.csv")) as f:
        metrics = f.read()
    assert sweep.main(["--resume", folder, "--quiet"]) == 0
    assert "resuming at epoch 2/2" in capsys.readouterr().err
    with open(os.path.join(folder, "metrics.csv")) as f:
        assert f.read() == metrics
    with open(os.path.join(folder, "config.json")) as f:
        assert json.load(f)["spec"]["out"] == folder  # where it now is


def test_resume_refuses_a_folder_of_the_replayed_argv_era_naming_the_spec(tmp_path, capsys):
    """config.json before the record: the command's argv under "args", no "spec"."""
    (tmp_path / "config.json").write_text(json.dumps({"env": "racetrack", "args": {"argv": TINY}}))
    last = _refused(["--resume", str(tmp_path)], capsys)
    assert f"--resume {tmp_path}: its sweep record (config.json) does not parse: spec is missing" in last, last
    assert sorted(os.listdir(tmp_path)) == ["config.json"]


# --- records written before an arbitrator's settings moved into its plug-in (issue 37) ------------------------

RESULTS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "docs", "results")


def _recorded_configs(record: dict) -> list[dict]:
    """Every TrainConfig a run folder's config.json records: its agents' (older folders: "config") and the
    pre-trained modules'."""
    agents = record.get("agents") if isinstance(record.get("agents"), dict) else record.get("config") or {}
    pretrain = [p["config"] for p in (record.get("pretrain") or {}).values() if isinstance(p, dict)]
    return [c for c in [*agents.values(), *pretrain] if isinstance(c, dict)]


def _plain(x):
    """A config value as config.json records it: tuples as lists, an arbitrator's settings (a dataclass) as a dict."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: _plain(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    return [_plain(v) for v in x] if isinstance(x, (tuple, list)) else x


def test_every_committed_run_folders_record_still_loads_as_resume_reads_it():
    """docs/results/*/config.json, written with the built-ins' settings as flat TrainConfig fields: each "spec"
    parses as `--resume DIR` parses it, and each recorded config loads with every value where its name says."""
    folders = sorted(glob.glob(os.path.join(RESULTS, "*", "config.json")))
    assert len(folders) > 20
    specs = configs = 0
    for path in folders:
        with open(path) as f:
            record = json.load(f)
        if "spec" in record:  # the older ones have none: --resume refuses them by name, as it always did
            spec = from_record(record["spec"], out=os.path.dirname(path), resumed=True)
            assert not set(dict(spec.set)) & set(FLAT_NAMES), path  # each setting by the name it now has
            specs += 1
        for recorded in _recorded_configs(record):
            config = make_config(**recorded)
            for name, value in recorded.items():  # the flat names read through `FLAT_NAMES`
                got = _plain(getattr(config, name))
                if isinstance(value, dict):  # `arbitrators`: the record's; this process may have registered more
                    got = {k: v for k, v in got.items() if k in value}
                assert got == value, f"{path}: {name}"
            configs += 1
    assert specs > 10 and configs > 50


def test_a_records_flat_setting_and_todays_command_line_are_one_sweep():
    """A folder that recorded --set sac_target_entropy=X: its spec, migrated, is the spec its own command line
    parses to today (so the same command into that folder resumes it) and names the setting sac.target_entropy."""
    with open(os.path.join(RESULTS, "sac-entropy-Klog2-500x3", "config.json")) as f:
        record = json.load(f)
    assert record["spec"]["set"] == {"sac_target_entropy": -3.386294361119891}  # as it was written
    there = from_record(record["spec"])
    assert there.set == (("sac.target_entropy", -3.386294361119891),)
    here = sweep.parse_args(shlex.split(record["command"])[3:])  # after "python -m experiments.sweep"
    assert differences(there, here) == []


def _as_before_issue_37(record: dict) -> dict:
    """`record` (config.json) as the sweep wrote it while the built-ins' settings were TrainConfig's own fields:
    each config's `arbitrators` flat, under the old names. Only the built-ins had fields then: an arbitrator
    registered since (e.g. a test file's, registered in this process) had none to record."""
    flat_name = {dotted: flat for flat, dotted in FLAT_NAMES.items()}
    for config in _recorded_configs(record):
        for name, own in config.pop("arbitrators").items():
            config.update(
                {flat_name[f"{name}.{field}"]: value for field, value in own.items() if f"{name}.{field}" in flat_name}
            )
    return record


def test_a_folder_recorded_before_issue_37_resumes(tiny, tmp_path, capsys):
    """The tiny GM-Q folder with its config.json put back in the old form (and --set gmq_weights=ones, the default,
    recorded by its flat name) resumes from its checkpoints; the record it writes again has today's names."""
    folder = str(tmp_path / "old")
    shutil.copytree(tiny, folder)
    with open(os.path.join(folder, "config.json")) as f:
        record = _as_before_issue_37(json.load(f))
    record["spec"]["set"]["gmq_weights"] = "ones"
    assert "arbitrators" not in record["agents"]["gmq"] and record["agents"]["gmq"]["gmq_weights"] == "ones"
    with open(os.path.join(folder, "config.json"), "w") as f:
        json.dump(record, f)
    with open(os.path.join(folder, "metrics.csv")) as f:
        metrics = f.read()
    assert sweep.main(["--resume", folder, "--quiet"]) == 0
    assert "resuming at epoch 2/2" in capsys.readouterr().err
    with open(os.path.join(folder, "metrics.csv")) as f:
        assert f.read() == metrics
    with open(os.path.join(folder, "config.json")) as f:
        again = json.load(f)
    assert again["spec"]["set"] == {"equal.weights": "ones", "learning_starts": 32}
    assert again["agents"]["gmq"]["arbitrators"]["equal"] == {"weights": "ones"}

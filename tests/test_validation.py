"""Bad input never reaches JAX: every config field and environment parameter is checked by type and range,
refused in one line naming the field, before anything compiles; a checkpoint `--resume` cannot use is refused
with exit code 2 and leaves the run folder as it was.

No training runs here: the CLI cases stop at their flag checks, the checkpoints are written with orbax directly.
"""

from __future__ import annotations

import dataclasses
import json
import os

import jax
import jax.stages
import numpy as np
import pytest

import envs
import gracias_jax as gj
from envs import bunny_world, qbert, racetrack
from experiments import presets as P, qbert as qbert_experiment, sweep
from gracias_jax import arbitrators, checkpoint, fields
from gracias_jax.config import LOW_LR_PRESET, TrainConfig, parse_overrides

NAN, INF = float("nan"), float("inf")


@pytest.fixture
def no_compile(monkeypatch):
    """Fail the test if anything is jitted or compiled while it runs."""

    def compiled(*args, **kwargs):
        raise AssertionError("compiled before the bad value was refused")

    monkeypatch.setattr(jax, "jit", compiled)
    monkeypatch.setattr(jax.stages.Lowered, "compile", compiled)


@pytest.fixture
def no_jax(monkeypatch):
    """Fail the test if JAX compiles anything at all, even one eager op (make_config is pure Python)."""

    def compiled(*args, **kwargs):
        raise AssertionError("JAX compiled something")

    monkeypatch.setattr(jax._src.compiler, "backend_compile_and_load", compiled)


def _refused(call, field: str, value_text: str | None = None) -> str:
    with pytest.raises(ValueError) as info:
        call()
    message = str(info.value)
    assert field in message and "\n" not in message, message
    if value_text is not None:
        assert value_text in message, message
    return message


# --- TrainConfig: one bad value of every field kind -------------------------------------------------------------

BAD_CONFIG = [
    # float: NaN, Inf, out of range, a bool, a string
    ("module_lr", NAN, "got nan"),
    ("module_lr", INF, "got inf"),
    ("module_lr", -1e-3, "positive"),
    ("module_lr", True, "(bool)"),
    ("module_lr", "1e-3", "'1e-3'"),
    ("arbitrator_lr", 0.0, "positive"),
    ("module_gamma", 1.0, "[0, 1)"),
    ("tau", -0.1, "[0, 1]"),
    ("weight_noise", 2.0, "[0, 1]"),
    ("epsilon_end", NAN, "nan"),
    ("actor_preactivation_l2", -1.0, ">= 0"),
    ("module_lr_exponent", INF, "inf"),
    # int: a float (even a whole one), a bool, a string, below its minimum
    ("num_epochs", 2.5, "got 2.5"),
    ("num_epochs", 3.0, "got 3.0"),
    ("buffer_size", True, "(bool)"),
    ("batch_size", "32", "'32'"),
    ("train_steps_per_epoch", 0, ">= 1"),
    ("learning_starts", -1, ">= 0"),
    ("solo_module", -1, ">= 0"),
    ("target_update_period", NAN, "nan"),
    # bool: a string, an int
    ("normalize_weights", "maybe", "'maybe'"),
    ("normalize_weights", 1, "True or False"),
    # str with choices
    ("agent", "sarsa", "'sarsa'"),
    ("lr_schedule", "cosine", "'cosine'"),
    # tuple of ints: a bare int, a zero, a float, a bool
    ("module_hidden", 64, "got 64"),
    ("module_hidden", (64, 0), "module_hidden[1]"),
    ("arbitrator_hidden", (64.5,), "arbitrator_hidden[0]"),
    ("module_hidden", (True,), "module_hidden[0]"),
    # tuple of bools: ints, a bare bool
    ("frozen_modules", (1, 0), "frozen_modules[0]"),
    ("frozen_modules", True, "got True"),
    # optional float
    ("actor_lr", 0.0, "or None"),
    ("actor_lr", "none", "'none'"),
    # an arbitrator's own settings, by '<arbitrator>.<field>' or by the flat name of before
    ("td3.policy_delay", 0, ">= 1"),
    ("td3_policy_delay", 1.5, "got 1.5"),
    ("sac.initial_alpha", 0.0, "positive"),
    ("sac.target_entropy", INF, "or None"),
    ("equal.weights", "twice", "'twice'"),
    ("gmq_weights", 1, "got 1"),
]


@pytest.mark.parametrize("field, value, shown", BAD_CONFIG, ids=[f"{f}={v!r}" for f, v, _ in BAD_CONFIG])
def test_every_config_field_kind_refuses_bad_values_before_jax_runs(field, value, shown, no_jax):
    message = _refused(lambda: gj.make_config(**{field: value}), field, shown)
    assert message.startswith("Invalid config: ")


def test_config_refusals_quote_the_papers_value():
    assert "(paper: 0.01)" in _refused(lambda: gj.make_config(module_lr=INF), "module_lr")
    assert "(paper: 50000)" in _refused(lambda: gj.make_config(buffer_size=0), "buffer_size")


@pytest.mark.parametrize(
    "bad, message",
    [
        (dict(batch_size=128, buffer_size=64), "batch_size 128 is larger than buffer_size 64"),
        (dict(lr_schedule="two_timescale", module_lr_exponent=0.4), "Assumption 1"),
        (dict(agent="ddqn", frozen_modules=(True,)), "single learner"),
    ],
)
def test_config_relations_are_checked_after_the_fields(bad, message, no_jax):
    with pytest.raises(ValueError, match=message):
        gj.make_config(**bad)


def test_accepted_values_are_normalised():
    config = gj.make_config(module_lr=1, module_hidden=[8, 8], frozen_modules=[True, False], buffer_size=np.int64(64))
    assert config.module_lr == 1.0 and isinstance(config.module_lr, float)
    assert config.module_hidden == (8, 8) and config.frozen_modules == (True, False)
    assert config.buffer_size == 64 and type(config.buffer_size) is int


def test_every_field_of_every_checked_dataclass_declares_its_check():
    own = tuple(arbitrators.with_fields().values())  # every arbitrator's settings (`arbitrators.register` checks them)
    for cls in (TrainConfig, *own, bunny_world.EnvParams, racetrack.EnvParams, qbert.EnvParams):
        undeclared = [
            f.name
            for f in dataclasses.fields(cls)
            if "check" not in f.metadata and not (cls is TrainConfig and f.name == "arbitrators")
        ]  # the settings above
        assert not undeclared, f"{cls.__module__}.{cls.__name__}: declare {undeclared} with fields.bounded"
        for name, c in fields.checks(cls).items():  # the defaults pass their own checks
            fields.check_value(name, c, getattr(cls(), name))


# --- command-line text, converted by the field's type -----------------------------------------------------------


@pytest.mark.parametrize(
    "field, text, want",
    [
        ("module_lr", "5e-4", 5e-4),
        ("buffer_size", "3e4", 30_000),
        ("buffer_size", "64", 64),
        ("normalize_weights", "True", True),
        ("normalize_weights", "false", False),
        ("agent", "gmq", "gmq"),
        ("module_hidden", "(32, 32)", (32, 32)),
        ("module_hidden", "16,", (16,)),
        ("actor_lr", "None", None),
        ("actor_lr", "1e-4", 1e-4),
        ("td3.policy_delay", "3", 3),
        ("td3_policy_delay", "3e0", 3),
        ("sac.target_entropy", "None", None),
        ("equal.weights", "preference", "preference"),
    ],
)
def test_override_text_is_converted_by_the_fields_type(field, text, want):
    assert parse_overrides({field: text}) == {field: want}


@pytest.mark.parametrize(
    "field, text, message",
    [
        ("module_lr", "abc", "module_lr=abc: not a float"),
        ("buffer_size", "2.5", "buffer_size=2.5: not an integer"),
        ("buffer_size", "True", "not an integer"),
        ("normalize_weights", "maybe", "normalize_weights=maybe: not a bool"),
        ("module_hidden", "(32,", "module_hidden=(32,: not a Python literal"),
        ("td3.policy_delay", "two", "td3.policy_delay=two: not an integer"),
    ],
)
def test_override_text_that_is_not_of_the_fields_type_is_refused_by_name(field, text, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        parse_overrides({field: text})


def test_an_arbitrators_setting_has_one_name_however_it_is_spelt(no_jax):
    """The flat names of before (`gracias_jax.config.FLAT_NAMES`) and `<arbitrator>.<field>` set the same
    setting; both at once is refused, and a config reads the flat name too."""
    c = gj.make_config(td3_policy_delay=3, **{"sac.target_entropy": -1.5})
    assert c.fields_of("td3").policy_delay == c.td3_policy_delay == 3 and c.sac_target_entropy == -1.5
    assert c == gj.make_config(**{"td3.policy_delay": 3}, sac_target_entropy=-1.5) and c.replace() == c
    assert c.replace(td3_policy_delay=4).fields_of("td3").policy_delay == 4
    with pytest.raises(ValueError, match="td3_policy_delay and td3.policy_delay both set td3.policy_delay"):
        gj.make_config(td3_policy_delay=3, **{"td3.policy_delay": 3})
    with pytest.raises(TypeError, match="read-only"):
        c.arbitrators["td3"] = None  # type: ignore[index]


# --- environment parameters -------------------------------------------------------------------------------------

BAD_ENV = [
    ("bunny_world", dict(num_food=0), "num_food", "got 0"),
    ("bunny_world", dict(num_food=2.5), "num_food", "got 2.5"),
    ("bunny_world", dict(capture_radius=-1.0), "capture_radius", "(paper: 0.1)"),
    ("bunny_world", dict(action_success_prob=2.0), "action_success_prob", "[0, 1]"),
    ("bunny_world", dict(world_size="big"), "world_size", "'big'"),
    ("bunny_world", dict(food_reward=NAN), "food_reward", "nan"),
    ("bunny_world", dict(eat_radius=0.0), "eat_radius", "positive"),
    ("bunny_world", dict(step_size=INF), "step_size", "inf"),
    ("bunny_world", dict(max_steps_in_episode=True), "max_steps_in_episode", "(bool)"),
    ("bunny_world", dict(walls=[[1.0, 2.0, INF, 3.0]]), "walls", "inf"),
    ("racetrack", dict(max_steps_in_episode=0), "max_steps_in_episode", ">= 1"),
    ("racetrack", dict(noise_p_chosen=-0.1), "noise_p_chosen", "(paper: 0.9)"),
    ("racetrack", dict(size=INF), "size", "inf"),
    ("racetrack", dict(lap_fraction=0.0), "lap_fraction", "(0, 1]"),
    ("racetrack", dict(collision_penalty=NAN), "collision_penalty", "nan"),
    # relations
    ("bunny_world", dict(action_success_prob=0.7), "action_success_prob", "must sum to 1"),
    ("bunny_world", dict(walls=[[10.0, 10.0, 60.0, 11.0]]), "walls[0]", "(world_size=50)"),
    ("bunny_world", dict(walls=[[10.0, 10.0, 5.0, 11.0]]), "walls[0]", "(10, 10, 5, 11)"),
    ("bunny_world", dict(spawn_clearance=25.0), "spawn_clearance", "world_size / 2"),
    ("bunny_world", dict(walls=[[0.0, 0.0, 50.0, 49.0]]), "num_food", "does not fit"),
    ("bunny_world", dict(min_start_distance=80.0), "min_start_distance", "diagonal"),
    ("racetrack", dict(noise_p_none=0.5), "noise_p_*", "must sum to 1"),
    ("racetrack", dict(track_width=25.0), "track_width", "size / 2"),
    ("racetrack", dict(start_line_x=60.0), "start_line_x", "below size=50"),
]


@pytest.mark.parametrize(
    "name, overrides, field, shown",
    BAD_ENV,
    ids=[f"{n}-{next(iter(o))}={next(iter(o.values()))!r}" for n, o, _, _ in BAD_ENV],
)
def test_every_bad_env_parameter_is_refused_before_compiling(name, overrides, field, shown, no_compile):
    message = _refused(lambda: envs.make(name, **overrides), field, shown)
    assert message.startswith(f"{name}: ")


def test_a_padding_wall_empty_in_both_axes_is_accepted():
    _, params = envs.make("bunny_world", walls=[[10.0, 10.0, 20.0, 11.0], [1.0, 1.0, 0.0, 0.0]])
    assert params.walls.shape == (2, 4)


def test_qbert_params_and_constructor_arguments_are_checked_without_building_games(no_compile):
    _refused(lambda: envs.check("qbert", qbert.EnvParams(death_penalty=INF)), "death_penalty", "inf")
    for bad in (
        dict(num_envs=0),
        dict(num_envs=2.5),
        dict(sticky_actions=True),
        dict(sticky_actions=1.5),
        dict(noop_max=-1),
        dict(max_episode_frames=0),
    ):
        _refused(lambda bad=bad: qbert.Qbert(**bad), next(iter(bad)))


def test_reward_settings_are_checked_row_by_row(monkeypatch, no_compile):
    _refused(lambda: envs.reward_settings("bunny_world", death_penalty=NAN), "death_penalty", "nan")
    rows = list(racetrack.REWARD_SETTINGS)
    rows[3] = dict(rows[3], collision_module_time_reward=INF)
    monkeypatch.setattr(racetrack, "REWARD_SETTINGS", tuple(rows))
    _refused(lambda: envs.reward_settings("racetrack"), "collision_module_time_reward", "inf")
    _refused(lambda: envs.reward_settings("racetrack", 4), "collision_module_time_reward", "inf")
    envs.reward_settings("racetrack", 3)  # the other rows are fine


def test_env_override_text_is_converted_by_the_params_fields_type():
    assert envs.parse_overrides(
        "bunny_world", {"num_food": "3", "capture_radius": "0.5", "walls": "[[1, 1, 2, 2]]"}
    ) == {"num_food": 3, "capture_radius": 0.5, "walls": [[1, 1, 2, 2]]}
    assert envs.parse_overrides("qbert", {"num_envs": "2"}) == {"num_envs": 2}  # a constructor argument
    with pytest.raises(ValueError, match="num_food=2.5: not an integer"):
        envs.parse_overrides("bunny_world", {"num_food": "2.5"})


# --- the good defaults ------------------------------------------------------------------------------------------


def test_every_domains_and_presets_defaults_are_accepted():
    for name in ("bunny_world", "racetrack"):
        envs.make(name)
        envs.reward_settings(name)  # all five settings
    for row in qbert.REWARD_SETTINGS:
        envs.check("qbert", qbert.EnvParams(**row))
    gj.make_config()
    gj.make_config(**LOW_LR_PRESET)
    gj.make_config(**qbert.QBERT_CONFIG)
    for env in ("racetrack", "bunny_world", "deep_sea_treasure"):
        for preset in P.PRESETS:
            if (P.PRESETS[preset].settings in ("front", "conditioned")) != (env == "deep_sea_treasure"):
                continue  # the front and conditioned presets need an MO domain (tests/test_front.py: others refused)
            args = sweep.parse_args(["--preset", preset, "--env", env, "--out", "/nonexistent/x"])
            for agent in args.agents:
                gj.make_config(
                    **P.agent_config(agent, args.overrides),
                    num_epochs=args.num_epochs,
                    train_steps_per_epoch=args.steps_per_epoch,
                    test_episodes=args.test_episodes,
                )


# --- the command line: exit 2, one line, no traceback, nothing compiled -----------------------------------------

FLAGS = ["--episodes", "10", "--seeds", "1", "--settings", "1", "--agents", "ddqn", "--quiet", "--cache-dir", ""]

CLI_CASES = [
    (["--set", "module_lr=abc"], "--set: module_lr=abc: not a float"),
    (["--set", "module_hidden=64"], "module_hidden must be a tuple of integers >= 1, got 64"),
    (["--set", "normalize_weights=maybe"], "normalize_weights=maybe: not a bool"),
    (["--set", "module_lr=inf"], "module_lr must be positive and finite, got inf (paper: 0.01)"),
    (["--set", "buffer_size=True"], "buffer_size=True: not an integer"),
    (["--set", "buffer_size=2.5"], "buffer_size=2.5: not an integer"),
    (["--set", "td3.policy_delay=0"], "td3.policy_delay must be an integer >= 1, got 0"),
    (["--set", "td3_noise_clip=wide"], "td3_noise_clip=wide: not a float"),
    (["--set", "td3.delay=2"], "Unknown config key(s) ['td3.delay']"),
    (["--env", "bunny_world", "--env-set", "num_food=0"], "--env-set: bunny_world: num_food must be an integer >= 1"),
    (["--env", "bunny_world", "--env-set", "capture_radius=-1"], "capture_radius must be a finite number >= 0"),
    (["--env", "bunny_world", "--env-set", "world_size=big"], "world_size=big: not a float"),
    (["--env", "bunny_world", "--env-set", "food_reward=nan"], "food_reward must be a finite number, got nan"),
    (["--env", "bunny_world", "--env-set", "num_food=2.5"], "num_food=2.5: not an integer"),
    (["--env", "racetrack", "--env-set", "max_steps_in_episode=0"], "max_steps_in_episode must be an integer >= 1"),
    (["--env", "racetrack", "--env-set", "noise_p_chosen=0.5"], "must sum to 1"),
]


@pytest.mark.parametrize("flags, message", CLI_CASES, ids=[" ".join(f) for f, _ in CLI_CASES])
def test_the_sweep_refuses_bad_values_in_one_line_with_exit_2(flags, message, capsys, monkeypatch):
    monkeypatch.setattr(jax.stages.Lowered, "compile", lambda *a, **k: pytest.fail("compiled despite a bad value"))
    with pytest.raises(SystemExit) as exit_info:
        sweep.main(FLAGS + flags + ["--out", "/nonexistent/x"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2
    assert "Traceback" not in err
    assert message in err.strip().splitlines()[-1], err
    assert not os.path.exists("/nonexistent/x")


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--set", "module_lr=abc"], "--set: module_lr=abc: not a float"),
        (["--set", "batch_size=0"], "batch_size must be an integer >= 1"),
        (["--sticky-actions", "nan"], "--sticky-actions must be a finite number in [0, 1], got nan"),
        (["--global-reward-scale", "-1"], "--global-reward-scale must be positive and finite"),
    ],
)
def test_the_qbert_command_refuses_bad_values_with_exit_2(flags, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        qbert_experiment.main(["--steps", "1000", "--epoch-steps", "1000", *flags, "--out", "/nonexistent/x"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and "Traceback" not in err
    assert message in err.strip().splitlines()[-1], err


# --- checkpoints that --resume cannot use -----------------------------------------------------------------------

STATE = {"w": np.arange(40_000, dtype=np.float32), "step": np.array([3], np.int32)}


def _saved(tmp_path, state=STATE) -> str:
    directory = str(tmp_path / "checkpoints" / "gracias")
    checkpoint.save_state(directory, 2, state, {"epoch": 2})
    return directory


def _files(directory: str) -> list[str]:
    """Every file of a checkpoint, largest first."""
    paths = [os.path.join(r, f) for r, _, names in os.walk(directory) for f in names]
    return sorted(paths, key=os.path.getsize, reverse=True)


def _truncate(path: str) -> None:
    with open(path, "r+b") as f:
        f.truncate(os.path.getsize(path) // 2)


def _overwrite_in_place(path: str) -> None:
    with open(path, "r+b") as f:
        f.seek(os.path.getsize(path) // 2)
        f.write(bytes(range(100)))


def _replace_by_random_bytes(path: str) -> None:
    with open(path, "wb") as f:
        f.write(np.random.default_rng(0).bytes(100))


def test_an_intact_checkpoint_restores_exactly(tmp_path):
    step, state, meta = checkpoint.restore_latest_state(_saved(tmp_path), STATE, name="run gracias")
    assert step == 2 and meta == {"epoch": 2}
    for k in STATE:
        np.testing.assert_array_equal(state[k], STATE[k])


@pytest.mark.parametrize(
    "damage, what",
    [
        (_truncate, "is unreadable or corrupt"),
        (_replace_by_random_bytes, "is unreadable or corrupt"),
        (_overwrite_in_place, "is corrupt (its data no longer matches the checksums"),  # orbax alone reads it fine
    ],
)
def test_a_damaged_checkpoint_is_refused_in_one_line_naming_the_run(tmp_path, damage, what, capfd):
    directory = _saved(tmp_path)
    damage(_files(directory)[0])  # the largest file: the array data
    capfd.readouterr()
    with pytest.raises(checkpoint.CheckpointError) as info:
        checkpoint.restore_latest_state(directory, STATE, name="run gracias")
    message = str(info.value)
    assert message.startswith(f"run gracias: the checkpoint {directory} (step 2) {what}"), message
    assert (
        message.endswith(f"delete {directory} to restart run gracias from its first epoch (nothing else is touched)")
        and "\n" not in message
        and len(message) < 600
    )
    out = capfd.readouterr()
    assert "Traceback" not in out.err and "ERROR" not in out.err, out.err


def test_a_checkpoint_of_another_grid_shape_is_refused_as_foreign(tmp_path):
    directory = _saved(tmp_path)
    other = {"w": np.zeros(30_000, np.float32), "step": np.zeros(1, np.int32)}  # fewer runs, say
    with pytest.raises(
        checkpoint.CheckpointError,
        match=r"was written by another configuration \(\['w'\] is "
        r"float32\[40000\] there, float32\[30000\] here\)",
    ):
        checkpoint.restore_latest_state(directory, other, name="run gracias")


def _resumable_folder(tmp_path) -> str:
    """A sweep folder as a killed sweep leaves it: its record and results so far (as text here)."""
    out = tmp_path / "sweep"
    out.mkdir()
    argv = [
        *FLAGS,
        "--set",
        "module_hidden=(8,)",
        "--set",
        "learning_starts=8",
        "--steps-per-epoch",
        "16",
        "--test-episodes",
        "1",
        "--map-episodes",
        "0",
        "--out",
        str(out),
    ]
    spec = sweep.parse_args(argv)  # the record the sweep writes (experiments.sweep.spec)
    (out / "config.json").write_text(json.dumps({"env": "racetrack", "spec": spec.record()}))
    for name in ("metrics.csv", "summary.md"):
        (out / name).write_text(f"{name} of the agents that finished\n")
    return str(out)


@pytest.mark.parametrize(
    "damage, what", [("truncate", "is unreadable or corrupt"), ("foreign", "was written by another configuration")]
)
def test_resume_refuses_a_bad_checkpoint_with_exit_2_and_touches_nothing(tmp_path, damage, what, capsys, monkeypatch):
    out = _resumable_folder(tmp_path)
    directory = os.path.join(out, "checkpoints", "ddqn")
    checkpoint.save_state(directory, 1, STATE, {"epoch": 1})  # not the layout of this sweep's grid
    if damage == "truncate":
        _truncate(os.path.join(directory, "1", "meta", "metadata"))
    before = {name: open(os.path.join(out, name)).read() for name in ("config.json", "metrics.csv", "summary.md")}
    monkeypatch.setattr(jax.stages.Lowered, "compile", lambda *a, **k: pytest.fail("compiled before the refusal"))
    with pytest.raises(SystemExit) as exit_info:
        sweep.main(["--resume", out])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert f"error: --resume {out}: run ddqn: the checkpoint {directory} (step 1) {what}" in last, err
    assert f"delete {directory} to restart run ddqn" in last
    assert {name: open(os.path.join(out, name)).read() for name in before} == before
    assert sorted(os.listdir(out)) == ["checkpoints", "config.json", "figures", "metrics.csv", "summary.md"]

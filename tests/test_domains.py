"""The open registry (envs.register, --env package.module, mo:<id>), domains' own protocols, plain-struct
params, and envs.check_env on the built-in domains, the worked example and small broken envs."""

from __future__ import annotations

import sys
import types

import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

import envs
from envs import registry
from envs.protocol import EPISODES_PER_EPOCH, Protocol
from examples import treasure_grid
from examples.treasure_grid import TreasureGrid
from experiments import presets as P, sweep

EXAMPLE = "examples.treasure_grid"


@pytest.fixture
def fresh_registry(monkeypatch):
    """Registrations and looked-up domains made by a test stay in it."""
    monkeypatch.setattr(registry, "_registered", dict(registry._registered))
    monkeypatch.setattr(registry, "_cache", {})


# --- the registry ----------------------------------------------------------------------------------------------


def test_a_module_path_and_a_registered_name_resolve_to_the_same_domain(fresh_registry):
    assert envs.domain(EXAMPLE) is treasure_grid
    envs.register("treasure", EXAMPLE)
    assert "treasure" in envs.names() and envs.domain("treasure") is treasure_grid
    env, params = envs.make("treasure", trap_penalty=-2.0)
    assert isinstance(env, TreasureGrid) and params.trap_penalty == -2.0
    envs.register("treasure", EXAMPLE)  # the same again is fine
    with pytest.raises(ValueError, match="'treasure' is already registered as 'examples.treasure_grid'"):
        envs.register("treasure", "envs.racetrack")
    with pytest.raises(ValueError, match="not starting with 'mo:'"):
        envs.register("mo:x", EXAMPLE)


@pytest.mark.parametrize(
    "name, message",
    [
        ("mars", "Unknown environment 'mars'; registered: bunny_world, racetrack, qbert"),
        ("examples.no_such_domain", "no module 'examples.no_such_domain' can be imported"),
        ("envs.protocol", "a domain must export ENV_CLASS"),
        ("mo:deep-sea-treasure-v0", "MO-Gymnasium domains \\(mo:<gym id>\\) need the module envs.mo_gymnasium"),
    ],
)
def test_a_name_that_is_no_domain_is_refused_in_one_line(name, message, fresh_registry, monkeypatch):
    if name.startswith("mo:"):
        monkeypatch.setitem(sys.modules, "envs.mo_gymnasium", None)  # as if the module were missing
    with pytest.raises(ValueError, match=message) as e:
        envs.domain(name)
    assert "\n" not in str(e.value)


def test_mo_names_resolve_through_envs_mo_gymnasium(fresh_registry, monkeypatch):
    asked = []
    fake = types.SimpleNamespace(ENV_CLASS=TreasureGrid, REWARD_SETTINGS=({},))
    module = types.SimpleNamespace(domain=lambda env_id: asked.append(env_id) or fake)
    monkeypatch.setitem(sys.modules, "envs.mo_gymnasium", module)
    assert envs.domain("mo:four-room-v0") is fake and asked == ["four-room-v0"]
    assert envs.protocol("mo:four-room-v0") == Protocol()  # no PROTOCOL: every default


def test_the_domains_protocols_are_what_the_presets_read():
    assert EPISODES_PER_EPOCH == P.EPISODES_PER_EPOCH
    race, bunny = envs.protocol("racetrack"), envs.protocol("bunny_world")
    assert (race.episodes, race.quick_episodes, race.steps_per_epoch, race.incomparable, race.pretrain_module) == (
        2000,
        400,
        1000,
        5,
        1,
    )
    assert (bunny.episodes, bunny.quick_episodes, bunny.steps_per_epoch, bunny.incomparable, bunny.config) == (
        4000,
        100,
        3000,
        2,
        {"module_lr": 3e-4},
    )
    assert Protocol().quick_episodes == 100 and Protocol().steps_per_epoch == 1000  # a new domain's defaults
    assert Protocol().incomparable_setting(3) == 3  # the last setting
    with pytest.raises(ValueError, match="Protocol.episodes must be a multiple of 10"):
        Protocol(episodes=25)
    with pytest.raises(ValueError, match="PROTOCOL.incomparable is setting 4, but the domain has reward settings 1..3"):
        Protocol(incomparable=4).checked("x", 3)


def test_presets_and_settings_follow_the_domains_own_count():
    args = sweep.parse_args(["--env", EXAMPLE, "--preset", "sensitivity", "--out", "/nonexistent/x"])
    assert args.settings == (1, 2, 3) and args.episodes == 500 and args.steps_per_epoch == 200  # its PROTOCOL
    args = sweep.parse_args(["--env", EXAMPLE, "--preset", "pretrained-one", "--out", "/nonexistent/x"])
    assert args.settings == (2,)  # PROTOCOL.incomparable
    assert sweep.parse_args(["--env", EXAMPLE, "--settings", "all", "--out", "/x"]).settings == (1, 2, 3)
    assert sweep.parse_args(["--env", "bunny_world", "--preset", "comparable", "--out", "/x"]).settings == (1,)


def test_plain_struct_params_are_checked_by_their_defaults_types():
    assert envs.parse_overrides(EXAMPLE, {"trap_penalty": "-2", "max_steps_in_episode": "30"}) == {
        "trap_penalty": -2.0,
        "max_steps_in_episode": 30,
    }
    for overrides, message in (
        (dict(trap_penalty=float("nan")), "trap_penalty must be a finite number, got nan"),
        (dict(max_steps_in_episode=2.5), "max_steps_in_episode must be an integer, got 2.5"),
        (dict(step_cost=True), "step_cost must be a finite number, got True"),
    ):
        with pytest.raises(ValueError, match=message):
            envs.make(EXAMPLE, **overrides)
    with pytest.raises(ValueError, match="trap_penalty=x: not a float"):
        envs.parse_overrides(EXAMPLE, {"trap_penalty": "x"})
    settings = envs.reward_settings(EXAMPLE)
    np.testing.assert_array_equal(settings.trap_module_penalty, [-5.0, -0.5, -5.0])


def test_an_undeclared_field_is_checked_by_its_annotation_then_its_default():
    from flax import struct
    from gymnax.environments import environment

    from envs import param_checks

    @struct.dataclass
    class Params(environment.EnvParams):
        scale: float = 5  # annotated float: 2.5 is fine although the default is an int
        walls: tuple = (1, 2)  # a tuple of ints, by its default
        label: str = "x"  # nothing to infer a check from: unchecked

    checks = param_checks.checks(Params)
    assert set(checks) == {"max_steps_in_episode", "scale", "walls"}
    assert param_checks.checked_values(Params, {"scale": 2}) == {"scale": 2.0}
    with pytest.raises(ValueError, match="walls must be a tuple of integers, got 3"):
        param_checks.checked_values(Params, {"walls": 3})


def test_a_domain_without_draw_or_agent_position_gets_a_note_not_a_failure():
    from experiments.agent_views import AgentViews

    class Blind(TreasureGrid):
        agent_position = envs.ModularEnvironment.agent_position  # the base's: not implemented

    spec = types.SimpleNamespace(env=EXAMPLE, map_episodes=10, gif_frames=100)  # the SweepSpec fields it reads
    views = AgentViews(types.SimpleNamespace(spec=spec, env=Blind()))
    assert views.notes == [
        "No arbitrator weight maps: examples.treasure_grid's environment has no agent_position(state) "
        "(envs.core.ModularEnvironment), so positions are unknown.",
        "No rollout GIFs: examples.treasure_grid exports no draw(ax, state, params) (envs/registry.py).",
    ]
    views.weight_map("gracias", None, None, set())  # returns before touching the agent or the results
    views.rollout_gif("gracias", None, None, set())
    assert views.figures == [] and views.rollouts == []


# --- check_env -------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["racetrack", "bunny_world"])
def test_the_built_in_domains_keep_every_rule(name):
    # Their own test files compare jit with eager and vmap with single envs over many steps
    # (test_jit_matches_disable_jit, test_vmap*): the costly two are not repeated here.
    env, params = envs.make(name)
    envs.check_env(env, params, skip=("jit equals eager", "vmap over keys"))


def test_the_example_keeps_every_rule_on_every_setting():
    env, _ = envs.make(EXAMPLE)
    for row in range(1, len(treasure_grid.REWARD_SETTINGS) + 1):
        envs.check_env(env, envs.reward_settings(EXAMPLE, row))
    with pytest.raises(ValueError, match="cannot skip \\['params'\\]"):
        envs.check_env(env, skip=("params",))


def test_qbert_keeps_the_rules_a_batch_of_host_games_can():
    from tests.optional import require

    require("ale_py", "pip install -e '.[atari]'")
    env, params = envs.make("qbert", num_envs=2)
    envs.check_env(env, params)


class OneRewardTooFew(TreasureGrid):
    def step_env(self, key, state, action, params):
        obs, state, reward, done, info = super().step_env(key, state, action, params)
        return obs, state, reward, done, {"module_rewards": info["module_rewards"][:1]}


class ModulesMissing(TreasureGrid):
    def get_obs(self, state, params=None, key=None):
        return super().get_obs(state, params, key).replace(modules=())


class AcceptsAnyAction(TreasureGrid):
    def check_inputs(self, action, params):
        pass


class HostRandom(TreasureGrid):
    def step_env(self, key, state, action, params):
        obs, state, reward, done, info = super().step_env(key, state, action, params)
        return obs, state, reward + np.float32(np.random.default_rng().random()), done, info  # not from the key


class PythonIf(TreasureGrid):
    def step_env(self, key, state, action, params):
        obs, state, reward, done, info = super().step_env(key, state, action, params)
        # the commonest first-domain mistake: a Python branch on a traced value
        if reward > 0:
            reward = 2.0 * reward
        return obs, state, reward, done, info


class NumpyOfTraced(TreasureGrid):
    def step_env(self, key, state, action, params):
        obs, state, reward, done, info = super().step_env(key, state, action, params)
        return obs, state, jnp.float32(np.asarray(reward)), done, info


class ListIndexedByAction(TreasureGrid):
    def step_env(self, key, state, action, params):
        obs, state, reward, done, info = super().step_env(key, state, action, params)
        return obs, state, reward * [1.0, 1.0, 2.0, 2.0][action], done, info


@struct.dataclass
class LabelledState(treasure_grid.EnvState):
    label: str = "start"


class StringInState(TreasureGrid):
    def reset_env(self, key, params):
        obs, state = super().reset_env(key, params)
        return obs, LabelledState(time=state.time, position=state.position)


def test_a_python_if_on_a_traced_value_is_named_with_its_line_and_the_fix():
    with pytest.raises(envs.EnvCheckError) as e:
        envs.check_env(PythonIf())
    message = str(e.value)
    assert "breaks the rule 'no Python `if` on a traced value'" in message and "\n" not in message
    assert "tests/test_domains.py:" in message and "(`if reward > 0:`)" in message  # the env's own line, not JAX's
    assert "TracerBoolConversionError" in message and "jnp.where" in message and "jax.lax.cond" in message


class NeverTruncated(TreasureGrid):
    def is_truncated(self, state, params):
        return jnp.zeros((), bool)


class TruncatedEarly(TreasureGrid):
    def is_truncated(self, state, params):
        return state.time >= 3  # a natural end reported as truncated


@pytest.mark.parametrize(
    "env, rule, fix",
    [
        (OneRewardTooFew(), "module_rewards", "expected shape (2,) float"),
        (ModulesMissing(), "observation", "Observation.modules has 0 entries for 2 modules"),
        (AcceptsAnyAction(), "action range", "step accepted the action 4 (valid: 0..3)"),
        (HostRandom(), "jit equals eager", "use jnp.where / lax.cond and the key you are given"),
        (NeverTruncated(), "terminated vs truncated", "reached its time limit max_steps_in_episode=12 without ending"),
        (TruncatedEarly(), "terminated vs truncated", "step 3 of an episode is truncated, before the time limit"),
        (NumpyOfTraced(), "no Python `if` on a traced value", "TracerArrayConversionError under jax.jit"),
        (ListIndexedByAction(), "no Python `if` on a traced value", "jnp.asarray(table)[i]"),
        (StringInState(), "array state", "a <class 'str'> at [1].label"),
    ],
)
def test_a_broken_env_is_told_the_rule_it_breaks_and_the_fix(env, rule, fix):
    with pytest.raises(envs.EnvCheckError) as e:
        envs.check_env(env)
    assert f"breaks the rule '{rule}'" in str(e.value) and fix in str(e.value) and "\n" not in str(e.value)


# --- the worked example through the sweep (docs/own_domain.md) --------------------------------------------------


def test_the_example_runs_through_the_sweep_and_writes_its_run_folder(tmp_path, monkeypatch):
    import json
    import os

    from experiments import report
    from experiments.figures import is_png

    monkeypatch.setenv("XLA_FLAGS", os.environ.get("XLA_FLAGS", ""))  # the sweep's device count stays in it
    out = tmp_path / "run"
    assert (
        sweep.main(
            [
                "--env",
                EXAMPLE,
                "--agents",
                "gracias",
                "--episodes",
                "20",
                "--seeds",
                "1",
                "--settings",
                "1,2",
                "--steps-per-epoch",
                "50",
                "--test-episodes",
                "2",
                "--map-episodes",
                "2",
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
    for name in (
        "config.json",
        "metrics.csv",
        "summary.md",
        "figures/learning_curves.png",
        "figures/sensitivity.png",
        "figures/weight_map_gracias.png",
    ):
        assert (out / name).is_file(), name
    assert all(is_png(str(p)) for p in (out / "figures").glob("*.png"))
    assert not list((out / "figures").glob("*.gif"))  # the example has no draw
    config = json.loads((out / "config.json").read_text())
    assert config["env"] == EXAMPLE and config["module_names"] == ["find_treasure", "avoid_traps"]
    assert config["env_params"]["setting 2"]["trap_module_penalty"] == -0.5
    table = report.read_csv(str(out / "metrics.csv"))
    assert set(table["setting"]) == {1, 2} and set(table["epoch"]) == {1, 2}
    assert np.all(np.isfinite(table["test_return"]))
    summary = (out / "summary.md").read_text()
    assert "No rollout GIFs: examples.treasure_grid exports no draw(ax, state, params)" in summary
    assert "trained 20 of the domain's default 500 episodes" in summary  # its PROTOCOL.episodes, not a paper's
    assert "| GRACIAS |" in summary and "None: every run finished" in summary
    # every sentence is of this run (issue 28 item 4): no word of Racetrack, '1 seed', the epochs averaged
    assert "racetrack" not in summary.lower() and "1 seeds" not in summary and "; 1 seed;" in summary
    assert f"on settings 1, 2 of {EXAMPLE}, 1 seed, 2 epochs of 50 training env steps per run" in summary
    assert "over all its 2 epochs" in summary and "over its last 15 epochs (greedy" not in summary

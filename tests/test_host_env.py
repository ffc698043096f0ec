"""A plain-Python simulator as a domain (`envs.host_env`): the host call's packed outputs and same-step
restarts worked by hand, the rules `check_env` holds such a domain to (examples.forage and broken variants of
it), and examples.forage through the sweep, killed and resumed on the very same games."""

from __future__ import annotations

import os
import pickle

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs.host_env import HostEnv, HostSimulator
from examples.forage import Forage, ForageEnv


class Countdown(HostSimulator):
    """Game i counts down from START[i]; game 0 ends terminated at 0, game 1 truncated. The observation is
    (steps left, episodes begun), the reward the action, the module rewards (1, action); an extra column
    is ten times the steps left."""

    START = (2, 3)
    module_names = ("one", "action")
    num_actions, observation_size, episode_cap, extra_columns = 3, 2, 3, ("ten_left",)

    def reset(self, seeds):
        self.left, self.episode = np.array(self.START), np.zeros(2, np.int64)
        return self.observe()

    def step(self, actions):
        self.left = self.left - 1
        end = self.left == 0
        return (
            self.observe(),
            actions * 1.0,
            np.stack([np.ones(2), actions], axis=1),
            end & [True, False],
            end & [False, True],
        )

    def restart(self, done):
        self.left = np.where(done, self.START, self.left)
        self.episode = self.episode + done
        return self.observe()

    def observe(self):
        return np.stack([self.left, self.episode], axis=1)

    def extras(self):
        return 10.0 * self.left[:, None]


class CountdownEnv(HostEnv):
    simulator_class = Countdown


def test_the_host_call_restarts_the_games_that_ended_and_keeps_their_last_observation():
    env = CountdownEnv(num_envs=2)
    assert CountdownEnv.module_names == ("one", "action") and env.episode_cap == 3
    params = env.default_params.replace(module_scales=(1.0, 0.5))

    def play(key):
        _, state = env.reset(key, params)

        def step(state, _):
            obs, state, r, term, trunc, info = env.step(key, state, jnp.array([1, 2]), params)
            return state, (
                obs.full,
                info["final_observation"].full,
                r,
                info["module_rewards"],
                term,
                trunc,
                info["episode_return"],
                state.episode_return,
                state.episode_length,
            )

        return jax.lax.scan(step, state, None, 3)[1]  # three host calls in one compiled loop, in order

    obs, final, r, module, term, trunc, ret, kept, length = (
        np.asarray(x) for x in jax.jit(play)(jax.random.PRNGKey(0))
    )
    # game 0 ends (terminated) on step 2 and restarts at once; game 1 ends (truncated) on step 3
    np.testing.assert_array_equal(final, [[[1, 0], [2, 0]], [[0, 0], [1, 0]], [[1, 1], [0, 0]]])
    np.testing.assert_array_equal(obs, [[[1, 0], [2, 0]], [[2, 1], [1, 0]], [[1, 1], [3, 1]]])
    np.testing.assert_array_equal(term, [[False, False], [True, False], [False, False]])
    np.testing.assert_array_equal(trunc, [[False, False], [False, False], [False, True]])
    np.testing.assert_array_equal(r, [[1, 2]] * 3)
    np.testing.assert_array_equal(module, [[[1, 0.5], [1, 1]]] * 3)  # module 1's reward x0.5
    np.testing.assert_array_equal(ret, [[1, 2], [2, 4], [1, 6]])  # the episode's return, its last step included
    np.testing.assert_array_equal(kept, [[1, 2], [0, 4], [1, 0]])  # and from 0 on the next one
    np.testing.assert_array_equal(length, [[1, 1], [0, 2], [1, 0]])
    # the packed array of a step: the next observations, the last ones, reward, module rewards, the two ends,
    # the extras beside the last and beside the next observations (game 0 restarted: 0 left, then 2)
    sim = env.simulator
    sim.left, sim.episode = np.array([1, 2]), np.zeros(2, np.int64)
    token, packed = env.calls.step(np.uint32(7), np.array([2, 0]))
    assert token == 8 and packed.dtype == np.float32
    np.testing.assert_array_equal(packed, [[2, 1, 0, 0, 2, 1, 2, 1, 0, 0, 20], [1, 0, 1, 0, 0, 1, 0, 0, 0, 10, 10]])


def test_a_wrong_output_and_a_missing_count_are_refused_in_one_line():
    class TooWide(Countdown):
        observation_size = 3

    with pytest.raises(
        envs.EnvCheckError,
        match=r"rule 'host outputs': .*TooWide.reset returned observations of "
        r"shape \(2, 2\).*expected shape \(2, 3\)",
    ):
        envs.check_env(type("TooWideEnv", (HostEnv,), dict(simulator_class=TooWide))(num_envs=2))
    with pytest.raises(ValueError, match="module_scales has 3 entries; CountdownEnv has 2 modules"):
        CountdownEnv.check_relations(CountdownEnv(num_envs=1).default_params.replace(module_scales=(1.0,) * 3))


def test_the_example_keeps_every_rule():
    env, _ = envs.make("examples.forage", num_envs=3)
    assert env.resumable and env.trainer_family == "host"
    envs.check_env(env, envs.reward_settings("examples.forage", 2, num_envs=3))


class Unseeded(Forage):
    def reset(self, seeds):  # the generator goes on from the last run: a run is not its key's
        return self.restart(np.ones(self.num_envs, bool))


class ForgetfulSnapshot(Forage):
    def snapshot(self):  # the fox's and the apple's draws are not saved
        return pickle.dumps((self.forager, self.apple, self.fox, self.time))

    def restore(self, blob):
        self.forager, self.apple, self.fox, self.time = pickle.loads(blob)


class Endless(Forage):
    def step(self, actions):  # never caught, never truncated
        obs, reward, module_rewards, _, _ = super().step(actions)
        return obs, reward, module_rewards, np.zeros(self.num_envs, bool), np.zeros(self.num_envs, bool)


@pytest.mark.parametrize(
    "simulator, rule",
    [(Unseeded, "reset seeds the games"), (ForgetfulSnapshot, "snapshot restores the games"), (Endless, "episode cap")],
)
def test_a_broken_simulator_is_named_by_the_rule_it_breaks(simulator, rule):
    env = type(f"{simulator.__name__}Env", (ForageEnv,), dict(simulator_class=simulator))(num_envs=2, fox_speed=0.0)
    with pytest.raises(envs.EnvCheckError, match=f"breaks the rule '{rule}'"):
        envs.check_env(env)


def test_the_mo_adapter_keeps_every_rule():
    pytest.importorskip("mo_gymnasium")
    env, params = envs.make("mo:deep-sea-treasure-v0", num_envs=2)
    envs.check_env(env, params)
    assert not env.resumable  # MO-Gymnasium's games are not saved: a resumed run gets new ones
    env.close()


@pytest.mark.slow  # Qbert's consoles: about 10 s
def test_qbert_on_ram_keeps_every_rule():
    pytest.importorskip("ale_py")
    env, params = envs.make("qbert_ram", num_envs=2, max_episode_frames=200)
    envs.check_env(env, params)


FORAGE_SWEEP = [
    "--env",
    "examples.forage",
    "--agents",
    "gracias",
    "--settings",
    "2",
    "--seeds",
    "1",
    "--episodes",
    "30",
    "--num-envs",
    "2",
    "--steps-per-epoch",
    "100",
    "--test-episodes",
    "2",
    "--set",
    "buffer_size=300",
    "--set",
    "batch_size=8",
    "--set",
    "learning_starts=20",
    "--quiet",
    "--gif-frames",
    "0",
    "--checkpoint-every",
    "1",
    "--fast-compile",
]


@pytest.mark.slow  # three short sweeps, one compile each
def test_the_example_runs_through_the_sweep_and_resumes_on_the_same_games(tmp_path, capsys):
    """Killed after its first checkpoint and resumed, the sweep writes the very metrics.csv of an
    uninterrupted one: the games (positions and generator) were saved with the checkpoint and restored."""
    from experiments import sweep
    from tests.helpers import Killed, raise_killed

    whole, cut = str(tmp_path / "whole"), str(tmp_path / "cut")
    assert sweep.run(FORAGE_SWEEP + ["--out", whole]).exit_code == 0
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(os, "kill", raise_killed)
        with pytest.raises(Killed):
            sweep.run(FORAGE_SWEEP + ["--out", cut, "--debug-kill-after-checkpoints", "1"])
    assert os.listdir(os.path.join(cut, "checkpoints", "gracias", "run0", "state", "games")) == ["epoch-1.pkl"]
    capsys.readouterr()
    assert sweep.run(["--resume", cut, "--quiet"]).exit_code == 0
    # runs go one after another here: the resume names the run it resumes and the runs already finished
    said = capsys.readouterr().err
    assert "[gracias] resuming with 0 of 1 runs finished, run 1 at epoch 1/3 from its checkpoint" in said, said
    with open(os.path.join(whole, "metrics.csv")) as a, open(os.path.join(cut, "metrics.csv")) as b:
        whole_rows, cut_rows = a.read(), b.read()
    assert whole_rows.count("\n") == 4  # a header and 3 epochs
    assert cut_rows == whole_rows


@pytest.mark.slow  # two short training runs, about 20 s each
@pytest.mark.parametrize("name", ["mo/gracias", "qbert_ram/gmq"])
def test_host_training_is_bit_identical_to_the_reference(name):
    """The host family's runs, recorded before MO-Gymnasium and Qbert on RAM were rebuilt on envs.host_env."""
    from tests import trainer_references as refs

    pytest.importorskip("mo_gymnasium" if name.startswith("mo/") else "ale_py")
    refs.require()
    expected = refs.load()["runs"]
    if name not in expected:
        pytest.skip(f"{name} was not recorded on this CPU ({refs.cpu_fingerprint()})")
    assert refs.differences(expected[name], refs.run(name)) == []

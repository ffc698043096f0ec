"""Qbert on RAM (`envs.qbert_ram`, `--env qbert_ram`): the observation, the same rewards and events as the
pixel domain on the same games, and a killed sweep resumed on the very same games."""

from __future__ import annotations

import os

import pytest

from tests.optional import require

require("ale_py", "pip install '.[atari]'")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import envs  # noqa: E402
from envs import qbert_ram  # noqa: E402


@pytest.mark.parametrize("observation, length", [("bytes", 128), ("bits", 1024)])
def test_observation_is_the_consoles_ram(observation, length):
    env, params = envs.make("qbert_ram", num_envs=2, observation=observation)
    obs, state = env.reset(jax.random.PRNGKey(0), params)
    for _ in range(3):
        obs, state, *_ = env.step(jax.random.PRNGKey(1), state, jnp.array([1, 4]), params)
    x = np.asarray(obs.full)
    assert x.shape == (2, length) and x.dtype == np.float32 and env.observation_space().shape == (length,)
    assert x.min() >= 0.0 and x.max() <= 1.0 and x.max() > 0.0
    for i, ale in enumerate(env.games.games):
        ram = np.zeros(128, np.uint8)
        ale.getRAM(ram)
        expected = np.unpackbits(ram) if observation == "bits" else ram / 255.0
        np.testing.assert_allclose(x[i], expected, atol=1e-7)
    for view in (obs.arbitrator, *obs.modules):  # every learner sees the one vector
        np.testing.assert_array_equal(np.asarray(view), x)


def test_rewards_and_events_equal_the_pixel_domains_on_the_same_games():
    """With no random no-ops (noop_max=0) and no sticky actions both domains play the same emulator games:
    for the same actions, every score, life, episode end, event and module reward is the same, over
    several episodes. The pixel domain's reset step (ALE's NEXT_STEP auto-reset) is skipped."""
    steps, seed = 1500, 0
    pixel, pixel_params = envs.make("qbert", num_envs=1, noop_max=0)
    ram, ram_params = envs.make("qbert_ram", num_envs=1, noop_max=0)
    pixel_step, ram_step = jax.jit(pixel.step), jax.jit(ram.step)
    _, p_state = pixel.reset(jax.random.PRNGKey(seed), pixel_params)
    _, r_state = ram.reset(jax.random.PRNGKey(seed), ram_params)
    key = jax.random.PRNGKey(0)
    actions = np.random.default_rng(seed).integers(0, 5, steps)
    ends, scored = 0, 0.0
    for a in actions:
        a = jnp.array([a])
        _, p_state, p_r, p_term, p_trunc, p_info = pixel_step(key, p_state, a, pixel_params)
        if bool(p_info["is_reset_step"][0]):  # no transition: ALE reset the game; play the action again
            _, p_state, p_r, p_term, p_trunc, p_info = pixel_step(key, p_state, a, pixel_params)
        _, r_state, r_r, r_term, r_trunc, r_info = ram_step(key, r_state, a, ram_params)
        assert float(p_r[0]) == float(r_r[0])
        assert bool(p_term[0]) == bool(r_term[0]) and bool(p_trunc[0]) == bool(r_trunc[0])
        assert int(p_info["lives"][0]) == int(r_info["lives"][0])
        for name, value in vars(p_info["events"]).items():
            assert float(value[0]) == float(getattr(r_info["events"], name)[0]), name
        np.testing.assert_array_equal(np.asarray(p_info["module_rewards"]), np.asarray(r_info["module_rewards"]))
        ends += bool(r_term[0])
        scored += float(r_r[0])
    assert ends >= 2 and scored > 0  # the stream held whole games, with points and deaths
    pixel.close()


def test_checks_refuse_bad_arguments():
    with pytest.raises(ValueError, match="observation"):
        qbert_ram.QbertRAM(observation="pixels")
    with pytest.raises(ValueError, match="num_envs"):
        qbert_ram.QbertRAM(num_envs=0)
    env, params = envs.make("qbert_ram", num_envs=2)
    _, state = env.reset(jax.random.PRNGKey(0), params)
    with pytest.raises(ValueError, match="0..4"):
        env.step(jax.random.PRNGKey(0), state, jnp.array([0, 5]), params)
    with pytest.raises(ValueError, match="vmap"):
        jax.vmap(lambda k: env.reset(k, params))(jax.random.split(jax.random.PRNGKey(0), 2))


def test_snapshot_restores_the_same_games():
    env, params = envs.make("qbert_ram", num_envs=2, sticky_actions=0.25)
    _, state = env.reset(jax.random.PRNGKey(3), params)
    step = jax.jit(env.step)
    rng = np.random.default_rng(0)
    for a in rng.integers(0, 5, (300, 2)):
        _, state, *_ = step(jax.random.PRNGKey(0), state, jnp.asarray(a), params)
    blob, saved_state = env.snapshot(), state
    actions = rng.integers(0, 5, (400, 2))

    def play(env, state):
        step, out = jax.jit(env.step), []
        for a in actions:
            obs, state, r, term, trunc, _ = step(jax.random.PRNGKey(0), state, jnp.asarray(a), params)
            out.append(np.concatenate([np.asarray(obs.full).ravel(), np.asarray(r), np.asarray(term)]))
        return np.stack(out)

    first = play(env, saved_state)
    other, _ = envs.make("qbert_ram", num_envs=2, sticky_actions=0.25)  # fresh consoles, as in a new process
    other.restore(blob)
    np.testing.assert_array_equal(play(other, saved_state), first)


RAM_SWEEP = [
    "--env",
    "qbert_ram",
    "--steps",
    "1200",
    "--steps-per-epoch",
    "400",
    "--num-envs",
    "2",
    "--test-episodes",
    "2",
    "--env-set",
    "max_episode_frames=1200",
    "--agents",
    "ddqn",
    "--settings",
    "1",
    "--seeds",
    "1",
    "--set",
    "buffer_size=1000",
    "--set",
    "batch_size=8",
    "--set",
    "learning_starts=200",
    "--set",
    "epsilon_decay_steps=1200",
    "--quiet",
    "--gif-frames",
    "0",
    "--checkpoint-every",
    "1",
]


@pytest.mark.slow  # three short sweeps (one compile each)
def test_killed_ram_sweep_resumes_on_the_same_games(tmp_path):
    """Killed after the checkpoint of epoch 2 and resumed, a RAM sweep writes the very metrics.csv of an
    uninterrupted one: the games were saved with the checkpoint and restored, not replaced."""
    from experiments import sweep
    from tests.helpers import Killed, raise_killed

    whole, cut = str(tmp_path / "whole"), str(tmp_path / "cut")
    assert sweep.run(RAM_SWEEP + ["--out", whole]).exit_code == 0
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(os, "kill", raise_killed)
        with pytest.raises(Killed):
            sweep.run(RAM_SWEEP + ["--out", cut, "--debug-kill-after-checkpoints", "2"])
    games = os.path.join(cut, "checkpoints", "ddqn", "run0", "state", "games")
    assert os.listdir(games) == ["epoch-2.pkl"]
    assert sweep.run(["--resume", cut, "--quiet"]).exit_code == 0
    with open(os.path.join(whole, "metrics.csv")) as a, open(os.path.join(cut, "metrics.csv")) as b:
        whole_rows, cut_rows = a.read(), b.read()
    assert whole_rows.count("\n") == 4  # a header and 3 epochs
    assert cut_rows == whole_rows  # the event counts too: the games' bonus-rule state resumed with them
    header = whole_rows.splitlines()[0].split(",")  # each epoch's events of the training games, one column each
    assert [c for c in header if c.startswith("events_")] == list(qbert_ram.QbertRAM.event_columns)


def test_a_greedy_game_is_recorded_from_the_consoles_screen(tmp_path):
    """The rollout GIF of a host domain: one greedy game of game 0, its screens kept sparsely (at most about
    2 x max_frames), drawn beside w."""
    from PIL import Image

    import gracias_jax as gj
    from experiments import rollout

    env, params = envs.make("qbert_ram", num_envs=2, max_episode_frames=400)  # 100 steps at most
    test_env, _ = envs.make("qbert_ram", num_envs=1, max_episode_frames=400)
    trainer = gj.make_trainer(
        gj.make_config(agent="gmq", buffer_size=100, train_steps_per_epoch=2), env, test_env=test_env
    )
    learners = jax.jit(trainer.init)(jax.random.PRNGKey(0), params).learners
    episode = rollout.record_host_episode(trainer.agent, env, learners, params, jax.random.PRNGKey(1), max_frames=5)
    length = episode["length"]
    assert 1 <= length <= 100 and episode["w"].shape == (length, 4) and episode["rewards"].shape == (length,)
    screens = {id(episode["state_at"](t)) for t in range(length + 1)}
    assert len(screens) <= 2 * 5 + 1  # sparse: not one screen per step
    assert episode["state_at"](length).shape == (210, 160, 3)
    path = rollout.draw_rollout_gif(
        "qbert_ram", env, params, trainer.agent, episode, str(tmp_path / "g.gif"), "GM-Q", max_frames=5
    )
    with Image.open(path) as gif:
        assert gif.n_frames <= 5 and gif.size[0] > 160

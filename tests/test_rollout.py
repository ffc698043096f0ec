"""experiments.rollout: one greedy episode recorded in a scan (checked against a Python loop), drawn as a GIF.

Two small compiles (one recorder per domain) and two for the Python-loop check,
short episodes (at most 12 steps), learners with random parameters.
"""

from __future__ import annotations

import os

import jax
import numpy as np
import pytest
from PIL import Image

import envs
from experiments import report, rollout, sweep
from gracias_jax.agent import Learners, make_agent
from gracias_jax.config import make_config
from gracias_jax.grids.chunked import FAST_COMPILE

HORIZON = 12


def fresh(name: str, agent_name: str):
    """(env, setting-1 params with a short episode cap, agent, learners with random N(0, 0.5) parameters).

    Random parameters of the learners' shapes stand in for trained ones: the rollout only needs
    their structure, and compiling the networks' own init would cost seconds.
    """
    env, _ = envs.make(name)
    params = envs.reward_settings(name, 1, max_steps_in_episode=HORIZON)
    example = zeros_like_obs(env, params)
    agent = make_agent(make_config(agent=agent_name), env, example)
    shapes = jax.eval_shape(lambda k: Learners(agent.modules.init(k), agent.arbitrator.init(k)), jax.random.key(0))
    rng = np.random.default_rng(0)
    fill = lambda x: rng.normal(0.0, 0.5, x.shape) if np.issubdtype(x.dtype, np.floating) else np.zeros(x.shape)
    return env, params, agent, jax.tree.map(lambda x: fill(x).astype(x.dtype), shapes)


def zeros_like_obs(env, params):
    """An observation of the right shapes (make_agent reads only shapes), without running a reset eagerly."""
    shapes, _ = jax.eval_shape(env.reset_env, jax.random.key(0), params)
    return jax.tree.map(lambda x: np.zeros(x.shape, x.dtype), shapes)


@pytest.fixture(scope="module")
def racetrack():
    env, params, agent, learners = fresh("racetrack", "gracias")
    recorder = rollout.make_recorder(agent, env, HORIZON, FAST_COMPILE)
    return env, params, agent, learners, recorder(learners, params, jax.random.key(3))


@pytest.fixture(scope="module")
def bunny():
    env, params, agent, learners = fresh("bunny_world", "arbiq")
    return env, params, agent, learners, rollout.make_recorder(agent, env, HORIZON, FAST_COMPILE)


def test_frame_indices_take_every_kth_state_and_the_last():
    np.testing.assert_array_equal(rollout.frame_indices(5, 10), [0, 1, 2, 3, 4])
    np.testing.assert_array_equal(rollout.frame_indices(10, 10), np.arange(10))
    # 31 states, at most 10 frames: stride ceil(31 / 9) = 4, then the last state.
    np.testing.assert_array_equal(rollout.frame_indices(31, 10), [0, 4, 8, 12, 16, 20, 24, 28, 30])
    # 1001 states (Bunny World's cap), at most 100 frames: stride ceil(1001 / 99) = 11: 0, 11, .., 990, then 1000.
    np.testing.assert_array_equal(rollout.frame_indices(1001, 100), np.append(np.arange(0, 991, 11), 1000))
    with pytest.raises(ValueError, match="at least 2"):
        rollout.frame_indices(10, 1)


def test_the_gifs_setting_is_setting_1_else_the_first():
    assert rollout.rollout_setting([1, 5]) == 0
    assert rollout.rollout_setting([3, 1]) == 1
    assert rollout.rollout_setting([4, 2]) == 0


def test_recorded_episode_is_the_python_loop_of_act_and_step(racetrack):
    env, params, agent, learners, episode = racetrack
    key = jax.random.key(3)
    k_reset, key = jax.random.split(key)
    obs, state = env.reset_env(k_reset, params)
    act, step = jax.jit(agent.act), jax.jit(env.step_env)  # one step at a time, outside any scan
    positions, weights, rewards = [state.position], [], []
    for k in jax.random.split(key, HORIZON):
        k_act, k_env = jax.random.split(k)
        w, action = act(learners, obs, k_act, 0.0)
        obs, state, r, terminated, _ = step(k_env, state, action, params)
        positions.append(state.position)
        weights.append(w)
        rewards.append(r)
        assert not terminated  # an untrained car does not finish a lap in 12 steps
    # Truncated at the cap: every step, and the state after the last one.
    assert episode["length"] == HORIZON
    np.testing.assert_allclose(episode["states"].position, np.stack(positions), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(episode["w"], np.stack(weights), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(episode["rewards"], np.stack(rewards), rtol=1e-5, atol=1e-5)
    assert episode["w"].shape == (HORIZON, 2) and np.all((episode["w"] >= 0) & (episode["w"] <= 1))


def test_episode_is_cut_at_the_first_done(bunny):
    env, params, agent, learners, recorder = bunny
    # A capture radius wider than the world: the first step ends the episode (same compile: a traced field).
    episode = recorder(learners, params.replace(capture_radius=100.0), jax.random.key(5))
    assert episode["length"] == 1
    assert episode["w"].shape == (1, 2) and episode["rewards"].shape == (1,)
    np.testing.assert_array_equal(episode["states"].caught, [False, True])  # the final state, not a reset one
    np.testing.assert_array_equal(episode["states"].time, [0, 1])
    np.testing.assert_array_equal(episode["w"].sum(-1), [1.0])  # Arbi-Q: one-hot


def check_gif(path: str, frames: int) -> None:
    with Image.open(path) as gif:
        assert gif.format == "GIF"
        assert gif.n_frames == frames
        assert gif.size == (480, 320)  # 7.5 x 5 inches at 64 dpi
    assert os.path.getsize(path) < 2 * 2**20


def test_gifs_of_both_domains(racetrack, bunny, tmp_path):
    env, params, agent, _, episode = racetrack
    path = rollout.draw_rollout_gif(
        "racetrack", env, params, agent, episode, str(tmp_path / "r.gif"), "GRACIAS", max_frames=6
    )
    check_gif(path, len(rollout.frame_indices(HORIZON + 1, 6)))  # stride 3: 0, 3, 6, 9, 12
    assert len(rollout.frame_indices(HORIZON + 1, 6)) == 5

    env, params, agent, learners, recorder = bunny
    episode = recorder(learners, params, jax.random.key(6))
    path = rollout.draw_rollout_gif("bunny_world", env, params, agent, episode, str(tmp_path / "b.gif"))
    check_gif(path, episode["length"] + 1)  # short episode: every state
    assert episode["length"] > 1
    with Image.open(path) as gif:
        first = np.asarray(gif.convert("RGB"))
        gif.seek(gif.n_frames - 1)
        assert np.any(np.asarray(gif.convert("RGB")) != first)  # the frames move


def test_bars_say_which_agent_has_no_arbitrator():
    env, _ = envs.make("racetrack")
    example = zeros_like_obs(env, env.default_params)
    for name, labels in (("gmq", ("finish_race", "avoid_collision")), ("ddqn", ("monolithic",))):
        agent = make_agent(make_config(agent=name), env, example)
        assert rollout.bar_labels(agent, env) == labels
        assert "w = 1" in rollout.bars_title(agent)


def test_draw_puts_the_state_on_the_axes():
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    env, params = envs.make("bunny_world")
    _, state = jax.jit(env.reset_env)(jax.random.key(0), params)
    state = state.replace(food_eaten=state.food_eaten.at[0].set(True))
    ax = Figure().add_subplot()
    envs.draw("bunny_world", ax, state, params)
    walls = np.asarray(params.walls)
    valid = int(np.sum((walls[:, 0] <= walls[:, 2]) & (walls[:, 1] <= walls[:, 3])))
    assert ax.get_title() == "Bunny World, t = 0" and len(ax.patches) == 1 + valid + 2  # border, walls, 2 animals
    np.testing.assert_allclose(ax.patches[-2].center, state.agent_pos)
    np.testing.assert_allclose(ax.patches[-1].center, state.predator_pos)
    np.testing.assert_allclose(ax.collections[0].get_offsets(), np.asarray(state.food_pos)[1:])  # uneaten only

    env, params = envs.make("racetrack")
    _, state = env.reset_env(jax.random.key(0), params)
    ax = Figure().add_subplot()
    envs.draw("racetrack", ax, state, params)
    car = [line for line in ax.lines if line.get_label() == "car"][0]
    np.testing.assert_allclose(np.ravel(car.get_data()), state.position)


def test_summary_links_the_gifs(tmp_path):
    meta = dict(
        preset="default",
        env="racetrack",
        command="c",
        started="s",
        devices=1,
        episodes=20,
        num_epochs=2,
        train_steps_per_epoch=50,
        test_episodes=2,
        seeds=1,
        settings=[1],
        rollouts=["figures/rollout_gracias.gif", "figures/rollout_ddqn.gif"],
        rollout_note="seed 0, setting 1",
        rollout_s=1.5,
    )
    text = open(report.write_summary(str(tmp_path / "summary.md"), {}, meta)).read()
    assert "## Watch a trained agent" in text and "(seed 0, setting 1)" in text
    assert "![rollout_gracias.gif](figures/rollout_gracias.gif)" in text
    assert "![rollout_ddqn.gif](figures/rollout_ddqn.gif)" in text


def test_gif_frames_flag(capsys):
    with pytest.raises(SystemExit) as exit_info:
        sweep.parse_args(["--gif-frames", "1"])
    assert exit_info.value.code == 2 and "--gif-frames must be 0" in capsys.readouterr().err
    assert sweep.parse_args(["--gif-frames", "0"]).gif_frames == 0
    assert sweep.parse_args([]).gif_frames == 100

"""Bunny World: hand-worked dynamics and rewards, noise statistics, jit/vmap agreement, input checks."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnax.environments import environment as gymnax_env

import envs
from envs import bunny_world as bw
from envs.core import check_params

UP, DOWN, LEFT, RIGHT, STAY = range(5)

ENV, PARAMS = envs.make("bunny_world")
# Deterministic dynamics: the chosen action always executes, no Gaussian noise, greedy predator.
DET = PARAMS.replace(
    action_success_prob=1.0,
    stay_slip_prob=0.0,
    opposite_slip_prob=0.0,
    other_slip_prob=0.0,
    noise_variance=0.0,
    predator_chase_prob=1.0,
)
KEY = jax.random.PRNGKey(0)
FAR_PREDATOR = (45.0, 5.0)

step_env = jax.jit(ENV.step_env)  # one compile for every hand-worked case (same params structure)


def make_state(agent, predator=FAR_PREDATOR, food=(), time=0) -> bw.EnvState:
    """A state with the given uneaten food; the remaining particles count as already eaten."""
    n = PARAMS.num_food
    food_pos = np.full((n, 2), 49.0, np.float32)
    food_pos[: len(food)] = np.asarray(food, np.float32).reshape(-1, 2)
    return bw.EnvState(
        agent_pos=jnp.asarray(agent, jnp.float32),
        predator_pos=jnp.asarray(predator, jnp.float32),
        food_pos=jnp.asarray(food_pos),
        food_eaten=jnp.arange(n) >= len(food),
        caught=jnp.array(False),
        time=jnp.array(time, jnp.int32),
    )


def one_step(state, action, params=DET, key=KEY):
    return step_env(key, state, jnp.int32(action), params)


# ---------------------------------------------------------------------------------------------
# Hand-worked dynamics


@pytest.mark.parametrize(
    "agent, action, params, expected",
    [
        ((20.0, 30.0), UP, DET, (20.0, 31.0)),  # open space: the move happens
        ((20.0, 35.5), UP, DET, (20.0, 35.5)),  # end point inside the bar (8, 36)-(22, 37)
        ((20.0, 35.6), UP, DET.replace(step_size=2.0), (20.0, 35.6)),  # would jump over it: no tunnelling
        ((0.5, 25.0), LEFT, DET, (0.5, 25.0)),  # out of the square
        ((29.5, 40.0), RIGHT, DET, (29.5, 40.0)),  # into the vertical wall (30, 30)-(31, 44)
    ],
)
def test_move_into_wall_or_border_leaves_position_unchanged(agent, action, params, expected):
    _, state, _, terminated, _ = one_step(make_state(agent, food=[(5.0, 5.0)]), action, params)
    np.testing.assert_allclose(state.agent_pos, expected, atol=1e-6)
    assert not terminated


def test_empty_walls_pad_a_layout():
    # Replace the bar (8, 36)-(22, 37) by a reversed (empty) rectangle: the move up passes and the
    # ray up reaches the border.
    walls = np.asarray(DET.walls).copy()
    walls[0] = (22.0, 37.0, 8.0, 36.0)
    params = DET.replace(walls=jnp.asarray(walls))
    _, state, _, _, _ = one_step(make_state((20.0, 35.5), food=[(5.0, 5.0)]), UP, params)
    np.testing.assert_allclose(state.agent_pos, (20.0, 36.5))
    np.testing.assert_allclose(ENV.get_obs(state, params).full[6] * 50.0, 50.0 - 36.5, rtol=1e-6)


def test_food_eaten_once_pays_global_and_module_reward():
    state = make_state((5.0, 5.0), food=[(5.0, 6.5), (45.0, 45.0)])
    _, state, reward, terminated, info = one_step(state, UP)  # (5, 6) is 0.5 from the food
    assert bool(state.food_eaten[0]) and not bool(state.food_eaten[1])
    assert float(reward) == pytest.approx(-1.0 + 10.0)
    np.testing.assert_allclose(info["module_rewards"], [-10.0 + 10.0, 1.0])
    assert not terminated

    _, state, reward, _, info = one_step(state, STAY)
    assert float(reward) == pytest.approx(-1.0)
    np.testing.assert_allclose(info["module_rewards"], [-10.0, 1.0])


def test_food_eaten_along_the_whole_move():
    # The move (5, 5) -> (8, 5) passes 0.9 from the food; its end point is 1.75 away (radius 1).
    state = make_state((5.0, 5.0), food=[(6.5, 5.9), (45.0, 45.0)])
    _, state, reward, _, _ = one_step(state, RIGHT, DET.replace(step_size=3.0, eat_radius=1.0))
    assert bool(state.food_eaten[0])
    assert float(reward) == pytest.approx(9.0)


def test_all_food_eaten_wins():
    state = make_state((5.0, 5.0), food=[(5.0, 6.5)])
    _, state, reward, terminated, info = one_step(state, UP)
    assert bool(terminated) and bool(info["won"]) and not bool(info["caught"])
    assert bool(ENV.is_terminated(state, DET))
    assert float(reward) == pytest.approx(9.0)
    np.testing.assert_allclose(state.predator_pos, FAR_PREDATOR)  # the game is over: no predator move


def test_agent_walking_into_predator_is_caught():
    state = make_state((5.0, 45.0), predator=(5.0, 46.0), food=[(45.0, 45.0)])
    _, state, reward, terminated, info = one_step(state, UP)
    assert bool(terminated) and bool(info["caught"])
    assert float(reward) == pytest.approx(-1.0 - 20.0)
    np.testing.assert_allclose(info["module_rewards"], [-10.0, -20.0])


def test_predator_move_over_agent_is_caught():
    # The greedy predator steps 0.5 down from (5, 45.3) to (5, 44.8), across the standing agent.
    state = make_state((5.0, 45.0), predator=(5.0, 45.3), food=[(45.0, 45.0)])
    _, state, reward, terminated, info = one_step(state, STAY)
    np.testing.assert_allclose(state.predator_pos, (5.0, 44.8), atol=1e-6)
    assert bool(terminated) and bool(state.caught)
    assert float(reward) == pytest.approx(-21.0)
    np.testing.assert_allclose(info["module_rewards"], [-10.0, -20.0])


def test_predator_chases_at_its_own_speed_and_respects_walls():
    _, state, reward, terminated, info = one_step(make_state((5.0, 45.0), (5.0, 47.5), [(45.0, 45.0)]), STAY)
    np.testing.assert_allclose(state.predator_pos, (5.0, 47.0))  # half a unit closer (predator_step_size)
    assert not terminated and float(reward) == -1.0
    np.testing.assert_allclose(info["module_rewards"], [-10.0, 1.0])
    # The bunny moves a full unit away (up): the gap grows by 1 - 0.5 per step.
    _, state, _, _, _ = one_step(make_state((5.0, 40.0), (5.0, 35.0), [(45.0, 45.0)]), UP)
    np.testing.assert_allclose(state.agent_pos, (5.0, 41.0))
    np.testing.assert_allclose(state.predator_pos, (5.0, 35.5))
    # Sideways, the predator picks the axis that closes the distance most: right, 0.5.
    _, state, _, _, _ = one_step(make_state((10.0, 20.0), (4.0, 21.0), [(45.0, 45.0)]), STAY)
    np.testing.assert_allclose(state.predator_pos, (4.5, 21.0))
    # The step is a field: at 1.0 the predator is as fast as the bunny.
    _, state, _, _, _ = one_step(
        make_state((5.0, 45.0), (5.0, 47.5), [(45.0, 45.0)]), STAY, DET.replace(predator_step_size=1.0)
    )
    np.testing.assert_allclose(state.predator_pos, (5.0, 46.5))
    # Behind the bar (8, 36)-(22, 37), the predator's direct move is blocked: it stays put.
    _, state, _, _, _ = one_step(make_state((15.0, 30.0), (15.0, 37.5), [(45.0, 45.0)]), STAY)
    np.testing.assert_allclose(state.predator_pos, (15.0, 37.5))


def test_capture_ends_the_episode_through_env_step():
    state = make_state((5.0, 45.0), predator=(5.0, 46.0), food=[(45.0, 45.0)], time=7)
    _, new, reward, terminated, truncated, info = ENV.step(KEY, state, jnp.int32(UP), DET)
    assert bool(terminated) and not bool(truncated)
    assert float(reward) == pytest.approx(-21.0)
    assert int(new.time) == 0  # auto-reset


def test_truncation_is_not_termination():
    params = PARAMS.replace(max_steps_in_episode=3)
    state = make_state((20.0, 30.0), food=[(5.0, 5.0), (45.0, 45.0)])
    for t in range(1, 4):
        key = jax.random.PRNGKey(t)
        _, state, _, terminated, truncated, _ = ENV.step(key, state, jnp.int32(STAY), params)
        assert not bool(terminated)
        assert bool(truncated) == (t == 3)
    assert int(state.time) == 0  # auto-reset after the cap


@pytest.mark.parametrize("features", ["relative", "absolute"])
def test_observation_layout(features):
    state = make_state((21.0, 30.0), predator=(40.0, 10.0), food=[(45.0, 45.0), (25.0, 30.0)])
    params = PARAMS.replace(features=features)
    obs = ENV.get_obs(state, params)
    # Up to the bar at y=36, down to the bar at y=15, left to the border, right to the bar at x=30.
    walls = np.array([6.0, 15.0, 21.0, 9.0]) / 50.0
    agent = np.array([21.0, 30.0]) / 50.0
    if features == "relative":  # offsets from the agent / offset_scale (10), clipped to [-1, 1]
        predator, food = np.array([1.0, -1.0]), np.array([0.4, 0.0])
    else:
        predator, food = np.array([40.0, 10.0]) / 50.0, np.array([25.0, 30.0]) / 50.0
    np.testing.assert_allclose(obs.full, np.concatenate([agent, predator, food, walls]), rtol=1e-6)
    np.testing.assert_allclose(obs.arbitrator, obs.full)
    np.testing.assert_allclose(obs.modules[0], np.concatenate([agent, food, walls]), rtol=1e-6)
    np.testing.assert_allclose(obs.modules[1], np.concatenate([agent, predator, walls]), rtol=1e-6)
    assert obs.full.dtype == jnp.float32
    # All food eaten: the closest food is the agent itself.
    eaten = state.replace(food_eaten=jnp.ones(PARAMS.num_food, bool))
    expected = np.zeros(2) if features == "relative" else agent
    np.testing.assert_allclose(ENV.get_obs(eaten, params).full[4:6], expected, atol=1e-7)


def test_is_free_matches_a_numpy_loop_over_the_walls():
    points = np.asarray(jax.random.uniform(jax.random.PRNGKey(0), (400, 2), minval=-5.0, maxval=105.0))
    c, size, walls = PARAMS.spawn_clearance, PARAMS.world_size, np.asarray(PARAMS.walls)
    want = []
    for x, y in points:
        inside = c <= x <= size - c and c <= y <= size - c
        hit = any(x0 - c <= x <= x1 + c and y0 - c <= y <= y1 + c for x0, y0, x1, y1 in walls if x0 <= x1 and y0 <= y1)
        want.append(inside and not hit)
    got = np.asarray(jax.jit(bw.is_free)(jnp.asarray(points), PARAMS))
    np.testing.assert_array_equal(got, want)
    assert 0 < got.mean() < 1  # both kinds of point occur


def test_first_valid_takes_the_first_valid_candidates_in_order():
    candidates = jnp.arange(6.0)[:, None] * 10.0  # candidate i is the point (10 i)
    valid = jnp.array([False, True, False, True, True, False])
    np.testing.assert_array_equal(bw._first_valid(candidates, valid, 2)[:, 0], [10.0, 30.0])
    # more asked for than valid: candidate 0 stands in for the missing ones
    np.testing.assert_array_equal(bw._first_valid(candidates, valid, 5)[:, 0], [10.0, 30.0, 40.0, 0.0, 0.0])


def test_resets_are_valid(batch):
    obs, states = jax.device_get(batch[2][0])
    points = np.concatenate([states.agent_pos[:, None], states.predator_pos[:, None], states.food_pos], 1)
    assert np.all(jax.jit(bw.is_free)(points, PARAMS))  # agent, predator and food clear of the walls
    assert np.all(np.linalg.norm(states.agent_pos - states.predator_pos, axis=-1) >= 15.0)
    # No food within reach of the first move (eat_radius + step_size).
    assert np.all(np.linalg.norm(states.food_pos - states.agent_pos[:, None], axis=-1) > 3.0)
    assert not np.any(states.food_eaten) and not np.any(states.caught) and not np.any(states.time)
    assert states.food_pos.shape == (BATCH, 150, 2)
    # Spread over the free space: every quarter of the square holds its share (about a quarter) of the food.
    quarter = (states.food_pos[..., 0] < 25.0) * 2 + (states.food_pos[..., 1] < 25.0)
    shares = np.bincount(quarter.ravel(), minlength=4) / quarter.size
    np.testing.assert_allclose(shares, 0.25, atol=0.04)
    assert len(np.unique(states.food_pos.reshape(-1, 2), axis=0)) == BATCH * 150  # distinct particles
    assert obs.full.shape == (BATCH, 10) and [m.shape for m in obs.modules] == [(BATCH, 8), (BATCH, 8)]
    assert np.all((obs.full >= -1) & (obs.full <= 1))
    assert len(np.unique(states.agent_pos, axis=0)) == BATCH  # distinct keys, distinct starts


# ---------------------------------------------------------------------------------------------
# Noise statistics


def _within_binomial_error(counts: np.ndarray, probs: np.ndarray, n: int, z: float = 5.0) -> None:
    se = np.sqrt(probs * (1 - probs) / n)
    np.testing.assert_array_less(np.abs(counts / n - probs), z * se + 1e-12)


def test_action_execution_distribution():
    n = 100_000
    u = jax.random.uniform(jax.random.PRNGKey(1), (n,))
    executed = jax.jit(jax.vmap(jax.vmap(bw.executed_action, (0, None, None)), (None, 0, None)))(
        u, jnp.arange(5), PARAMS
    )
    counts = np.stack([np.bincount(np.asarray(row), minlength=5) for row in executed])
    expected = np.array(
        [
            [0.80, 0.02, 0.06, 0.06, 0.06],  # up: down is opposite
            [0.02, 0.80, 0.06, 0.06, 0.06],
            [0.06, 0.06, 0.80, 0.02, 0.06],
            [0.06, 0.06, 0.02, 0.80, 0.06],
            [0.05, 0.05, 0.05, 0.05, 0.80],  # stay
        ]
    )
    table = jax.vmap(bw.action_probabilities, (0, None))(jnp.arange(5), PARAMS)
    np.testing.assert_allclose(np.asarray(table), expected)
    for row, probs in zip(counts, expected):
        _within_binomial_error(row, probs, n)


def test_displacement_noise_through_step():
    n = 100_000
    state = make_state((25.0, 45.0), food=[(5.0, 5.0)])  # no wall within 2 units
    step = jax.vmap(ENV.step_env, (0, None, None, None))
    keys = jax.random.split(jax.random.PRNGKey(2), n)
    _, states, _, _, _ = jax.jit(step)(keys, state, jnp.int32(UP), PARAMS)
    displacement = np.asarray(states.agent_pos - state.agent_pos)
    unit = np.round(displacement)
    # The executed action, read off the rounded displacement (noise > 0.5 is a 5-sigma event).
    moves = np.asarray(bw.MOVES)
    executed = np.argmax(np.all(unit[:, None, :] == moves[None], axis=-1), axis=1)
    _within_binomial_error(np.bincount(executed, minlength=5), np.array([0.8, 0.02, 0.06, 0.06, 0.06]), n)
    noise = displacement - unit
    np.testing.assert_allclose(noise.mean(axis=0), 0.0, atol=5 * 0.1 / np.sqrt(n))
    np.testing.assert_allclose(noise.std(axis=0), 0.1, atol=5 * 0.1 / np.sqrt(2 * n))
    assert abs(np.corrcoef(noise.T)[0, 1]) < 5 / np.sqrt(n)  # independent coordinates


# ---------------------------------------------------------------------------------------------
# Registry, jit/vmap agreement


TABLE_2 = np.array(
    [
        [10, -10, -20, 1],
        [10, -10, -5, 0.25],
        [10, -10, -2, 0.1],
        [2.5, -2.5, -20, 1],
        [1, -1, -20, 1],
    ],
    np.float32,
)
MODULE_FIELDS = (
    "food_module_food_reward",
    "food_module_time_penalty",
    "predator_module_death_penalty",
    "predator_module_time_reward",
)


def test_reward_settings_match_table_2():
    stacked = envs.reward_settings("bunny_world")
    for column, field in enumerate(MODULE_FIELDS):
        np.testing.assert_array_equal(np.asarray(getattr(stacked, field)), TABLE_2[:, column])
    assert stacked.walls.shape == (5, 5, 4)
    assert np.asarray(stacked.food_reward).dtype == np.float32
    second = envs.reward_settings("bunny_world", 2)
    assert [getattr(second, f) for f in MODULE_FIELDS] == pytest.approx(TABLE_2[1].tolist())
    defaults = [getattr(PARAMS, f) for f in MODULE_FIELDS]
    assert defaults == pytest.approx(TABLE_2[0].tolist())
    assert (PARAMS.food_reward, PARAMS.death_penalty, PARAMS.time_penalty) == (10.0, -20.0, -1.0)


def rollout_inputs(key: jax.Array, steps: int = 5):
    """Keys and random actions for `rollout`, drawn outside it (so eager runs skip the PRNG)."""
    k_reset, k_steps, k_actions = jax.random.split(key, 3)
    return k_reset, jax.random.split(k_steps, steps), jax.random.randint(k_actions, (steps,), 0, 5)


ROLLOUT_INPUTS = jax.jit(rollout_inputs)
BATCH_INPUTS = jax.jit(jax.vmap(rollout_inputs))


def rollout(inputs, params: bw.EnvParams):
    """reset + one env.step (with auto-reset) per action; returns the per-step outputs."""
    k_reset, step_keys, actions = inputs
    obs, state = ENV.reset(k_reset, params)

    def body(state, xs):
        key, action = xs
        obs, state, reward, terminated, truncated, info = ENV.step(key, state, action, params)
        return state, (obs.full, obs.modules, state, reward, terminated, truncated, info["module_rewards"])

    return (obs, state), jax.lax.scan(body, state, (step_keys, actions))[1]


ROLLOUT = jax.jit(rollout)
# A capture radius above the minimum start distance, so that some short episodes end (and auto-reset).
ROLLOUT_SETTINGS = envs.reward_settings("bunny_world", capture_radius=20.0)
# Host (numpy) leaves, like the slices of the batch test below, so that ROLLOUT compiles once.
ROLLOUT_PARAMS = jax.tree.map(lambda x: np.asarray(x[0]), ROLLOUT_SETTINGS)
BATCH = 1024


@pytest.fixture(scope="module")
def batch():
    """1024 envs, env i under Table 2 setting i % 5: reset + 5 random steps, vmapped over envs and params."""
    inputs = BATCH_INPUTS(jax.random.split(jax.random.PRNGKey(4), BATCH))
    params = jax.tree.map(lambda x: x[jnp.arange(BATCH) % 5], ROLLOUT_SETTINGS)
    return inputs, params, jax.jit(jax.vmap(rollout))(inputs, params)


def _assert_trees_close(a, b) -> None:
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        x, y = np.asarray(x), np.asarray(y)
        if np.issubdtype(x.dtype, np.floating):
            np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-5)
        else:
            np.testing.assert_array_equal(x, y)


def test_jit_matches_disable_jit():
    inputs = jax.device_get(ROLLOUT_INPUTS(jax.random.PRNGKey(5)))  # host arrays, as in the batch test
    compiled = ROLLOUT(inputs, ROLLOUT_PARAMS)
    with jax.disable_jit():
        eager = rollout(inputs, ROLLOUT_PARAMS)
    _assert_trees_close(compiled, eager)
    assert bool(jnp.any(compiled[1][4])) and not bool(jnp.all(compiled[1][4]))  # some steps end episodes


def test_vmapped_batch_matches_single_envs(batch):
    inputs, params, batched = batch
    _, (_, _, _, reward, terminated, _, module_rewards) = batched
    assert 0.05 < float(jnp.mean(terminated)) < 0.95  # plain steps and auto-resets both occur
    # The reward settings really differ per env: the collect_food time penalty of a step without food.
    no_food = np.asarray(module_rewards[..., 0] < 0)
    penalty = np.broadcast_to(TABLE_2[np.arange(BATCH) % 5, 1][:, None], no_food.shape)
    np.testing.assert_allclose(np.asarray(module_rewards[..., 0])[no_food], penalty[no_food])
    inputs, params, batched = jax.device_get((inputs, params, batched))  # slice on the host: fast loop
    for i in range(BATCH):
        pick = lambda x, i=i: x[i]  # noqa: E731
        single = ROLLOUT(jax.tree.map(pick, inputs), jax.tree.map(pick, params))
        _assert_trees_close(jax.tree.map(pick, batched), single)


# ---------------------------------------------------------------------------------------------
# Input checks


def test_bad_inputs_raise_helpful_errors():  # the checks every domain shares: tests/test_env_core.py
    state = make_state((20.0, 30.0), food=[(5.0, 5.0)])
    with pytest.raises(ValueError, match="integer"):
        ENV.step_env(KEY, state, 1.0, PARAMS)  # step_env checks too, not only gymnax's step
    with pytest.raises(ValueError, match="out of range"):
        ENV.step_env(KEY, state, 7, PARAMS)
    with pytest.raises(ValueError, match="EnvParams"):
        ENV.reset_env(KEY, gymnax_env.EnvParams())
    with pytest.raises(ValueError, match="valid keys.*capture_radius"):
        envs.make("bunny_world", foo=1)
    with pytest.raises(ValueError, match=r"\[num_walls, 4\]"):
        envs.make("bunny_world", walls=[1.0, 2.0, 3.0])


def test_custom_wall_layout_through_make():
    env, params = envs.make("bunny_world", walls=[[10.0, 10.0, 40.0, 11.0]], capture_radius=0.5)
    assert params.walls.shape == (1, 4) and params.capture_radius == 0.5
    check_params(env, params)  # the layout's shape is the env's default, so steps accept it
    with pytest.raises(ValueError, match="walls"):
        check_params(ENV, params)


def test_render_writes_png(tmp_path):
    state = make_state((20.0, 30.0), food=[(5.0, 5.0), (45.0, 45.0)])
    path = envs.render("bunny_world", state, PARAMS, str(tmp_path / "bunny.png"))
    with open(path, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"

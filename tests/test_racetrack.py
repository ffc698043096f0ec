"""Racetrack: hand-worked dynamics cases, rewards, noise statistics, API checks."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs.racetrack import REWARD_SETTINGS, EnvState, render

ENV, DEFAULT = envs.make("racetrack")
# Noise switched off: every action is executed as chosen.
DET = DEFAULT.replace(
    noise_p_chosen=1.0,
    noise_p_left45=0.0,
    noise_p_right45=0.0,
    noise_p_left90=0.0,
    noise_p_right90=0.0,
    noise_p_none=0.0,
)
KEY = jax.random.PRNGKey(0)
SCALE = 20.0 / (2.0 * math.pi)
R = math.sqrt(0.5)
# Few distinct compiles: every single-env step goes through ENV.step with Python-float params
# (one executable), every batched step through VSTEP with batch N.
N = 1024
VSTEP = jax.jit(jax.vmap(ENV.step, in_axes=(0, 0, 0, None)))
VRESET = jax.jit(jax.vmap(ENV.reset, in_axes=(0, None)))


def action(ax: int, ay: int) -> jax.Array:
    return jnp.int32(3 * (ax + 1) + (ay + 1))


def make_state(pos, vel, progress: float = 0.0, time: int = 0) -> EnvState:
    return EnvState(
        time=jnp.int32(time),
        position=jnp.asarray(pos, jnp.float32),
        velocity=jnp.asarray(vel, jnp.float32),
        progress=jnp.float32(progress),
        finished=jnp.bool_(False),
    )


def swept(p, q) -> float:
    """Counter-clockwise angle from p to q around the centre (25, 25), by hand."""
    a = math.atan2(p[1] - 25.0, p[0] - 25.0)
    b = math.atan2(q[1] - 25.0, q[0] - 25.0)
    return (b - a + math.pi) % (2 * math.pi) - math.pi


def step(state, act, params=DET, key=KEY):
    obs, new, reward, term, trunc, info = ENV.step(key, state, act, params)
    return obs, new, float(reward), bool(term), bool(trunc), info


def assert_state(state, pos, vel):
    np.testing.assert_allclose(np.asarray(state.position), pos, atol=1e-5)
    np.testing.assert_allclose(np.asarray(state.velocity), vel, atol=1e-5)


# --- dynamics -------------------------------------------------------------------------------


def test_reset_on_start_line_at_rest():
    obs, state = VRESET(jax.random.split(KEY, N), DEFAULT)
    pos = np.asarray(state.position)
    assert np.all(pos[:, 0] == 26.0)
    assert np.all((pos[:, 1] >= 0.0) & (pos[:, 1] <= 8.0)) and pos[:, 1].std() > 1.5
    assert np.all(np.asarray(state.velocity) == 0.0) and np.all(np.asarray(state.progress) == 0.0)
    np.testing.assert_allclose(np.asarray(obs.full)[:, :2], pos / 50.0, rtol=1e-6)


def test_velocity_cap_zeroes_the_capped_component_only():
    # At +3 in x, accelerating (+1, +1) keeps vx = 3 while vy still changes.
    obs, s, *_ = step(make_state((20.0, 45.0), (3.0, 0.0)), action(1, 1))
    assert_state(s, (23.0, 46.0), (3.0, 1.0))
    # Normalised observation (x/50, y/50, vx/3, vy/3).
    np.testing.assert_allclose(np.asarray(obs.full), [23 / 50, 46 / 50, 1.0, 1 / 3], rtol=1e-6)
    assert obs.full.dtype == jnp.float32 and len(obs.modules) == 2
    # At -3 in x, (-1, +1): vx stays -3, vy 2 -> 3.
    _, s, *_ = step(make_state((30.0, 44.0), (-3.0, 2.0)), action(-1, 1))
    assert_state(s, (27.0, 47.0), (-3.0, 3.0))
    # Decelerating from the cap is allowed.
    _, s, *_ = step(make_state((20.0, 45.0), (3.0, 0.0)), action(-1, 0))
    assert_state(s, (22.0, 45.0), (2.0, 0.0))


def test_rotated_accelerations_are_continuous_and_capped_per_component():
    left45 = DET.replace(noise_p_chosen=0.0, noise_p_left45=1.0)
    # (1, 0) rotated 45 degrees counter-clockwise is (0.707, 0.707) ...
    _, s, *_ = step(make_state((20.0, 45.0), (0.0, 0.0)), action(1, 0), left45)
    assert_state(s, (20 + R, 45 + R), (R, R))
    # ... (1, 1) is (0, 1.414): a rotation, not renormalised ...
    _, s, *_ = step(make_state((20.0, 45.0), (0.0, 0.0)), action(1, 1), left45)
    assert_state(s, (20.0, 45 + 2 * R), (0.0, 2 * R))
    # ... and 2.5 + 0.707 > 3 zeroes the x part while the y part applies.
    _, s, *_ = step(make_state((20.0, 45.0), (2.5, 0.0)), action(1, 0), left45)
    assert_state(s, (22.5, 45 + R), (2.5, R))


def test_collision_projects_onto_wall_and_slides_along_it():
    # Into the left outer wall: end point (-1.5, 23) is projected to (0, 23); each velocity
    # component loses one unit of magnitude keeping its sign.
    p0 = (0.5, 20.0)
    _, s, r, term, _, info = step(make_state(p0, (-2.0, 3.0)), action(0, 0))
    assert_state(s, (0.0, 23.0), (-1.0, 2.0))
    assert bool(info["collided"]) and not term
    assert r == pytest.approx(-1.0 - 5.0 + SCALE * swept(p0, (0.0, 23.0)), abs=1e-4)
    # FinishRace gets the lap shaping too (finish_module_shaping_scale, a documented deviation).
    np.testing.assert_allclose(
        np.asarray(info["module_rewards"]), [-1.0 + SCALE * swept(p0, (0.0, 23.0)), -8.0], atol=1e-4
    )
    assert info["module_rewards"].dtype == jnp.float32
    # Not steering away: it collides again and keeps slipping up the wall ...
    _, s, _, _, _, info = step(s, action(0, 0))
    assert_state(s, (0.0, 25.0), (0.0, 1.0))
    assert bool(info["collided"])
    # ... until no velocity points into the wall: sliding along it is no collision.
    _, s, r, _, _, info = step(s, action(0, 0))
    assert_state(s, (0.0, 26.0), (0.0, 1.0))
    assert not bool(info["collided"])
    np.testing.assert_allclose(
        np.asarray(info["module_rewards"]), [-1.0 + SCALE * swept((0.0, 25.0), (0.0, 26.0)), -1.0], atol=1e-4
    )
    assert r == pytest.approx(-1.0 + SCALE * swept((0.0, 25.0), (0.0, 26.0)), abs=1e-4)


def test_outer_and_inner_corners():
    # Right wall hit at t = 2/3 (y = 48); the remaining y motion slides up to (50, 49).
    _, s, _, _, _, info = step(make_state((48.0, 46.0), (3.0, 3.0)), action(0, 0))
    assert_state(s, (50.0, 49.0), (2.0, 2.0))
    assert bool(info["collided"])
    # Into the top-right corner: stops in it.
    _, s, *_ = step(make_state((49.0, 49.0), (3.0, 3.0)), action(0, 0))
    assert_state(s, (50.0, 50.0), (2.0, 2.0))
    # (7, 9.5) -> (10, 6.5) ends on the track but cuts the inner square's corner (8, 8): it hits
    # the left face at (8, 8.5) and slides down to (8, 6.5).
    _, s, _, _, _, info = step(make_state((7.0, 9.5), (3.0, -3.0)), action(0, 0))
    assert_state(s, (8.0, 6.5), (2.0, -2.0))
    assert bool(info["collided"])


def test_cannot_pass_the_barrier():
    # From the start line backwards into the barrier's right face.
    _, s, _, term, _, info = step(make_state((26.0, 4.0), (-3.0, 0.0)), action(-1, 0))
    assert_state(s, (25.05, 4.0), (-2.0, 0.0))
    assert bool(info["collided"]) and not term
    # Along the outer wall (y = 0) from the left: the barrier reaches past the wall.
    _, s, _, _, _, info = step(make_state((23.0, 0.0), (3.0, 0.0)), action(0, 0))
    assert_state(s, (24.95, 0.0), (2.0, 0.0))
    # Diagonally under the inner square: hits its bottom face at (24.5, 8), slides right into
    # the barrier.
    _, s, _, _, _, info = step(make_state((24.0, 7.5), (3.0, 3.0)), action(0, 0))
    assert_state(s, (24.95, 8.0), (2.0, 2.0))
    assert bool(info["collided"])


def test_finish_counts_only_after_a_lap():
    p0, q = (22.5, 4.0), (24.5, 4.0)
    shaping = SCALE * swept(p0, q)
    # Crossing the finish line without a lap of progress: nothing happens.
    _, s, r, term, trunc, info = step(make_state(p0, (2.0, 0.0), progress=0.0), action(0, 0))
    assert not term and not trunc
    assert_state(s, q, (2.0, 0.0))
    assert r == pytest.approx(-1.0 + shaping, abs=1e-4)
    np.testing.assert_allclose(np.asarray(info["module_rewards"]), [-1.0 + shaping, -1.0], atol=1e-4)
    # The same step after a lap: finish reward in the global and the FinishRace rewards.
    lap = 2 * math.pi - 0.2
    _, s, r, term, trunc, info = step(make_state(p0, (2.0, 0.0), progress=lap, time=90), action(0, 0))
    assert term and not trunc and bool(info["finished"])
    assert r == pytest.approx(-1.0 + 20.0 + shaping, abs=1e-4)
    np.testing.assert_allclose(np.asarray(info["module_rewards"]), [-1.0 + 15.0 + shaping, -1.0], atol=1e-4)
    final = np.asarray(info["final_observation"].full)
    np.testing.assert_allclose(final, [24.5 / 50, 0.08, 2 / 3, 0.0], rtol=1e-6)
    # gymnax auto-reset: the returned state is a fresh start.
    assert int(s.time) == 0 and float(s.position[0]) == 26.0
    # Touching the finish line and then hitting the barrier in one step: both count.
    _, _, r, term, _, info = step(make_state((23.0, 4.0), (3.0, 0.0), progress=lap), action(0, 0))
    assert term and bool(info["collided"])
    assert r == pytest.approx(-1.0 - 5.0 + 20.0 + SCALE * swept((23.0, 4.0), (24.95, 4.0)), abs=1e-4)


def test_truncation_at_the_step_cap_is_not_termination():
    params = DET.replace(max_steps_in_episode=3)
    s = make_state((26.0, 4.0), (0.0, 0.0))  # as reset leaves it
    for t in range(1, 4):
        _, s, _, term, trunc, _ = step(s, action(1, 0), params)
        assert not term
        assert trunc == (t == 3)
    assert int(s.time) == 0  # auto-reset after the truncated step


# --- statistics, settings, transformations -------------------------------------------------


def test_execution_noise_distribution():
    calls = 100  # 102,400 samples
    rng = np.random.default_rng(1)
    at_rest = make_state((20.0, 45.0), (0.0, 0.0))
    state = jax.tree.map(lambda x: np.broadcast_to(np.asarray(x), (N,) + x.shape), at_rest)
    acts = np.full(N, int(action(1, 0)), np.int32)
    v = np.concatenate([np.asarray(VSTEP(random_keys(rng), state, acts, DEFAULT)[1].velocity) for _ in range(calls)])
    n = len(v)
    outcomes = {  # intended (1, 0): chosen, +-45 degrees, +-90 degrees, nothing
        (1.0, 0.0): 0.90,
        (R, R): 0.03,
        (R, -R): 0.03,
        (0.0, 1.0): 0.01,
        (0.0, -1.0): 0.01,
        (0.0, 0.0): 0.02,
    }
    total = 0
    for vec, p in outcomes.items():
        count = int(np.sum(np.all(np.abs(v - np.asarray(vec)) < 1e-5, axis=1)))
        total += count
        se = math.sqrt(p * (1 - p) / n)
        assert abs(count / n - p) < 5 * se, (vec, count / n, p)
    assert total == n  # nothing else ever happens


def test_reward_settings_are_table_1():
    table1 = [  # paper Table 1: finish reward, time penalty | collision penalty, time reward
        (15, -1, -8, -1),
        (15, -1, -20, -1),
        (15, -1, -25, -3),
        (15, -1, -25, -2),
        (15, -1, -30, -5),
    ]
    names = (
        "finish_module_finish_reward",
        "finish_module_time_penalty",
        "collision_module_collision_penalty",
        "collision_module_time_reward",
    )
    assert [tuple(row[k] for k in names) for row in REWARD_SETTINGS] == table1
    stacked = envs.reward_settings("racetrack")
    for i, name in enumerate(names):
        leaf = np.asarray(getattr(stacked, name))
        assert leaf.shape == (5,)
        np.testing.assert_array_equal(leaf, [row[i] for row in table1])
    three = envs.reward_settings("racetrack", 3)
    assert tuple(float(getattr(three, k)) for k in names) == table1[2]
    # Defaults are setting 1; the global rewards are Table 4's.
    assert tuple(getattr(DEFAULT, k) for k in names) == table1[0]
    assert (DEFAULT.finish_reward, DEFAULT.collision_penalty, DEFAULT.time_penalty) == (20, -5, -1)
    # The stacked settings vmap straight into step: module rewards per setting, same global.
    stacked = stacked.replace(noise_p_chosen=jnp.ones(5), noise_p_left45=jnp.zeros(5))
    crash = make_state((0.5, 20.0), (-2.0, 3.0))
    vstep = jax.jit(jax.vmap(ENV.step, in_axes=(None, None, None, 0)))
    _, _, r, _, _, info = vstep(KEY, crash, action(0, 0), stacked)
    np.testing.assert_array_equal(np.asarray(info["module_rewards"])[:, 1], [row[2] for row in table1])
    # FinishRace: time penalty + the same shaping as the global reward (which also has the -5).
    np.testing.assert_allclose(np.asarray(info["module_rewards"])[:, 0], np.asarray(r) + 5.0, atol=1e-5)
    assert np.all(np.asarray(r) == np.asarray(r)[0])


def random_keys(rng: np.random.Generator, n: int = N) -> np.ndarray:
    """Raw threefry keys drawn on the host, so that no eager jax.random op needs compiling."""
    return rng.integers(0, 2**32, size=(n, 2), dtype=np.uint32)


def test_jit_matches_disable_jit():
    rng = np.random.default_rng(2)
    step_keys, actions = random_keys(rng, 4), rng.integers(0, 9, size=4).astype(np.int32)
    start = make_state((44.0, 4.0), (3.0, -2.0))  # heads for a collision first

    def run():
        s, out = start, []
        for k, a in zip(step_keys, actions):
            _, s, r, term, trunc, info = ENV.step(k, s, a, DEFAULT)
            out.append((s, r, term, trunc, info["module_rewards"], info["collided"]))
        return out

    compiled = run()
    with jax.disable_jit():
        eager = run()
    assert any(bool(o[-1]) for o in compiled)  # the sequence exercises a collision
    for a, b in zip(jax.tree.leaves(compiled), jax.tree.leaves(eager)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-5)


def test_vmap_matches_single_env_and_stays_on_track():
    rng = np.random.default_rng(3)
    _, state = VRESET(jax.random.split(jax.random.PRNGKey(3), N), DEFAULT)
    positions, progress = [], []
    for _ in range(200):
        acts = rng.integers(0, 9, size=N).astype(np.int32)
        state = VSTEP(random_keys(rng), state, acts, DEFAULT)[1]
        positions.append(np.asarray(state.position))
        progress.append(np.asarray(state.progress))
    pos, progress = np.stack(positions), np.stack(progress)
    # Invariants over 200k random steps: inside the outer square, never inside the inner square
    # or the barrier, and the progress stays within one lap (the barrier cannot be crossed).
    x, y = pos[..., 0], pos[..., 1]
    assert np.all((x >= 0) & (x <= 50) & (y >= 0) & (y <= 50))
    assert not np.any((x > 8) & (x < 42) & (y > 8) & (y < 42))
    assert not np.any((x > 24.95) & (x < 25.05) & (y < 8))
    assert progress.min() > -0.2 and progress.max() < 2 * math.pi

    # One more step: batched vs one env at a time through the jitted single-env step.
    keys, acts = random_keys(rng), rng.integers(0, 9, size=N).astype(np.int32)
    batched = jax.tree.map(np.asarray, VSTEP(keys, state, acts, DEFAULT))
    state = jax.tree.map(np.asarray, state)
    for i in range(N):
        one = ENV.step(keys[i], jax.tree.map(lambda x, i=i: x[i], state), acts[i], DEFAULT)
        for a, b in zip(jax.tree.leaves(one), jax.tree.leaves(batched)):
            np.testing.assert_allclose(np.asarray(a), b[i], atol=1e-6)


# --- API checks -----------------------------------------------------------------------------


def test_render_writes_png(tmp_path):
    state = make_state((46.0, 20.0), (0.0, 3.0), progress=1.2, time=17)
    path = render(state, DEFAULT, str(tmp_path / "track.png"))
    assert path == str(tmp_path / "track.png")
    with open(path, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    assert envs.render("racetrack", state, DEFAULT, str(tmp_path / "b.png")).endswith("b.png")
    with pytest.raises(ValueError, match="one state"):
        render(jax.tree.map(lambda x: jnp.stack([x, x]), state), DEFAULT, str(tmp_path / "c.png"))

"""Qbert: reward decomposition, FFI stepping vs a plain ALE loop, reset-step masking, API."""

from __future__ import annotations

import builtins
import sys

import pytest

from tests.optional import require

require("ale_py", "pip install '.[atari]'")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import envs  # noqa: E402
from envs import qbert  # noqa: E402
from envs.qbert_rewards import BONUS_LOOKBACK, EVENT_COLUMNS, NO_RUN, decompose, event_counts, score_parts  # noqa: E402

LIFE, COLOR, DISC, GREEN = range(4)
PARAMS = qbert.EnvParams()  # setting 1: death -10, time +1, cube 5, level 20, disc 10, green 10


# -- reward decomposition on synthetic streams ------------------------------------------------


STREAM_LEN = 96  # streams are padded to one length so the scan compiles once


def run_stream(scores, lives=None, terminated=None, truncated=None, params=PARAMS, totals=False):
    """Drive the env's pure step bookkeeping (`qbert.transition`) over one synthetic game; with `totals`, also
    the state's `event_totals` at the end of the (zero-padded) stream."""
    t = len(scores)
    length = max(t, STREAM_LEN)
    pad = lambda x, fill: np.concatenate([np.asarray(x), np.full(length - t, fill)])  # noqa: E731
    lives = np.full(t, 4) if lives is None else np.asarray(lives)
    scores = pad(scores, 0).astype(np.int32)
    lives = pad(lives, lives[-1]).astype(np.int32)
    terminated = pad(np.zeros(t) if terminated is None else terminated, 0).astype(bool)
    truncated = pad(np.zeros(t) if truncated is None else truncated, 0).astype(bool)
    (reward, mods, events, is_reset), event_totals = _scan_stream(scores, lives, terminated, truncated, params)
    out = jax.tree.map(lambda x: np.asarray(x)[:t], (reward, mods, events, is_reset))
    return (*out, np.asarray(event_totals)) if totals else out


@jax.jit
def _scan_stream(scores, lives, terminated, truncated, params):
    state = qbert.QbertState(
        handle=jnp.zeros(8, jnp.uint8),
        frames=jnp.zeros((1, 1, 1, 1), jnp.uint8),
        lives=jnp.full(1, 4, jnp.int32),
        prev_done=jnp.zeros(1, bool),
        score_history=jnp.zeros((1, BONUS_LOOKBACK), jnp.int32),
        episode_return=jnp.zeros(1, jnp.float32),
        time=jnp.zeros(1, jnp.int32),
        bonus_run=jnp.full(1, NO_RUN, jnp.int32),
        event_totals=jnp.zeros(len(EVENT_COLUMNS), jnp.float32),
    )

    def body(state, x):
        score, live, term, trunc = (v[None] for v in x)
        _, state, reward, _, _, info = qbert.transition(state, state.frames, score, term, trunc, live, params)
        return state, (
            reward[0],
            info["module_rewards"][0],
            jax.tree.map(lambda e: e[0], info["events"]),
            info["is_reset_step"][0],
        )

    state, out = jax.lax.scan(body, state, (scores, lives, terminated, truncated))
    return out, state.event_totals


def test_score_parts_of_every_value_seen():
    cubes, coily, sam, hundreds, leftover = map(np.asarray, score_parts(jnp.array([0, 25, 100, 300, 325, 500, 525])))
    np.testing.assert_array_equal(cubes, [0, 1, 0, 0, 1, 0, 1])
    np.testing.assert_array_equal(coily, [0, 0, 0, 0, 0, 1, 1])
    np.testing.assert_array_equal(sam, [0, 0, 0, 1, 1, 0, 0])
    np.testing.assert_array_equal(hundreds, [0, 0, 1, 0, 0, 0, 0])
    np.testing.assert_array_equal(leftover, 0)
    # any other amount is unexplained as a whole: a 50 is not two cubes, a 125 not a cube and a 100
    parts = np.asarray(score_parts(jnp.array([50, 75, 125, 150, 200, 350, 600, 3100, 10])))
    np.testing.assert_array_equal(parts[:4], 0)
    np.testing.assert_array_equal(parts[4], [50, 75, 125, 150, 200, 350, 600, 3100, 10])


def test_cubes_sam_and_coily():
    scores = [25, 0, 0, 0, 0, 325, 0, 0, 0, 0, 525, 0, 300, 0, 0, 0, 500]
    reward, mods, events, _ = run_stream(scores)
    np.testing.assert_array_equal(reward, scores)  # the global reward is the unclipped score
    np.testing.assert_array_equal(events.cubes, [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(events.sam, np.isin(scores, [300, 325]))
    np.testing.assert_array_equal(events.coily, np.isin(scores, [500, 525]))
    np.testing.assert_array_equal(mods[:, COLOR], 5.0 * events.cubes)
    np.testing.assert_array_equal(mods[:, DISC], 10.0 * events.coily)
    np.testing.assert_array_equal(mods[:, GREEN], 10.0 * events.sam)
    np.testing.assert_array_equal(mods[:, LIFE], 1.0)  # survived every step
    assert events.green_ball.sum() == events.bonus_tick.sum() == events.level_complete.sum() == 0


def test_isolated_hundred_is_the_green_ball():
    # no 25/100 in the 3 steps before: the green ball, even 4 steps after a cube
    scores = [0, 0, 100, 0, 0, 0, 25, 0, 0, 0, 100]
    _, mods, events, _ = run_stream(scores)
    np.testing.assert_array_equal(np.nonzero(events.green_ball)[0], [2, 10])
    assert events.bonus_tick.sum() == 0 and events.level_complete.sum() == 0
    np.testing.assert_array_equal(mods[[2, 10], GREEN], 10.0)
    assert mods[:, COLOR].sum() == 5.0


def test_level_bonus_is_31_ticks_after_the_last_cube():
    # last cube, a short pause, then 31 +100 ticks with gaps of up to 2 steps, then a green ball
    ticks = []
    for i in range(31):
        ticks += [100] + [0] * (i % 3)
    scores = [25, 0, 0] + ticks + [0, 0, 0, 0] + [100]
    reward, mods, events, _, totals = run_stream(scores, totals=True)
    assert events.bonus_tick.sum() == 31
    assert events.level_complete.sum() == 1
    # the first tick (step 3, two steps after the cube) is held: the green ball or a bonus? The second
    # (step 4) says bonus: the level is complete there, and both ticks are counted there.
    assert events.bonus_tick[3] == 0 and events.green_ball[3] == 0 and np.all(mods[3, 1:] == 0)
    assert events.level_complete[4] == 1 and events.bonus_tick[4] == 2
    assert events.green_ball.sum() == 1 and events.green_ball[-1] == 1
    np.testing.assert_array_equal(mods[:, COLOR].sum(), 5.0 + 20.0)  # one cube + one completion
    assert mods[4, COLOR] == 20.0
    assert mods[:, GREEN].sum() == 10.0  # only the final green ball
    assert reward.sum() == 25 + 3100 + 100  # the global reward still counts every tick
    np.testing.assert_array_equal(totals, [1, 1, 31, 0, 0, 1, 0, 0])  # EVENT_COLUMNS' order


def test_fifty_seventy_five_and_other_amounts_are_unexplained_not_cubes():
    # a 50 or 75 is not two or three cubes, a 3100 in one step not a bonus, a 125 not a cube and a 100: each is
    # unexplained as a whole, pays no module and counts as no cube for the bonus rule (the 100 at step 1)
    scores = [50, 100, 0, 0, 0, 75, 0, 0, 0, 0, 3100, 0, 0, 0, 0, 125]
    reward, mods, events, _, totals = run_stream(scores, totals=True)
    np.testing.assert_array_equal(reward, scores)  # the global reward is the score all the same
    np.testing.assert_array_equal(np.nonzero(events.unexplained)[0], [0, 5, 10, 15])
    np.testing.assert_array_equal(events.unexplained[[0, 5, 10, 15]], [50, 75, 3100, 125])
    assert events.cubes.sum() == 0 and mods[:, COLOR].sum() == 0 and mods[:, DISC].sum() == 0
    np.testing.assert_array_equal(np.nonzero(events.green_ball)[0], [1])  # 50 is no cube: the ball is paid at once
    np.testing.assert_array_equal(mods[:, GREEN], 10.0 * (np.arange(16) == 1))
    np.testing.assert_array_equal(mods[:, LIFE], 1.0)
    np.testing.assert_array_equal(totals, [0, 0, 0, 0, 0, 1, 0, 50 + 75 + 3100 + 125])


def test_green_ball_1_to_3_steps_after_a_cube_is_held_then_paid_never_a_level():
    # a 100 one, two and three steps after a cube: the green ball or a level's first bonus tick? It is held
    # and, no second 100 coming within 3 steps, paid as the green ball 3 steps after the catch
    scores = [25, 100, 0, 0, 0, 0, 0, 25, 0, 100, 0, 0, 0, 0, 0, 25, 0, 0, 100, 0, 0, 0, 0, 0]
    _, mods, events, _, totals = run_stream(scores, totals=True)
    assert events.level_complete.sum() == 0 and events.bonus_tick.sum() == 0
    np.testing.assert_array_equal(np.nonzero(events.green_ball)[0], [4, 12, 21])
    np.testing.assert_array_equal(np.nonzero(mods[:, GREEN])[0], [4, 12, 21])
    np.testing.assert_array_equal(mods[[4, 12, 21], GREEN], 10.0)
    np.testing.assert_array_equal(np.nonzero(mods[:, COLOR])[0], [0, 7, 15])  # the cubes, 5 each, no completion
    assert mods[:, COLOR].sum() == 15.0
    np.testing.assert_array_equal(totals, [3, 0, 0, 0, 0, 3, 0, 0])
    # the episode ends while the 100 is held: it is the green ball, paid on that last step (a death, or a
    # time-limit end that is no death); the reset step after a game over pays nothing
    _, mods, events, is_reset = run_stream([25, 100, 0, 0], lives=[4, 4, 3, 4], terminated=[0, 0, 1, 0])
    np.testing.assert_array_equal(events.green_ball, [0, 0, 1, 0])
    np.testing.assert_array_equal(mods[:, GREEN], [0, 0, 10, 0])
    np.testing.assert_array_equal(mods[:, LIFE], [1, 1, -10, 0])
    assert is_reset[3] and events.level_complete.sum() == 0
    _, mods, events, _ = run_stream([25, 0, 100, 0], truncated=[0, 0, 1, 0])
    np.testing.assert_array_equal(events.green_ball, [0, 0, 1, 0])  # caught and decided on the last step
    np.testing.assert_array_equal(mods[:, GREEN], [0, 0, 10, 0])
    np.testing.assert_array_equal(mods[:3, LIFE], 1.0)


def test_a_green_ball_just_before_a_levels_last_cube_leaves_the_level_counted():
    # green ball (no cube before it: paid at once), the level's last cube, then the bonus: its first tick sees
    # the ball and the cube in its look-back, is held as any 100 after a cube, and the second tick completes
    scores = [100, 25, 0, 100, 100, 0, 100, 0, 0, 0, 0]
    _, mods, events, _ = run_stream(scores)
    np.testing.assert_array_equal(events.green_ball, 1.0 * (np.arange(11) == 0))
    np.testing.assert_array_equal(events.level_complete, 1.0 * (np.arange(11) == 4))
    np.testing.assert_array_equal(events.bonus_tick[[3, 4, 6]], [0, 2, 1])
    np.testing.assert_array_equal(mods[:, COLOR][[1, 4]], [5.0, 20.0])
    assert mods[:, GREEN].sum() == 10.0


def test_sam_or_coily_with_a_cube_count_the_cube():
    # 325 = a cube and Sam, 525 = a cube and Coily: the cube is paid and is a cube for the bonus rule (the 100
    # at step 1 is held, then paid at step 4); the 100 at step 10 has no cube in its 3 steps: paid at once
    scores = [325, 100, 0, 0, 0, 0, 525, 0, 0, 0, 100]
    _, mods, events, _, totals = run_stream(scores, totals=True)
    np.testing.assert_array_equal(np.nonzero(events.cubes)[0], [0, 6])
    np.testing.assert_array_equal(np.nonzero(events.sam)[0], [0])
    np.testing.assert_array_equal(np.nonzero(events.coily)[0], [6])
    np.testing.assert_array_equal(np.nonzero(events.green_ball)[0], [4, 10])
    np.testing.assert_array_equal(np.nonzero(mods[:, COLOR])[0], [0, 6])
    np.testing.assert_array_equal(mods[[0, 6], COLOR], 5.0)
    np.testing.assert_array_equal(np.nonzero(mods[:, DISC])[0], [6])
    np.testing.assert_array_equal(np.nonzero(mods[:, GREEN])[0], [0, 4, 10])
    assert events.level_complete.sum() == 0 and events.unexplained.sum() == 0
    np.testing.assert_array_equal(totals, [2, 0, 0, 1, 1, 2, 0, 0])


def test_event_counts_sum_every_game():
    events, _ = decompose(
        jnp.array([25, 525, 50, 0]),
        jnp.zeros((4, BONUS_LOOKBACK), jnp.int32),
        jnp.zeros(4, jnp.int32),
        jnp.full(4, 4),
        jnp.array([4, 4, 4, 3]),
        jnp.zeros(4, bool),
        jnp.zeros(4, bool),
    )
    np.testing.assert_array_equal(event_counts(events), [2, 0, 0, 1, 0, 0, 1, 50])
    assert [c for c, _ in EVENT_COLUMNS] == list(qbert.Qbert.event_columns)


def test_life_loss_and_game_over():
    lives = [4, 4, 3, 3, 3, 2, 2, 1, 1, 0, 4, 4]
    terminated = [0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0]
    reward, mods, events, is_reset, totals = run_stream(np.zeros(12), lives, terminated, totals=True)
    # lives drop at steps 2, 5, 7 and 9 (9 is also the game over: one penalty, not two)
    np.testing.assert_array_equal(np.nonzero(events.life_lost)[0], [2, 5, 7, 9])
    np.testing.assert_array_equal(mods[[2, 5, 7, 9], LIFE], -10.0)
    np.testing.assert_array_equal(mods[[0, 1, 3, 4, 6, 8, 11], LIFE], 1.0)
    # step 10 is ALE's auto-reset step: lives jump back to 4, everything is zero and flagged
    np.testing.assert_array_equal(is_reset, np.arange(12) == 10)
    np.testing.assert_array_equal(mods[10], 0.0)
    assert events.life_lost[10] == 0
    np.testing.assert_array_equal(totals, [0, 0, 0, 0, 0, 0, 4, 0])  # events_lives_lost: 4


def test_reset_step_is_masked_and_history_cleared():
    # the game ends on a cube (25); a 100 soon after the reset must not become a bonus tick
    scores = [0, 25, 525, 0, 100, 0]  # ALE scores a reset step 0; the 525 checks the mask anyway
    terminated = [0, 1, 0, 0, 0, 0]
    truncated = [0, 0, 0, 0, 0, 0]
    lives = [4, 3, 4, 4, 4, 4]
    reward, mods, events, is_reset = run_stream(scores, lives, terminated, truncated)
    np.testing.assert_array_equal(is_reset, [0, 0, 1, 0, 0, 0])
    assert reward[2] == 0 and np.all(mods[2] == 0)
    # truncation ends an episode too: the step after it is a reset step
    _, mods_t, _, is_reset_t = run_stream([0, 0, 0], truncated=[0, 1, 0])
    np.testing.assert_array_equal(is_reset_t, [0, 0, 1])
    assert mods_t[1, LIFE] == 1.0  # a time-limit end is no death
    assert events.cubes[2] == events.coily[2] == 0
    # history restarts at the reset step: the 100 at step 4 does not see the 25/525 before it
    assert events.green_ball[4] == 1 and events.bonus_tick.sum() == 0


def test_module_rewards_follow_each_reward_setting():
    settings = envs.reward_settings("qbert")
    assert settings.death_penalty.shape == (5,)
    events, _ = decompose(
        jnp.array([525, 0]),
        jnp.zeros((2, BONUS_LOOKBACK), jnp.int32),
        jnp.zeros(2, jnp.int32),
        jnp.array([4, 4]),
        jnp.array([4, 3]),
        jnp.array([False, False]),
        jnp.array([False, False]),
    )
    from envs.qbert_rewards import module_rewards

    mods = np.asarray(jax.vmap(module_rewards, in_axes=(None, 0))(events, settings))
    assert mods.shape == (5, 2, 4)
    np.testing.assert_array_equal(mods[:, 0, COLOR], [5, 5, 25, 5, 5])
    np.testing.assert_array_equal(mods[:, 0, DISC], [10, 10, 10, 50, 10])
    np.testing.assert_array_equal(mods[:, 1, LIFE], [-10, -50, -10, -10, -10])
    np.testing.assert_array_equal(mods[:, 0, LIFE], [1, 5, 1, 1, 1])


def test_each_event_pays_the_module_the_published_tables_name():
    """envs.qbert_rewards.PAYS (the event tables' "pays the module" column) against module_rewards itself: one
    event at a time, with no survival reward, moves exactly the module PAYS names (or none)."""
    from envs.qbert_rewards import PAYS, QbertEvents, module_rewards

    names = ("life", "color_transition", "disc", "green")  # module_rewards' order
    fields = [f for _, f in EVENT_COLUMNS]
    params = PARAMS.replace(time_reward=0.0)
    for field in fields:
        events = QbertEvents(**{f: jnp.float32(f == field) for f in fields})
        paid = [n for n, r in zip(names, np.asarray(module_rewards(events, params))) if r != 0]
        assert paid == ([PAYS[field]] if field in PAYS else []), field
    assert set(PAYS) <= set(fields)


# A real game: 1200 steps (frameskip 4) of a look-ahead search agent on ALE Qbert (seed 3),
# which cleared levels 1 and 2 (21 cubes each) and started level 3's bonus without losing a
# life. Nonzero scores only, as step:score.
RECORDED_GAME = """
44:25 56:25 64:25 66:300 71:25 79:25 86:25 94:25 101:25 110:25 118:25 125:25 133:25 140:25
163:25 244:25 251:25 259:25 268:25 284:25 304:25 461:25 463:100 465:100 466:100 467:100 468:100
470:100 471:100 472:100 473:100 475:100 476:100 477:100 478:100 480:100 481:100 482:100 483:100
485:100 486:100 487:100 488:100 490:100 491:100 492:100 493:100 495:100 496:100 497:100 498:100
500:100 501:100 509:25 518:25 525:25 533:25 540:25 549:25 556:25 571:25 601:25 611:25 620:25
628:25 635:25 643:25 650:25 658:25 665:25 698:25 723:25 738:25 745:25 747:100 748:100 750:100
751:100 752:100 753:100 755:100 756:100 757:100 758:100 760:100 761:100 762:100 763:100 765:100
766:100 767:100 768:100 770:100 771:100 772:100 773:100 775:100 776:100 777:100 778:100 780:100
781:100 782:100 783:100 785:100 794:25 803:25 810:25 818:25 825:25 833:25 840:25 852:100 864:25
871:25 879:25 888:25 898:25 905:25 913:25 921:25 929:25 936:25 953:25 960:25 1000:25 1101:500
1190:25 1192:100 1193:100 1195:100 1196:100 1197:100 1198:100
"""


def test_recorded_game_decomposes_as_played():
    scores = np.zeros(1200, np.int32)
    for item in RECORDED_GAME.split():
        step, score = map(int, item.split(":"))
        scores[step] = score
    reward, mods, events, _, totals = run_stream(scores, totals=True)
    np.testing.assert_array_equal(np.nonzero(events.level_complete)[0], [465, 748, 1193])  # each bonus's 2nd tick
    assert events.bonus_tick.sum() == 31 + 31 + 6  # two full bonuses and the start of a third
    np.testing.assert_array_equal(np.nonzero(events.green_ball)[0], [852])  # 12 steps after a cube
    np.testing.assert_array_equal(np.nonzero(events.sam)[0], [66])
    np.testing.assert_array_equal(np.nonzero(events.coily)[0], [1101])
    assert events.cubes.sum() == 21 + 21 + 21
    assert events.unexplained.sum() == 0 and events.life_lost.sum() == 0
    assert mods[:, COLOR].sum() == 5 * 63 + 20 * 3
    assert mods[:, GREEN].sum() == 10 * 2 and mods[:, DISC].sum() == 10
    assert reward.sum() == scores.sum() == 9275
    np.testing.assert_array_equal(totals, [63, 3, 68, 1, 1, 1, 0, 0])


# -- the real games -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def env2():
    env, params = envs.make("qbert", num_envs=2)
    yield env, params
    env.close()


def python_loop(seeds, paper_actions, sticky=0.0):
    """Reference: AtariVectorEnv stepped from Python with numpy actions."""
    from ale_py import AtariVectorEnv

    vec = AtariVectorEnv("qbert", num_envs=len(seeds), reward_clipping=False, repeat_action_probability=sticky)
    frames0, info0 = vec.reset(seed=np.asarray(seeds, np.int32))
    table = np.asarray(qbert.MINIMAL_ACTION_INDEX, np.int32)
    out = {"frames": [], "reward": [], "lives": [], "done": []}
    for a in paper_actions:
        frames, reward, terminated, truncated, info = vec.step(table[a])
        out["frames"].append(frames)
        out["reward"].append(reward)
        out["lives"].append(info["lives"])
        out["done"].append(terminated | truncated)
    vec.close()
    return frames0, {k: np.stack(v) for k, v in out.items()}


# (sticky, steps): with these seeds both games end near step 285, so 320 steps cover the
# game over and ALE's reset step; at 0.5 the sticky games already differ from the plain ones.
@pytest.mark.parametrize("sticky, steps", [(0.0, 320), (0.5, 160)])
def test_jitted_scan_matches_python_ale_loop(sticky, steps):
    n = 2
    env = qbert.Qbert(num_envs=n, sticky_actions=sticky)
    params = env.default_params
    key = jax.random.key(7)
    actions = np.asarray(jax.random.randint(jax.random.key(1), (steps, n), 0, 5), np.int32)

    @jax.jit
    def rollout(key, actions):
        obs, state = env.reset(key, params)

        def body(state, action):
            obs, state, reward, terminated, truncated, info = env.step(key, state, action, params)
            return state, (
                obs.full,
                reward,
                info["lives"],
                terminated | truncated,
                info["is_reset_step"],
                info["module_rewards"],
            )

        return obs.full, jax.lax.scan(body, state, actions)[1]

    frames0, (frames, reward, lives, done, is_reset, mods) = jax.tree.map(np.asarray, rollout(key, actions))
    env.close()
    seeds = np.asarray(env.reset_seeds(key))
    ref0, ref = python_loop(seeds, actions, sticky)

    np.testing.assert_array_equal(frames0, ref0.transpose(0, 2, 3, 1))
    np.testing.assert_array_equal(frames, ref["frames"].transpose(0, 1, 3, 4, 2))
    np.testing.assert_array_equal(reward, ref["reward"])  # ALE scores a reset step 0 itself
    np.testing.assert_array_equal(lives, ref["lives"])
    np.testing.assert_array_equal(done, ref["done"])
    assert reward.sum() > 0
    if sticky:
        _, plain = python_loop(seeds, actions, 0.0)
        assert not np.array_equal(plain["frames"], ref["frames"]), "sticky_actions did not reach ALE"
        return
    assert (done.sum(axis=0) == 1).all(), "every game should end once"
    # the step after each done is the reset step, and only those
    expected_reset = np.concatenate([np.zeros((1, n), bool), done[:-1]])
    np.testing.assert_array_equal(is_reset, expected_reset)
    assert np.all(mods[is_reset] == 0) and np.all(reward[is_reset] == 0)
    assert np.all(lives[is_reset] == 4)  # a fresh game
    np.testing.assert_array_equal(mods[done, LIFE], -10.0)  # the game over is a death


def test_api_shapes_dtypes_and_one_frame_array(env2, tmp_path):
    env, params = env2
    assert isinstance(params, qbert.EnvParams)
    assert env.module_names == ("life", "color_transition", "disc", "green")
    assert env.num_actions == 5 and env.num_modules == 4
    assert env.observation_space(params).shape == (84, 84, 4)
    obs, state = env.reset(jax.random.key(0), params)
    assert obs.full.shape == (2, 84, 84, 4) and obs.full.dtype == jnp.uint8
    assert all(m is obs.full for m in obs.modules) and obs.arbitrator is obs.full
    np.testing.assert_array_equal(state.lives, [4, 4])
    obs, state, reward, terminated, truncated, info = env.step(
        jax.random.key(1), state, jnp.array([1, 2], jnp.int32), params
    )
    assert obs.full.shape == (2, 84, 84, 4) and obs.full.dtype == jnp.uint8
    assert all(m is obs.full for m in obs.modules) and info["final_observation"] is obs
    assert info["module_rewards"].shape == (2, 4) and info["module_rewards"].dtype == jnp.float32
    assert reward.shape == terminated.shape == truncated.shape == info["is_reset_step"].shape == (2,)
    assert reward.dtype == jnp.float32 and terminated.dtype == jnp.bool_
    assert info["lives"].shape == (2,)
    path = qbert.render(state, params, str(tmp_path / "qbert.png"))
    assert open(path, "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    assert envs.render("qbert", state, params, str(tmp_path / "q2.png")).endswith("q2.png")


def test_eager_matches_jitted(env2):
    env, params = env2
    actions = np.asarray(jax.random.randint(jax.random.key(3), (5, 2), 0, 5), np.int32)

    def play():
        obs, state = env.reset(jax.random.key(5), params)
        out = []
        for a in actions:
            obs, state, reward, *_, info = env.step(jax.random.key(0), state, jnp.asarray(a), params)
            out.append((np.asarray(obs.full), np.asarray(reward), np.asarray(info["module_rewards"])))
        return out

    jitted = play()
    with jax.disable_jit():
        eager = play()
    for a, b in zip(jitted, eager):
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)


def test_bad_inputs_are_named(env2):
    env, params = env2
    _, state = env.reset(jax.random.key(0), params)
    with pytest.raises(ValueError, match="one action per game"):
        env.step(jax.random.key(0), state, jnp.array(1), params)
    with pytest.raises(ValueError, match="0..4"):
        env.step(jax.random.key(0), state, jnp.array([0, 5]), params)
    with pytest.raises(ValueError, match="integers"):
        env.step(jax.random.key(0), state, jnp.array([0.0, 1.0]), params)
    with pytest.raises(ValueError, match="vmap"):
        env.step(jax.random.key(0), state, jnp.array([0, 1]), envs.reward_settings("qbert"))
    with pytest.raises(ValueError, match="cannot be jax.vmap-ped"):
        jax.vmap(lambda a: env.step(jax.random.key(0), state, a, params)[2])(jnp.zeros((3, 2), jnp.int32))
    with pytest.raises(ValueError, match="Unknown qbert override"):
        envs.make("qbert", num_envs=1, frameskip=3)


# -- missing ale-py / ROM -----------------------------------------------------------------------


def test_missing_ale_py_names_the_install_command(monkeypatch):
    real_import = builtins.__import__

    def no_ale(name, *args, **kwargs):
        if name == "ale_py" or name.startswith("ale_py."):
            raise ModuleNotFoundError("No module named 'ale_py'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ale)
    for mod in [m for m in sys.modules if m == "ale_py" or m.startswith("ale_py.")]:
        monkeypatch.delitem(sys.modules, mod)
    with pytest.raises(ImportError, match=r'pip install "\.\[atari\]"'):
        envs.make("qbert", num_envs=2)


def test_missing_rom_names_the_install_command(monkeypatch):
    from ale_py import roms

    monkeypatch.setattr(roms, "get_rom_path", lambda name: None)
    with pytest.raises(FileNotFoundError, match=r"no Qbert ROM.*pip install \"\.\[atari\]\""):
        qbert.Qbert(num_envs=1)

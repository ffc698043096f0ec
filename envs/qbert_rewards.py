"""Qbert's module rewards, decomposed from the unclipped game score (pure JAX).

ALE gives one number per agent step (4 frames): the score gained. The paper's
four modules need to know *why* it was gained. At frameskip 4 the scores seen
are 25, 100, 300, 325, 500 and 525 (`KNOWN_SCORES`, with 0), which decompose as

* 25 for a cube turned to the target colour         -> ColorTransition
* 500 for luring Coily off the pyramid on a disc    -> Disc
* 300 for catching Sam                              -> Green
* 100 for catching the green ball                   -> Green
* 100 per end-of-level bonus tick                   -> ColorTransition (completion)
* 325 and 525: a cube and Sam, a cube and Coily, in the same step

**Unexplained points.** A step's score is explained only as a whole: any other
amount (a 50 or a 75, a 125, a 200, a 3100 in one step, ...) is no event at all
and its points go to `unexplained`, never to cubes or catches (the Life
module's reward does not depend on the score and is paid as usual).

**The end-of-level bonus** (3100) never arrives as one number: it is paid as 31
separate +100 ticks over about 39 steps (at most one empty step between two),
starting two steps after the level's last cube (its 25). So a 100 has three
readings, told apart by the previous `BONUS_LOOKBACK` steps and one number of
state per game (`bonus_run`: `NO_RUN`, `HELD`, `IN_BONUS`):

1. *continuing a run*: a 100 (held, or a bonus tick) occurred in the look-back
   and a run is open: a **bonus tick**. If the run's first 100 was still held,
   this second 100 confirms the bonus: the **level is complete** here (the
   completion reward is paid once, on a run's second tick) and the held 100 is
   counted as a bonus tick here too (`bonus_tick` is 2 on that step).
2. *right after a cube*: a 25 in the look-back, no run open: either the green
   ball caught just after a cube change or a level's first bonus tick, which
   this step cannot tell apart. The 100 is **held**: no event, no reward yet.
3. *otherwise*: the **green ball**, paid now.

A held 100 that no second 100 follows within `BONUS_LOOKBACK` steps was the
green ball: it is counted, and the Green module paid, on the step its run can no
longer go on (`BONUS_LOOKBACK` steps after the catch), or on the step the episode
ends, whichever comes first. So a green ball caught 1-3 steps after a cube is
paid late, never taken for a level, and a level needs two 100s in a row (each
within `BONUS_LOOKBACK` steps of the one before). A run closes, and `bonus_run`
goes back to `NO_RUN`, when its last 100 leaves the look-back or the episode
ends; the caller clears the history with it at every reset.

Everything is elementwise over any leading batch shape, so it runs inside
`jax.jit`, `lax.scan` and `jax.vmap` (e.g. one stream of events, five reward
settings: `jax.vmap(module_rewards, in_axes=(None, 0))(events, settings)`).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

BONUS_LOOKBACK = 3  # steps of score history the bonus-tick rule looks back over

CUBE_POINTS = 25
COILY_POINTS = 500
SAM_POINTS = 300
HUNDRED_POINTS = 100  # green ball or one end-of-level bonus tick
KNOWN_SCORES = (0, 25, 100, 300, 325, 500, 525)  # every other step score is unexplained

NO_RUN, HELD, IN_BONUS = 0, 1, 2  # `bonus_run`: no run open; one 100 held undecided; a level's bonus under way

# The per-epoch metrics of a Qbert run (`event_counts`): column -> `QbertEvents` field, summed over the games.
EVENT_COLUMNS = (
    ("events_cubes", "cubes"),
    ("events_levels", "level_complete"),
    ("events_bonus_ticks", "bonus_tick"),
    ("events_coily", "coily"),
    ("events_sam", "sam"),
    ("events_green_ball", "green_ball"),
    ("events_lives_lost", "life_lost"),
    ("events_unexplained", "unexplained"),
)

# The module each event pays in `module_rewards` (bonus ticks and unexplained score pay none): the published
# event tables' column (tests/test_qbert_rewards.py checks it against module_rewards itself).
PAYS = {
    "cubes": "color_transition",
    "level_complete": "color_transition",
    "coily": "disc",
    "sam": "green",
    "green_ball": "green",
    "life_lost": "life",
}


@struct.dataclass
class QbertEvents:
    """What happened in one step, as float32 counts (0/1 in practice; `bonus_tick` 2 where a bonus is confirmed)."""

    cubes: jax.Array  # cubes changed to the target colour (25 points each)
    coily: jax.Array  # Coily lured off the pyramid (500)
    sam: jax.Array  # Sam caught (300)
    green_ball: jax.Array  # green ball caught (a 100 that is not a bonus tick; a held one counted when decided)
    bonus_tick: jax.Array  # +100 ticks of the end-of-level bonus (a held first tick counted with the second)
    level_complete: jax.Array  # a run's second tick: the level was completed
    life_lost: jax.Array  # lives dropped or the game ended (terminated)
    unexplained: jax.Array  # points of a step score outside KNOWN_SCORES (no other event for that step)


def score_parts(score: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array, jax.Array]:
    """Split integer scores into (cubes, coily, sam, hundreds, unexplained).

    The first four are 0/1 counts, nonzero only for a score in `KNOWN_SCORES`;
    `unexplained` is the whole score (in points) of any other value, 0 otherwise.
    """
    score = jnp.asarray(score, jnp.int32)
    known = jnp.isin(score, jnp.asarray(KNOWN_SCORES, jnp.int32))
    cubes = known & (score % HUNDRED_POINTS == CUBE_POINTS)
    rest = score - CUBE_POINTS * cubes
    i32 = lambda x: jnp.asarray(x, jnp.int32)  # noqa: E731
    return (
        i32(cubes),
        i32(known & (rest == COILY_POINTS)),
        i32(known & (rest == SAM_POINTS)),
        i32(known & (rest == HUNDRED_POINTS)),
        jnp.where(known, 0, score),
    )


def decompose(
    score: jax.Array,
    score_history: jax.Array,
    bonus_run: jax.Array,
    prev_lives: jax.Array,
    lives: jax.Array,
    terminated: jax.Array,
    truncated: jax.Array,
) -> tuple[QbertEvents, jax.Array]:
    """The events behind one step's score, and the game's `bonus_run` after it.

    Args:
      score: int [...], this step's unclipped score.
      score_history: int [..., BONUS_LOOKBACK], the previous steps' scores, oldest first.
      bonus_run: int [...], `NO_RUN`, `HELD` or `IN_BONUS` before this step (the module docstring).
      prev_lives, lives: int [...], lives before and after the step.
      terminated, truncated: bool [...], the episode ended this step (a held 100 is decided then).
    """
    cubes, coily, sam, hundreds, unexplained = score_parts(score)
    h_cubes, _, _, h_hundreds, _ = score_parts(score_history)
    hundred = hundreds > 0
    recent_cube = jnp.any(h_cubes > 0, axis=-1)
    recent_hundred = jnp.any(h_hundreds > 0, axis=-1)
    # the look-back's latest 100 is its oldest step: a 100 after this step could no longer continue its run
    leaving = (h_hundreds[..., 0] > 0) & ~jnp.any(h_hundreds[..., 1:] > 0, axis=-1)
    held = bonus_run == HELD

    tick = hundred & (bonus_run != NO_RUN) & recent_hundred  # continues a run: a bonus tick
    hold = hundred & ~tick & recent_cube  # right after a cube: the green ball or a level's first tick
    ball_now = hundred & ~tick & ~recent_cube
    after = jnp.where(
        tick, IN_BONUS, jnp.where(hold, HELD, jnp.where(ball_now | (~hundred & leaving), NO_RUN, bonus_run))
    )
    ended = terminated | truncated
    held_ball = (held & ~hundred & leaving) | ((after == HELD) & ended)  # a held 100 that was the green ball
    after = jnp.where(ended | held_ball, NO_RUN, after).astype(jnp.int32)

    life_lost = (lives < prev_lives) | terminated
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    events = QbertEvents(
        cubes=f32(cubes),
        coily=f32(coily),
        sam=f32(sam),
        green_ball=f32(ball_now) + f32(held_ball),
        bonus_tick=f32(tick) * (1.0 + f32(held)),
        level_complete=f32(tick & held),
        life_lost=f32(life_lost),
        unexplained=f32(unexplained),
    )
    return events, after


def module_rewards(events: QbertEvents, params: Any, valid: jax.Array | None = None) -> jax.Array:
    """Local rewards [..., 4] in the order (life, color_transition, disc, green).

    `params` is anything with the reward fields of `envs.qbert.EnvParams`
    (death_penalty, time_reward, transition_reward, completion_reward,
    luring_reward, caught_reward). Where `valid` is False (ALE's auto-reset
    steps) every module reward is 0, the Life module's time reward included.
    """
    life = jnp.where(events.life_lost > 0, params.death_penalty * events.life_lost, params.time_reward)
    color = params.transition_reward * events.cubes + params.completion_reward * events.level_complete
    disc = params.luring_reward * events.coily
    green = params.caught_reward * (events.sam + events.green_ball)
    rewards = jnp.stack(jnp.broadcast_arrays(life, color, disc, green), axis=-1).astype(jnp.float32)
    if valid is not None:
        rewards = jnp.where(jnp.asarray(valid)[..., None], rewards, 0.0)
    return rewards


def mask_events(events: QbertEvents, keep: jax.Array) -> QbertEvents:
    """Zero every event where `keep` is False (e.g. ALE's auto-reset steps)."""
    return jax.tree.map(lambda x: jnp.where(keep, x, jnp.zeros_like(x)), events)


def event_counts(events: QbertEvents) -> jax.Array:
    """float32 [len(EVENT_COLUMNS)]: each event summed over every game (the order of `EVENT_COLUMNS`)."""
    return jnp.stack([jnp.sum(getattr(events, field)) for _, field in EVENT_COLUMNS]).astype(jnp.float32)

"""Qbert's module rewards, decomposed from the unclipped game score (pure JAX).

ALE gives one number per agent step (4 frames): the score gained. The paper's
four modules need to know *why* it was gained. At frameskip 4 the scores seen
are 25, 100, 300, 325, 500 and 525, which decompose as

* 25 per cube turned to the target colour          -> ColorTransition
* 500 for luring Coily off the pyramid on a disc    -> Disc
* 300 for catching Sam                              -> Green
* 100 for catching the green ball                   -> Green
* 100 per end-of-level bonus tick                   -> ColorTransition (completion)

The end-of-level bonus (3100) never arrives as one number: it is paid as 31
separate +100 ticks over about 39 steps (at most one empty step between two),
starting two steps after the level's last cube (its 25). So a
100 is a bonus tick when a 25 or a 100 occurred in the previous
`BONUS_LOOKBACK` steps, and a green ball otherwise. The first tick of a run (a
bonus tick with no 100 in the look-back, i.e. preceded only by the last cube)
marks the level as completed; the completion reward is paid once, there.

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


@struct.dataclass
class QbertEvents:
    """What happened in one step, as float32 counts (0/1 in practice)."""

    cubes: jax.Array  # cubes changed to the target colour (25 points each)
    coily: jax.Array  # Coily lured off the pyramid (500)
    sam: jax.Array  # Sam caught (300)
    green_ball: jax.Array  # green ball caught (a 100 that is not a bonus tick)
    bonus_tick: jax.Array  # one +100 tick of the end-of-level bonus
    level_complete: jax.Array  # first bonus tick of a level: the level was completed
    life_lost: jax.Array  # lives dropped or the game ended (terminated)
    unexplained: jax.Array  # score points no rule explains (0 for every score seen so far)


def score_parts(score: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array, jax.Array]:
    """Split integer scores into (cubes, coily, sam, hundreds, leftover) counts.

    Cubes are the 25s below the hundreds; the rest is taken greedily as 500s,
    then 300s, then 100s. Only the values listed in the module docstring have
    been seen; anything the rule cannot explain lands in `leftover` (points).
    """
    score = jnp.asarray(score, jnp.int32)
    cubes = (score % 100) // CUBE_POINTS
    rest = score - CUBE_POINTS * cubes
    coily = rest // COILY_POINTS
    rest = rest - COILY_POINTS * coily
    sam = rest // SAM_POINTS
    rest = rest - SAM_POINTS * sam
    hundreds = rest // HUNDRED_POINTS
    leftover = rest - HUNDRED_POINTS * hundreds
    return cubes, coily, sam, hundreds, leftover


def decompose(
    score: jax.Array,
    score_history: jax.Array,
    prev_lives: jax.Array,
    lives: jax.Array,
    terminated: jax.Array,
) -> QbertEvents:
    """The events behind one step's score.

    Args:
      score: int [...], this step's unclipped score.
      score_history: int [..., BONUS_LOOKBACK], the previous steps' scores (any order).
      prev_lives, lives: int [...], lives before and after the step.
      terminated: bool [...], the game ended this step.
    """
    cubes, coily, sam, hundreds, leftover = score_parts(score)
    h_cubes, _, _, h_hundreds, _ = score_parts(score_history)
    recent_cube = jnp.any(h_cubes > 0, axis=-1)
    recent_hundred = jnp.any(h_hundreds > 0, axis=-1)
    has_hundred = hundreds > 0
    is_tick = has_hundred & (recent_cube | recent_hundred)
    # A run of ticks starts right after the level's last cube: no 100 before it.
    first_tick = is_tick & ~recent_hundred
    life_lost = (lives < prev_lives) | terminated
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return QbertEvents(
        cubes=f32(cubes),
        coily=f32(coily),
        sam=f32(sam),
        green_ball=f32(jnp.where(is_tick, 0, hundreds)),
        bonus_tick=f32(jnp.where(is_tick, hundreds, 0)),
        level_complete=f32(first_tick),
        life_lost=f32(life_lost),
        unexplained=f32(leftover),
    )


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

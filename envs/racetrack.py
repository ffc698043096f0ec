"""Racetrack (paper appendix G.1), a pure-JAX continuous racetrack with two reward modules.

A car drives one counter-clockwise lap of a square ring track. Everything below is an
`EnvParams` field, so a config (or a test) can change it; the defaults are the choices we made
where the paper is silent or self-contradictory:

* Geometry. Outer square [0, 50]^2, inner square [8, 42]^2, so the track has the uniform width
  of 8 that the paper states (its "inner rectangle 30x30" would give width 10; the authors' own
  layout has width 8). A thin barrier, the box [24.95, 25.05] x [-1, 9], cuts the bottom straight
  (it reaches past the outer wall and into the inner square so that a car sliding along either
  wall cannot slip round its ends). The start line is x = 26 (just right of the barrier), the
  finish line x = 24 (just left of it), both spanning y in [0, 8]: the car must drive a full
  lap, right along the bottom, up the right side, left along the top, down the left side and
  right along the bottom again into the finish line. The barrier has a small thickness (rather
  than zero) so that a car resting against it is unambiguously on one side.
* Reset: at rest at (26, y), y ~ U[0, 8).
* Actions: 9 accelerations (ax, ay) in {-1, 0, 1}^2, index = 3 * (ax + 1) + (ay + 1), i.e.
  0:(-1,-1) 1:(-1,0) 2:(-1,1) 3:(0,-1) 4:(0,0) 5:(0,1) 6:(1,-1) 7:(1,0) 8:(1,1).
* Execution noise (paper): the chosen acceleration w.p. 0.9; rotated 45 degrees left
  (counter-clockwise) or right w.p. 0.03 each; rotated 90 degrees left or right w.p. 0.01 each;
  no acceleration w.p. 0.02. Rotation is a true rotation that keeps the vector's length (no
  renormalisation, no rounding): (1, 0) rotated 45 degrees is (0.707, 0.707) and (1, 1) is
  (0, 1.414); this is what makes positions and velocities continuous. A zero acceleration stays
  zero under every outcome.
* Velocity cap (paper): per component, |v_i + a_i| > 3 zeroes a_i (the component keeps its
  value; it is not clipped to 3). Then v <- v + a and the car moves by the new velocity.
* Collision: the motion segment from the old position p to p + v is checked against every wall
  (outer square, inner square, barrier) as a whole, so no car can tunnel through the barrier or
  cut a corner of the inner square. At the first wall hit the car keeps the part of its motion
  parallel to that wall and loses the part into it: its end point is projected onto that wall
  (the paper's "projected back onto the track at the point of collision ... will continue to
  slip parallel to the wall"); the slide stops at any perpendicular wall it meets. Then each
  velocity component's magnitude is reduced by one keeping its sign, floored at 0. The component
  into the wall survives if it was above 1, so a car that does not steer away collides again.
  Ending exactly on a wall or moving along it is not a collision; only a motion into a wall is.
* Progress: the state carries the unwrapped angle the car has swept around the centre (25, 25)
  since the start (counter-clockwise positive). A finish counts when the step's path touches the
  finish line and the progress is at least `lap_fraction` (0.9) of a full turn, so no shortcut or
  start-line wiggle can count. (A full lap from the start to the finish line is 2*pi minus
  about 0.1 rad.)
* Rewards (per step). Global (Table 4): -1 time, -5 on a collision, +20 on finishing, plus a
  shaping term shaping_scale * (change of progress), i.e. Phi(s) = shaping_scale * progress with
  the undiscounted difference Phi(s') - Phi(s) (Ng et al. 1999 use gamma * Phi(s') - Phi(s); the
  paper only says "proportional to the arc swept"). shaping_scale = 20 / (2*pi), so a full lap of
  shaping is worth about the finish reward. FinishRace (Table 1): finish_module_time_penalty
  every step, + finish_module_finish_reward on finishing, + finish_module_shaping_scale * (change
  of progress): the module gets the same lap shaping (a deviation, see the field's comment;
  set it to 0 for the paper's Table 1 alone).
  AvoidCollision: collision_module_collision_penalty on a collision, otherwise
  collision_module_time_reward (negative in the paper's Table 1; kept verbatim).
* Termination on finishing; the 200-step cap is truncation (gymnax's `is_truncated`).
* Observations: full = arbitrator = each module = (x / 50, y / 50, vx / 3, vy / 3), float32, so
  positions lie in [0, 1] and velocities in [-1, 1].
* `info` also carries `collided` and `finished` (bools) for evaluation metrics.
* `Racetrack.step` runs the input checks before gymnax's jit as well as inside it, so that a
  concrete out-of-range action (`env.step(key, state, 9)`) raises instead of being traced.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct
from gymnax.environments import environment, spaces

from envs.core import ModularEnvironment, Observation, check_params, module_reward
from envs.protocol import Protocol
from gracias_jax.fields import bounded

__all__ = [
    "EnvParams",
    "EnvState",
    "Racetrack",
    "ENV_CLASS",
    "REWARD_SETTINGS",
    "PROTOCOL",
    "map_layout",
    "draw",
    "render",
    "check_relations",
]

# A finite stand-in for "never": keeps min/argmin arithmetic free of inf - inf.
_NEVER = 1e9
# Slack on the speed cap so that e.g. 2.2929 + 0.7071 (== 3 up to rounding) is not zeroed.
_CAP_SLACK = 1e-5


@struct.dataclass
class EnvParams(environment.EnvParams):
    # Geometry (see the module docstring).
    size: float = bounded(50.0, lo=0, lo_open=True)  # outer square [0, size]^2
    track_width: float = bounded(8.0, lo=0, lo_open=True, paper=8.0)  # inner square [w, size - w]^2
    barrier_x: float = bounded(25.0, lo=0, lo_open=True)
    barrier_half_thickness: float = bounded(0.05, lo=0, lo_open=True)
    start_line_x: float = bounded(26.0, lo=0, lo_open=True)
    finish_line_x: float = bounded(24.0, lo=0, lo_open=True)
    lap_fraction: float = bounded(0.9, lo=0, hi=1, lo_open=True)  # progress needed for a finish, as a fraction of 2*pi
    # Dynamics.
    max_speed: float = bounded(3.0, lo=0, lo_open=True, paper=3.0)
    noise_p_chosen: float = bounded(0.9, lo=0, hi=1, paper=0.9)
    noise_p_left45: float = bounded(0.03, lo=0, hi=1, paper=0.03)
    noise_p_right45: float = bounded(0.03, lo=0, hi=1, paper=0.03)
    noise_p_left90: float = bounded(0.01, lo=0, hi=1, paper=0.01)
    noise_p_right90: float = bounded(0.01, lo=0, hi=1, paper=0.01)
    noise_p_none: float = bounded(0.02, lo=0, hi=1, paper=0.02)
    max_steps_in_episode: int = bounded(200, kind=int, lo=1)
    # Global rewards (paper Table 4) and shaping.
    finish_reward: float = bounded(20.0, paper=20.0)
    collision_penalty: float = bounded(-5.0, paper=-5.0)
    time_penalty: float = bounded(-1.0, paper=-1.0)
    shaping_scale: float = bounded(20.0 / (2.0 * math.pi))
    # Module rewards (paper Table 1, setting 1); only the module rewards read them (`module_reward`).
    finish_module_finish_reward: float = module_reward(bounded(15.0))
    finish_module_time_penalty: float = module_reward(bounded(-1.0))
    # The FinishRace module also gets the lap shaping (not in the paper's Table 1): with gamma 0.9
    # a finish at least 60 steps away is worth 0.9^60 ~ 0.002 today, so without it the module
    # has no preference between actions and no modular agent ever leaves the start.
    finish_module_shaping_scale: float = module_reward(bounded(20.0 / (2.0 * math.pi)))
    collision_module_collision_penalty: float = module_reward(bounded(-8.0))
    collision_module_time_reward: float = module_reward(bounded(-1.0))


@struct.dataclass
class EnvState(environment.EnvState):
    position: jax.Array  # [2] float32
    velocity: jax.Array  # [2] float32
    progress: jax.Array  # () float32, unwrapped angle swept around the centre since the start
    finished: jax.Array  # () bool, the last step crossed the finish line after a lap


# Paper Table 1, rows 1-5: (finish reward, time penalty | collision penalty, time reward).
REWARD_SETTINGS: tuple[dict[str, float], ...] = tuple(
    {
        "finish_module_finish_reward": fr,
        "finish_module_time_penalty": tp,
        "collision_module_collision_penalty": cp,
        "collision_module_time_reward": tr,
    }
    for fr, tp, cp, tr in (
        (15.0, -1.0, -8.0, -1.0),
        (15.0, -1.0, -20.0, -1.0),
        (15.0, -1.0, -25.0, -3.0),
        (15.0, -1.0, -25.0, -2.0),
        (15.0, -1.0, -30.0, -5.0),
    )
)

# How the sweep runs Racetrack (envs/protocol.py). 200-step cap; a lap of the 50x50 ring takes ~60-100
# steps once learnt, 200 before, so an epoch of 10 episodes is 1000 steps. Paper 5.2: setting 5 is where
# GM-Q fails; 5.4: AvoidCollision (module 1) is the pre-trained one.
PROTOCOL = Protocol(
    episodes=2000,
    from_paper=True,
    default_preset_episodes=400,
    typical_episode_length=100,
    train_steps_per_epoch=1000,
    comparable=1,
    incomparable=5,
    pretrain_module=1,
    budget_note=(
        "What Racetrack's full-budget grid (every setting, the paper's episodes and seeds) shows over training, "
        'setting by setting, is in docs/results.md ("Racetrack, all five reward settings"), computed from its '
        "run folder docs/results/sensitivity-racetrack: a short run shows less than the paper's budget can."
    ),
)


def map_layout(params: EnvParams) -> tuple[tuple[float, float, float, float], list[tuple[float, ...]]]:
    """The weight map's extent, [0, size]^2, and the inner square drawn over it."""
    size, width = float(params.size), float(params.track_width)
    return (0.0, size, 0.0, size), [(width, width, size - width, size - width)]


_R = math.sqrt(0.5)
# Noise outcomes in the order of the probabilities in `_noise_probs`: (cos, sin) of the rotation,
# with (0, 0) for "no acceleration". Exact 0/1 entries keep the 90-degree turns integral.
_ROT_COS = (1.0, _R, _R, 0.0, 0.0, 0.0)
_ROT_SIN = (0.0, _R, -_R, 1.0, -1.0, 0.0)


def _noise_probs(params: EnvParams) -> jax.Array:
    return jnp.stack(
        [
            jnp.asarray(p, jnp.float32)
            for p in (
                params.noise_p_chosen,
                params.noise_p_left45,
                params.noise_p_right45,
                params.noise_p_left90,
                params.noise_p_right90,
                params.noise_p_none,
            )
        ]
    )


def check_relations(params: EnvParams) -> None:
    """Raise a one-line ValueError when fields that are each in range contradict each other (run by
    `envs.check` on concrete params, before anything compiles)."""
    noise = [
        float(p)
        for p in (
            params.noise_p_chosen,
            params.noise_p_left45,
            params.noise_p_right45,
            params.noise_p_left90,
            params.noise_p_right90,
            params.noise_p_none,
        )
    ]
    if abs(sum(noise) - 1) > 1e-6:
        raise ValueError(
            f"the execution-noise probabilities noise_p_* must sum to 1, got {sum(noise):g} "
            "(paper: 0.9 + 2 * 0.03 + 2 * 0.01 + 0.02)."
        )
    size, width = float(params.size), float(params.track_width)
    if not 2 * width < size:
        raise ValueError(f"track_width={width:g} leaves no inner square in size={size:g} (it must be below size / 2).")
    for name in ("barrier_x", "start_line_x", "finish_line_x"):
        if not float(getattr(params, name)) < size:
            raise ValueError(f"{name}={float(getattr(params, name)):g} must lie inside the track, below size={size:g}.")


def action_to_acceleration(action: jax.Array) -> jax.Array:
    """The intended acceleration (ax, ay) of action index 0..8, float32 [2]."""
    return jnp.stack([action // 3 - 1, action % 3 - 1]).astype(jnp.float32)


def execution_noise(key: jax.Array, accel: jax.Array, params: EnvParams) -> jax.Array:
    """The acceleration actually applied: `accel` rotated by the sampled noise outcome."""
    # One uniform draw per step (cheaper than a categorical's per-outcome Gumbels on CPU).
    cum = jnp.cumsum(_noise_probs(params))
    u = jax.random.uniform(key) * cum[-1]
    outcome = jnp.sum(u >= cum[:-1])  # zero-probability outcomes are never selected
    c = jnp.asarray(_ROT_COS, jnp.float32)[outcome]
    s = jnp.asarray(_ROT_SIN, jnp.float32)[outcome]
    return jnp.stack([c * accel[0] - s * accel[1], s * accel[0] + c * accel[1]])


def _inner_box(params: EnvParams) -> tuple[jax.Array, jax.Array]:
    w, size = params.track_width, params.size
    return jnp.stack([w, w]), jnp.stack([size - w, size - w])


def _barrier_box(params: EnvParams) -> tuple[jax.Array, jax.Array]:
    bx, h, w = params.barrier_x, params.barrier_half_thickness, params.track_width
    # It overlaps the outer wall and the inner square so that its ends are sealed.
    return jnp.stack([bx - h, -1.0]), jnp.stack([bx + h, w + 1.0])


def _box_entry(p: jax.Array, d: jax.Array, lo: jax.Array, hi: jax.Array):
    """First time t in [0, 1] at which p + t d enters the open box (lo, hi); slab method.

    Touching or sliding along a face is not an entry. Returns (t or _NEVER, axis of the
    face hit, that face's coordinate).
    """
    moving = d != 0
    dd = jnp.where(moving, d, 1.0)
    t1, t2 = (lo - p) / dd, (hi - p) / dd
    inside = (p > lo) & (p < hi)
    near = jnp.where(moving, jnp.minimum(t1, t2), jnp.where(inside, -_NEVER, _NEVER))
    far = jnp.where(moving, jnp.maximum(t1, t2), jnp.where(inside, _NEVER, -_NEVER))
    t_enter, t_exit = jnp.max(near), jnp.min(far)
    # Also a hit when rounding put t_enter at 1 but the end point itself is inside.
    end = p + d
    end_inside = jnp.all((end > lo) & (end < hi))
    hit = (t_enter < t_exit) & (t_exit > 0.0) & ((t_enter < 1.0) | end_inside)
    axis = jnp.argmax(near)
    coord = jnp.where(d[axis] > 0, lo[axis], hi[axis])
    return jnp.where(hit, jnp.clip(t_enter, 0.0, 1.0), _NEVER), axis, coord


def _first_hit(p: jax.Array, d: jax.Array, params: EnvParams):
    """The first wall that the segment p -> p + d runs into: (t or _NEVER, axis, coord)."""
    # Leaving the outer square, per axis.
    moving = d != 0
    dd = jnp.where(moving, d, 1.0)
    wall = jnp.where(d > 0, params.size, 0.0)
    t_out = jnp.where(moving, jnp.clip((wall - p) / dd, 0.0, 1.0), _NEVER)
    end = p + d
    outside = (end < 0.0) | (end > params.size)  # catches t == 1 by rounding, too
    t_out = jnp.where((t_out < 1.0) | outside, t_out, _NEVER)
    t_in, ax_in, c_in = _box_entry(p, d, *_inner_box(params))
    t_bar, ax_bar, c_bar = _box_entry(p, d, *_barrier_box(params))
    ts = jnp.stack([t_in, t_bar, t_out[0], t_out[1]])
    axes = jnp.stack([ax_in, ax_bar, 0, 1])
    coords = jnp.stack([c_in, c_bar, wall[0], wall[1]])
    k = jnp.argmin(ts)
    return ts[k], axes[k], coords[k]


def move(p: jax.Array, d: jax.Array, params: EnvParams) -> tuple[jax.Array, jax.Array]:
    """Move from p by d, sliding along the first wall hit; returns (end point, collided)."""
    t1, axis1, coord1 = _first_hit(p, d, params)
    hit1 = t1 <= 1.0
    t1 = jnp.minimum(t1, 1.0)
    idx = jnp.arange(2)
    # Stop at the wall (on it exactly, so the next segment test sees the car touching it) ...
    h = jnp.where(hit1 & (idx == axis1), coord1, p + t1 * d)
    # ... and slide on with the rest of the motion parallel to the wall.
    slide = jnp.where(hit1 & (idx != axis1), (1.0 - t1) * d, 0.0)
    t2, axis2, coord2 = _first_hit(h, slide, params)
    hit2 = t2 <= 1.0
    q = jnp.where(hit2 & (idx == axis2), coord2, h + jnp.minimum(t2, 1.0) * slide)
    return jnp.clip(q, 0.0, params.size), hit1  # the clip only absorbs rounding at corners


def _swept_angle(p: jax.Array, q: jax.Array, params: EnvParams) -> jax.Array:
    """Signed angle from p to q around the track's centre (counter-clockwise positive)."""
    c = 0.5 * params.size
    a, b = p - c, q - c
    return jnp.arctan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])


def _touches_finish(p: jax.Array, q: jax.Array, params: EnvParams) -> jax.Array:
    """Whether the step p -> q touches the finish line (x = finish_line_x, y in [0, width])."""
    fx = params.finish_line_x
    dx = q[0] - p[0]
    touches = (jnp.minimum(p[0], q[0]) <= fx) & (fx <= jnp.maximum(p[0], q[0]))
    frac = jnp.where(dx != 0, (fx - p[0]) / jnp.where(dx != 0, dx, 1.0), 1.0)
    y = p[1] + frac * (q[1] - p[1])
    return touches & (y >= 0.0) & (y <= params.track_width)


class Racetrack(ModularEnvironment):
    """The paper's Racetrack: modules FinishRace and AvoidCollision."""

    module_names = ("finish_race", "avoid_collision")
    params_class = EnvParams
    num_actions = 9

    def reset_env(self, key: jax.Array, params: EnvParams) -> tuple[Observation, EnvState]:
        check_params(self, params)
        y = jax.random.uniform(key, (), jnp.float32, 0.0, params.track_width)
        state = EnvState(
            time=jnp.zeros((), jnp.int32),
            position=jnp.stack([jnp.asarray(params.start_line_x, jnp.float32), y]),
            velocity=jnp.zeros(2, jnp.float32),
            progress=jnp.zeros((), jnp.float32),
            finished=jnp.zeros((), bool),
        )
        return self.get_obs(state, params), state

    def step_env(
        self, key: jax.Array, state: EnvState, action: Any, params: EnvParams
    ) -> tuple[Observation, EnvState, jax.Array, jax.Array, dict[str, Any]]:
        self.check_inputs(action, params)
        accel = execution_noise(key, action_to_acceleration(action), params)
        v = state.velocity
        # The paper's cap: an acceleration that would take a component past it is dropped.
        accel = jnp.where(jnp.abs(v + accel) > params.max_speed + _CAP_SLACK, 0.0, accel)
        v = v + accel
        p = state.position
        q, collided = move(p, v, params)
        v = jnp.where(collided, jnp.sign(v) * jnp.maximum(jnp.abs(v) - 1.0, 0.0), v)
        delta = _swept_angle(p, q, params)
        progress = state.progress + delta
        finished = _touches_finish(p, q, params) & (progress >= params.lap_fraction * 2.0 * math.pi)

        reward = (
            params.time_penalty
            + jnp.where(collided, params.collision_penalty, 0.0)
            + jnp.where(finished, params.finish_reward, 0.0)
            + params.shaping_scale * delta
        ).astype(jnp.float32)
        module_rewards = jnp.stack(
            [
                params.finish_module_time_penalty
                + jnp.where(finished, params.finish_module_finish_reward, 0.0)
                + params.finish_module_shaping_scale * delta,
                jnp.where(
                    collided,
                    params.collision_module_collision_penalty,
                    params.collision_module_time_reward,
                ),
            ]
        ).astype(jnp.float32)

        state = EnvState(
            time=state.time + 1,
            position=q.astype(jnp.float32),
            velocity=v.astype(jnp.float32),
            progress=progress.astype(jnp.float32),
            finished=finished,
        )
        info = {"module_rewards": module_rewards, "collided": collided, "finished": finished}
        return self.get_obs(state, params), state, reward, finished, info

    def get_obs(self, state: EnvState, params: EnvParams | None = None, key: Any = None) -> Observation:
        params = self.default_params if params is None else params
        obs = jnp.concatenate([state.position / params.size, state.velocity / params.max_speed]).astype(jnp.float32)
        return Observation(full=obs, arbitrator=obs, modules=(obs, obs))

    def is_terminated(self, state: EnvState, params: EnvParams) -> jax.Array:
        return state.finished

    def agent_position(self, state: EnvState) -> jax.Array:
        return state.position

    def observation_space(self, params: EnvParams | None = None) -> spaces.Box:
        """The space of each observation array (full, arbitrator and every module's)."""
        low = jnp.array([0.0, 0.0, -1.0, -1.0], jnp.float32)
        return spaces.Box(low, jnp.ones(4, jnp.float32), (4,), jnp.float32)


ENV_CLASS = Racetrack


def draw(ax: Any, state: EnvState, params: EnvParams) -> None:
    """Draw the track, barrier, start/finish lines and the car (with its velocity) onto matplotlib `ax`."""
    import numpy as np
    from matplotlib.patches import Rectangle

    pos = np.asarray(state.position, dtype=float)
    vel = np.asarray(state.velocity, dtype=float)
    if pos.shape != (2,):
        raise ValueError(f"Racetrack.render draws one state; got position shape {pos.shape}.")
    size, w = float(params.size), float(params.track_width)
    bx, bh = float(params.barrier_x), float(params.barrier_half_thickness)

    ax.add_patch(Rectangle((0, 0), size, size, fill=False, lw=2, ec="black"))
    ax.add_patch(Rectangle((w, w), size - 2 * w, size - 2 * w, fc="0.75", ec="black", lw=2))
    ax.add_patch(Rectangle((bx - bh, 0), 2 * bh, w, fc="black", ec="black", lw=2))
    ax.plot([params.start_line_x] * 2, [0, w], color="tab:green", lw=2, label="start")
    ax.plot([params.finish_line_x] * 2, [0, w], color="tab:red", lw=2, ls="--", label="finish")
    ax.plot(*pos, "o", color="tab:blue", ms=7, label="car")
    if np.any(vel != 0):
        arrow = dict(arrowstyle="-|>", color="tab:blue", lw=2, mutation_scale=15, shrinkA=0, shrinkB=0)
        ax.annotate("", xy=pos + vel, xytext=pos, arrowprops=arrow)  # velocity, in track units per step
    ax.set_xlim(-1, size + 1)
    ax.set_ylim(-1, size + 1)
    ax.set_aspect("equal")
    ax.set_title(
        f"Racetrack  t={int(state.time)}  v=({vel[0]:.2f}, {vel[1]:.2f})  "
        f"lap={float(state.progress) / (2 * math.pi):.0%}",
        fontsize=9,
    )
    ax.legend(loc="center", fontsize=8, frameon=False)


def render(state: EnvState, params: EnvParams, path: str) -> str:
    """Draw one state (see `draw`) to a PNG at `path`; returns the path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5, 5), dpi=100)
    FigureCanvasAgg(fig)  # attaches an Agg canvas without touching pyplot's global backend
    draw(fig.add_subplot(1, 1, 1), state, params)
    fig.savefig(path, format="png")
    return path

"""Bunny World (paper appendix G.2) as a pure-JAX, jit- and vmap-able gymnax environment.

The world is the continuous square [0, 50]^2 (x to the right, y up) with a few axis-aligned wall
rectangles (`DEFAULT_WALLS`, drawn in docs/img/bunny_world.png). The bunny (agent) must eat every
food particle while a predator chases it. Two modules: `collect_food` and `avoid_predator`.

Actions (`num_actions = 5`): 0 up (+y), 1 down (-y), 2 left (-x), 3 right (+x), 4 stay.

Choices the paper leaves open, all of them `EnvParams` fields:

* Layout: `DEFAULT_WALLS`, five thin straight walls in the spirit of the paper's Figure 1; every
  gap (between walls, or to the border) is at least 4 wide. No concave corner on purpose: with an
  L-shaped wall the greedy predator got stuck for good in its inner corner (5% of random-policy
  episodes). Another layout goes through the constructor (`envs.make("bunny_world", walls=...)`,
  `ENV_KWARGS`), since the number of walls fixes the params' shape; a wall with x0 > x1 or y0 > y1
  is empty, so layouts can be padded to a common shape and vmapped.
* Agent dynamics: the executed action is drawn from the paper's table (chosen w.p. 0.8; for
  'stay' each other action w.p. 0.05; otherwise the opposite w.p. 0.02 and the two perpendicular
  moves and 'stay' w.p. 0.06 each), then N(0, 0.01) noise is added to each coordinate of the
  displacement, 'stay' included. A move whose segment touches a wall (closed rectangle) or leaves
  the square is cancelled: the agent stays put. Checking the whole segment means no tunnelling.
* Predator: moves after the agent, `predator_step_size` (0.5) per step, half the bunny's unit step.
  With probability 0.8 it takes the best of its four moves (the one whose wall-checked end point is
  closest to the agent's new position; the first one on a tie), otherwise a uniformly random action
  out of all five. It gets no Gaussian noise (the paper gives noise to the agent only), and the same
  wall rule. The paper is silent on its speed; at the bunny's own speed (1.0) a greedy flee was
  caught in 99.8% of episodes and dying early was the best policy (see "Defaults, measured").
* Capture is swept: the agent is caught if its own move passes within `capture_radius` of the
  predator, or the predator's move passes within `capture_radius` of the agent. The default is
  the paper's 0.1.
* Food: `num_food` (150) particles at uniformly random free points, no respawn; a particle is eaten
  (once) when the agent's move passes within `eat_radius` (2.0) of it. If the agent eats the last
  particle it has won, and the predator does not move on that step. The paper says only that food
  is "distributed over the entire space"; the authors' grid version had a pellet on almost every
  free cell.
* Defaults, measured (`python -m experiments.diagnostics.bunny_policies`, 2048 episodes, docs/deviations.md):
  predator speed, food count and eat radius were chosen so that the heuristic policies separate:
  greedy flee survives to the cap in most episodes (but starves: -1 per step), greedy food-seeking
  is caught in most, and "seek food, flee while the predator is within 3" is rarely caught, often
  eats everything and earns far more than either. A policy must both eat and flee to do well.
* Starts: agent, predator and food are drawn at free points (at least `spawn_clearance` from every
  wall and from the border), the predator at least `min_start_distance` from the agent, the food
  farther than `eat_radius + step_size` from it. Points are picked from a fixed batch of uniform
  candidates (the first valid ones); if none is valid (probability below 1e-24 with the default
  layout) the first candidate is used anyway.
* Observations (float32), `features` = "relative" (default): agent (x, y) / world_size, the
  predator and the closest uneaten food as offsets from the agent, divided by `offset_scale` (10)
  and clipped to [-1, 1], and the distances to the nearest wall or border up, down, left, right /
  world_size. `full` and `arbitrator` (10 numbers): agent, predator, food, walls. Modules (8 each):
  phi_food = agent, food, walls; phi_predator = agent, predator, walls. "absolute" gives the
  predator and the food as positions / world_size instead (every input in [0, 1]), as first built:
  the direction to the food is then a difference the network must learn (`experiments.diagnostics.solo_modules`
  measures both). The closest food is the nearest by straight-line distance; once all food is eaten
  it is the agent's own position (offset 0).
* Rewards per step: global = time_penalty + food_reward * eaten + death_penalty if caught;
  collect_food = food_module_time_penalty + food_module_food_reward * eaten; avoid_predator =
  predator_module_death_penalty if caught else predator_module_time_reward.
* Episode end: terminated on capture (death) or when all food is eaten (win); the 1000-step cap is
  gymnax's truncation (`is_truncated`), not termination. An action outside 0..4 that is only
  known inside jit is clipped to that range (a concrete one raises a ValueError).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from gymnax.environments import spaces

from envs.core import ModularEnvironment, Observation, check_params, module_reward
from envs.protocol import Protocol
from gracias_jax.fields import ARRAY, bounded

UP, DOWN, LEFT, RIGHT, STAY = range(5)
ACTION_NAMES = ("up", "down", "left", "right", "stay")
# (dx, dy) of each action's unit step.
MOVES = np.array([[0, 1], [0, -1], [-1, 0], [1, 0], [0, 0]], np.float32)
OPPOSITE = np.array([DOWN, UP, RIGHT, LEFT, STAY], np.int32)
FEATURES = ("relative", "absolute")  # EnvParams.features: how the predator and the food are observed

# (x0, y0, x1, y1) of each wall, in world units.
DEFAULT_WALLS = (
    (8.0, 36.0, 22.0, 37.0),  # top left, horizontal
    (30.0, 30.0, 31.0, 44.0),  # top right, vertical
    (36.0, 22.0, 46.0, 23.0),  # right, horizontal
    (12.0, 8.0, 13.0, 24.0),  # bottom left, vertical
    (20.0, 14.0, 32.0, 15.0),  # bottom, horizontal
)


@struct.dataclass
class EnvParams:
    world_size: float = bounded(50.0, lo=0, lo_open=True)
    walls: jax.Array = bounded(kind=ARRAY, columns=4, default_factory=lambda: jnp.asarray(DEFAULT_WALLS, jnp.float32))
    num_food: int = bounded(150, kind=int, lo=1, pytree_node=False)
    eat_radius: float = bounded(2.0, lo=0, lo_open=True)
    capture_radius: float = bounded(0.1, lo=0, paper=0.1)  # 0: the predator never catches
    min_start_distance: float = bounded(15.0, lo=0)
    spawn_clearance: float = bounded(1.0, lo=0)
    step_size: float = bounded(1.0, lo=0, lo_open=True)  # the bunny's unit move
    # The predator's move: slower than the bunny, so fleeing can work (0: it never moves).
    predator_step_size: float = bounded(0.5, lo=0)
    # Observations: "relative" gives the predator and the closest food as offsets from the agent,
    # divided by offset_scale and clipped to [-1, 1]; "absolute" as positions / world_size.
    features: str = bounded("relative", kind=str, choices=FEATURES, pytree_node=False)
    offset_scale: float = bounded(10.0, lo=0, lo_open=True)
    # Execution noise of the agent's action (paper G.2) and Gaussian displacement noise.
    action_success_prob: float = bounded(0.8, lo=0, hi=1, paper=0.8)
    stay_slip_prob: float = bounded(0.05, lo=0, hi=1, paper=0.05)  # each other action, when 'stay' was chosen
    opposite_slip_prob: float = bounded(0.02, lo=0, hi=1, paper=0.02)
    other_slip_prob: float = bounded(0.06, lo=0, hi=1, paper=0.06)  # each perpendicular move and 'stay'
    noise_variance: float = bounded(0.01, lo=0)
    predator_chase_prob: float = bounded(0.8, lo=0, hi=1)
    max_steps_in_episode: int = bounded(1000, kind=int, lo=1)
    # Global rewards (paper Table 4).
    food_reward: float = bounded(10.0, paper=10.0)
    death_penalty: float = bounded(-20.0, paper=-20.0)
    time_penalty: float = bounded(-1.0, paper=-1.0)
    # Module rewards (paper Table 2, setting 1); only the module rewards read them (`module_reward`).
    food_module_food_reward: float = module_reward(bounded(10.0))
    food_module_time_penalty: float = module_reward(bounded(-10.0))
    predator_module_death_penalty: float = module_reward(bounded(-20.0))
    predator_module_time_reward: float = module_reward(bounded(1.0))


@struct.dataclass
class EnvState:
    agent_pos: jax.Array  # [2]
    predator_pos: jax.Array  # [2]
    food_pos: jax.Array  # [num_food, 2]
    food_eaten: jax.Array  # [num_food] bool
    caught: jax.Array  # bool: the predator caught the agent on the last step
    time: jax.Array  # int32


def _setting(food: float, food_time: float, death: float, time_reward: float) -> dict[str, float]:
    return {
        "food_module_food_reward": food,
        "food_module_time_penalty": food_time,
        "predator_module_death_penalty": death,
        "predator_module_time_reward": time_reward,
    }


# Paper Table 2, rows 1..5.
REWARD_SETTINGS = (
    _setting(10.0, -10.0, -20.0, 1.0),
    _setting(10.0, -10.0, -5.0, 0.25),
    _setting(10.0, -10.0, -2.0, 0.1),
    _setting(2.5, -2.5, -20.0, 1.0),
    _setting(1.0, -1.0, -20.0, 1.0),
)

ENV_KWARGS = ("walls",)

# How the sweep runs Bunny World (envs/protocol.py). 1000-step cap; a random policy is caught after ~140
# steps, the heuristics live 380-870 (docs/deviations.md), so an epoch of 10 episodes is 3000 steps. Paper 5.2:
# setting 2 is where GM-Q fails; 5.4: AvoidPredator (module 1) is the pre-trained one.
# The modules' rate, chosen by whether each module learns its own sub-task alone
# (`python -m experiments.diagnostics.solo_modules`, docs/deviations.md): at the paper's 1e-2 most of
# AvoidPredator's ReLUs die and it never learns to flee; at 3e-4 both modules learn theirs
# on every seed (1e-3 misses on one seed of three). --set module_lr=1e-2 gives the paper's back.
PROTOCOL = Protocol(
    episodes=4000,
    from_paper=True,
    default_preset_episodes=100,
    typical_episode_length=300,
    train_steps_per_epoch=3000,
    comparable=1,
    incomparable=2,
    pretrain_module=1,
    config={"module_lr": 3e-4},
)


def map_layout(params: EnvParams) -> tuple[tuple[float, float, float, float], list[tuple[float, ...]]]:
    """The weight map's extent, [0, world_size]^2, and the walls drawn over it."""
    size = float(params.world_size)
    return (0.0, size, 0.0, size), [tuple(float(v) for v in wall) for wall in np.asarray(params.walls)]


# ---------------------------------------------------------------------------------------------
# Geometry


def _valid_walls(walls: jax.Array) -> jax.Array:
    return (walls[:, 0] <= walls[:, 2]) & (walls[:, 1] <= walls[:, 3])


def segment_hits_walls(p: jax.Array, q: jax.Array, walls: jax.Array) -> jax.Array:
    """Whether each segment p -> q ([..., 2]) touches any (closed) wall rectangle; slab method."""
    p, d = p[..., None, :], (q - p)[..., None, :]  # [..., 1, 2] against the walls' [W, 2]
    lo, hi = walls[:, :2], walls[:, 2:]
    moving = d != 0
    safe_d = jnp.where(moving, d, 1.0)
    t1, t2 = (lo - p) / safe_d, (hi - p) / safe_d
    # An axis the segment does not move along either always overlaps the slab or never does.
    in_slab = (p >= lo) & (p <= hi)
    t_near = jnp.where(moving, jnp.minimum(t1, t2), jnp.where(in_slab, -jnp.inf, jnp.inf))
    t_far = jnp.where(moving, jnp.maximum(t1, t2), jnp.where(in_slab, jnp.inf, -jnp.inf))
    t_enter = jnp.maximum(jnp.max(t_near, axis=-1), 0.0)
    t_exit = jnp.minimum(jnp.min(t_far, axis=-1), 1.0)
    return jnp.any(_valid_walls(walls) & (t_enter <= t_exit), axis=-1)


def move(pos: jax.Array, displacement: jax.Array, params: EnvParams) -> jax.Array:
    """pos + displacement ([..., 2]), or pos where that segment touches a wall or leaves the square."""
    new = pos + displacement
    inside = jnp.all((new >= 0.0) & (new <= params.world_size), axis=-1)
    blocked = ~inside | segment_hits_walls(pos, new, params.walls)
    return jnp.where(blocked[..., None], pos, new)


def point_segment_distance(x: jax.Array, a: jax.Array, b: jax.Array) -> jax.Array:
    """Distance from point(s) x [..., 2] to the segment a -> b."""
    ab = b - a
    length2 = jnp.dot(ab, ab)
    t = jnp.clip(jnp.sum((x - a) * ab, axis=-1) / jnp.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    closest = a + t[..., None] * ab
    return jnp.sqrt(jnp.sum((x - closest) ** 2, axis=-1))


def wall_distances(pos: jax.Array, params: EnvParams) -> jax.Array:
    """Distance from pos to the nearest wall or border going up, down, left, right."""
    x, y = pos[0], pos[1]
    x0, y0, x1, y1 = params.walls.T
    valid = _valid_walls(params.walls)
    in_column = valid & (x0 <= x) & (x <= x1)
    in_row = valid & (y0 <= y) & (y <= y1)
    s = params.world_size

    def nearest(mask: jax.Array, gap: jax.Array, border: jax.Array) -> jax.Array:
        return jnp.minimum(border, jnp.min(jnp.where(mask & (gap >= 0), gap, jnp.inf), initial=jnp.inf))

    return jnp.stack(
        [
            nearest(in_column, y0 - y, s - y),
            nearest(in_column, y - y1, y),
            nearest(in_row, x - x1, x),
            nearest(in_row, x0 - x, s - x),
        ]
    )


def is_free(points: jax.Array, params: EnvParams) -> jax.Array:
    """Whether each point [..., 2] keeps spawn_clearance from every wall and from the border."""
    c = params.spawn_clearance
    in_square = jnp.all((points >= c) & (points <= params.world_size - c), axis=-1)
    lo = params.walls[:, :2] - c
    hi = params.walls[:, 2:] + c
    x, y = points[..., 0:1], points[..., 1:2]  # x and y apart: no reduction over a 2-wide axis (faster)
    in_wall = (x >= lo[:, 0]) & (x <= hi[:, 0]) & (y >= lo[:, 1]) & (y <= hi[:, 1]) & _valid_walls(params.walls)
    return in_square & ~jnp.any(in_wall, axis=-1)


def _first_valid(candidates: jax.Array, valid: jax.Array, n: int) -> jax.Array:
    """The first n valid candidates (candidate 0 stands in for any that are missing).

    `nonzero` with a size is a cumsum and a scatter: O(candidates), where an [n, candidates] match
    table cost n times more (a third of a training step at 150 food, as every step computes a reset)."""
    (index,) = jnp.nonzero(valid, size=n, fill_value=0)
    return candidates[index]


# ---------------------------------------------------------------------------------------------
# Stochastic parts


def action_probabilities(action: jax.Array, params: EnvParams) -> jax.Array:
    """P(executed action | chosen action), shape [5], in action order."""
    actions = jnp.arange(5)
    slip = jnp.where(
        action == STAY,
        params.stay_slip_prob,
        jnp.where(actions == jnp.asarray(OPPOSITE)[action], params.opposite_slip_prob, params.other_slip_prob),
    )
    return jnp.where(actions == action, params.action_success_prob, slip)


def executed_action(u: jax.Array, action: jax.Array, params: EnvParams) -> jax.Array:
    """The executed action for chosen `action`, by inverse CDF from one uniform u in [0, 1)."""
    probs = action_probabilities(action, params)
    cdf = jnp.cumsum(probs / jnp.sum(probs))
    return jnp.sum(u >= cdf[:-1]).astype(jnp.int32)


def gaussian_pair(u1: jax.Array, u2: jax.Array) -> jax.Array:
    """Two independent N(0, 1) draws from two uniforms in [0, 1) (Box-Muller)."""
    radius = jnp.sqrt(-2.0 * jnp.log1p(-u1))
    angle = 2.0 * jnp.pi * u2
    return radius * jnp.stack([jnp.cos(angle), jnp.sin(angle)])


# ---------------------------------------------------------------------------------------------
# Environment


class BunnyWorld(ModularEnvironment):
    """Bunny World: eat all the food, avoid the predator. See the module docstring."""

    module_names = ("collect_food", "avoid_predator")
    params_class = EnvParams
    num_actions = 5

    def __init__(self, walls: Any = None):
        super().__init__()
        if walls is not None:
            walls = np.asarray(walls, np.float32)
            if walls.ndim != 2 or walls.shape[1] != 4:
                raise ValueError(
                    f"BunnyWorld: walls must have shape [num_walls, 4] as (x0, y0, x1, y1), got {walls.shape}."
                )
        self._walls = walls

    @property
    def default_params(self) -> EnvParams:
        params = EnvParams()
        if self._walls is not None:
            params = params.replace(walls=jnp.asarray(self._walls))
        return params

    def observation_space(self, params: EnvParams | None = None) -> spaces.Box:
        """The space of `Observation.full` (and `.arbitrator`); each module sees 8 of these numbers."""
        return spaces.Box(-1.0, 1.0, (10,), jnp.float32)

    def agent_position(self, state: EnvState) -> jax.Array:
        return state.agent_pos

    def is_terminated(self, state: EnvState, params: EnvParams) -> jax.Array:
        return state.caught | jnp.all(state.food_eaten)

    def reset_env(self, key: jax.Array, params: EnvParams) -> tuple[Observation, EnvState]:
        check_params(self, params)
        n = params.num_food
        c, s = params.spawn_clearance, params.world_size
        # One draw for every candidate point (a single PRNG call keeps the graph small).
        points = jax.random.uniform(key, (128 + 4 * n + 32, 2), minval=c, maxval=s - c)
        agent_c, pred_c, food_c = points[:64], points[64:128], points[128:]

        free = is_free(points, params)
        agent = _first_valid(agent_c, free[:64], 1)[0]
        distance = jnp.linalg.norm(points[64:] - agent, axis=-1)
        predator = _first_valid(pred_c, free[64:128] & (distance[:64] >= params.min_start_distance), 1)[0]
        food = _first_valid(food_c, free[128:] & (distance[64:] > params.eat_radius + params.step_size), n)

        state = EnvState(
            agent_pos=agent,
            predator_pos=predator,
            food_pos=food,
            food_eaten=jnp.zeros(n, bool),
            caught=jnp.array(False),
            time=jnp.array(0, jnp.int32),
        )
        return self.get_obs(state, params), state

    def step_env(
        self, key: jax.Array, state: EnvState, action: int | jax.Array, params: EnvParams
    ) -> tuple[Observation, EnvState, jax.Array, jax.Array, dict[str, Any]]:
        self.check_inputs(action, params)
        action = jnp.clip(jnp.asarray(action), 0, 4)
        # One draw of all the step's randomness: action slip, Gaussian noise (2), predator (2).
        u = jax.random.uniform(key, (5,))

        # Wall-checked end points of the agent's move and of the predator's five options, at once.
        executed = executed_action(u[0], action, params)
        noise = jnp.sqrt(params.noise_variance) * gaussian_pair(u[1], u[2])
        moves = jnp.asarray(MOVES)
        starts = jnp.concatenate([state.agent_pos[None], jnp.broadcast_to(state.predator_pos, (5, 2))])
        displacements = jnp.concatenate(
            [(moves[executed] * params.step_size + noise)[None], moves * params.predator_step_size]
        )
        ends = move(starts, displacements, params)

        # The agent moves first: food and capture along its move.
        agent = ends[0]
        others = jnp.concatenate([state.food_pos, state.predator_pos[None]])
        distance = point_segment_distance(others, state.agent_pos, agent)
        eaten_now = ~state.food_eaten & (distance[:-1] <= params.eat_radius)
        food_eaten = state.food_eaten | eaten_now
        won = jnp.all(food_eaten)
        caught = distance[-1] < params.capture_radius

        # Then the predator, unless the game is already over: the best of its 4 moves w.p.
        # predator_chase_prob, else a uniformly random action.
        greedy = jnp.argmin(jnp.sum((ends[1:5] - agent) ** 2, axis=-1))
        random_action = jnp.minimum(jnp.floor(u[4] * 5).astype(jnp.int32), 4)
        chased = ends[1 + jnp.where(u[3] < params.predator_chase_prob, greedy, random_action)]
        predator = jnp.where(won | caught, state.predator_pos, chased)
        predator_path = point_segment_distance(agent, state.predator_pos, predator)
        caught = caught | (predator_path < params.capture_radius)

        n_eaten = jnp.sum(eaten_now).astype(jnp.float32)
        death = jnp.where(caught, params.death_penalty, 0.0)
        reward = params.time_penalty + params.food_reward * n_eaten + death
        food_module = params.food_module_time_penalty + params.food_module_food_reward * n_eaten
        predator_module = jnp.where(caught, params.predator_module_death_penalty, params.predator_module_time_reward)

        state = EnvState(
            agent_pos=agent,
            predator_pos=predator,
            food_pos=state.food_pos,
            food_eaten=food_eaten,
            caught=caught,
            time=state.time + 1,
        )
        info = {
            "module_rewards": jnp.stack([food_module, predator_module]).astype(jnp.float32),
            "won": won,
            "caught": caught,
        }
        return self.get_obs(state, params), state, jnp.asarray(reward, jnp.float32), won | caught, info

    def get_obs(self, state: EnvState, params: EnvParams, key: jax.Array | None = None) -> Observation:
        s = params.world_size
        agent = state.agent_pos / s
        walls = wall_distances(state.agent_pos, params) / s
        if params.features not in FEATURES:
            raise ValueError(f"BunnyWorld: features must be one of {FEATURES}, got {params.features!r}.")
        if params.features == "absolute":
            predator, food = state.predator_pos / s, closest_food(state) / s
        else:  # offsets from the agent: what a module must steer by, at a scale a small MLP resolves
            offset = lambda p: jnp.clip((p - state.agent_pos) / params.offset_scale, -1.0, 1.0)
            predator, food = offset(state.predator_pos), offset(closest_food(state))
        full = jnp.concatenate([agent, predator, food, walls]).astype(jnp.float32)
        return Observation(
            full=full,
            arbitrator=full,
            modules=(
                jnp.concatenate([agent, food, walls]).astype(jnp.float32),
                jnp.concatenate([agent, predator, walls]).astype(jnp.float32),
            ),
        )


def closest_food(state: EnvState) -> jax.Array:
    """Position of the nearest uneaten food particle; the agent's own position once all are eaten."""
    d2 = jnp.sum((state.food_pos - state.agent_pos) ** 2, axis=-1)
    nearest = state.food_pos[jnp.argmin(jnp.where(state.food_eaten, jnp.inf, d2))]
    return jnp.where(jnp.all(state.food_eaten), state.agent_pos, nearest)


ENV_CLASS = BunnyWorld


def draw(ax: Any, state: EnvState, params: EnvParams) -> None:
    """Draw one (unbatched) state onto matplotlib `ax`: walls grey, agent blue, predator red, uneaten food green."""
    from matplotlib.patches import Circle, Rectangle

    if np.shape(state.agent_pos) != (2,):
        raise ValueError(f"render draws one state; agent_pos has shape {np.shape(state.agent_pos)} (batched?).")
    s = float(params.world_size)
    ax.add_patch(Rectangle((0, 0), s, s, fill=False, edgecolor="black", linewidth=2))
    for x0, y0, x1, y1 in np.asarray(params.walls):
        if x0 <= x1 and y0 <= y1:
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor="dimgrey", edgecolor="black"))
    food = np.asarray(state.food_pos)[~np.asarray(state.food_eaten)]
    if len(food):
        ax.scatter(food[:, 0], food[:, 1], s=40, c="forestgreen", marker="o", label="food", zorder=3)
    agents = ((state.agent_pos, "royalblue", "bunny"), (state.predator_pos, "crimson", "predator"))
    for pos, color, label in agents:
        ax.add_patch(Circle(tuple(np.asarray(pos)), 1.0, color=color, label=label, zorder=4))
    ax.set_xlim(-1, s + 1)
    ax.set_ylim(-1, s + 1)
    ax.set_aspect("equal")
    ax.set_title(f"Bunny World, t = {int(state.time)}")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=3, fontsize=9, frameon=False)


def render(state: EnvState, params: EnvParams, path: str) -> str:
    """Draw one (unbatched) state (see `draw`) to a PNG at `path`; returns the path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5, 5), dpi=100)
    FigureCanvasAgg(fig)
    draw(fig.add_subplot(), state, params)
    fig.savefig(path, bbox_inches="tight")
    return path


# ---------------------------------------------------------------------------------------------
# Relations between params fields (each field's own range is declared next to it, above), run by
# `envs.check` on concrete params before anything compiles.


def check_relations(params: EnvParams) -> None:
    """Raise a one-line ValueError when fields that are each in range contradict each other."""
    chosen, stay = float(params.action_success_prob), float(params.stay_slip_prob)
    moved = chosen + float(params.opposite_slip_prob) + 3 * float(params.other_slip_prob)
    stayed = chosen + 4 * stay
    if abs(moved - 1) > 1e-6 or abs(stayed - 1) > 1e-6:
        raise ValueError(
            "the execution-noise table must sum to 1: action_success_prob + opposite_slip_prob + "
            f"3 * other_slip_prob = {moved:g} and action_success_prob + 4 * stay_slip_prob = {stayed:g} "
            "(paper: 0.8 + 0.02 + 3 * 0.06 and 0.8 + 4 * 0.05)."
        )
    s, c = float(params.world_size), float(params.spawn_clearance)
    if not 2 * c < s:
        raise ValueError(
            f"spawn_clearance={c:g} leaves no room to start in a world of world_size={s:g} "
            "(it must be below world_size / 2)."
        )
    for i, (x0, y0, x1, y1) in enumerate(np.asarray(params.walls, np.float64)):
        if x0 > x1 and y0 > y1:
            continue  # empty in both axes: a padding row (see the module docstring)
        if x0 > x1 or y0 > y1 or min(x0, y0) < 0 or max(x1, y1) > s:
            raise ValueError(
                f"walls[{i}]=({x0:g}, {y0:g}, {x1:g}, {y1:g}) must be (x0, y0, x1, y1) with 0 <= x0 <= x1 <= "
                f"world_size and 0 <= y0 <= y1 <= world_size (world_size={s:g}), or empty in both axes "
                "(x0 > x1 and y0 > y1) to pad a layout."
            )
    reach = (s - 2 * c) * np.sqrt(2)
    if float(params.min_start_distance) > reach:
        raise ValueError(
            f"min_start_distance={float(params.min_start_distance):g} is farther than any two start "
            f"points can be ({reach:.3g}: the diagonal of the start square)."
        )
    # The food is the first free points of 4 * num_food + 32 uniform candidates (`reset_env`): refuse a
    # num_food that the free part of the start square cannot be expected to hold.
    # `is_free` in numpy, on a grid of the start square (no JAX op may run before the checks are done).
    n, walls = params.num_food, np.asarray(params.walls, np.float64)
    grid = np.linspace(c, s - c, 101)
    p = np.stack(np.meshgrid(grid, grid), -1).reshape(-1, 1, 2)
    valid = (walls[:, 0] <= walls[:, 2]) & (walls[:, 1] <= walls[:, 3])
    in_wall = np.all((p >= walls[:, :2] - c) & (p <= walls[:, 2:] + c), axis=-1) & valid
    free = float(np.mean(~np.any(in_wall, axis=-1)))
    if free * (4 * n + 32) < n:
        raise ValueError(
            f"num_food={n} does not fit: {free:.1%} of the start square is free (spawn_clearance={c:g} from every "
            f"wall and the border), so the {4 * n + 32} candidate points hold about {free * (4 * n + 32):.0f} free "
            "ones; use fewer food particles, a smaller spawn_clearance or fewer walls."
        )

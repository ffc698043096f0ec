"""Qbert (paper G.3): ALE's Q*bert, stepped from inside `jax.jit` / `lax.scan`.

**Batched, unlike the pure-JAX domains.** One `Qbert` object owns a batch of
`num_envs` ALE games (one C++ `ale_py.AtariVectorEnv`). Every array it takes
or returns carries that leading `num_envs` axis:

    obs, state = env.reset(key, params)                      # frames [num_envs, 84, 84, 4]
    obs, state, reward, terminated, truncated, info = env.step(key, state, action, params)
    # action int [num_envs]; reward, terminated, truncated [num_envs];
    # info["module_rewards"] [num_envs, 4]; info["is_reset_step"] [num_envs]

Do not `jax.vmap` `reset`/`step` (it raises): the games live in C++, and a
batch of them is already what `num_envs` gives. To run S seeds or reward
settings side by side, build one env with `num_envs=S*E` and reshape; module
rewards for other settings can be recomputed from `info["events"]` with
`envs.qbert_rewards.module_rewards` (pure, vmappable over params).

Stepping goes through ale-py's XLA FFI calls (`AtariVectorEnv.xla()`): the
emulator runs as a custom call inside the compiled program, ordered by the
8-byte env handle that `QbertState.handle` threads from call to call.

Preprocessing is ALE's standard DQN pipeline, done in C++: frameskip 4 with
max-pooling over the last two frames, 84x84 greyscale, a stack of the last 4
frames (newest last, `frames[..., -1]`), up to 30 no-op steps after each reset,
FIRE on reset, 108k-frame (27k-step) episode cap (truncation). The score is
not clipped. Sticky actions (`sticky_actions`, ALE's repeat_action_probability)
default to 0.0, the DQN setting of the paper's era; 0.25 is the newer
Machado et al. (2018) protocol.

Auto-reset is ALE's NEXT_STEP mode: the step that ends an episode returns the
episode's true last frame (so `info["final_observation"]` is the returned
observation itself), and the *next* `step` call ignores its action and resets
that game. That reset step is no transition of the MDP: `info["is_reset_step"]`
flags it, and its reward, module rewards and events are zero there. Mask it
out of replay/learning.

Actions are the paper's five: 0 NOOP, 1 UP, 2 RIGHT, 3 LEFT, 4 DOWN (the
diagonal hops), mapped onto ALE's minimal action set
(NOOP, FIRE, UP, RIGHT, LEFT, DOWN), so FIRE is never used.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from gymnax.environments import spaces

from envs.core import ModularEnvironment, Observation, check_batched_actions, check_params, no_vmap
from envs.protocol import Protocol
from envs.qbert_rewards import (
    BONUS_LOOKBACK,
    EVENT_COLUMNS,
    NO_RUN,
    QbertEvents,
    decompose,
    event_counts,
    mask_events,
    module_rewards,
)
from gracias_jax.fields import Check, FieldError, bounded, check_value

INSTALL_HINT = 'pip install ".[atari]"  (or: pip install "ale-py>=0.12,<0.13")'

# Paper action index -> index into ALE's minimal action set (NOOP, FIRE, UP, RIGHT, LEFT, DOWN).
ACTION_NAMES = ("NOOP", "UP", "RIGHT", "LEFT", "DOWN")
MINIMAL_ACTION_INDEX = (0, 2, 3, 4, 5)

ALE_BATCH = (
    "one Qbert env already steps a batch of num_envs ALE games in C++. Build it with num_envs = "
    "(runs x envs) and reshape."
)
FRAME_SHAPE = (84, 84, 4)  # height, width, stacked frames (newest last)


@struct.dataclass
class EnvParams:
    """Module reward scales (paper Table 3, setting 1 by default).

    Only rewards live here, all floats, so the five settings stack into one
    batched pytree. The dynamics (sticky actions, episode cap, ...) are fixed
    when the C++ games are built: they are constructor arguments.

    Table 3 prints the Life module as "Death Penalty 1, Timestep Reward -10"
    (row 2: 5, -50). Read literally, that rewards dying and punishes surviving,
    the opposite of the paper's own text (G.3: "Every time step the agent
    survives, this module receives a positive reward, and whenever the agent
    dies, it receives a penalty"). We read the two columns as swapped: death
    -10 (row 2: -50), survival +1 per step (row 2: +5), the same shape as Bunny
    World's AvoidPredator (death -20, time +1) and consistent with "row 2 is
    row 1 times five".

    The fields are not declared `envs.core.module_reward`, though only the modules read them: DDQN
    trains on every setting, as the recorded runs did.
    """

    death_penalty: float = bounded(-10.0)  # Life: per life lost (or game over)
    time_reward: float = bounded(1.0)  # Life: per step survived
    transition_reward: float = bounded(5.0)  # ColorTransition: per cube turned to the target colour
    completion_reward: float = bounded(20.0)  # ColorTransition: once per completed level
    luring_reward: float = bounded(10.0)  # Disc: per Coily lured off the pyramid
    caught_reward: float = bounded(10.0)  # Green: per Sam or green ball caught


@struct.dataclass
class QbertState:
    """Everything the jitted step needs besides the C++ games themselves (all [num_envs, ...])."""

    handle: jax.Array  # uint8[8]: the ALE vector env; threading it orders the FFI calls
    frames: jax.Array  # uint8[num_envs, 84, 84, 4]: the latest observation (for render)
    lives: jax.Array  # int32[num_envs]: lives after the last step
    prev_done: jax.Array  # bool[num_envs]: the last step ended an episode, so the next is a reset step
    score_history: jax.Array  # int32[num_envs, BONUS_LOOKBACK]: recent scores, oldest first
    episode_return: jax.Array  # float32[num_envs]: unclipped score so far this episode
    time: jax.Array  # int32[num_envs]: steps so far this episode
    bonus_run: jax.Array  # int32[num_envs]: the bonus-tick rule's run (envs.qbert_rewards: NO_RUN, HELD, IN_BONUS)
    event_totals: jax.Array  # float32[len(EVENT_COLUMNS)]: events summed over the games since reset (or cleared)


# paper Table 3 (Life columns read as swapped, see EnvParams); setting 1 first.
REWARD_SETTINGS: tuple[dict[str, float], ...] = tuple(
    dict(
        death_penalty=d,
        time_reward=t,
        transition_reward=tr,
        completion_reward=c,
        luring_reward=lu,
        caught_reward=ca,
    )
    for d, t, tr, c, lu, ca in (
        (-10.0, 1.0, 5.0, 20.0, 10.0, 10.0),
        (-50.0, 5.0, 5.0, 20.0, 10.0, 10.0),
        (-10.0, 1.0, 25.0, 100.0, 10.0, 10.0),
        (-10.0, 1.0, 5.0, 20.0, 50.0, 10.0),
        (-10.0, 1.0, 5.0, 20.0, 10.0, 50.0),
    )
)

# Qbert run defaults (`TrainConfig` fields): the paper gives the protocol (30M steps, 40k-step
# epochs, 20 test episodes) and the module network (Mnih et al. 2015) but no Qbert
# hyper-parameters. The DQN ones are Nature DQN's (gamma 0.99, 1M replay, 50k steps before
# learning, epsilon 1 -> 0.1 over 1M steps, target copy every 10k updates; 4 games per run and
# one update per vector step = Nature's one update per 4 steps), with Adam as in the paper's
# Tables 5-6 at 1e-4 (Nature used RMSProp 2.5e-4). The DDPG ones are Lillicrap et al.'s
# (gamma 0.99, tau 0.001, actor lr 1e-4), with that one rate for the critic too (actor_lr
# sets the actor's apart; Lillicrap's critic rate is 1e-3).
QBERT_CONFIG: dict[str, Any] = dict(
    num_epochs=750,
    train_steps_per_epoch=40_000,
    test_episodes=20,
    learning_starts=50_000,
    buffer_size=1_000_000,
    batch_size=32,
    epsilon_start=1.0,
    epsilon_end=0.1,
    epsilon_decay_steps=1_000_000,
    module_lr=1e-4,
    module_gamma=0.99,
    target_update_period=10_000,
    arbitrator_lr=1e-4,
    arbitrator_gamma=0.99,
    tau=0.001,
)
QBERT_NUM_ENVS = 4  # ALE games per run

# The paper's protocol (appendix E): 30M env steps per run in 40k-step epochs (750 epochs, counted as 7500
# "episodes" by the sweep's 10 per epoch; `--steps` sets it in env steps), each followed by 20 greedy test
# games; the DQN/DDPG defaults of `QBERT_CONFIG`. Setting 1 comparable, setting 2 (the
# death penalty x5) where GM-Q should suffer (experiments.report).
PROTOCOL = Protocol(
    episodes=7500,
    from_paper=True,
    train_steps_per_epoch=40_000,
    test_episodes=20,
    comparable=1,
    paper_claims=("gmq_qbert",),
    incomparable=2,
    config={k: v for k, v in QBERT_CONFIG.items() if k not in ("num_epochs", "train_steps_per_epoch", "test_episodes")},
)

ENV_KWARGS = ("num_envs", "sticky_actions", "num_threads", "noop_max", "max_episode_frames")
# What the constructor's arguments accept (checked before any ALE game is built).
CONSTRUCTOR_CHECKS = dict(
    num_envs=Check(int, lo=1),
    sticky_actions=Check(float, lo=0, hi=1),
    num_threads=Check(int, lo=0),
    noop_max=Check(int, lo=0),
    max_episode_frames=Check(int, lo=1),
)


def require_ale() -> Any:
    """Import ale_py and check it can play Qbert; raise a clear error naming the fix if not."""
    try:
        import ale_py
        from ale_py import roms
    except ImportError as err:
        raise ImportError(
            "The Qbert environment needs ale-py (the Arcade Learning Environment, which ships "
            f"the Qbert ROM). Install it with: {INSTALL_HINT}"
        ) from err
    if not hasattr(getattr(ale_py, "AtariVectorEnv", None), "xla"):
        raise ImportError(
            f"The Qbert environment needs ale-py 0.12 (AtariVectorEnv.xla), found "
            f"{getattr(ale_py, '__version__', 'unknown')}. Install it with: {INSTALL_HINT}"
        )
    try:
        rom = roms.get_rom_path("qbert")
    except Exception:  # noqa: BLE001 - ale-py raises different errors per version
        rom = None
    if rom is None:
        raise FileNotFoundError(
            f"ale-py is installed but has no Qbert ROM (ale-py >= 0.9 bundles it). Reinstall it with: {INSTALL_HINT}"
        )
    return ale_py


class Qbert(ModularEnvironment):
    """A batch of `num_envs` ALE Q*bert games with the paper's four reward modules."""

    module_names = ("life", "color_transition", "disc", "green")
    params_class = EnvParams
    # per-epoch metrics: `state.event_totals`, cleared at each epoch's start (gracias_jax.families.counting_events)
    event_columns = tuple(column for column, _ in EVENT_COLUMNS)
    trainer_family = "ale"  # gracias_jax.make_trainer: pixel frame ring, E games per run (gracias_jax.families.ale)

    def __init__(
        self,
        num_envs: int = 1,
        sticky_actions: float = 0.0,
        num_threads: int = 0,
        noop_max: int = 30,
        max_episode_frames: int = 108_000,
    ) -> None:
        """Build the C++ games now, so a missing ale-py/ROM fails here, before any compile.

        Args:
          num_envs: games stepped together (the leading axis of every array).
          sticky_actions: ALE repeat_action_probability (0.0: DQN era; 0.25: Machado et al.).
          num_threads: ALE worker threads (0: ALE's default, one per core up to num_envs).
          noop_max: at most this many random no-op steps after each reset.
          max_episode_frames: emulator frames before truncation (108k = 30 min of play).
        """
        given = dict(
            num_envs=num_envs,
            sticky_actions=sticky_actions,
            num_threads=num_threads,
            noop_max=noop_max,
            max_episode_frames=max_episode_frames,
        )
        try:
            given = {name: check_value(name, CONSTRUCTOR_CHECKS[name], v) for name, v in given.items()}
        except FieldError as e:
            raise FieldError(f"Qbert: {e}") from None
        num_envs, sticky_actions = given["num_envs"], given["sticky_actions"]
        ale_py = require_ale()
        from gymnasium.vector import AutoresetMode  # ale-py depends on gymnasium

        ale_py.ALEInterface.setLoggerMode(ale_py.LoggerMode.Error)  # no banner per game
        self.num_envs = int(num_envs)
        self.sticky_actions = float(sticky_actions)
        self.vector_env = ale_py.AtariVectorEnv(
            "qbert",
            num_envs=self.num_envs,
            num_threads=num_threads,
            repeat_action_probability=self.sticky_actions,
            reward_clipping=False,  # the global reward is the game score; modules need raw points
            noop_max=noop_max,
            max_num_frames_per_episode=max_episode_frames,
            episodic_life=False,  # a life lost is a Life-module event, not an episode end
            autoreset_mode=AutoresetMode.NEXT_STEP,
        )
        self._handle, xla_reset, xla_step = self.vector_env.xla()

        @no_vmap("Qbert.reset", ALE_BATCH)
        def _reset(handle, seeds):
            handle, (frames, info) = xla_reset(handle, seed=seeds)
            return handle, frames, info["lives"]

        @no_vmap("Qbert.step", ALE_BATCH)
        def _step(handle, ale_actions):
            handle, (frames, score, terminated, truncated, info) = xla_step(handle, ale_actions)
            return handle, frames, score, terminated, truncated, info["lives"]

        self._ffi_reset, self._ffi_step = _reset, _step
        self._action_table = np.asarray(MINIMAL_ACTION_INDEX, np.int32)

    # -- gymnax API -------------------------------------------------------------------------

    @property
    def name(self) -> str:
        return "Qbert"

    @property
    def num_actions(self) -> int:
        return len(ACTION_NAMES)

    @property
    def default_params(self) -> EnvParams:
        return EnvParams()

    def action_space(self, params: EnvParams | None = None) -> spaces.Discrete:
        """One game's action space (step takes `num_envs` of these)."""
        return spaces.Discrete(self.num_actions)

    def observation_space(self, params: EnvParams | None = None) -> spaces.Box:
        """One game's frame stack (arrays returned carry a leading `num_envs` axis)."""
        return spaces.Box(0, 255, FRAME_SHAPE, jnp.uint8)

    def reset_seeds(self, key: jax.Array) -> jax.Array:
        """The per-game ALE seeds `reset(key, ...)` uses (int32 [num_envs])."""
        return jax.random.randint(key, (self.num_envs,), 0, np.iinfo(np.int32).max, jnp.int32)

    def get_obs(self, state: QbertState, params: EnvParams | None = None, key: Any = None) -> Observation:
        """The observation of `state`'s current frames (gymnax's hook; what `reset` and `step` return)."""
        return observation(state.frames)

    def reset(self, key: jax.Array, params: EnvParams | None = None) -> tuple[Observation, QbertState]:
        """Reset all `num_envs` games, seeding ALE from `key` (see `reset_seeds`)."""
        if params is None:
            params = self.default_params
        check_params(self, params)
        state = self._reset(key, params)
        return observation(state.frames), state  # one array behind every view, not seven copies

    def step(
        self,
        key: jax.Array,
        state: QbertState,
        action: jax.Array,
        params: EnvParams | None = None,
    ) -> tuple[Observation, QbertState, jax.Array, jax.Array, jax.Array, dict[str, Any]]:
        """Step all games once; ALE auto-resets a finished game on its next step.

        `action` is int [num_envs] in 0..4 (`ACTION_NAMES`). `key` is unused:
        ALE's own per-game RNG (seeded at `reset`) draws the no-ops and sticky
        actions. Returns the gymnax 1.0 six-tuple, every array batched.
        """
        if params is None:
            params = self.default_params
        self.check_inputs(action, params)  # before jit, so concrete actions are range-checked
        state, reward, terminated, truncated, info = self._step(key, state, action, params)
        obs = observation(state.frames)  # one array behind every view, not seven copies
        return obs, state, reward, terminated, truncated, {**info, "final_observation": obs}

    @functools.partial(jax.jit, static_argnames=("self",))
    def _reset(self, key: jax.Array, params: EnvParams) -> QbertState:
        del params
        handle, frames, lives = self._ffi_reset(jnp.asarray(self._handle), self.reset_seeds(key))
        n = self.num_envs
        state = QbertState(
            handle=handle,
            frames=_to_nhwc(frames),
            lives=lives,
            prev_done=jnp.zeros(n, bool),
            score_history=jnp.zeros((n, BONUS_LOOKBACK), jnp.int32),
            episode_return=jnp.zeros(n, jnp.float32),
            time=jnp.zeros(n, jnp.int32),
            bonus_run=jnp.full(n, NO_RUN, jnp.int32),
            event_totals=jnp.zeros(len(EVENT_COLUMNS), jnp.float32),
        )
        return state  # the public reset builds the Observation, so jit outputs the frames once

    @functools.partial(jax.jit, static_argnames=("self",))
    def _step(
        self, key: jax.Array, state: QbertState, action: jax.Array, params: EnvParams
    ) -> tuple[QbertState, jax.Array, jax.Array, jax.Array, dict[str, Any]]:
        del key
        ale_actions = jnp.asarray(self._action_table)[action]
        handle, frames, score, terminated, truncated, lives = self._ffi_step(state.handle, ale_actions)
        state = state.replace(handle=handle)
        _, state, reward, terminated, truncated, info = transition(
            state, _to_nhwc(frames), score, terminated, truncated, lives, params
        )
        del info["final_observation"]  # rebuilt outside, so jit outputs the frames once
        return state, reward, terminated, truncated, info

    def check_inputs(self, action: Any, params: Any) -> None:
        """Trace-time checks: params unbatched, one integer action per game, in range when concrete."""
        check_batched_actions(self, action, params, ACTION_NAMES)

    def close(self) -> None:
        """Stop the C++ games (the object is unusable afterwards)."""
        self.vector_env.close()


def observation(frames: jax.Array) -> Observation:
    """Every module, the arbitrator and the monolithic agent see the whole screen (paper G.3)."""
    return Observation(full=frames, arbitrator=frames, modules=(frames,) * len(Qbert.module_names))


def transition(
    state: QbertState,
    frames: jax.Array,
    score: jax.Array,
    terminated: jax.Array,
    truncated: jax.Array,
    lives: jax.Array,
    params: EnvParams,
) -> tuple[Observation, QbertState, jax.Array, jax.Array, jax.Array, dict[str, Any]]:
    """The pure part of `Qbert.step`: ALE's outputs for one step -> rewards, info, next state.

    `state.handle` must already be the handle ALE returned for this step. Kept
    apart from the FFI call so tests can drive it with synthetic score streams.
    """
    is_reset = state.prev_done  # ALE ignored the action and reset these games this step
    valid = ~is_reset
    events, bonus_run = decompose(
        score, state.score_history, state.bonus_run, state.lives, lives, terminated, truncated
    )
    events = mask_events(events, valid)
    mod_rewards = module_rewards(events, params, valid)
    reward = jnp.where(valid, score, 0).astype(jnp.float32)

    history = jnp.concatenate([state.score_history[:, 1:], score[:, None].astype(jnp.int32)], axis=1)
    history = jnp.where(valid[:, None], history, 0)  # a new episode starts with no history
    episode_return = jnp.where(is_reset, 0.0, state.episode_return + reward)
    time = jnp.where(is_reset, 0, state.time + 1)
    new_state = state.replace(
        frames=frames,
        lives=lives,
        prev_done=terminated | truncated,
        score_history=history,
        episode_return=episode_return,
        time=time,
        bonus_run=jnp.where(valid, bonus_run, NO_RUN),  # NO_RUN after an episode's end already
        event_totals=state.event_totals + event_counts(events),
    )
    obs = observation(frames)
    info = {
        "module_rewards": mod_rewards,  # [num_envs, 4], order of Qbert.module_names
        "is_reset_step": is_reset,  # mask these transitions out of learning
        "lives": lives,
        "events": events,  # QbertEvents of [num_envs] counts, to re-weight for other settings
        "episode_return": episode_return,  # includes this step's score; read it where done
        "episode_length": time,
        "terminated": terminated,
        "truncated": truncated,
        "final_observation": obs,  # NEXT_STEP mode: the returned frame is the episode's last
    }
    return obs, new_state, reward, terminated, truncated, info


def _to_nhwc(frames: jax.Array) -> jax.Array:
    """ALE's [N, stack, H, W] to the [N, H, W, stack] layout flax convolutions take."""
    return jnp.transpose(frames, (0, 2, 3, 1))


def render(state: QbertState, params: EnvParams | None, path: str, env_index: int = 0) -> str:
    """Save the newest frame of game `env_index` (84x84 grey, as the agent sees it) to a PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    del params
    frames = np.asarray(state.frames)
    if frames.ndim != 4:
        raise ValueError(f"Qbert render: expected frames [num_envs, 84, 84, 4], got {frames.shape}.")
    fig = Figure(figsize=(4, 4.4), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.imshow(frames[env_index, :, :, -1], cmap="gray", vmin=0, vmax=255, interpolation="nearest")
    ax.set_axis_off()
    ax.set_title(
        f"Qbert game {env_index}: lives {int(np.asarray(state.lives)[env_index])}, "
        f"score {float(np.asarray(state.episode_return)[env_index]):g}, "
        f"step {int(np.asarray(state.time)[env_index])}",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path)
    return path


ENV_CLASS = Qbert

__all__ = [
    "ACTION_NAMES",
    "ENV_CLASS",
    "ENV_KWARGS",
    "EnvParams",
    "QbertEvents",
    "QbertState",
    "Qbert",
    "REWARD_SETTINGS",
    "PROTOCOL",
    "QBERT_CONFIG",
    "QBERT_NUM_ENVS",
    "observation",
    "render",
    "require_ale",
    "transition",
]

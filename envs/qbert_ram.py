"""Qbert on the console's 128 bytes of RAM: `--env qbert_ram`, the Qbert domain an MLP agent learns on a CPU.

    env, params = envs.make("qbert_ram", num_envs=4)              # 4 ALE games on the host
    obs, state = env.reset(key, params)                           # obs.full float32 [4, 128]
    obs, state, r, terminated, truncated, info = env.step(key, state, actions, params)   # actions int [4]

The same domain as `envs.qbert` (paper G.3) but for what the agent sees: the paper's five actions
(NOOP and the four hops), the module rewards decomposed from the unclipped score and the lives
(`envs.qbert_rewards`, the same pure functions) under the five settings of Table 3, the global reward
the game score, FIRE and up to `noop_max - 1` no-op frames after every reset, 108k frames per episode
(truncation), sticky actions off by default. Only the observation differs (a deviation from the paper,
docs/deviations.md): every module, the arbitrator and DDQN see the same RAM vector, as the paper feeds
the whole screen to every module, either

* ``observation="bytes"`` (default): the 128 bytes scaled to [0, 1] (x / 255), or
* ``observation="bits"``: the 1024 bits of the 128 bytes, each 0 or 1.

**Host games, like MO-Gymnasium's** (the "host" trainer family, `gracias_jax.families.host`): a plain-Python
simulator (`envs.host_env`, whose `HostEnv` holds the io_callback, the token and the packed outputs): one
env owns `num_envs` `ale_py.ALEInterface` games (`RamGames`), stepped one after another in one host call
per vector step; the MLP learners of the vector domains. The consoles are saved with each checkpoint
(`snapshot`), so a resumed run continues on the very same games. ALE's own vector env (the pixel
domain's XLA FFI path) returns screens only, never RAM. A game whose episode ended is reset in the same
step: the returned observation is the new episode's first, `info["final_observation"]` the true last one.

The reset follows ALE's vector env (`ale_py.AtariVectorEnv`, the pixel domain's) frame for frame:
`reset_game`, one FIRE frame, then a uniform draw k in 0..noop_max-1 and k - 1 single no-op frames;
an agent step is 4 frames with the score summed and no max-pooling (nothing is drawn). The no-op
draws come from a numpy generator seeded per game (ALE's vector env uses its own C++ generator), so
the two domains play the same games only with `noop_max=0`; tests/test_qbert_ram.py checks them
equal score for score, life for life, event for event, there.
"""

from __future__ import annotations

import pickle
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs.core import Observation, check_params
from envs.host_env import HostEnv, HostSimulator
from envs.protocol import Protocol
from envs.qbert import ACTION_NAMES, MINIMAL_ACTION_INDEX, QBERT_CONFIG, REWARD_SETTINGS, EnvParams, require_ale
from envs.qbert_rewards import BONUS_LOOKBACK, EVENT_COLUMNS, NO_RUN, decompose, event_counts, module_rewards
from gracias_jax.fields import Check, FieldError, check_value

RAM_BYTES = 128
FRAMESKIP = 4  # emulator frames per agent step, as the pixel domain's
OBSERVATIONS = {"bytes": RAM_BYTES, "bits": 8 * RAM_BYTES}  # observation -> its length
ENV_KWARGS = ("num_envs", "sticky_actions", "noop_max", "max_episode_frames", "observation")
CONSTRUCTOR_CHECKS = dict(
    num_envs=Check(int, lo=1),
    sticky_actions=Check(float, lo=0, hi=1),
    noop_max=Check(int, lo=0),
    max_episode_frames=Check(int, lo=1),
    observation=Check(str, choices=tuple(OBSERVATIONS)),
)

# Chosen before any run, from what the domain and the budget are (docs/qbert.md, "Qbert on RAM"): the pixel
# domain's DQN/DDPG values (Nature DQN, Lillicrap et al.: gamma 0.99, Adam 1e-4, batch 32, tau 0.001, one
# update per vector step of 4 games) with the replay, warm-up and exploration scaled to a run of 1-2M env
# steps instead of 50M (buffer 200k, 20k steps before learning, epsilon 1 -> 0.1 over 250k steps), a target
# copy every 2,500 updates (10k env steps), and the paper's Table 5-6 MLPs (64-64-32 modules and DDQN,
# 64-128-64 arbitrator), the sizes of every other MLP domain here.
RAM_CONFIG: dict[str, Any] = {
    **{k: v for k, v in QBERT_CONFIG.items() if k not in ("num_epochs", "train_steps_per_epoch", "test_episodes")},
    "learning_starts": 20_000,
    "buffer_size": 200_000,
    "epsilon_decay_steps": 250_000,
    "target_update_period": 2_500,
    "module_hidden": (64, 64, 32),
    "arbitrator_hidden": (64, 128, 64),
}

# 1M env steps per run (25 epochs of the paper's 40k steps; counted as 250 "episodes" by the sweep's 10
# per epoch; `--steps` sets it in env steps), 10 greedy test games after each epoch; setting 1 comparable,
# setting 2 (the death penalty x5) where GM-Q should suffer, as on the pixel domain.
PROTOCOL = Protocol(
    episodes=250,
    train_steps_per_epoch=40_000,
    test_episodes=10,
    comparable=1,
    incomparable=2,
    default_preset_episodes=20,
    config=RAM_CONFIG,
    paper_claims=("gmq_qbert",),
    budget_note='Qbert on RAM at 1M env steps x 3 seeds: docs/results.md, "Qbert".',
)


@struct.dataclass
class RamState:
    """All [num_envs, ...] but `token`."""

    token: jax.Array  # uint32: threads the host calls in order
    obs: jax.Array  # float32 [E, D]: the current observations (RAM, encoded)
    lives: jax.Array  # int32 [E]: lives at the current observation
    score_history: jax.Array  # int32 [E, BONUS_LOOKBACK]: the episode's recent scores, oldest first
    episode_return: jax.Array  # float32 [E]: game score so far this episode
    episode_length: jax.Array  # int32 [E]: steps so far this episode
    bonus_run: jax.Array  # int32 [E]: the bonus-tick rule's run (envs.qbert_rewards: NO_RUN, HELD, IN_BONUS)
    event_totals: jax.Array  # float32 [len(EVENT_COLUMNS)]: events summed over the games since reset (or cleared)


class RamGames(HostSimulator):
    """`n` ALE Q*bert games on the host (`envs.host_env`): the score is the reward, the lives an extra column;
    the module rewards are decomposed from them in JAX (`QbertRAM.step`)."""

    module_names = ("life", "color_transition", "disc", "green")
    num_actions = len(ACTION_NAMES)
    action_names = ACTION_NAMES
    observation_bounds = (0.0, 1.0)
    extra_columns = ("lives",)
    module_rewards_on_host = False  # envs.qbert_rewards' pure functions, shared with the pixel domain

    def __init__(self, n: int, sticky_actions: float, noop_max: int, max_episode_frames: int, observation: str) -> None:
        super().__init__(n)
        ale_py = require_ale()
        from ale_py import roms

        ale_py.ALEInterface.setLoggerMode(ale_py.LoggerMode.Error)
        self.rom = roms.get_rom_path("qbert")
        self.sticky_actions, self.noop_max, self.max_frames = sticky_actions, noop_max, max_episode_frames
        self.episode_cap = -(-max_episode_frames // FRAMESKIP)  # agent steps (27,000 by default)
        self.bits = observation == "bits"
        self.observation_size = OBSERVATIONS[observation]
        self.games = [self._console(ale_py, seed=i) for i in range(n)]
        minimal = self.games[0].getMinimalActionSet()
        self.actions = [minimal[i] for i in MINIMAL_ACTION_INDEX]
        self.fire, self.noop = minimal[1], minimal[0]
        self.rngs = [np.random.default_rng(i) for i in range(n)]
        self.frames = np.zeros(n, np.int64)  # frames played this episode (the truncation clock)
        self.ram = np.zeros((n, RAM_BYTES), np.uint8)  # each console's RAM, as last read

    def _console(self, ale_py: Any, seed: int) -> Any:
        ale = ale_py.ALEInterface()
        ale.setFloat("repeat_action_probability", self.sticky_actions)
        ale.setInt("random_seed", seed)
        ale.loadROM(self.rom)
        return ale

    def new_episode(self, i: int) -> None:
        """ALE's vector-env reset: reset_game, a FIRE frame, then k - 1 no-op frames, k uniform in 0..noop_max-1."""
        ale = self.games[i]
        ale.reset_game()
        ale.act(self.fire)
        for _ in range(int(self.rngs[i].integers(max(self.noop_max, 1))) - 1):
            ale.act(self.noop)
            if ale.game_over():
                ale.reset_game()
        self.frames[i] = 0

    def reset(self, seeds: np.ndarray) -> np.ndarray:
        for i, (ale, seed) in enumerate(zip(self.games, seeds.tolist())):
            ale.setInt("random_seed", int(seed))
            ale.loadROM(self.rom)  # applies the seed (sticky actions), as ALE's seeded reset does
            self.rngs[i] = np.random.default_rng(int(seed))
            self.new_episode(i)
            ale.getRAM(self.ram[i])
        return self.encode_many(self.ram)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, None, np.ndarray, np.ndarray]:
        """(the encoded RAM, the score of the agent step's 4 frames, no module rewards, terminated, truncated)."""
        n = len(self.games)
        score, terminated, truncated = np.zeros(n, np.float32), np.zeros(n, bool), np.zeros(n, bool)
        for i, (ale, a) in enumerate(zip(self.games, actions.tolist())):
            action = self.actions[a]
            for _ in range(FRAMESKIP):  # ALE's vector env: stop at game over or the episode's frame cap
                score[i] += ale.act(action)
                self.frames[i] += 1
                if ale.game_over() or self.frames[i] >= self.max_frames:
                    break
            terminated[i] = ale.game_over()
            truncated[i] = not terminated[i] and self.frames[i] >= self.max_frames
            ale.getRAM(self.ram[i])
        return self.encode_many(self.ram), score, None, terminated, truncated

    def restart(self, done: np.ndarray) -> np.ndarray:
        for i in np.flatnonzero(done):
            self.new_episode(i)
            self.games[i].getRAM(self.ram[i])
        return self.encode_many(self.ram)

    def extras(self) -> np.ndarray:
        """Each console's lives, float32 [E, 1]."""
        return np.asarray([[ale.lives()] for ale in self.games], np.float32)

    def encode_many(self, ram: np.ndarray) -> np.ndarray:
        """uint8 [n, 128] -> float32 [n, D]: bytes / 255, or the bits (`encode` in JAX: the same floats)."""
        if self.bits:
            return np.unpackbits(ram, axis=-1).astype(np.float32)
        return ram.astype(np.float32) * np.float32(1 / 255)

    def screen(self, i: int) -> np.ndarray:
        """Game `i`'s screen as the console shows it, uint8 RGB [210, 160, 3] (for the rollout GIFs)."""
        return self.games[i].getScreenRGB()

    def snapshot(self) -> bytes:
        """Everything the games hold (consoles with their RNGs, no-op generators, frame clocks), so that a
        checkpointed run resumes on the very same games (`gracias_jax.grids.one_by_one`)."""
        return pickle.dumps(
            dict(
                consoles=[ale.cloneState(include_rng=True) for ale in self.games],
                rngs=[rng.bit_generator.state for rng in self.rngs],
                frames=self.frames.copy(),
            )
        )

    def restore(self, blob: bytes) -> None:
        """The games of `snapshot()`."""
        saved = pickle.loads(blob)
        if len(saved["consoles"]) != len(self.games):
            raise ValueError(
                f"qbert_ram: a snapshot of {len(saved['consoles'])} games cannot restore {len(self.games)}."
            )
        for ale, console, rng, state in zip(self.games, saved["consoles"], self.rngs, saved["rngs"]):
            ale.act(self.noop)  # measured: a console that has not run a frame since its reset restores inexactly
            ale.restoreState(console)
            rng.bit_generator.state = state
        self.frames[:] = saved["frames"]

    def close(self) -> None:
        self.games = []


class QbertRAM(HostEnv):
    """`num_envs` ALE Q*bert games observed through their RAM, with the paper's four reward modules."""

    simulator_class = RamGames
    params_class = EnvParams
    num_actions = len(ACTION_NAMES)
    # per-epoch metrics: `state.event_totals`, cleared at each epoch's start (gracias_jax.families.counting_events)
    event_columns = tuple(column for column, _ in EVENT_COLUMNS)

    def __init__(
        self,
        num_envs: int = 1,
        sticky_actions: float = 0.0,
        noop_max: int = 30,
        max_episode_frames: int = 108_000,
        observation: str = "bytes",
    ) -> None:
        given = dict(
            num_envs=num_envs,
            sticky_actions=sticky_actions,
            noop_max=noop_max,
            max_episode_frames=max_episode_frames,
            observation=observation,
        )
        try:
            given = {name: check_value(name, CONSTRUCTOR_CHECKS[name], v) for name, v in given.items()}
        except FieldError as e:
            raise FieldError(f"qbert_ram: {e}") from None
        self.sticky_actions, self.observation_kind = float(given["sticky_actions"]), given["observation"]
        super().__init__(
            int(given["num_envs"]),
            sticky_actions=self.sticky_actions,
            noop_max=int(given["noop_max"]),
            max_episode_frames=int(given["max_episode_frames"]),
            observation=self.observation_kind,
        )

    @property
    def name(self) -> str:
        return "qbert_ram"

    @property
    def games(self) -> RamGames:
        return self.simulator

    def reset(self, key: jax.Array, params: EnvParams | None = None) -> tuple[Any, RamState]:
        params = self.default_params if params is None else params
        check_params(self, params)
        token, obs, extras = self.host_reset(key)
        n = self.num_envs
        state = RamState(
            token,
            obs,
            extras[:, 0].astype(jnp.int32),
            jnp.zeros((n, BONUS_LOOKBACK), jnp.int32),
            jnp.zeros(n, jnp.float32),
            jnp.zeros(n, jnp.int32),
            jnp.full(n, NO_RUN, jnp.int32),
            jnp.zeros(len(EVENT_COLUMNS), jnp.float32),
        )
        return self.observation(obs), state

    def step(self, key: jax.Array, state: RamState, action: jax.Array, params: EnvParams | None = None):
        """Step all games once (`key` unused: ALE's per-game RNG, seeded at `reset`, draws the sticky actions);
        the gymnax 1.0 six-tuple, every array batched; `info["events"]` are the score's `QbertEvents`."""
        params = self.default_params if params is None else params
        self.check_inputs(action, params)
        out = self.host_step(state.token, action)
        score = out.reward.astype(jnp.int32)
        last_lives, next_lives = out.extras[:, 0].astype(jnp.int32), out.next_extras[:, 0].astype(jnp.int32)
        terminated, truncated = out.terminated, out.truncated
        events, bonus_run = decompose(
            score, state.score_history, state.bonus_run, state.lives, last_lives, terminated, truncated
        )  # bonus_run is NO_RUN where the episode ended
        reward = score.astype(jnp.float32)
        done = terminated | truncated
        history = jnp.concatenate([state.score_history[:, 1:], score[:, None]], axis=1)
        episode_return, episode_length = state.episode_return + reward, state.episode_length + 1
        info = dict(
            module_rewards=module_rewards(events, params),
            events=events,
            lives=last_lives,
            episode_return=episode_return,
            episode_length=episode_length,
            terminated=terminated,
            truncated=truncated,
            final_observation=self.observation(out.final_obs),
        )
        state = RamState(
            out.token,
            out.obs,
            jnp.where(done, next_lives, last_lives),
            jnp.where(done[:, None], 0, history),  # a new episode starts with no history
            jnp.where(done, 0.0, episode_return),
            jnp.where(done, 0, episode_length),
            bonus_run,
            state.event_totals + event_counts(events),
        )
        return self.observation(out.obs), state, reward, terminated, truncated, info

    # The compact observation (`gracias_jax.replay.flat`): the replay keeps each observation's 128 RAM bytes once.

    def compact_obs(self, obs: Observation) -> jax.Array:
        """The RAM bytes uint8 [..., 128] behind views [..., D]: the host's encoding inverted exactly (x * 255
        lies within 5e-5 of the byte; the bits are packed again). The host call keeps sending the encoded
        floats, so acting reads what it always did."""
        if self.observation_kind == "bits":
            return jnp.packbits(obs.full > 0.5, axis=-1)
        return jnp.round(obs.full * 255).astype(jnp.uint8)

    def expand_obs(self, ram: jax.Array) -> Observation:
        """The views of RAM bytes uint8 [..., 128], bit for bit those of the host's `RamGames.encode_many`."""
        return self.observation(encode(ram, self.observation_kind == "bits"))

    def screen(self, index: int = 0) -> np.ndarray:
        """Game `index`'s current screen, uint8 RGB [210, 160, 3] (what `draw` shows in the rollout GIFs)."""
        return self.games.screen(index)


def encode(ram: jax.Array, bits: bool) -> jax.Array:
    """`RamGames.encode_many` in JAX: uint8 [..., 128] -> float32 [..., D], the same floats (bytes / 255 is one
    correctly rounded float32 product on either side)."""
    if bits:
        return jnp.unpackbits(ram, axis=-1).astype(jnp.float32)
    return ram.astype(jnp.float32) * jnp.float32(1 / 255)


def draw(ax: Any, screen: Any, params: Any) -> None:
    """A host rollout's state is the console's RGB screen (`QbertRAM.screen`): draw it as the player sees it."""
    del params
    ax.imshow(np.asarray(screen), interpolation="nearest")
    ax.set_axis_off()


def render(state: RamState, params: Any, path: str, env_index: int = 0) -> str:
    """Save game `env_index`'s observation (its 128 RAM bytes as a 8 x 16 grid, or its bits) to a PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    del params
    obs = np.asarray(state.obs)[env_index]
    fig = Figure(figsize=(5, 3), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.imshow(obs.reshape(8, -1), cmap="gray", vmin=0, vmax=1, interpolation="nearest", aspect="auto")
    ax.set_title(
        f"qbert_ram game {env_index}: step {int(np.asarray(state.episode_length)[env_index])}, "
        f"score {float(np.asarray(state.episode_return)[env_index]):g}",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path)
    return path


ENV_CLASS = QbertRAM

__all__ = [
    "ENV_CLASS",
    "ENV_KWARGS",
    "EnvParams",
    "PROTOCOL",
    "QbertRAM",
    "RAM_CONFIG",
    "REWARD_SETTINGS",
    "RamGames",
    "RamState",
    "draw",
    "encode",
    "render",
]

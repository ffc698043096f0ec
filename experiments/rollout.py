"""Watch a trained agent: one greedy episode as a GIF, the world beside the arbitrator's weights w.

    path = write_rollout_gif("racetrack", env, params, agent, learners, key, "figures/rollout_gracias.gif")

`record_episode` plays one greedy (epsilon 0) episode in one jitted `lax.scan`
over `max_steps_in_episode` steps, recording every state and the w that chose
each action, then cuts it at the first terminated or truncated step. The world
is drawn by the domain's `envs.draw` (what `envs.render` draws); w is drawn as
bars: GRACIAS's weights in [0, 1], Arbi-Q's one-hot choice of module, and a
constant w = 1 for the agents without an arbitrator (GM-Q, DDQN). Long
episodes are subsampled to at most `max_frames` frames, so a GIF lasts a few
seconds and stays well under 2 MB.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import envs
from gracias_jax.agent import Agent
from gracias_jax.agents import label_of
from gracias_jax.grids.chunked import FAST_COMPILE

MAX_FRAMES = 100  # at FPS frames per second: at most 5 s
FPS = 20
DPI = 64


def bars_title(agent: Agent) -> str:
    """What the bars show, from what the arbitrator declares (`gracias_jax.arbitrators.base`)."""
    arbitrator = agent.arbitrator
    if not arbitrator.learns:
        return "no arbitrator: w = 1 (constant)"
    if arbitrator.one_hot:
        return f"{arbitrator.label}: chosen module (one-hot w)"
    return f"{arbitrator.label} arbitrator's weights w"


def make_recorder(
    agent: Agent,
    env: Any,
    horizon: int,
    compiler_options: dict[str, Any] | None = None,
) -> Callable[[Any, Any, jax.Array], dict[str, Any]]:
    """recorder(learners, env_params, key) -> one greedy episode from a reset, as numpy arrays.

    The episode is `horizon` steps in one jitted scan (compiled once, by default
    at XLA's lowest optimisation level, `FAST_COMPILE`; env params are traced, so
    other settings reuse it), cut on the host at the first
    terminated or truncated step: states [L + 1] (pytree), w [L, K], rewards [L],
    length L. Step t acts on states[t] with weights w[t] and reaches states[t + 1];
    the last state is the final one (steps are `step_env`'s, without auto-reset).
    """

    def run(learners: Any, env_params: Any, key: jax.Array):
        k_reset, key = jax.random.split(key)
        obs, state = env.reset_env(k_reset, env_params)

        def step(carry, key):
            obs, state = carry
            k_act, k_env = jax.random.split(key)
            w, action = agent.act(learners, obs, k_act, 0.0, agent.preference(env_params))
            obs, state, reward, terminated, _ = env.step_env(k_env, state, action, env_params)
            done = terminated | env.is_truncated(state, env_params)
            return (obs, state), (state, w, reward, done)

        _, (states, w, rewards, done) = jax.lax.scan(step, (obs, state), jax.random.split(key, horizon))
        states = jax.tree.map(lambda first, rest: jnp.concatenate([first[None], rest]), state, states)
        return states, w, rewards, done

    # One episode runs in milliseconds; compiling its scan is what costs (25 s of the recorder's 25 s
    # on Bunny World on a loaded 2-core CPU, 13 s at XLA's lowest backend optimisation level).
    run = jax.jit(run, compiler_options=FAST_COMPILE if compiler_options is None else compiler_options)

    def recorder(learners: Any, env_params: Any, key: jax.Array) -> dict[str, Any]:
        states, w, rewards, done = run(learners, env_params, key)
        done = np.asarray(done)
        length = int(np.argmax(done)) + 1 if done.any() else horizon
        return dict(
            states=jax.tree.map(lambda x: np.asarray(x)[: length + 1], states),
            w=np.asarray(w)[:length],
            rewards=np.asarray(rewards)[:length],
            length=length,
        )

    return recorder


def record_episode(
    agent: Agent,
    env: Any,
    learners: Any,
    env_params: Any,
    key: jax.Array,
    compiler_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One greedy episode of `agent` on `env_params` (see `make_recorder`), up to `max_steps_in_episode`;
    on host games that show a screen (`env.screen`), `record_host_episode`'s."""
    if hasattr(env, "screen"):
        return record_host_episode(agent, env, learners, env_params, key)
    horizon = int(env_params.max_steps_in_episode)
    return make_recorder(agent, env, horizon, compiler_options)(learners, env_params, key)


def record_host_episode(
    agent: Agent, env: Any, learners: Any, env_params: Any, key: jax.Array, max_frames: int = MAX_FRAMES
) -> dict[str, Any]:
    """One greedy episode of game 0 of a host-games env (its `num_envs` games all play; game 0 is recorded)
    up to its first end or `env.episode_cap` steps, one jitted act and one env step per Python step.

    The states are the console's screens (`env.screen(0)`, drawn by the domain's `draw`). At most about
    2 * `max_frames` of them are kept (every s-th step, s doubling as the episode grows), so a long game
    holds no more than a few hundred screens; `state_at(t)` is the newest kept screen at or before step t.
    """
    act = jax.jit(jax.vmap(agent.act, (None, 0, 0, None)))
    step = jax.jit(env.step)
    k_reset, key = jax.random.split(key)
    obs, state = env.reset(k_reset, env_params)
    kept, stride, w_all, rewards = {0: env.screen(0)}, 1, [], []
    for t in range(1, int(env.episode_cap) + 1):
        key, k_act, k_env = jax.random.split(key, 3)
        w, action = act(learners, obs, jax.random.split(k_act, env.num_envs), 0.0)
        obs, state, reward, terminated, truncated, _ = step(k_env, state, action, env_params)
        w_all.append(np.asarray(w)[0])
        rewards.append(float(np.asarray(reward)[0]))
        done = bool(np.asarray(terminated | truncated)[0])
        if t % stride == 0 and not done:  # after the end, game 0 shows the next episode's first screen
            kept[t] = env.screen(0)
        if len(kept) > 2 * max_frames:
            stride *= 2
            kept = {i: x for i, x in kept.items() if i % stride == 0}
        if done:
            break
    length, steps = len(rewards), sorted(kept)

    def state_at(t: int) -> np.ndarray:
        return kept[max(i for i in steps if i <= t)]

    return dict(state_at=state_at, w=np.stack(w_all), rewards=np.asarray(rewards, np.float32), length=length)


def frame_indices(num_states: int, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """Every k-th state, with k the smallest stride giving at most `max_frames` frames, plus the last state."""
    if max_frames < 2:
        raise ValueError(f"max_frames must be at least 2 (the first and the last state), got {max_frames}.")
    stride = math.ceil(num_states / (max_frames - 1)) if num_states > max_frames else 1
    picked = np.arange(0, num_states, stride)
    return picked if picked[-1] == num_states - 1 else np.append(picked, num_states - 1)


def bar_labels(agent: Agent, env: Any) -> tuple[str, ...]:
    """One label per entry of w: the env's module names, or the monolithic net's for DDQN."""
    if agent.num_modules == env.num_modules:
        return tuple(env.module_names)
    return ("monolithic",) if agent.num_modules == 1 else tuple(f"w{i}" for i in range(agent.num_modules))


def write_rollout_gif(
    env_name: str,
    env: Any,
    params: Any,
    agent: Agent,
    learners: Any,
    key: jax.Array,
    path: str,
    title: str = "",
    max_frames: int = MAX_FRAMES,
    compiler_options: dict[str, Any] | None = None,
) -> str:
    """Record one greedy episode of `agent` (with `learners`, one run's) on `params`; write it as a GIF at `path`."""
    episode = record_episode(agent, env, learners, params, key, compiler_options)
    return draw_rollout_gif(env_name, env, params, agent, episode, path, title, max_frames)


def draw_rollout_gif(
    env_name: str,
    env: Any,
    params: Any,
    agent: Agent,
    episode: dict[str, Any],
    path: str,
    title: str = "",
    max_frames: int = MAX_FRAMES,
) -> str:
    """Write a recorded episode (from `make_recorder`) as a GIF at `path`; returns `path`.

    Each frame shows the state as `envs.draw` draws it, and w as bars: the
    weights that choose the action from that state (the final state repeats
    the last step's w).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from PIL import Image  # a matplotlib dependency

    length, w, rewards = episode["length"], episode["w"], episode["rewards"]
    state_at = episode.get("state_at") or (lambda t: jax.tree.map(lambda x: x[t], episode["states"]))
    returns = np.concatenate([[0.0], np.cumsum(rewards)])  # return so far at each state
    labels = bar_labels(agent, env)

    fig = Figure(figsize=(7.5, 5.0), dpi=DPI)
    canvas = FigureCanvasAgg(fig)
    world = fig.add_axes((0.03, 0.12, 0.6, 0.74))  # fixed positions: every frame has the same layout
    world.set_axis_off()  # the world has its own border
    bars_ax = fig.add_axes((0.71, 0.22, 0.26, 0.6))
    bars = bars_ax.bar(range(len(labels)), w[0], color="tab:purple")
    bars_ax.set_xticks(range(len(labels)), labels, rotation=20, fontsize=9)
    bars_ax.set_ylim(0.0, 1.05)
    bars_ax.set_yticks([0.0, 0.5, 1.0])
    bars_ax.set_title(bars_title(agent), fontsize=9)
    heading = fig.suptitle("", fontsize=10)
    # Blitting: the axes, ticks and labels are drawn once into a background; each frame restores it
    # and draws only what moves (the world's drawing, the bars, the titles). Redrawing the whole
    # figure per frame spent most of a GIF's time laying out the same tick labels again.
    frames, background = [], None
    for t in frame_indices(length + 1, max_frames):
        for bar, height in zip(bars, w[min(t, length - 1)]):
            bar.set_height(float(height))
        _remove_drawing(world)
        envs.draw(env_name, world, state_at(t), params)
        heading.set_text(f"{title}  step {t}/{length}  return {returns[t]:.1f}".strip())
        if background is not None and world.get_legend() is not None:
            world.get_legend().remove()  # the first frame's legend is in the background: the same key every frame
        moving = [*_drawing(world, legend=False), world.title, *bars, heading]
        for artist in moving:
            artist.set_animated(True)
        if background is None:
            canvas.draw()  # all but `moving`, with the world's limits and aspect as envs.draw set them
            background = canvas.copy_from_bbox(fig.bbox)
        canvas.restore_region(background)
        for artist in moving:
            fig.draw_artist(artist)
        frames.append(Image.fromarray(np.array(canvas.buffer_rgba())))
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(1000 / FPS), loop=0)
    return path


def _drawing(ax: Any, legend: bool = True) -> list[Any]:
    """What `envs.draw` put on `ax`: its patches, lines, collections, texts (and legend)."""
    key = ax.get_legend() if legend else None
    return [*ax.patches, *ax.lines, *ax.collections, *ax.texts, *ax.images, *([key] if key is not None else [])]


def _remove_drawing(ax: Any) -> None:
    """Take away what `envs.draw` put on `ax`, but its legend (cheaper than `ax.clear()`, which rebuilds
    the axes' ticks); the legend goes after the next `envs.draw` has made its own."""
    for artist in _drawing(ax, legend=False):
        artist.remove()


def rollout_title(agent_name: str, env_name: str, setting: int, seed: int) -> str:
    return f"{label_of(agent_name)} on {env_name}, setting {setting}, seed {seed}, greedy:"


def rollout_setting(settings: Sequence[int]) -> int:
    """Index into a sweep's settings of the one its GIFs show: setting 1, else the first one run."""
    return list(settings).index(1) if 1 in settings else 0

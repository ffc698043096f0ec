"""docs/qbert.md: the numbers the code computes from shapes and constants, and the recorded game's facts.

Nothing here reads a timing or trains anything:

* the pixel domain's memory: one frame stack (`envs.qbert.FRAME_SHAPE`), the frame ring's bytes per transition
  and per run (`gracias_jax.replay.frames.replay_bytes`, what the trainer prints before allocating) against
  obs + next-obs stacks per learner (the same sum as `frames.describe_replay`);
* the Nature CNNs' parameter counts (`gracias_jax.networks`, laid out by `jax.eval_shape`);
* Qbert on RAM's replay bytes (`benchmarks/replay_memory.py`'s `replays`, `jax.eval_shape` of the trainer's
  `init`: it builds the ALE consoles, so it needs ale-py, but plays no frame of training);
* the real game recorded in tests/test_qbert.py (`RECORDED_GAME`, read from the file's source, not imported):
  how ALE paid its level bonuses, how many cubes a level has, where its green ball came;
* the Table 3 settings (`envs.qbert.REWARD_SETTINGS`) as a table.
"""

from __future__ import annotations

import ast
import functools
import os
from collections.abc import Sequence

import numpy as np

from experiments.published.core import ROOT, generator
from experiments.published.sections.common import meta

# ---- the pixel domain's memory --------------------------------------------------------------------------------


def _ring_cell_bytes(num_weights: int | None) -> int:
    """Bytes of one ring slot (one transition of one game): every field of `FrameRing` but the counter."""
    from envs.qbert import Qbert
    from gracias_jax.replay import frames

    b = frames.replay_bytes(1, 1, len(Qbert.module_names), num_weights)
    cells = frames.ring_steps(1, 1)
    return (b["total"] - b["count"]) // cells


def _stack_bytes() -> int:
    from envs.qbert import FRAME_SHAPE

    return int(np.prod(FRAME_SHAPE))  # uint8


@generator
def qbert_doc_bytes(what: str) -> str:
    """'stack': one game's observation (84x84x4 uint8) in bytes; 'frame': one 84x84 frame; 'transition': the
    ring's bytes per transition for GRACIAS (the executed w stored), 'transition_no_w' without it."""
    from gracias_jax.replay.frames import FRAME

    if what == "stack":
        return f"{_stack_bytes():,}"
    if what == "frame":
        return f"{int(np.prod(FRAME)):,}"
    if what == "transition":
        return f"{_ring_cell_bytes(4):,}"
    if what == "transition_no_w":
        return f"{_ring_cell_bytes(None):,}"
    raise ValueError(f"bytes {what!r}: stack, frame, transition or transition_no_w")


@generator
def qbert_doc_stack_buffer(transitions: int, next_obs: bool = False) -> str:
    """A replay of full frame stacks for `transitions` transitions of one game, in GB (1e9 bytes): '1.4 GB'."""
    n = transitions * _stack_bytes() * (2 if next_obs else 1)
    return f"{n / 1e9:.1f} GB"


@generator
def qbert_doc_ring_share(learners: int = 1) -> str:
    """The ring's bytes per GRACIAS transition as a fraction of `learners` obs + next-obs stack pairs: '1/8'."""
    return f"1/{round(2 * _stack_bytes() * learners / _ring_cell_bytes(4))}"


@generator
def qbert_doc_ring_table(buffer_sizes: Sequence[int], labels: Sequence[str] = (), num_envs: int = 4) -> str:
    """Per buffer_size: the frame ring's bytes for GRACIAS (replay_bytes) and obs + next-obs stacks for its five
    learners (four modules and the arbitrator), as `describe_replay` prints them."""
    from envs.qbert import Qbert
    from gracias_jax.replay import frames

    k = len(Qbert.module_names)
    lines = [
        f"| buffer_size, E = {num_envs} | frame ring (GRACIAS) | obs + next-obs stacks, {k + 1} learners |",
        "|---:|---:|---:|",
    ]
    for i, size in enumerate(buffer_sizes):
        ring = frames.replay_bytes(size, num_envs, k, k)["total"]
        cells = frames.ring_steps(size, num_envs) * num_envs
        copies = cells * 2 * _stack_bytes() * (k + 1)
        label = f" ({labels[i]})" if i < len(labels) and labels[i] else ""
        lines.append(f"| {size:,}{label} | {frames._mb(ring)} | {frames._mb(copies)} |")
    return "\n".join(lines)


@generator
def qbert_doc_ring_size(buffer_size: int, num_envs: int = 4) -> str:
    """The GRACIAS frame ring's bytes at `buffer_size` ('6.61 GiB'), as the trainer prints it."""
    from envs.qbert import Qbert
    from gracias_jax.replay import frames

    k = len(Qbert.module_names)
    return frames._mb(frames.replay_bytes(buffer_size, num_envs, k, k)["total"])


# ---- the Nature CNNs ------------------------------------------------------------------------------------------


@functools.cache
def _params(net: str) -> int:
    import jax
    import jax.numpy as jnp

    from envs.qbert import ACTION_NAMES, FRAME_SHAPE, Qbert
    from gracias_jax import networks

    key, frames = jax.random.PRNGKey(0), jnp.zeros(FRAME_SHAPE, jnp.uint8)
    k = len(Qbert.module_names)
    if net == "qnet":
        tree = jax.eval_shape(networks.NatureQNet(len(ACTION_NAMES)).init, key, frames)
    elif net == "actor":
        tree = jax.eval_shape(networks.CNNActor(k).init, key, frames)
    elif net == "critic":
        tree = jax.eval_shape(networks.CNNCritic().init, key, frames, jnp.zeros(k))
    else:
        raise ValueError(f"network {net!r}: qnet, actor or critic")
    return sum(int(np.prod(x.shape)) for x in jax.tree.leaves(tree))


@generator
def qbert_doc_params(net: str, how: str = "exact") -> str:
    """A Nature CNN's parameter count: 'qnet' (one module, five actions), 'actor' or 'critic' (GRACIAS's DDPG
    arbitrator, four weights); 'exact' ('1,686,693') or 'millions' ('1.7M')."""
    n = _params(net)
    return f"{n:,}" if how == "exact" else f"{n / 1e6:.1f}M"


# ---- Qbert on RAM's replay ------------------------------------------------------------------------------------


@functools.cache
def _ram_replay(agent: str, observation: str) -> tuple[dict[str, int], dict[str, int]]:
    from benchmarks.replay_memory import field_bytes, replays

    compact, views = replays(agent, observation)
    return field_bytes(compact), field_bytes(views)


def _obs_fields(d: dict[str, int]) -> int:
    return sum(v for name, v in d.items() if name.endswith("obs"))


@generator
def qbert_doc_ram_replay(what: str, agent: str = "gracias", observation: str = "bytes") -> str:
    """benchmarks/replay_memory.py at RAM_CONFIG's buffer_size: 'compact' and 'views' (total MB, 1e6 bytes),
    'ratio' (views / compact, '17.2x'), 'obs_compact' / 'obs_views' (the observation fields' MB), 'obs_ratio',
    'rest' (the other fields' MB, the same in both), 'buffer' (transitions)."""
    compact, views = _ram_replay(agent, observation)
    mb = lambda n: f"{n / 1e6:,.1f} MB"  # noqa: E731
    if what == "compact":
        return mb(sum(compact.values()))
    if what == "views":
        return mb(sum(views.values()))
    if what == "ratio":
        return f"{sum(views.values()) / sum(compact.values()):.1f}x"
    if what == "obs_compact":
        return mb(_obs_fields(compact))
    if what == "obs_views":
        return mb(_obs_fields(views))
    if what == "obs_ratio":
        return f"{_obs_fields(views) / _obs_fields(compact):.0f}x"
    if what == "rest":
        rest = sum(compact.values()) - _obs_fields(compact)
        if rest != sum(views.values()) - _obs_fields(views):
            raise ValueError("the non-observation fields differ between the two layouts")
        return mb(rest)
    if what == "buffer":
        from envs.qbert_ram import RAM_CONFIG

        return f"{RAM_CONFIG['buffer_size'] // 1000}k"
    raise ValueError(f"ram replay {what!r}: compact, views, ratio, obs_compact, obs_views, obs_ratio, rest, buffer")


# ---- Qbert on RAM: the bytes-or-bits runs ---------------------------------------------------------------------


@generator
def qbert_doc_slower(folder: str, other_folder: str, agent: str = "ddqn") -> str:
    """How much slower `folder`'s agent stepped than `other_folder`'s (config.json timing): '13%'."""
    a = meta(folder)["timing"][agent]["steps_per_s"]
    b = meta(other_folder)["timing"][agent]["steps_per_s"]
    return f"{100 * (1 - a / b):.0f}%"


# ---- the recorded game (tests/test_qbert.py) ------------------------------------------------------------------

TEST_FILE = os.path.join(ROOT, "tests", "test_qbert.py")
RECORDED_TEST = "test_recorded_game_decomposes_as_played"


@functools.cache
def _recorded() -> tuple[np.ndarray, int]:
    """(the recorded game's score per step, its length in steps), from the test file's source."""
    with open(TEST_FILE) as f:
        tree = ast.parse(f.read())
    text, length = None, None
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "RECORDED_GAME" for t in node.targets):
            text = ast.literal_eval(node.value)
        if isinstance(node, ast.FunctionDef) and node.name == RECORDED_TEST:
            for call in ast.walk(node):
                if isinstance(call, ast.Call) and getattr(call.func, "attr", None) == "zeros":
                    length = ast.literal_eval(call.args[0])
    if text is None or length is None:
        raise ValueError(f"{TEST_FILE}: no RECORDED_GAME or no np.zeros(length) in {RECORDED_TEST}")
    scores = np.zeros(length, np.int64)
    for item in text.split():
        step, score = map(int, item.split(":"))
        scores[step] = score
    return scores, length


def _bonus_runs() -> list[list[int]]:
    """The runs of +100 steps that are level bonuses: two or more 100s, each within BONUS_LOOKBACK steps of the
    one before (a lone 100 is the green ball)."""
    from envs.qbert_rewards import BONUS_LOOKBACK, HUNDRED_POINTS

    scores, _ = _recorded()
    hundreds = [int(t) for t in np.nonzero(scores == HUNDRED_POINTS)[0]]
    runs: list[list[int]] = []
    for t in hundreds:
        if runs and t - runs[-1][-1] <= BONUS_LOOKBACK:
            runs[-1].append(t)
        else:
            runs.append([t])
    return [r for r in runs if len(r) > 1]


def _full_bonuses() -> list[list[int]]:
    """The bonus runs the game played to the end (scores follow them)."""
    scores, _ = _recorded()
    return [r for r in _bonus_runs() if np.any(scores[r[-1] + 1 :] > 0)]


def _one(values: Sequence[int], what: str) -> int:
    if len(set(values)) != 1:
        raise ValueError(f"the recorded game's {what} differ: {sorted(set(values))}")
    return int(values[0])


@generator
def qbert_doc_recorded(what: str) -> str:
    """A fact of the recorded game: 'steps' (its length), 'levels' (bonuses paid in full), 'ticks' (+100 ticks
    per full bonus), 'span' (steps from a bonus's first tick to its last), 'gap' (the most empty steps between two
    ticks), 'after_cube' (steps from a level's last cube to its first tick), 'cubes' (cubes per level),
    'ball_after_cube' (steps from the green ball back to the nearest cube)."""
    from envs.qbert_rewards import CUBE_POINTS, HUNDRED_POINTS

    scores, length = _recorded()
    full = _full_bonuses()
    cube_steps = np.nonzero(scores % HUNDRED_POINTS == CUBE_POINTS)[0]
    if what == "steps":
        return f"{length:,}"
    if what == "levels":
        return str(len(full))
    if what == "ticks":
        return str(_one([len(r) for r in full], "bonus lengths"))
    if what == "span":
        return str(_one([r[-1] - r[0] + 1 for r in full], "bonus spans"))
    if what == "gap":
        return str(max(b - a - 1 for r in full for a, b in zip(r, r[1:])))
    if what == "after_cube":
        return str(_one([r[0] - int(cube_steps[cube_steps < r[0]].max()) for r in _bonus_runs()], "pauses"))
    if what == "cubes":
        bounds = [-1] + [r[0] for r in _bonus_runs()]
        per_level = [int(((cube_steps > a) & (cube_steps < b)).sum()) for a, b in zip(bounds, bounds[1:])]
        return str(_one(per_level, "cubes per level"))
    if what == "ball_after_cube":
        in_runs = {t for r in _bonus_runs() for t in r}
        balls = [int(t) for t in np.nonzero(scores == HUNDRED_POINTS)[0] if int(t) not in in_runs]
        if len(balls) != 1:
            raise ValueError(f"the recorded game has {len(balls)} green balls, not one")
        return str(int(np.abs(cube_steps - balls[0]).min()))
    raise ValueError(f"recorded {what!r}: steps, levels, ticks, span, gap, after_cube, cubes, ball_after_cube")


# ---- Table 3 --------------------------------------------------------------------------------------------------

_EVENTS = (  # (module, event, EnvParams field)
    ("life", "life lost / game over", "death_penalty"),
    ("life", "any other step", "time_reward"),
    ("color_transition", "each cube to the target colour", "transition_reward"),
    ("color_transition", "level completed (once)", "completion_reward"),
    ("disc", "Coily lured off", "luring_reward"),
    ("green", "Sam or green ball caught", "caught_reward"),
)


@generator
def qbert_doc_settings_table() -> str:
    """Each module reward's params field and its value in every setting of `envs.qbert.REWARD_SETTINGS`."""
    from envs.qbert import REWARD_SETTINGS

    n = len(REWARD_SETTINGS)
    fields = {f for _, _, f in _EVENTS}
    if any(set(s) != fields for s in REWARD_SETTINGS):
        raise ValueError("REWARD_SETTINGS' fields are not the table's")
    lines = [
        "| module | event | params field | " + " | ".join(f"setting {i + 1}" for i in range(n)) + " |",
        "|---|---|---|" + "---:|" * n,
    ]
    for module, event, field in _EVENTS:
        cells = [f"{s[field]:+g}" for s in REWARD_SETTINGS]
        lines.append(f"| {module} | {event} | `{field}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)

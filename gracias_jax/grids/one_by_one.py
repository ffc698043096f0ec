"""A grid's runs one after another, for the domains whose games live outside JAX (ALE's, the host's).

ALE's and MO-Gymnasium's games are stepped by host callbacks, which `jax.vmap` cannot batch, so each
(setting, seed) run is `chunked.run_grid` on a batch of one (`chunked.make_runs(..., restart=...)`):
the same chunks of `checkpoint_every` epochs (one compiled call each, a scan over epochs, reused by every
run), the same NaN/Inf guard inside it, the same checkpoints, under OUT/checkpoints/<label>/run<i>/.
A resumed run gets new games (`Runs.restart`): the games' own state is not in its checkpoint, unless the
env can save it (`resumable`: an `envs.host_env` simulator with `snapshot()` / `restore(blob)`, as
`envs.qbert_ram`'s and `examples.forage`'s): then each checkpoint also writes the games as they are
(OUT/checkpoints/<label>/run<i>/state/games/epoch-<n>.pkl), and a resumed run continues on the very same
games (the same numbers as an uninterrupted run).

A finished run keeps only what the sweep reads (learners, metrics, diverged_at) in
OUT/checkpoints/<label>/run<i>/final/, not its replay, and drops its resumable state.
The runs come back as one `GridResult`, [S, R, ...], as `chunked.run_grid`'s for a vmapped grid.
"""

from __future__ import annotations

import functools
import os
import shutil
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from gracias_jax import checkpoint
from gracias_jax.grids import chunked
from gracias_jax.grids.chunked import GridResult, Runs
from gracias_jax.grids.layout import unflatten_runs


def run_one_by_one(
    runs: Runs,
    inputs: dict[str, Any],
    num_settings: int,
    num_seeds: int,
    devices: list | None = None,
    checkpoint_dir: str | None = None,
    label: str = "grid",
    games: Any = None,
    on_checkpoint: Callable[[int], None] | None = None,
    on_start: Callable[[list[int]], None] | None = None,
    **options: Any,
) -> GridResult:
    """Every run of `inputs` ([S * R, ...]) one after another on the first device; `options` as `run_grid`'s.
    `games`: the training env, whose games each checkpoint also saves if it can (`snapshot`). `on_start`
    (the progress clock) is called once, by the first run that trains: the grid's clock, not each run's, with
    the epochs every run has done (the runs before it finished, itself at its checkpoint's epoch, the rest 0)."""
    compiled: dict[Any, Any] = {}  # one compile for every run of the grid
    started: list[int] = []
    total = num_settings * num_seeds

    def start_once(i: int, first_epoch: int) -> None:
        if on_start is not None and not started:
            on_start([runs.num_epochs] * i + [first_epoch] + [0] * (total - 1 - i))
        started.append(first_epoch)

    done: list[GridResult] = []
    for i in range(total):
        one = jax.tree.map(lambda x, i=i: x[i : i + 1], inputs)
        where = os.path.join(checkpoint_dir, f"run{i}") if checkpoint_dir else None
        result = _finished(runs, one, where, label) if where else None
        if result is None:
            saved = GameSnapshots(games, os.path.join(where, "state", "games")) if where and resumable(games) else None
            result = chunked.run_grid(
                runs,
                one,
                1,
                1,
                list(devices or jax.devices())[:1],
                checkpoint_dir=where and os.path.join(where, "state"),
                label=label,
                compiled=compiled,
                on_checkpoint=_after(saved, on_checkpoint),
                restore_games=saved.restore if saved else None,
                on_start=functools.partial(start_once, i),
                **options,
            )
            if where:
                _keep_final(where, result, runs.num_epochs)
        done.append(result)
    return _together(done, num_settings, num_seeds)


def resumable(games: Any) -> bool:
    """Whether the env `games` can save its games with a checkpoint: an `envs.host_env.HostEnv` whose simulator
    has `snapshot` / `restore` (its `resumable`), or any env with a `snapshot` method."""
    return bool(getattr(games, "resumable", callable(getattr(games, "snapshot", None))))


class GameSnapshots:
    """The host games of one run at each of its checkpoints: the latest only, named by its epoch, written after
    the checkpoint itself (a run killed in between finds no snapshot of that epoch and gets new games)."""

    def __init__(self, games: Any, folder: str) -> None:
        self.games, self.folder = games, folder

    def path(self, epoch: int) -> str:
        return os.path.join(self.folder, f"epoch-{epoch}.pkl")

    def save(self, epoch: int) -> None:
        os.makedirs(self.folder, exist_ok=True)
        with open(self.path(epoch) + ".tmp", "wb") as f:
            f.write(self.games.snapshot())
        os.replace(self.path(epoch) + ".tmp", self.path(epoch))  # complete or absent, never half written
        for name in os.listdir(self.folder):
            if name != os.path.basename(self.path(epoch)):
                os.remove(os.path.join(self.folder, name))

    def restore(self, epoch: int) -> bool:
        """Put back the games of checkpoint `epoch`; False (the run gets new games) if none was saved."""
        if not os.path.exists(self.path(epoch)):
            return False
        with open(self.path(epoch), "rb") as f:
            self.games.restore(f.read())
        return True


def _after(saved: GameSnapshots | None, then: Callable[[int], None] | None) -> Callable[[int], None] | None:
    """The checkpoint callback: save the games first, then `then` (the sweep's progress)."""
    if saved is None:
        return then

    def on_checkpoint(epoch: int) -> None:
        saved.save(epoch)
        if then is not None:
            then(epoch)

    return on_checkpoint


def _keep_final(where: str, result: GridResult, num_epochs: int) -> None:
    state = dict(learners=result.learners, metrics=result.metrics, diverged_at=result.diverged_at)
    checkpoint.save_state(
        os.path.join(where, "final"), num_epochs, state, dict(compile_s=result.compile_s, run_s=result.run_s)
    )
    shutil.rmtree(os.path.join(where, "state"), ignore_errors=True)


def _finished(runs: Runs, one: dict[str, Any], where: str, label: str) -> GridResult | None:
    """The kept result of run `where` if it finished in an earlier command, else None."""
    final = os.path.join(where, "final")
    if not os.path.isdir(final):
        return None
    saved = checkpoint.restore_latest_state(final, _final_shape(runs, one), name=f"run {label} ({where})")
    if saved is None:
        return None
    epoch, state, meta = saved
    return GridResult(
        {k: np.asarray(v) for k, v in state["metrics"].items()},
        state["learners"],
        np.asarray(state["diverged_at"]),
        meta.get("compile_s", 0.0),
        meta.get("run_s", 0.0),
        epoch,
    )


def _final_shape(runs: Runs, one: dict[str, Any]) -> dict[str, Any]:
    carry = jax.eval_shape(runs.init, one)
    _, metrics = jax.eval_shape(runs.chunk(1), carry, one, jax.ShapeDtypeStruct((), jnp.int32))
    learners = jax.eval_shape(chunked.raw_keys, carry["runners"].learners)  # as `run_grid` returns them
    return dict(
        learners=learners,
        diverged_at=jax.ShapeDtypeStruct((1, 1), jnp.int32),
        metrics={k: jax.ShapeDtypeStruct((1, 1, runs.num_epochs) + v.shape[2:], v.dtype) for k, v in metrics.items()},
    )


def _together(results: list[GridResult], num_settings: int, num_seeds: int) -> GridResult:
    """One run's results ([1, 1, ...], setting-major) as the grid's ([S, R, ...])."""
    flat: Callable[..., Any] = lambda *xs: np.concatenate(
        [
            np.asarray(x).reshape((1,) + np.shape(x)[2:])  # noqa: E731
            for x in xs
        ]
    )
    metrics = {k: flat(*(r.metrics[k] for r in results)) for k in results[0].metrics}
    diverged = flat(*(r.diverged_at for r in results))
    learners = jax.tree.map(lambda *xs: np.concatenate([np.asarray(x) for x in xs]), *(r.learners for r in results))
    return GridResult(
        unflatten_runs(metrics, num_settings, num_seeds),
        learners,
        unflatten_runs(diverged, num_settings, num_seeds),
        sum(r.compile_s for r in results),
        sum(r.run_s for r in results),
        min(r.resumed_at for r in results),
    )

"""Run one labelled grid of a sweep (an agent, or a module pre-trained alone): progress display,
checkpoints under OUT/checkpoints/<label>/, time per grid, and the runs the NaN/Inf guard stopped."""

from __future__ import annotations

import dataclasses
import os
import signal
import sys
from typing import Any

import jax
import numpy as np

from experiments.progress import Progress
from experiments.runs import GridResult, flat_inputs, make_runs
from experiments.sweep_plan import SweepPlan
from gracias_jax.agents import AGENTS
from gracias_jax.config import TrainConfig


class GridRunner:
    """Runs a sweep's grids one after another; keeps their results, times and problems."""

    def __init__(self, plan: SweepPlan, problems: list[str]) -> None:
        self.plan = plan
        self.problems = problems  # shared with the sweep: summary.md lists them
        self.results: dict[str, GridResult] = {}  # label -> the grid's metrics and final learners
        self.timing: dict[str, dict[str, float]] = {}
        self.checkpoints_saved = 0

    def run(self, label: str, config: TrainConfig, pretrained: dict[int, Any]) -> tuple[Any, GridResult]:
        """Every (setting, seed) run of `config`, from its checkpoint if there is one; returns (agent, result)."""
        plan, a = self.plan, self.plan.spec
        template = {m: jax.tree.map(lambda x: x[0], p) for m, p in pretrained.items()}  # one example each
        once = self.once_per_seed(config) and not pretrained
        settings = 1 if once else len(a.settings)
        runs = settings * a.seeds
        progress = None if a.quiet else Progress(label, runs, config.num_epochs, config.train_steps_per_epoch)
        batch = make_runs(config, plan.env, template or None, progress.on_epoch if progress else None,
                          **plan.runs_options)
        params = jax.tree.map(lambda x: x[:1], plan.params) if once else plan.params
        inputs = flat_inputs(a.seed, a.seeds, params, pretrained)
        if not a.quiet:
            what = (f"{a.seeds} seeds, once for all {len(a.settings)} settings: no setting changes the global reward"
                    if once else f"{len(a.settings)} settings x {a.seeds} seeds")
            print(f"[{label}] compiling {runs} runs ({what}) on {min(len(plan.devices), runs)} device(s) ...",
                  file=sys.stderr, flush=True)

        def on_start(first_epoch: int) -> None:
            if first_epoch:
                print(f"[{label}] resuming at epoch {first_epoch}/{config.num_epochs} from its checkpoint",
                      file=sys.stderr, flush=True)
            if progress:
                progress.reset(first_epoch)

        checkpoints = os.path.join(a.out, "checkpoints", label.replace(":", "-")) if a.checkpoint_every else None
        result = plan.seam(batch, inputs, settings, a.seeds, plan.devices, on_start=on_start,
                           compiler_options=plan.compiler_options, checkpoint_dir=checkpoints,
                           checkpoint_every=a.checkpoint_every, on_checkpoint=self._on_checkpoint, label=label)
        if progress and result.resumed_at < config.num_epochs:
            progress.finish()
        steps = runs * config.num_epochs * config.train_steps_per_epoch
        if once:
            result = on_every_setting(result, len(a.settings))
        self.results[label] = result
        self.timing[label] = dict(runs=runs, compile_s=result.compile_s, run_s=result.run_s,
                                  steps_per_s=steps / max(result.run_s, 1e-9))
        return batch.agent, result

    def once_per_seed(self, config: TrainConfig) -> bool:
        """Whether `config`'s runs train once per seed and stand for every setting of this sweep: DDQN
        (`trains_once_per_seed`), when the settings differ in module-reward fields only."""
        return (trains_once_per_seed(config) and len(self.plan.setting_params) > 1
                and all("_module_" in name for name in differing_fields(self.plan.setting_params)))

    def diverged(self, label: str, result: GridResult) -> set[tuple[int, int]]:
        """The (setting index, seed) runs the guard stopped, each named in `problems`."""
        bad = {(int(s), int(r)) for s, r in np.argwhere(result.diverged_at >= 0)}
        for s, r in sorted(bad):
            epoch = int(result.diverged_at[s, r])
            self.problems.append(
                f"{label}, setting {self.plan.spec.settings[s]}, seed {r}: a loss, parameter or test metric became "
                f"NaN/Inf in epoch {epoch}; that run was stopped there (its epochs before {epoch} are kept, later "
                "rows are NaN with diverged=1; left out of the summary and figures), the other runs finished")
        return bad

    def _on_checkpoint(self, epoch: int) -> None:
        self.checkpoints_saved += 1
        if self.plan.spec.debug_kill_after_checkpoints == self.checkpoints_saved:  # for the kill-and-resume test
            os.kill(os.getpid(), signal.SIGKILL)


def trains_once_per_seed(config: TrainConfig) -> bool:
    """DDQN learns from the global reward alone, which no reward setting changes (they set module
    rewards only), and seed r has the same key on every setting: one run per seed stands for all."""
    return AGENTS[config.agent].modules == "full"


def on_every_setting(result: GridResult, num_settings: int) -> GridResult:
    """A one-setting `result` ([1, R, ...]) as the same runs on each of `num_settings` settings."""
    tile = lambda x: np.repeat(np.asarray(x), num_settings, axis=0)  # noqa: E731 - [1, R] -> [S, R]
    flat = lambda x: np.tile(np.asarray(x), (num_settings,) + (1,) * (np.ndim(x) - 1))  # [R] -> [S * R], setting-major  # noqa: E731
    return dataclasses.replace(result, metrics={k: tile(v) for k, v in result.metrics.items()},
                               learners=jax.tree.map(flat, result.learners), diverged_at=tile(result.diverged_at))


def differing_fields(params: list[Any]) -> list[str]:
    """The env params fields whose values differ between the reward settings `params`."""
    first = params[0]
    return [f.name for f in dataclasses.fields(first)
            if any(not np.array_equal(np.asarray(getattr(first, f.name)), np.asarray(getattr(p, f.name)))
                   for p in params[1:])]

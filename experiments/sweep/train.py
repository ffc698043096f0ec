"""Stage 3 of a sweep, train: the modules pre-trained alone (the pre-trained presets), then each agent's grid.

`Sweep.run` trains one labelled grid after another (`GridRunner`: progress display, checkpoints under
OUT/checkpoints/<label>/, time per grid, the runs the NaN/Inf guard stopped), draws each agent's weight map,
GIF and front (`experiments.agent_views`, `experiments.front`), and hands what has finished to the write stage
(`experiments.sweep.write`) after every agent. One agent that fails is named in summary.md and the others go
on; a checkpoint that cannot be resumed (`CheckpointError`) stops the sweep writing nothing. The grids run
in `gracias_jax.grids.chunked` (vmapped, in compiled chunks of epochs) or, for games outside JAX, one run after
another (`gracias_jax.grids.one_by_one`): the plan's `run_grid`.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import sys
import time
import traceback
from typing import Any

import jax
import numpy as np

from envs.core import module_reward_fields
from experiments import conditioned, front, report
from experiments.agent_views import AgentViews
from experiments.progress import Progress
from experiments.sweep import write
from experiments.sweep.plan import SweepPlan
from gracias_jax import checkpoint
from gracias_jax.agents import AGENTS
from gracias_jax.config import TrainConfig
from gracias_jax.grids.chunked import GridResult, flat_inputs, make_runs


class Sweep:
    """One sweep: its plan, its grids' results as they come in, and the run folder they go to."""

    def __init__(self, plan: SweepPlan) -> None:
        spec = plan.spec
        if spec.cache_dir:
            jax.config.update("jax_compilation_cache_dir", os.path.expanduser(spec.cache_dir))
        self.spec = spec
        self.out = spec.out
        self.t0 = time.perf_counter()
        self.problems: list[str] = []
        self.plan = plan
        self.grids = GridRunner(self.plan, self.problems)
        self.views = AgentViews(self.plan)
        kind = self.plan.preset.settings
        self.front = (
            front.FrontRecorder(self.plan)
            if kind == front.FRONT
            else conditioned.ConditionedRecorder(self.plan)
            if kind == conditioned.CONDITIONED
            else None
        )
        self.tables: list[report.Table] = []
        self.pretrain_tables: list[report.Table] = []
        self.table_figures: list[str] = []  # drawn from metrics.csv at the end
        self.exit_code = 0

    @property
    def configs(self) -> dict[str, TrainConfig]:
        return self.plan.configs

    @property
    def results(self) -> dict[str, GridResult]:
        return self.grids.results

    def run(self) -> int:
        a = self.spec
        os.makedirs(os.path.join(self.out, "figures"), exist_ok=True)
        # The resolved plan first, so an interrupted run still says what it was. A resumed sweep writes
        # nothing until it has read every checkpoint: one it refuses (CheckpointError) leaves the folder as
        # the interrupted sweep left it, finished agents' results included.
        if not a.resumed:
            write.progress(self)
        failed = False
        try:
            pretrained = self._pretrain() if self.plan.pretrain_modules else {}
            failed = len(pretrained) < len(self.plan.pretrain_modules)
            for name in a.agents:
                failed = not self._train_agent(name, pretrained) or failed
                if not a.resumed:
                    write.progress(self)
        except checkpoint.CheckpointError:
            raise  # a refused --resume writes nothing (see above)
        except BaseException:
            write.results(self)  # what finished, even on Ctrl-C
            raise
        finally:
            for games in self.plan.host_envs:
                games.close()
        write.results(self)
        print(
            f"wrote {self.out}/ (summary.md, metrics.csv, config.json, figures/) in "
            f"{time.perf_counter() - self.t0:.0f} s" + (f"; problems: {len(self.problems)}" if self.problems else ""),
            file=sys.stderr,
        )
        self.exit_code = 1 if failed else 0
        return self.exit_code

    def _train_agent(self, name: str, pretrained: dict[int, Any]) -> bool:
        """One agent's grid, its table rows, weight map and GIF; False if it failed (the sweep goes on)."""
        config = self.plan.configs[name]
        uses = dict(pretrained) if config.frozen_modules else {}
        if config.frozen_modules and len(uses) < len(self.plan.pretrain_modules):
            self.problems.append(f"{name}: skipped, its pre-trained module(s) failed")
            return True
        try:
            agent, result = self.grids.run(name, config, uses)
            diverged = self.grids.diverged(name, result)
            self.tables.append(
                self._events(
                    report.metrics_table(name, self.spec.settings, result.metrics, self.plan.module_names, diverged),
                    result.metrics,
                )
            )
            write.tensorboard(self, name, self.tables[-1])
            self.views.weight_map(name, agent, result, diverged)
            self.views.rollout_gif(name, agent, result, diverged)
            if self.front is not None:  # --preset front: the final policies' vector returns
                self.front.add(name, agent, result, diverged)
        except checkpoint.CheckpointError:
            raise
        except Exception as e:  # noqa: BLE001 - keep every other agent's results
            self.fail(name, e)
            return False
        return True

    def _events(self, table: report.Table, metrics: dict[str, np.ndarray]) -> report.Table:
        """`table` with the env's per-epoch event counts after its columns (Qbert's `events_*`: what the training
        games' module rewards were paid for, `envs.qbert_rewards.EVENT_COLUMNS`; none for other domains)."""
        for column in getattr(self.plan.env, "event_columns", ()):
            if column in metrics:
                table[column] = np.asarray(metrics[column], np.float64).reshape(-1)  # [S, R, E]: metrics_table's rows
        return table

    def _pretrain(self) -> dict[int, Any]:
        """Pre-train each module alone per (setting, seed); save and return {module: params [runs, 1, ...]}."""
        a, out = self.spec, {}
        for m, config in self.plan.pretrain_configs.items():
            name = self.plan.module_names[m]
            label = f"pretrain:{name}"
            try:
                _, result = self.grids.run(label, config, {})
            except checkpoint.CheckpointError:
                raise  # the whole --resume is refused (Sweep.run)
            except Exception as e:  # noqa: BLE001 - report and carry on with what can still run
                self.fail(label, e)
                continue
            diverged = self.grids.diverged(label, result)
            self.pretrain_tables.append(
                self._events(
                    report.metrics_table(
                        label, a.settings, result.metrics, self.plan.module_names, diverged, solo_module=m
                    ),
                    result.metrics,
                )
            )
            write.tensorboard(self, label, self.pretrain_tables[-1])
            params = result.learners.modules.params  # leaves [runs, 1, ...]
            for i, (k, r) in enumerate((k, r) for k in a.settings for r in range(a.seeds) if self.plan.primary):
                checkpoint.save_module(
                    os.path.join(self.out, "modules", name, f"setting{k}_seed{r}"),
                    jax.tree.map(lambda x, i=i: x[i], params),
                    env=a.env,
                    module=name,
                    module_index=m,
                    setting=k,
                    seed=r,
                    base_seed=a.seed,
                    episodes=a.pretrain_episodes,
                    config=dataclasses.asdict(config),
                )
            out[m] = params
        if self.pretrain_tables:
            report.write_csv(report.concat(self.pretrain_tables), os.path.join(self.out, "pretrain_metrics.csv"))
        return out

    def fail(self, label: str, error: BaseException) -> None:
        self.problems.append(f"{label}: failed with {type(error).__name__}: {error}".replace("\n", " ")[:500])
        print(f"[{label}] FAILED:\n{traceback.format_exc()}", file=sys.stderr)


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
        batch = make_runs(
            config, plan.env, template or None, progress.on_epoch if progress else None, **plan.runs_options
        )
        params = jax.tree.map(lambda x: x[:1], plan.params) if once else plan.params
        inputs = flat_inputs(a.seed, a.seeds, params, pretrained)
        if not a.quiet:
            what = (
                f"{a.seeds} seeds, once for all {len(a.settings)} settings: no setting changes the global reward"
                if once
                else f"{len(a.settings)} settings x {a.seeds} seeds"
            )
            print(
                f"[{label}] compiling {runs} runs ({what}) on {min(len(plan.devices), runs)} device(s) ...",
                file=sys.stderr,
                flush=True,
            )

        def on_start(first_epoch: int | list[int]) -> None:
            """A vmapped grid resumes every run at one epoch; runs one after another pass each run's epochs."""
            if isinstance(first_epoch, int):
                where = f"at epoch {first_epoch}/{config.num_epochs}" if first_epoch else ""
            else:
                finished = sum(e == config.num_epochs for e in first_epoch)
                resumed = first_epoch[finished] if finished < len(first_epoch) else 0
                where = (
                    f"with {finished} of {len(first_epoch)} runs finished, run {finished + 1} at epoch "
                    f"{resumed}/{config.num_epochs}"
                    if sum(first_epoch)
                    else ""
                )
            if where:
                print(f"[{label}] resuming {where} from its checkpoint", file=sys.stderr, flush=True)
            if progress:
                progress.reset(first_epoch)

        checkpoints = os.path.join(a.out, "checkpoints", label.replace(":", "-")) if a.checkpoint_every else None
        result = plan.run_grid(
            batch,
            inputs,
            settings,
            a.seeds,
            plan.devices,
            on_start=on_start,
            compiler_options=plan.compiler_options,
            checkpoint_dir=checkpoints,
            checkpoint_every=a.checkpoint_every,
            on_checkpoint=self._on_checkpoint,
            label=label,
        )
        if progress and result.resumed_at < config.num_epochs:
            progress.finish()
        steps = runs * config.num_epochs * config.train_steps_per_epoch
        if once:
            result = on_every_setting(result, len(a.settings))
        self.results[label] = result
        self.timing[label] = dict(
            runs=runs, compile_s=result.compile_s, run_s=result.run_s, steps_per_s=steps / max(result.run_s, 1e-9)
        )
        return batch.agent, result

    def once_per_seed(self, config: TrainConfig) -> bool:
        """Whether `config`'s runs train once per seed and stand for every setting of this sweep: DDQN
        (`trains_once_per_seed`), when the settings differ in module-reward fields only."""
        return (
            trains_once_per_seed(config)
            and len(self.plan.setting_params) > 1
            and module_rewards_only_differ(self.plan.setting_params)
        )

    def diverged(self, label: str, result: GridResult) -> set[tuple[int, int]]:
        """The (setting index, seed) runs the guard stopped, each named in `problems`."""
        bad = {(int(s), int(r)) for s, r in np.argwhere(result.diverged_at >= 0)}
        for s, r in sorted(bad):
            epoch = int(result.diverged_at[s, r])
            self.problems.append(
                f"{label}, setting {self.plan.spec.settings[s]}, seed {r}: a loss, parameter or test metric became "
                f"NaN/Inf in epoch {epoch}; that run was stopped there (its epochs before {epoch} are kept, later "
                "rows are NaN with diverged=1; left out of the summary and figures), the other runs finished"
            )
        return bad

    def _on_checkpoint(self, epoch: int) -> None:
        self.checkpoints_saved += 1
        if self.plan.spec.debug_kill_after_checkpoints == self.checkpoints_saved:  # for the kill-and-resume test
            os.kill(os.getpid(), signal.SIGKILL)


def trains_once_per_seed(config: TrainConfig) -> bool:
    """DDQN learns from the global reward alone, and seed r has the same key on every setting: one run per
    seed stands for all the settings when they change nothing it sees (`module_rewards_only_differ`)."""
    return AGENTS[config.agent].modules == "full"


def on_every_setting(result: GridResult, num_settings: int) -> GridResult:
    """A one-setting `result` ([1, R, ...]) as the same runs on each of `num_settings` settings."""
    tile = lambda x: np.repeat(np.asarray(x), num_settings, axis=0)  # noqa: E731 - [1, R] -> [S, R]
    flat = lambda x: np.tile(np.asarray(x), (num_settings,) + (1,) * (np.ndim(x) - 1))  # [R] -> [S * R], setting-major  # noqa: E731
    return dataclasses.replace(
        result,
        metrics={k: tile(v) for k, v in result.metrics.items()},
        learners=jax.tree.map(flat, result.learners),
        diverged_at=tile(result.diverged_at),
    )


def module_rewards_only_differ(params: list[Any]) -> bool:
    """Whether the reward settings `params` differ only in fields that the domain declares read by the module
    rewards alone (`envs.core.module_reward` in its params dataclass): the global reward, the dynamics and the
    observations are then the same on every setting."""
    return set(differing_fields(params)) <= module_reward_fields(params[0])


def differing_fields(params: list[Any]) -> list[str]:
    """The env params fields whose values differ between the reward settings `params`."""
    first = params[0]
    return [
        f.name
        for f in dataclasses.fields(first)
        if any(
            not np.array_equal(np.asarray(getattr(first, f.name)), np.asarray(getattr(p, f.name))) for p in params[1:]
        )
    ]

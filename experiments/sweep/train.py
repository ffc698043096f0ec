"""The body of `experiments.sweep`: pre-train, train every agent, write the run folder.

The pieces, each doing one thing: `sweep_plan` resolves what runs, `grid_runner` runs each
agent's grid (checkpoints, progress, the NaN/Inf guard's problems), `agent_views` draws the weight
maps and GIFs, `run_folder` writes config.json, metrics.csv, summary.md and figures/; `Sweep`
strings them together and keeps going when one agent fails.

Imported only after the command line is checked and the device count is set
(importing it starts JAX).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
import traceback
from typing import Any

import jax

from experiments import presets as P
from experiments import front, report, run_folder
from experiments.agent_views import AgentViews
from experiments.grid_runner import GridRunner
from experiments.runs import GridResult
from experiments.sweep_plan import SweepPlan, config_record, make_plan
from experiments.sweep_spec import SweepSpec
from gracias_jax import checkpoint
from gracias_jax.agents import AGENTS
from gracias_jax.config import TrainConfig


def optimum_by_setting(env: str, settings: Any, setting_params: Any) -> dict[str, float]:
    """{setting (as text, a JSON key): the best undiscounted global return any policy reaches} for the settings
    whose optimum the domain knows (its optional `optimum(params)`; Deep Sea Treasure's); {} for the others."""
    import envs

    known = getattr(envs.domain(env), "optimum", None)
    if known is None:
        return {}
    values = {str(k): known(p) for k, p in zip(settings, setting_params)}
    return {k: float(v) for k, v in values.items() if v is not None}


class Sweep:
    """One sweep: its plan, its grids' results as they come in, and the run folder they go to."""

    def __init__(self, spec: SweepSpec) -> None:
        if spec.cache_dir:
            jax.config.update("jax_compilation_cache_dir", os.path.expanduser(spec.cache_dir))
        self.spec = spec
        self.out = spec.out
        self.t0 = time.perf_counter()
        self.problems: list[str] = []
        self.plan: SweepPlan = make_plan(spec)
        self.grids = GridRunner(self.plan, self.problems)
        self.views = AgentViews(self.plan)
        self.front = front.FrontRecorder(self.plan) if self.plan.preset.settings == front.FRONT else None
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

    # -------------------------------------------------------------------------------- running

    def run(self) -> int:
        a = self.spec
        os.makedirs(os.path.join(self.out, "figures"), exist_ok=True)
        # The resolved plan first, so an interrupted run still says what it was. A resumed sweep writes
        # nothing until it has read every checkpoint: one it refuses (CheckpointError) leaves the folder as
        # the interrupted sweep left it, finished agents' results included.
        if not a.resumed:
            self._write()
        failed = False
        try:
            pretrained = self._pretrain() if self.plan.pretrain_modules else {}
            failed = len(pretrained) < len(self.plan.pretrain_modules)
            for name in a.agents:
                failed = not self._train_agent(name, pretrained) or failed
                if not a.resumed:
                    self._write()
        except checkpoint.CheckpointError:
            raise  # a refused --resume writes nothing (see above)
        except BaseException:
            self._write_results()  # what finished, even on Ctrl-C
            raise
        finally:
            for games in self.plan.host_envs:
                games.close()
        self._write_results()
        print(f"wrote {self.out}/ (summary.md, metrics.csv, config.json, figures/) in "
              f"{time.perf_counter() - self.t0:.0f} s" + (f"; problems: {len(self.problems)}" if self.problems else ""),
              file=sys.stderr)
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
            self.tables.append(report.metrics_table(name, self.spec.settings, result.metrics,
                                                    self.plan.module_names, diverged))
            self.views.weight_map(name, agent, result, diverged)
            self.views.rollout_gif(name, agent, result, diverged)
            if self.front is not None:  # --preset front: the final policies' vector returns
                self.front.add(name, agent, result, diverged)
        except checkpoint.CheckpointError:
            raise
        except Exception as e:  # noqa: BLE001 - keep every other agent's results
            self._fail(name, e)
            return False
        return True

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
                self._fail(label, e)
                continue
            diverged = self.grids.diverged(label, result)
            self.pretrain_tables.append(report.metrics_table(label, a.settings, result.metrics,
                                                             self.plan.module_names, diverged, solo_module=m))
            params = result.learners.modules.params  # leaves [runs, 1, ...]
            for i, (k, r) in enumerate((k, r) for k in a.settings for r in range(a.seeds) if self.plan.primary):
                checkpoint.save_module(
                    os.path.join(self.out, "modules", name, f"setting{k}_seed{r}"),
                    jax.tree.map(lambda x: x[i], params), env=a.env, module=name, module_index=m, setting=k,
                    seed=r, base_seed=a.seed, episodes=a.pretrain_episodes, config=dataclasses.asdict(config))
            out[m] = params
        if self.pretrain_tables:
            report.write_csv(report.concat(self.pretrain_tables), os.path.join(self.out, "pretrain_metrics.csv"))
        return out

    def _fail(self, label: str, error: BaseException) -> None:
        self.problems.append(f"{label}: failed with {type(error).__name__}: {error}".replace("\n", " ")[:500])
        print(f"[{label}] FAILED:\n{traceback.format_exc()}", file=sys.stderr)

    # -------------------------------------------------------------------------------- writing

    def _meta(self) -> dict[str, Any]:
        """What summary.md says about the sweep (also kept in config.json, to redraw it)."""
        a, plan = self.spec, self.plan
        protocol = P.protocol(a.env)
        pretrain = ""
        if plan.pretrain_modules:
            names = ", ".join(plan.module_names[m] for m in plan.pretrain_modules)
            pretrain = (f"{names} pre-trained alone (agent solo, its own reward, {a.pretrain_episodes} episodes) per "
                        f"(setting, seed), saved under modules/, frozen in "
                        f"{', '.join(x for x in a.agents if AGENTS[x].takes_pretrained)}")
        # The run's own grid, not the preset's --help text (which speaks of the default domain and budget).
        description = P.run_description(a.preset, a.env, a.agents, a.settings, a.seeds, a.num_epochs,
                                        a.steps_per_epoch)
        return dict(preset=a.preset, env=a.env, description=description, command=a.command,
                    started=plan.started, devices=len(plan.devices), episodes=a.episodes, num_epochs=a.num_epochs,
                    train_steps_per_epoch=a.steps_per_epoch, test_episodes=a.test_episodes, seeds=a.seeds,
                    settings=list(a.settings), pretrain=pretrain, timing=self.grids.timing, problems=self.problems,
                    figures=self.table_figures + self.views.figures, rollouts=self.views.rollouts,
                    rollout_note=self.views.rollout_note(), rollout_s=self.views.rollout_s,
                    wall_s=time.perf_counter() - self.t0, pretrain_table=self._pretrain_markdown(),
                    budget_episodes=protocol.episodes, budget_from_paper=protocol.from_paper,
                    budget_note=protocol.budget_note, comparable=protocol.comparable,
                    incomparable=protocol.incomparable_setting(P.num_settings(a.env)),
                    views_notes=self.views.notes, optimum=optimum_by_setting(a.env, a.settings, plan.setting_params),
                    front=None if self.front is None else self.front.record,
                    once_per_seed=[n for n, c in plan.configs.items() if self.grids.once_per_seed(c)])

    def _pretrain_markdown(self) -> str:
        if not self.pretrain_tables:
            return ""
        table = report.concat(self.pretrain_tables)
        return ("Each module alone, acting greedily on its own Q (global test return, last epochs):\n\n"
                + report.final_table_markdown(table))

    def _write(self) -> None:
        """metrics.csv, summary.md and config.json of what has finished (not the figures)."""
        if not self.plan.primary:
            return
        table = report.concat(self.tables)
        meta = self._meta()
        run_folder.write_metrics(self.out, table)
        run_folder.write_summary(self.out, table, meta)
        run_folder.write_config(self.out, config_record(self.plan, meta))

    def _write_results(self) -> None:
        """Figures, weight maps, metrics.csv, summary.md and config.json of what has finished."""
        try:
            if self.plan.primary:
                meta = self._meta()
                self.table_figures[:] = run_folder.draw_figures(self.out, report.concat(self.tables), self.spec.env,
                                                                run_folder.figure_title(meta))
                if self.front is not None and front.plot(os.path.join(self.out, "figures", "front.png"),
                                                         self.front.record, run_folder.figure_title(meta)):
                    self.table_figures.append(os.path.join("figures", "front.png"))
        except Exception as e:  # noqa: BLE001
            self._fail("figures", e)
        self.views.save_maps()
        self._write()

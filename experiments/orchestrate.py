"""The body of `experiments.sweep`: pre-train, train every agent, write the run folder.

Imported only after the command line is checked and the device count is set
(importing it starts JAX).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import signal
import sys
import time
import traceback
from typing import Any

import jax
import numpy as np

import envs
from experiments import figures, report, rollout, weight_map
from experiments import presets as P
from experiments.progress import Progress
from experiments import runs as grid_runs
from experiments.runs import FAST_COMPILE, GridResult, flat_inputs, make_runs, stack_settings
from gracias_jax import checkpoint
from gracias_jax.config import make_config
from gracias_jax.grid import run_keys
from gracias_jax.train import ARBITRATOR_KIND


def _jsonable(x: Any) -> Any:
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: _jsonable(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.ndarray, jax.Array, np.generic)):
        return np.asarray(x).tolist()
    return x


class Sweep:
    """One sweep: the resolved plan, and the results as they come in."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.preset = P.PRESETS[args.preset]
        self.started = datetime.datetime.now().isoformat(timespec="seconds")
        self.t0 = time.perf_counter()
        self.out = args.out
        self.problems: list[str] = []
        self.tables: list[report.Table] = []
        self.pretrain_tables: list[report.Table] = []
        self.timing: dict[str, dict[str, float]] = {}
        self.figures: list[str] = []
        self.maps: dict[str, np.ndarray] = {}
        self.rollouts: list[str] = []  # figures/rollout_<agent>.gif, relative to the run folder
        self.rollout_s = 0.0  # time spent recording and drawing them
        self.results: dict[str, GridResult] = {}  # label -> the grid's metrics and final learners
        self.exit_code = 0
        self.checkpoints_saved = 0
        self.compiler_options = FAST_COMPILE if args.fast_compile else None

        if args.cache_dir:
            jax.config.update("jax_compilation_cache_dir", os.path.expanduser(args.cache_dir))
        self.env, _ = envs.make(args.env, **args.env_overrides)
        self.module_names = tuple(self.env.module_names)
        self.pretrain_modules: tuple[int, ...] = ()  # modules pre-trained alone, then frozen
        if self.preset.pretrain == "one":
            self.pretrain_modules = (args.pretrain_index,)
        elif self.preset.pretrain == "all":
            self.pretrain_modules = tuple(range(len(self.module_names)))
        if not any(a in P.MRL_AGENTS for a in args.agents):
            self.pretrain_modules = ()  # nothing would use them
        self.setting_params = [envs.reward_settings(args.env, k, **args.env_overrides) for k in args.settings]
        self.params = stack_settings(self.setting_params)
        # One process: the first --devices devices. Several (--distributed): every device of every host.
        self.devices = jax.devices() if jax.process_count() > 1 else jax.devices()[: args.devices]
        self.primary = jax.process_index() == 0  # the process that writes the outputs
        if jax.process_count() == 1 and len(self.devices) < args.devices:
            print(f"note: {args.devices} devices asked for, JAX has {len(self.devices)} (it was started before "
                  "the sweep could set the count); using those", file=sys.stderr)
        self.configs = {a: self._config(a) for a in args.agents}
        self.pretrain_configs = {m: self._config("solo", solo_module=m) for m in self.pretrain_modules}

    # -------------------------------------------------------------------------------- configs

    def _config(self, agent: str, solo_module: int | None = None) -> Any:
        a = self.args
        fields = dict(a.overrides, train_steps_per_epoch=a.steps_per_epoch, test_episodes=a.test_episodes)
        if agent == "solo":
            return make_config(**fields, agent="solo", solo_module=solo_module, num_epochs=a.pretrain_epochs)
        fields.update(agent=P.AGENTS[agent], num_epochs=a.num_epochs)
        if agent in P.MRL_AGENTS and self.pretrain_modules:
            fields["frozen_modules"] = tuple(i in self.pretrain_modules for i in range(len(self.module_names)))
        return make_config(**fields)

    def _record(self) -> dict[str, Any]:
        a = self.args
        return dict(
            command=a.command,
            started=self.started,
            args={k: v for k, v in vars(a).items() if not k.startswith("_")},
            preset=dataclasses.asdict(self.preset),
            env=a.env,
            module_names=self.module_names,
            protocol=P.protocol_record(a.env, a.episodes, a.steps_per_epoch, a.test_episodes),
            seeds={"base_seed": a.seed, "num_seeds": a.seeds,
                   "keys": "jax.random.fold_in(PRNGKey(base_seed), seed); the same key on every setting"},
            env_params={f"setting {k}": _jsonable(p) for k, p in zip(a.settings, self.setting_params)},
            agents={name: dataclasses.asdict(c) for name, c in self.configs.items()},
            pretrain={self.module_names[m]: dict(config=dataclasses.asdict(c), episodes=a.pretrain_episodes)
                      for m, c in self.pretrain_configs.items()},
            devices=[str(d) for d in self.devices],
            versions={"jax": jax.__version__, "python": sys.version.split()[0]},
            summary=self._meta(),
        )

    def _meta(self) -> dict[str, Any]:
        a = self.args
        pretrain = ""
        if self.pretrain_modules:
            names = ", ".join(self.module_names[m] for m in self.pretrain_modules)
            pretrain = (f"{names} pre-trained alone (agent solo, its own reward, {a.pretrain_episodes} episodes) per "
                        f"(setting, seed), saved under modules/, frozen in "
                        f"{', '.join(x for x in a.agents if x in P.MRL_AGENTS)}")
        return dict(preset=a.preset, env=a.env, description=self.preset.description, command=a.command,
                    started=self.started, devices=len(self.devices), episodes=a.episodes, num_epochs=a.num_epochs,
                    train_steps_per_epoch=a.steps_per_epoch, test_episodes=a.test_episodes, seeds=a.seeds,
                    settings=list(a.settings), pretrain=pretrain, timing=self.timing, problems=self.problems,
                    figures=self.figures, rollouts=self.rollouts, rollout_note=self._rollout_note(),
                    rollout_s=self.rollout_s, wall_s=time.perf_counter() - self.t0,
                    pretrain_table=self._pretrain_markdown())

    # -------------------------------------------------------------------------------- running

    def _grid(self, label: str, config: Any, pretrained: dict[int, Any]) -> tuple[Any, GridResult]:
        a = self.args
        template = {m: jax.tree.map(lambda x: x[0], p) for m, p in pretrained.items()}
        runs = len(a.settings) * a.seeds
        progress = None if a.quiet else Progress(label, runs, config.num_epochs, config.train_steps_per_epoch)
        batch = make_runs(config, self.env, template or None, progress.on_epoch if progress else None)
        inputs = flat_inputs(a.seed, a.seeds, self.params, pretrained)
        if not a.quiet:
            print(f"[{label}] compiling {runs} runs ({len(a.settings)} settings x {a.seeds} seeds) on "
                  f"{min(len(self.devices), runs)} device(s) ...", file=sys.stderr, flush=True)

        def on_start(first_epoch: int) -> None:
            if first_epoch:
                print(f"[{label}] resuming at epoch {first_epoch}/{config.num_epochs} from its checkpoint",
                      file=sys.stderr, flush=True)
            if progress:
                progress.reset(first_epoch)

        checkpoints = os.path.join(self.out, "checkpoints", label.replace(":", "-")) if a.checkpoint_every else None
        result = grid_runs.run_grid(batch, inputs, len(a.settings), a.seeds, self.devices, on_start=on_start,
                                    compiler_options=self.compiler_options, checkpoint_dir=checkpoints,
                                    checkpoint_every=a.checkpoint_every, on_checkpoint=self._on_checkpoint,
                                    label=label)
        if progress and result.resumed_at < config.num_epochs:
            progress.finish()
        agent = batch.agent
        steps = runs * config.num_epochs * config.train_steps_per_epoch
        self.results[label] = result
        self.timing[label] = dict(runs=runs, compile_s=result.compile_s, run_s=result.run_s,
                                  steps_per_s=steps / max(result.run_s, 1e-9))
        return agent, result

    def _diverged(self, label: str, result: GridResult) -> set[tuple[int, int]]:
        bad = {(int(s), int(r)) for s, r in np.argwhere(result.diverged_at >= 0)}
        for s, r in sorted(bad):
            epoch = int(result.diverged_at[s, r])
            self.problems.append(
                f"{label}, setting {self.args.settings[s]}, seed {r}: a loss, parameter or test metric became "
                f"NaN/Inf in epoch {epoch}; that run was stopped there (its epochs before {epoch} are kept, later "
                "rows are NaN with diverged=1; left out of the summary and figures), the other runs finished")
        return bad

    def _on_checkpoint(self, epoch: int) -> None:
        self.checkpoints_saved += 1
        if self.args.debug_kill_after_checkpoints == self.checkpoints_saved:  # for the kill-and-resume test
            os.kill(os.getpid(), signal.SIGKILL)

    def _pretrain(self) -> dict[int, Any]:
        """Pre-train each module alone per (setting, seed); save and return {module: params [runs, 1, ...]}."""
        a, out = self.args, {}
        for m, config in self.pretrain_configs.items():
            name = self.module_names[m]
            label = f"pretrain:{name}"
            try:
                _, result = self._grid(label, config, {})
            except checkpoint.CheckpointError:
                raise  # the whole --resume is refused (Sweep.run)
            except Exception as e:  # noqa: BLE001 - report and carry on with what can still run
                self._fail(label, e)
                continue
            diverged = self._diverged(label, result)
            self.pretrain_tables.append(report.metrics_table(label, a.settings, result.metrics, self.module_names,
                                                             diverged, solo_module=m))
            params = result.learners.modules.params  # leaves [runs, 1, ...]
            for i, (k, r) in enumerate((k, r) for k in a.settings for r in range(a.seeds) if self.primary):
                checkpoint.save_module(
                    os.path.join(self.out, "modules", name, f"setting{k}_seed{r}"),
                    jax.tree.map(lambda x: x[i], params), env=a.env, module=name, module_index=m, setting=k,
                    seed=r, base_seed=a.seed, episodes=a.pretrain_episodes, config=dataclasses.asdict(config))
            out[m] = params
        if self.pretrain_tables:
            report.write_csv(report.concat(self.pretrain_tables), os.path.join(self.out, "pretrain_metrics.csv"))
        return out

    def _pretrain_markdown(self) -> str:
        if not self.pretrain_tables:
            return ""
        table = report.concat(self.pretrain_tables)
        return ("Each module alone, acting greedily on its own Q (global test return, last epochs):\n\n"
                + report.final_table_markdown(table))

    def _fail(self, label: str, error: BaseException) -> None:
        self.problems.append(f"{label}: failed with {type(error).__name__}: {error}".replace("\n", " ")[:500])
        print(f"[{label}] FAILED:\n{traceback.format_exc()}", file=sys.stderr)

    def _weight_map(self, name: str, agent: Any, result: GridResult, diverged: set[tuple[int, int]]) -> None:
        a = self.args
        if a.map_episodes == 0 or ARBITRATOR_KIND[agent.config.agent] not in ("ddpg", "dqn"):
            return
        horizon = int(max(np.max(np.asarray(p.max_steps_in_episode)) for p in self.setting_params))
        inputs = flat_inputs(a.seed + 1_000_003, a.seeds, self.params)  # fresh keys, not the training ones
        positions, weights, alive = weight_map.rollout_runs(agent, self.env, result.learners, inputs["params"],
                                                            inputs["key"], a.map_episodes, horizon,
                                                            self.compiler_options)
        bounds = weight_map.bounds_of(self.setting_params[0], positions, alive)
        maps, visits = {}, []
        for s, k in enumerate(a.settings):
            keep = [s * a.seeds + r for r in range(a.seeds) if (s, r) not in diverged]
            mean, count = weight_map.bin_weights(positions[keep], weights[keep], alive[keep], bounds)
            maps[k] = mean
            visits.append(count)
        self.maps[f"{name}_mean_weight"] = np.stack([maps[k] for k in a.settings])
        self.maps[f"{name}_visits"] = np.stack(visits)
        path = os.path.join(self.out, "figures", f"weight_map_{name}.png")
        title = (f"{P.LABELS.get(name, name)} on {a.env}: mean arbitrator weight per position "
                 f"(final greedy policy, {a.map_episodes} episodes x {a.seeds} seeds)")
        if self.primary:
            weight_map.plot_weight_map(path, maps, self.module_names, bounds, title,
                                       weight_map.outline_rectangles(self.setting_params[0]))
        self.figures.append(os.path.relpath(path, self.out))

    def _rollout_note(self) -> str:
        a = self.args
        return (f"seed 0, setting {a.settings[rollout.rollout_setting(a.settings)]}, the final learners; at most "
                f"{a.gif_frames} frames, every k-th step of a longer episode, at {rollout.FPS} frames/s")

    def _rollout_gif(self, name: str, agent: Any, result: GridResult, diverged: set[tuple[int, int]]) -> None:
        """figures/rollout_<name>.gif: one greedy episode of seed 0 on the rollout setting."""
        a = self.args
        if a.gif_frames == 0:
            return
        start = time.perf_counter()
        s = rollout.rollout_setting(a.settings)
        run = s * a.seeds  # seed 0 of setting s: the run axis is setting-major
        title = rollout.rollout_title(name, a.env, a.settings[s], 0)
        if (s, 0) in diverged:
            title += " (diverged: its last finite learners)"
        path = os.path.join(self.out, "figures", f"rollout_{name}.gif")
        if self.primary:  # a plain jit on this host's copy of the learners: nothing to share between hosts
            rollout.write_rollout_gif(a.env, self.env, self.setting_params[s], agent,
                                      jax.tree.map(lambda x: x[run], result.learners),
                                      run_keys(a.seed + 2_000_003, 1)[0], path, title, a.gif_frames,
                                      self.compiler_options)  # fresh keys, not the training ones
        self.rollouts.append(os.path.relpath(path, self.out))
        self.rollout_s += time.perf_counter() - start

    def _write(self) -> None:
        if not self.primary:
            return
        table = report.concat(self.tables)
        if table:
            report.write_csv(table, os.path.join(self.out, "metrics.csv"))
        report.write_summary(os.path.join(self.out, "summary.md"), table, self._meta())
        with open(os.path.join(self.out, "config.json"), "w") as f:
            json.dump(_jsonable(self._record()), f, indent=2)

    def _write_results(self) -> None:
        """Figures, weight maps, metrics.csv, summary.md and config.json of what has finished."""
        a = self.args
        table = report.concat(self.tables)
        try:
            table_figures = [] if not self.primary else figures.plot_all(table, self.out, a.env, f"{a.preset} ({a.env})")
            self.figures[:0] = [os.path.relpath(p, self.out) for p in table_figures]
        except Exception as e:  # noqa: BLE001
            self._fail("figures", e)
        if self.maps and self.primary:
            np.savez_compressed(os.path.join(self.out, "weight_maps.npz"), **self.maps)
        self._write()

    def run(self) -> int:
        a = self.args
        os.makedirs(os.path.join(self.out, "figures"), exist_ok=True)
        # The resolved plan first, so an interrupted run still says what it was. A resumed sweep writes
        # nothing until it has read every checkpoint: one it refuses (CheckpointError) leaves the folder as
        # the interrupted sweep left it, finished agents' results included.
        if not a.resumed:
            self._write()
        failed = False
        try:
            pretrained = self._pretrain() if self.pretrain_modules else {}
            failed = len(pretrained) < len(self.pretrain_modules)
            for name in a.agents:
                config = self.configs[name]
                uses = {m: p for m, p in pretrained.items()} if config.frozen_modules else {}
                if config.frozen_modules and len(uses) < len(self.pretrain_modules):
                    self.problems.append(f"{name}: skipped, its pre-trained module(s) failed")
                    continue
                try:
                    agent, result = self._grid(name, config, uses)
                    diverged = self._diverged(name, result)
                    self.tables.append(report.metrics_table(name, a.settings, result.metrics, self.module_names,
                                                            diverged))
                    self._weight_map(name, agent, result, diverged)
                    self._rollout_gif(name, agent, result, diverged)
                except checkpoint.CheckpointError:
                    raise
                except Exception as e:  # noqa: BLE001 - keep every other agent's results
                    self._fail(name, e)
                    failed = True
                if not a.resumed:
                    self._write()
        except checkpoint.CheckpointError:
            raise  # a refused --resume writes nothing (see above)
        except BaseException:
            self._write_results()  # what finished, even on Ctrl-C
            raise
        self._write_results()
        print(f"wrote {self.out}/ (summary.md, metrics.csv, config.json, figures/) in "
              f"{time.perf_counter() - self.t0:.0f} s" + (f"; problems: {len(self.problems)}" if self.problems else ""),
              file=sys.stderr)
        self.exit_code = 1 if failed else 0
        return self.exit_code

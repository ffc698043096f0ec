"""The resolved plan of one sweep: environment, reward settings, devices and every agent's config.

Built once from the sweep's spec (`experiments.sweep_spec.SweepSpec`, itself built from the checked
command line or a folder's record), before anything compiles; config.json records both, so that a run
folder says what ran even if it was interrupted.
"""

from __future__ import annotations

import dataclasses
import datetime
import functools
import sys
from typing import Any, Callable

import jax
import numpy as np

import envs
from experiments import host_domains
from experiments import presets as P
from experiments import runs as grid_runs
from experiments.host_grid import run_host_grid
from experiments.runs import FAST_COMPILE, stack_settings
from experiments.sweep_spec import SweepSpec
from gracias_jax.agents import AGENTS
from gracias_jax.config import TrainConfig, make_config


@dataclasses.dataclass
class SweepPlan:
    spec: SweepSpec
    preset: P.Preset
    env: Any
    module_names: tuple[str, ...]
    pretrain_modules: tuple[int, ...]  # modules pre-trained alone, then frozen
    setting_params: list[Any]  # one env params per reward setting, in --settings order
    params: Any  # the same, stacked along a leading settings axis
    devices: list[Any]
    primary: bool  # the process that writes the outputs
    configs: dict[str, TrainConfig]  # agent name -> its config
    pretrain_configs: dict[int, TrainConfig]  # module index -> its solo config
    compiler_options: dict[str, Any] | None
    started: str
    # How the grids' runs execute: `runs.make_runs` options and the seam that runs them (the vector one, or,
    # for a trainer family whose games live outside JAX, one run after another: `experiments.host_domains`).
    runs_options: dict[str, Any]
    seam: Callable[..., Any]
    host_envs: tuple[Any, ...]  # the host games to close at the end


def make_plan(spec: SweepSpec) -> SweepPlan:
    """Resolve the preset, the environment, the devices and every config (no compiling)."""
    preset = P.PRESETS[spec.preset]
    family = host_domains.family(spec.env)
    if family.vmapped:
        env, _ = envs.make(spec.env, **spec.env_overrides)
        runs_options, seam, host_envs = {}, vector_seam, ()
    else:
        host = host_domains.of(spec.env)
        env, test_env = host.make_envs(spec.env, spec.domain_flags, spec.env_overrides, spec.test_episodes)
        runs_options = dict(test_env=test_env, trainer_options=host.trainer_options(spec.domain_flags),
                            restart=lambda runner, params, key: family.restart(runner, env, params, key))
        seam, host_envs = functools.partial(run_host_grid, games=env), (env, test_env)
    module_names = tuple(env.module_names)
    pretrain_modules: tuple[int, ...] = ()
    if preset.pretrain == "one":
        pretrain_modules = (spec.pretrain_module,)
    elif preset.pretrain == "all":
        pretrain_modules = tuple(range(len(module_names)))
    if not any(AGENTS[a].takes_pretrained for a in spec.agents):
        pretrain_modules = ()  # nothing would use them
    setting_params = [P.setting_params(spec.preset, spec.env, k, spec.env_overrides) for k in spec.settings]
    # One process: the first --devices devices. Several (--distributed): every device of every host.
    devices = jax.devices() if jax.process_count() > 1 else jax.devices()[: spec.devices]
    if jax.process_count() == 1 and len(devices) < spec.devices:
        print(f"note: {spec.devices} devices asked for, JAX has {len(devices)} (it was started before "
              "the sweep could set the count); using those", file=sys.stderr)
    if not family.vmapped:
        devices = devices[:1]  # games outside JAX: the runs go one after another on one device
    configs = {a: _config(spec, a, pretrain_modules, len(module_names)) for a in spec.agents}
    pretrain_configs = {m: _config(spec, "solo", pretrain_modules, len(module_names), solo_module=m)
                        for m in pretrain_modules}
    return SweepPlan(spec, preset, env, module_names, pretrain_modules, setting_params,
                     stack_settings(setting_params), devices, jax.process_index() == 0, configs, pretrain_configs,
                     FAST_COMPILE if spec.fast_compile else None,
                     datetime.datetime.now().isoformat(timespec="seconds"), runs_options, seam, host_envs)


def vector_seam(*args: Any, **kwargs: Any) -> Any:
    """The vector domains' seam: every run of the grid in one compiled call per chunk (`runs.run_grid`, looked up
    when called: tests replace it)."""
    return grid_runs.run_grid(*args, **kwargs)


def _config(spec: SweepSpec, agent: str, pretrain_modules: tuple[int, ...], num_modules: int,
            solo_module: int | None = None) -> TrainConfig:
    fields = dict(spec.overrides, train_steps_per_epoch=spec.steps_per_epoch, test_episodes=spec.test_episodes)
    if agent == "solo":
        return make_config(**fields, agent="solo", solo_module=solo_module, num_epochs=spec.pretrain_epochs)
    fields = P.agent_config(agent, fields)
    fields.update(num_epochs=spec.num_epochs)
    if AGENTS[agent].takes_pretrained and pretrain_modules:
        fields["frozen_modules"] = tuple(i in pretrain_modules for i in range(num_modules))
    return make_config(**fields)


def config_record(plan: SweepPlan, summary: dict[str, Any]) -> dict[str, Any]:
    """config.json: the plan, as plain JSON (`summary` is what summary.md is redrawn from)."""
    a = plan.spec
    return jsonable(dict(
        command=a.command,
        started=plan.started,
        spec=a.record(),  # what `--resume` rebuilds the sweep from, and what a sweep into this folder must match
        preset=dataclasses.asdict(plan.preset),
        env=a.env,
        module_names=plan.module_names,
        protocol=P.protocol_record(a.env, a.episodes, a.steps_per_epoch, a.test_episodes),
        seeds={"base_seed": a.seed, "num_seeds": a.seeds,
               "keys": "jax.random.fold_in(PRNGKey(base_seed), seed); the same key on every setting"},
        env_params={f"setting {k}": jsonable(p) for k, p in zip(a.settings, plan.setting_params)},
        agents={name: dataclasses.asdict(c) for name, c in plan.configs.items()},
        pretrain={plan.module_names[m]: dict(config=dataclasses.asdict(c), episodes=a.pretrain_episodes)
                  for m, c in plan.pretrain_configs.items()},
        devices=[str(d) for d in plan.devices],
        versions={"jax": jax.__version__, "python": sys.version.split()[0]},
        summary=summary,
    ))


def jsonable(x: Any) -> Any:
    """Dataclasses, tuples and arrays as JSON's dicts, lists and numbers."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: jsonable(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.ndarray, jax.Array, np.generic)):
        return np.asarray(x).tolist()
    return x

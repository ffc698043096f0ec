"""Stage 2 of a sweep, plan: the spec resolved into what runs, before anything compiles.

`make_plan(spec)` builds the domain's env once (a host-games domain's train and test games), each reward
setting's env params once, the devices, and every agent's config (the domain's defaults, its
`PROTOCOL.config` and `PROTOCOL.exploration_fraction` of the run's budget, then `--set`). What can only be
checked on them is checked here, where they are built: the settings against the domain's count, `--env-set` by
field and relation (`envs.check`), the configs, the pre-trained module's index; a `PlanError` names the flag
(the command exits 2, nothing compiled or written).
"""

from __future__ import annotations

import dataclasses
import datetime
import functools
import sys
from collections.abc import Callable
from typing import Any

import jax

import envs
from experiments import host_domains, presets as P
from experiments.sweep.spec import SweepSpec
from gracias_jax.agents import AGENTS
from gracias_jax.config import TrainConfig, make_config
from gracias_jax.grids import chunked
from gracias_jax.grids.chunked import FAST_COMPILE, stack_settings
from gracias_jax.grids.one_by_one import run_one_by_one


class PlanError(ValueError):
    """A flag that the domain's env, its settings or the configs built from it refuse; one line naming the flag."""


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
    # How the grids' runs execute: `chunked.make_runs` options and what runs them (every run of a grid at once, or,
    # for a trainer family whose games live outside JAX, one run after another: `gracias_jax.grids.one_by_one`).
    runs_options: dict[str, Any]
    run_grid: Callable[..., Any]
    host_envs: tuple[Any, ...]  # the host games to close at the end


def make_plan(spec: SweepSpec) -> SweepPlan:
    """Check the spec against the domain while building its env, settings and configs (`PlanError`; host games
    opened for it are closed again), take the devices. Compiles nothing."""
    preset = P.PRESETS[spec.preset]
    num_settings = P.num_settings(spec.env, spec.preset)
    if max(spec.settings) > num_settings:
        raise PlanError(
            f"reward setting(s) {[s for s in spec.settings if s > num_settings]} out of range: "
            f"{spec.env} has settings 1..{num_settings}"
            + (" (preference vectors of --preset front)" if preset.settings == "front" else "")
        )
    try:
        overrides = spec.env_overrides
        setting_params = [P.setting_params(spec.preset, spec.env, k, overrides) for k in spec.settings]
    except (ValueError, TypeError) as e:  # each setting's params checked by field and relation (envs.check)
        raise PlanError(f"--env-set: {e}") from None
    family = host_domains.family(spec.env)
    if family.vmapped:
        env, _ = envs.make(spec.env, **overrides)
        runs_options, run_grid, host_envs = {}, run_all_at_once, ()
    else:  # games outside JAX: the runs go one after another on one device
        host = host_domains.command_line(family)
        env, test_env = host.make_envs(spec.env, spec.domain_flags, dict(overrides), spec.test_episodes)
        runs_options = dict(
            test_env=test_env,
            trainer_options=host.trainer_options(spec.domain_flags),
            restart=lambda runner, params, key: family.restart(runner, env, params, key),
        )
        run_grid, host_envs = functools.partial(run_one_by_one, games=env), (env, test_env)
    try:
        pretrain_modules, configs, pretrain_configs = _configs(spec, preset, tuple(env.module_names))
    except PlanError:
        for games in host_envs:
            games.close()
        raise
    # One process: the first --devices devices. Several (--distributed): every device of every host.
    devices = jax.devices() if jax.process_count() > 1 else jax.devices()[: spec.devices]
    if jax.process_count() == 1 and len(devices) < spec.devices:
        print(
            f"note: {spec.devices} devices asked for, JAX has {len(devices)} (it was started before "
            "the sweep could set the count); using those",
            file=sys.stderr,
        )
    if not family.vmapped:
        devices = devices[:1]
    return SweepPlan(
        spec,
        preset,
        env,
        tuple(env.module_names),
        pretrain_modules,
        setting_params,
        stack_settings(setting_params),
        devices,
        jax.process_index() == 0,
        configs,
        pretrain_configs,
        FAST_COMPILE if spec.fast_compile else None,
        datetime.datetime.now().isoformat(timespec="seconds"),
        runs_options,
        run_grid,
        host_envs,
    )


def _configs(
    spec: SweepSpec, preset: P.Preset, module_names: tuple[str, ...]
) -> tuple[tuple[int, ...], dict[str, TrainConfig], dict[int, TrainConfig]]:
    """(the pre-trained modules, every agent's config, each pre-trained module's solo config)."""
    if spec.pretrain_module >= len(module_names):
        raise PlanError(
            f"pretrain module {spec.pretrain_module} (--pretrain-module, or the domain's "
            f"PROTOCOL.pretrain_module) is not a module of {spec.env}: "
            f"{', '.join(f'{i}={n}' for i, n in enumerate(module_names))}"
        )
    pretrain_modules: tuple[int, ...] = ()
    if preset.pretrain == "one":
        pretrain_modules = (spec.pretrain_module,)
    elif preset.pretrain == "all":
        pretrain_modules = tuple(range(len(module_names)))
    if not any(AGENTS[a].takes_pretrained for a in spec.agents):
        pretrain_modules = ()  # nothing would use them
    try:
        configs = {a: _config(spec, a, pretrain_modules, len(module_names)) for a in spec.agents}
        solo = {m: _config(spec, "solo", pretrain_modules, len(module_names), solo_module=m) for m in pretrain_modules}
    except ValueError as e:
        raise PlanError(f"--set: {e}") from None
    return pretrain_modules, configs, solo


def run_all_at_once(*args: Any, **kwargs: Any) -> Any:
    """The vector domains' grids: every run of the grid in one compiled call per chunk (`chunked.run_grid`, looked
    up when called: tests replace it)."""
    return chunked.run_grid(*args, **kwargs)


def _config(
    spec: SweepSpec, agent: str, pretrain_modules: tuple[int, ...], num_modules: int, solo_module: int | None = None
) -> TrainConfig:
    fields = dict(spec.overrides, train_steps_per_epoch=spec.steps_per_epoch, test_episodes=spec.test_episodes)
    epochs = spec.pretrain_epochs if agent == "solo" else spec.num_epochs
    decay = P.protocol(spec.env).epsilon_decay_steps(epochs * spec.steps_per_epoch)  # scaled to the run's budget
    if decay is not None and "epsilon_decay_steps" not in dict(spec.set):
        fields["epsilon_decay_steps"] = decay
    if agent == "solo":
        return make_config(**fields, agent="solo", solo_module=solo_module, num_epochs=epochs)
    fields = P.agent_config(agent, fields)
    fields.update(
        {k: v for k, v in P.PRESETS[spec.preset].agent_config.get(agent, {}).items() if k not in dict(spec.set)}
    )  # the preset's own for this agent (the front's GM-Q); --set wins
    fields.update(num_epochs=epochs)
    if AGENTS[agent].takes_pretrained and pretrain_modules:
        fields["frozen_modules"] = tuple(i in pretrain_modules for i in range(num_modules))
    return make_config(**fields)

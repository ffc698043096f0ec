"""Stage 4 of a sweep, write: the run folder, the same files for every domain (Racetrack, Bunny World, Qbert,
MO-Gymnasium): config.json (the spec, the plan, every config, versions; `summary` redraws summary.md),
metrics.csv, summary.md and figures/ (and with --tensorboard DIR each run's event files in DIR, `tensorboard`).
`progress(sweep)` writes what has finished after every agent (so an interrupted sweep's folder says what it was
and what finished), `results(sweep)` the figures too, at the end or when the sweep is stopped. A finished
folder can be redrawn from its metrics.csv and config.json alone:

    python -m experiments.sweep.write RUN_DIR     # figures/*.png and summary.md again
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import jax
import numpy as np

from experiments import figures, front, mo_metrics, presets as P, report, tensorboard_events
from experiments.report import Table
from gracias_jax.agents import AGENTS

if TYPE_CHECKING:
    from experiments.sweep.plan import SweepPlan

# The sweep so far, an `experiments.sweep.train.Sweep` (its spec, plan, tables, grids, views, problems and
# `fail`); not imported, since the train stage calls this one.
Sweep = Any


def summary_meta(sweep: Sweep) -> dict[str, Any]:
    """What summary.md says about the sweep (also kept in config.json, to redraw it)."""
    a, plan = sweep.spec, sweep.plan
    protocol = P.protocol(a.env)
    pretrain = ""
    if plan.pretrain_modules:
        names = ", ".join(plan.module_names[m] for m in plan.pretrain_modules)
        pretrain = (
            f"{names} pre-trained alone (agent solo, its own reward, {a.pretrain_episodes} episodes) per "
            f"(setting, seed), saved under modules/, frozen in "
            f"{', '.join(x for x in a.agents if AGENTS[x].takes_pretrained)}"
        )
    # The run's own grid, not the preset's --help text (which speaks of the default domain and budget).
    description = P.run_description(a.preset, a.env, a.agents, a.settings, a.seeds, a.num_epochs, a.steps_per_epoch)
    meta = dict(
        preset=a.preset,
        env=a.env,
        description=description,
        command=a.command,
        started=plan.started,
        devices=len(plan.devices),
        episodes=a.episodes,
        num_epochs=a.num_epochs,
        train_steps_per_epoch=a.steps_per_epoch,
        test_episodes=a.test_episodes,
        seeds=a.seeds,
        settings=list(a.settings),
        pretrain=pretrain,
        timing=sweep.grids.timing,
        problems=sweep.problems,
        figures=sweep.table_figures + sweep.views.figures,
        rollouts=sweep.views.rollouts,
        rollout_note=sweep.views.rollout_note(),
        rollout_s=sweep.views.rollout_s,
        wall_s=time.perf_counter() - sweep.t0,
        pretrain_table=_pretrain_markdown(sweep),
        budget_episodes=sweep.plan.preset.full_budget(a.env),
        budget_from_paper=protocol.from_paper,
        budget_note=protocol.budget_note,
        comparable=protocol.comparable,
        incomparable=protocol.incomparable_setting(P.num_settings(a.env)),
        views_notes=sweep.views.notes,
        optimum=optimum_by_setting(a.env, a.settings, plan.setting_params),
        front=None if sweep.front is None else sweep.front.record,
        once_per_seed=[n for n, c in plan.configs.items() if sweep.grids.once_per_seed(c)],
    )
    # At the training discount (the MO domains' PROTOCOL: 0.99): the optimum, and each agent's final discounted
    # return and its share (experiments/mo_metrics.py), recorded here so that docs can be generated from them.
    gamma = discount(plan)
    meta.update(
        discount=gamma,
        optimum_discounted={} if gamma is None else optimum_by_setting(a.env, a.settings, plan.setting_params, gamma),
    )
    if meta["optimum"] or meta["optimum_discounted"]:
        meta["against_optimum"] = mo_metrics.against_optimum(report.concat(sweep.tables), meta)
    return meta


def discount(plan: SweepPlan) -> float | None:
    """The run's training discount: its agents' `module_gamma` (None where they differ)."""
    gammas = {c.module_gamma for c in plan.configs.values()}
    return float(gammas.pop()) if len(gammas) == 1 else None


def _pretrain_markdown(sweep: Sweep) -> str:
    if not sweep.pretrain_tables:
        return ""
    table = report.concat(sweep.pretrain_tables)
    return (
        "Each module alone, acting greedily on its own Q (global test return, last epochs):\n\n"
        + report.final_table_markdown(table)
    )


def progress(sweep: Sweep) -> None:
    """metrics.csv, summary.md and config.json of what has finished (not the figures)."""
    if not sweep.plan.primary:
        return
    table = report.concat(sweep.tables)
    meta = summary_meta(sweep)
    write_metrics_and_summary(sweep.out, table, meta)
    write_config(sweep.out, config_record(sweep.plan, meta))


def results(sweep: Sweep) -> None:
    """Figures, weight maps, metrics.csv, summary.md and config.json of what has finished."""
    try:
        if sweep.plan.primary:
            meta = summary_meta(sweep)
            sweep.table_figures[:] = draw_figures(
                sweep.out, report.concat(sweep.tables), sweep.spec.env, figure_title(meta)
            )
            for name, discounted in (("front.png", False), ("front_discounted.png", True)):
                if sweep.front is not None and front.plot(
                    os.path.join(sweep.out, "figures", name), sweep.front.record, figure_title(meta), discounted
                ):
                    sweep.table_figures.append(os.path.join("figures", name))
    except Exception as e:  # noqa: BLE001
        sweep.fail("figures", e)
    sweep.views.save_maps()
    progress(sweep)


def tensorboard(sweep: Sweep, label: str, table: Table) -> None:
    """--tensorboard DIR: the runs of grid `label` (an agent, or pretrain:<module>) as event files, from the
    rows of its metrics table, as soon as it has finished (`experiments.tensorboard_events`). The grid's
    env-steps/s is written only where this process trained it from its first epoch: a resumed grid's time
    covers only the epochs after its checkpoint. A failed write is a problem, not the agent's failure."""
    if not sweep.spec.tensorboard or not sweep.plan.primary:
        return
    result, timing = sweep.grids.results.get(label), sweep.grids.timing.get(label, {})
    steps_per_s = timing.get("steps_per_s") if result is not None and result.resumed_at == 0 else None
    try:
        tensorboard_events.write_table(sweep.spec.tensorboard, table, steps_per_s)
    except Exception as e:  # noqa: BLE001 - metrics.csv and the other outputs are still written
        sweep.fail(f"tensorboard {label}", e)


def optimum_by_setting(env: str, settings: Any, setting_params: Any, gamma: float = 1.0) -> dict[str, float]:
    """{setting (as text, a JSON key): the best global return any policy reaches, discounted at `gamma` (1:
    undiscounted)} for the settings whose optimum the domain knows (its optional `optimum(params, gamma)`; Deep
    Sea Treasure's, minecart's and resource-gathering's discounted); {} for the others."""
    import envs

    known = getattr(envs.domain(env), "optimum", None)
    if known is None:
        return {}
    values = {str(k): known(p) if gamma == 1.0 else known(p, gamma) for k, p in zip(settings, setting_params)}
    return {k: float(v) for k, v in values.items() if v is not None}


def config_record(plan: SweepPlan, summary: dict[str, Any]) -> dict[str, Any]:
    """config.json: the plan, as plain JSON (`summary` is what summary.md is redrawn from)."""
    a = plan.spec
    return jsonable(
        dict(
            command=a.command,
            started=plan.started,
            spec=a.record(),  # what `--resume` rebuilds the sweep from, and what a sweep into this folder must match
            preset=dataclasses.asdict(plan.preset),
            env=a.env,
            module_names=plan.module_names,
            protocol=P.protocol_record(a.env, a.episodes, a.steps_per_epoch, a.test_episodes),
            seeds={
                "base_seed": a.seed,
                "num_seeds": a.seeds,
                "keys": "jax.random.fold_in(PRNGKey(base_seed), seed); the same key on every setting",
            },
            env_params={f"setting {k}": jsonable(p) for k, p in zip(a.settings, plan.setting_params)},
            agents={name: dataclasses.asdict(c) for name, c in plan.configs.items()},
            pretrain={
                plan.module_names[m]: dict(config=dataclasses.asdict(c), episodes=a.pretrain_episodes)
                for m, c in plan.pretrain_configs.items()
            },
            devices=[str(d) for d in plan.devices],
            versions={"jax": jax.__version__, "python": sys.version.split()[0]},
            summary=summary,
        )
    )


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


def write_config(out: str, record: dict[str, Any], default: Callable[[Any], Any] | None = None) -> str:
    """config.json: the resolved plan (flags, configs, versions); `meta` under "summary" redraws summary.md."""
    path = os.path.join(out, "config.json")
    with open(path, "w") as f:
        json.dump(record, f, indent=2, default=default)
    return path


def write_metrics(out: str, table: Table) -> str | None:
    """metrics.csv, atomically (a reader, or a kill, never sees half a file); nothing for an empty table."""
    if not table:
        return None
    path = os.path.join(out, "metrics.csv")
    report.write_csv(table, path + ".tmp")
    os.replace(path + ".tmp", path)
    return path


def write_metrics_and_summary(out: str, table: Table, meta: dict[str, Any]) -> None:
    """metrics.csv, then summary.md from the CSV just written (its rounded numbers), so that summary.md is what
    the folder's files give: `python -m experiments.diagnostics.claims --write-summaries` recomputes its claims
    from metrics.csv."""
    path = write_metrics(out, table)
    write_summary(out, report.read_csv(path) if path else table, meta)


def write_summary(out: str, table: Table, meta: dict[str, Any]) -> str:
    return report.write_summary(os.path.join(out, "summary.md"), table, meta)


def draw_figures(out: str, table: Table, env: str, title: str) -> list[str]:
    """figures/*.png from the table; their paths relative to the run folder."""
    return [os.path.relpath(p, out) for p in figures.plot_all(table, out, env, title)]


def figure_title(meta: dict[str, Any]) -> str:
    """'sensitivity (racetrack)'; just the env where the preset has its name (folders of the former Qbert command)."""
    return meta["env"] if meta["preset"] == meta["env"] else f"{meta['preset']} ({meta['env']})"


def redraw(run_dir: str) -> str:
    """Figures and summary.md of a finished run folder again, from metrics.csv and config.json."""
    table = report.read_csv(os.path.join(run_dir, "metrics.csv"))
    with open(os.path.join(run_dir, "config.json")) as f:
        meta = json.load(f)["summary"]
    kept = [
        f
        for f in meta.get("figures", [])  # not from the table
        if "weight_map" in f or os.path.basename(f) in ("front.png", "front_discounted.png")
    ]
    meta["figures"] = draw_figures(run_dir, table, meta["env"], figure_title(meta)) + kept
    return write_summary(run_dir, table, meta)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) != 1 or not os.path.isfile(os.path.join(argv[0], "metrics.csv")):
        print(
            "usage: python -m experiments.sweep.write RUN_DIR (a folder with metrics.csv and config.json)",
            file=sys.stderr,
        )
        return 2
    print(redraw(argv[0]))
    return 0


if __name__ == "__main__":
    sys.exit(main())

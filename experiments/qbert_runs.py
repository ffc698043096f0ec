"""The runs of the host-batched domains and their folder: each (agent, reward setting, seed) compiled,
trained epoch by epoch, checkpointed, guarded against NaN/Inf, its rows appended to metrics.csv; then
summary.md and figures/ through `experiments.run_folder`, as for the vector domains.

Host-batched domains step their games outside JAX (Qbert's ALE games, `python -m experiments.qbert`;
MO-Gymnasium's, `python -m experiments.mo`), so their runs cannot be vmapped: they go one after
another, driven here rather than through `experiments.runs.run_grid`, which vmaps a grid of runs.
What differs between those domains is one `HostDomain` (`args.domain`; Qbert's when absent). The
folder, the metrics.csv columns, the checkpoint format (`gracias_jax.checkpoint`), the health check
(`gracias_jax.loop.is_healthy`) and `--resume` (`experiments.cli.resume_argv`) are the sweep's.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import os
import platform
import shutil
import signal
import sys
import time
from typing import Any, Callable, Sequence

from experiments import presets as P
from experiments import report, run_folder


@dataclasses.dataclass(frozen=True)
class HostDomain:
    """What differs between host-batched domains in these runs (`qbert_domain()`, `experiments.mo.mo_domain`)."""

    name: str  # the envs name: "qbert", "mo:<id>"
    epoch_fns: Callable[..., Any]  # (args, config, env, test_env) -> (agent, init, epoch)
    restart: Callable[..., Any]  # (runner, env, params, key) -> the runner with new games (resume)
    replay_bytes: Callable[..., int]  # (args, env, agent, config) -> the replay's bytes, before allocating it
    meta: Callable[..., dict[str, Any]]  # args -> summary.md's preset, env, title, description, budget
    record: Callable[..., dict[str, Any]]  # args -> the domain's own fields of config.json
    fused_train: Callable[..., Any] | None = None  # (args, config, env, test_env) -> train (--fused), if any


def qbert_domain() -> HostDomain:
    """Qbert's ALE games (paper G.3): `gracias_jax.atari`."""

    def epoch_fns(args, config, env, test_env):
        from gracias_jax import atari

        return atari.make_qbert_epoch_fns(config, env, test_env, max_test_steps=args.max_test_steps,
                                          global_reward_scale=args.global_reward_scale)

    def fused_train(args, config, env, test_env):
        from gracias_jax import atari

        return atari.make_qbert_train(config, env, test_env, max_test_steps=args.max_test_steps,
                                      global_reward_scale=args.global_reward_scale)

    def restart(runner, env, params, key):
        from gracias_jax import atari

        return atari.restart_games(runner, env, params, key)

    def replay_bytes(args, env, agent, config):
        from gracias_jax import atari
        from gracias_jax.agent import arbitrator_learns

        return atari.replay_bytes(config.buffer_size, args.num_envs, env.num_modules,
                                  env.num_modules if arbitrator_learns(config, env.num_modules) else None)["total"]

    def meta(args):
        return dict(preset="qbert", env="qbert", title="# Qbert (paper G.3)", description=(
            "The paper's Qbert protocol (appendix E: 30M env steps, 40k-step training epochs, each followed by "
            "20 greedy test games; the flags' defaults) at the budget below; each run plays "
            f"{args.num_envs} ALE games at once, and runs go one after another."),
            budget=f"{args.num_epochs * args.epoch_steps:,} env steps per run")

    def record(args):
        return dict(max_test_steps=args.max_test_steps, sticky_actions=args.sticky_actions,
                    global_reward_scale=args.global_reward_scale, fused=args.fused)

    return HostDomain("qbert", epoch_fns, restart, replay_bytes, meta, record, fused_train)


def domain_of(args: argparse.Namespace) -> HostDomain:
    return getattr(args, "domain", None) or qbert_domain()


@dataclasses.dataclass
class Result:
    out: str
    rows: list[dict[str, Any]]
    last_runner: Any = None  # the final QbertRunner of the last per-epoch run (None with --fused)
    exit_code: int = 0
    problems: list[str] = dataclasses.field(default_factory=list)  # runs stopped by the NaN/Inf guard
    run_s: dict[str, float] = dataclasses.field(default_factory=dict)  # agent -> seconds trained by this command
    runs: dict[str, int] = dataclasses.field(default_factory=dict)  # agent -> runs trained by this command


@dataclasses.dataclass
class Session:
    """What the runs of one command share: flags, the training env, the metrics file, the result."""

    args: argparse.Namespace
    env: Any
    csv_path: str
    result: Result
    checkpoints_saved: int = 0

    @property
    def rows(self) -> list[dict[str, Any]]:
        return self.result.rows


def run_name(agent: str, setting: int, seed: int) -> str:
    return f"{agent}-setting{setting}-seed{seed}"


def _kill_self() -> None:
    os.kill(os.getpid(), signal.SIGKILL)  # --debug-kill-after-checkpoints: for the kill-and-resume test


def write_rows(session: Session) -> None:
    run_folder.write_metrics(session.args.out, report.table_from_rows(session.rows))


def read_rows(path: str) -> list[dict[str, Any]]:
    """The rows an earlier command wrote to metrics.csv (none if it wrote none)."""
    return report.rows_of(report.read_csv(path)) if os.path.isfile(path) else []


def metric_rows(agent: str, setting: int, seed: int, metrics: dict[str, Any], module_names: Sequence[str],
                first_epoch: int, episodes_before: float, wall_s: float, diverged: bool = False,
                learns: bool = True) -> list[dict[str, Any]]:
    """One row per epoch from metrics leaves [epochs, ...] (the sweep's column names); `learns`: the agent's
    arbitrator learns (else loss_arbitrator is NaN)."""
    import numpy as np

    m = {k: np.asarray(v) for k, v in metrics.items()}
    rows, total = [], episodes_before
    for i in range(m["test_return"].shape[0]):
        total += float(m["train_episodes"][i])
        row = dict(agent=agent, setting=setting, seed=seed, epoch=first_epoch + i + 1,
                   env_steps=float(m["env_steps"][i]), train_episodes=float(m["train_episodes"][i]),
                   train_episodes_total=total)
        for name in ("test_return", "test_length", "test_finished", "train_return", "train_length", "epsilon"):
            row[name] = float(m[name][i])
        row["loss_arbitrator"] = float(m["arbitrator_loss"][i]) if learns else math.nan
        loss, weights = m["module_loss"][i], m["weights"][i]
        single = loss.shape[-1] == 1
        for j, name in enumerate(module_names):
            row[f"loss_{name}"] = math.nan if single else float(loss[j])
        row["loss_monolithic"] = float(loss[0]) if single else math.nan
        for j, name in enumerate(module_names):
            row[f"w_{name}"] = math.nan if single else float(weights[j])
        row["w_corner"] = math.nan if single else float(m["w_corner"][i])
        for j, name in enumerate(module_names):
            row[f"w0_{name}"] = math.nan if single else float(m["w_at0"][i][j])
            row[f"w1_{name}"] = math.nan if single else float(m["w_at1"][i][j])
        row["updates"] = float(m["updates"][i])
        row["wall_s"] = wall_s
        row["diverged"] = int(diverged)
        rows.append(row)
    return rows


def compile_programs(args: argparse.Namespace, config: Any, env: Any, test_env: Any) -> dict[str, Any]:
    """One agent's jitted programs, reused by all its settings and seeds: `train` (--fused) or
    `init`, `epoch` (also returns `is_healthy`) and `restart` (new games for a resumed run)."""
    import jax

    from gracias_jax.agent import arbitrator_learns
    from gracias_jax.loop import is_healthy

    domain = domain_of(args)
    learns = arbitrator_learns(config, env.num_modules)
    if getattr(args, "fused", False):
        return dict(train=jax.jit(domain.fused_train(args, config, env, test_env)), learns=learns)
    _, init, epoch = domain.epoch_fns(args, config, env, test_env)

    def guarded_epoch(runner, params, i):
        runner, metrics = epoch(runner, params, i)
        return runner, metrics, is_healthy(runner.learners, metrics)

    return dict(
        init=jax.jit(init),
        epoch=jax.jit(guarded_epoch, donate_argnums=0),
        restart=jax.jit(lambda runner, params, key: domain.restart(runner, env, params, key), donate_argnums=0),
        learns=learns,
    )


def train_one(session: Session, programs: dict[str, Any], agent: str, setting: int, seed: int,
              done: list[dict[str, Any]]) -> bool:
    """One (agent, setting, seed) run: skipped when `done` says it finished (returns False), else trained
    (from its checkpoint when resuming), its rows appended to metrics.csv after every epoch (returns True)."""
    import jax
    import jax.numpy as jnp

    import envs
    from gracias_jax import checkpoint

    args, rows = session.args, session.rows
    name = run_name(agent, setting, seed)
    state_dir = os.path.join(args.out, "checkpoints", name)
    learners_dir = os.path.join(args.out, "learners", name)
    if done and (any(r["diverged"] for r in done) or os.path.isdir(learners_dir)):
        print(f"{name}: finished before (kept from {session.csv_path})", flush=True)
        rows += done
        stopped = [r["epoch"] for r in done if r["diverged"]]
        if stopped:  # summary.md lists it again, as the command that ran it did
            session.result.problems.append(f"{name}: a loss, parameter or test metric became NaN/Inf in epoch "
                                           f"{stopped[0]} (an earlier command); that run was stopped there")
        return False
    params = envs.reward_settings(domain_of(args).name, setting, **getattr(args, "env_overrides", {}))
    key = jax.random.PRNGKey(seed)
    start = time.perf_counter()
    print(f"{agent} setting {setting} seed {seed}: {args.num_epochs} epochs of {args.epoch_steps} "
          f"steps ({args.num_envs} games)", flush=True)
    if getattr(args, "fused", False):
        learners, metrics = jax.block_until_ready(programs["train"](key, params))
        rows += metric_rows(agent, setting, seed, metrics, session.env.module_names, 0, 0.0, time.perf_counter() - start,
                            learns=programs["learns"])
        write_rows(session)
        checkpoint.save_state(learners_dir, args.num_epochs, learners, dict(run=name, epoch=args.num_epochs))
        return True
    runner, first, episodes = _start(session, programs, name, key, params, done)
    for i in range(first, args.num_epochs):
        runner, metrics, healthy = programs["epoch"](runner, params, jnp.int32(i))
        metrics = jax.tree.map(lambda x: x[None], jax.device_get(metrics))
        new = metric_rows(agent, setting, seed, metrics, session.env.module_names, i, episodes,
                          time.perf_counter() - start, diverged=not bool(healthy), learns=programs["learns"])
        episodes = new[-1]["train_episodes_total"]
        rows += new
        write_rows(session)
        if not healthy:
            last = f"; its last good state is the checkpoint in {state_dir}" if os.path.isdir(state_dir) else ""
            problem = (f"{name}: a loss, parameter or test metric became NaN/Inf in epoch {i + 1}; "
                       f"that run was stopped (its row has diverged=1{last}), the other runs go on. "
                       "Try a smaller learning rate (--set module_lr=..., arbitrator_lr=...) or "
                       "--global-reward-scale")
            print(f"error: {problem}", file=sys.stderr, flush=True)
            session.result.problems.append(problem)
            session.result.last_runner = runner
            return True
        r = new[-1]
        print(f"  epoch {i + 1}/{args.num_epochs}: test {r['test_return']:.0f} "
              f"(finished {r['test_finished']:.0%}), train {r['train_return']:.0f} over "
              f"{r['train_episodes']:.0f} games, {r['wall_s']:.0f} s", flush=True)
        if args.checkpoint_every and (i + 1) % args.checkpoint_every == 0 and i + 1 < args.num_epochs:
            checkpoint.save_state(state_dir, i + 1, dict(learners=runner.learners, memory=runner.memory, key=runner.key),
                                  dict(run=name, epoch=i + 1, episodes=episodes))
            session.checkpoints_saved += 1
            if session.checkpoints_saved == args.debug_kill_after_checkpoints:
                _kill_self()
    # finished: keep the final learners (not the replay) and drop the resumable state
    checkpoint.save_state(learners_dir, args.num_epochs, runner.learners,
                          dict(run=name, epoch=args.num_epochs, episodes=episodes))
    shutil.rmtree(state_dir, ignore_errors=True)
    session.result.last_runner = runner
    return True


def _start(session: Session, programs: dict[str, Any], name: str, key: Any, params: Any,
           done: list[dict[str, Any]]) -> tuple[Any, int, float]:
    """(runner, epochs done, training episodes so far): a fresh run, or one resumed from its latest
    checkpoint (with new ALE games, since the emulators' state is not saved; its finished rows kept)."""
    import jax

    from gracias_jax import checkpoint
    from gracias_jax.atari import QbertRunner

    restored = None
    if session.args.resumed:
        template = jax.eval_shape(programs["init"], key, params)
        template = dict(learners=template.learners, memory=template.memory, key=template.key)
        restored = checkpoint.restore_latest_state(os.path.join(session.args.out, "checkpoints", name), template,
                                                   name=f"run {name}")
    if restored is None:
        return programs["init"](key, params), 0, 0.0
    first, state, meta = restored
    session.rows.extend(r for r in done if r["epoch"] <= first)
    runner = QbertRunner(state["learners"], state["memory"], None, state["key"])  # every host domain's runner
    runner = programs["restart"](runner, params, jax.random.fold_in(key, first))
    print(f"  resumed from the checkpoint of epoch {first} (new games)", flush=True)
    return runner, first, float(meta["episodes"])


def replay_estimates(args: argparse.Namespace, env: Any, configs: dict[str, Any]) -> dict[str, int] | None:
    """Replay bytes per agent, or None (with the error printed) when they do not fit the free memory."""
    import jax

    from experiments.runs import available_bytes

    estimates = {agent: domain_of(args).replay_bytes(args, env, agent, c) for agent, c in configs.items()}
    free, where = available_bytes(jax.devices()[0])
    if max(estimates.values()) > 0.9 * free and not getattr(args, "no_memory_check", False):
        print(f"error: the replay needs an estimated {max(estimates.values()) / 2**30:.2f} GiB, more than 90% of "
              f"the {free / 2**30:.2f} GiB free ({where}); pass a smaller --buffer-size (or --no-memory-check)",
              file=sys.stderr)
        return None
    return estimates


def summary_meta(args: argparse.Namespace, started: str, result: Result) -> dict[str, Any]:
    """What summary.md says about the command (`report.write_summary`'s meta, as the sweep's)."""
    steps = args.num_epochs * args.epoch_steps
    timing = {agent: dict(runs=result.runs[agent], compile_s=None, run_s=seconds,
                          steps_per_s=result.runs[agent] * steps / max(seconds, 1e-9))
              for agent, seconds in result.run_s.items()}  # compiling is inside each agent's first epoch
    return dict(
        **domain_of(args).meta(args), command=args.command, started=started, devices=1,
        num_epochs=args.num_epochs, train_steps_per_epoch=args.epoch_steps,
        test_episodes=args.test_episodes, seeds=args.seeds, settings=list(args.settings), timing=timing,
        problems=result.problems, figures=[], rollouts=[])


def write_config(args: argparse.Namespace, env: Any, configs: dict[str, Any], estimates: dict[str, int],
                 meta: dict[str, Any]) -> None:
    import jax

    run_folder.write_config(args.out, dict(
        command=args.command, argv=args.argv, env=domain_of(args).name, agents=list(args.agents),
        settings=list(args.settings), seeds=list(range(args.seed, args.seed + args.seeds)),
        steps=args.num_epochs * args.epoch_steps, num_envs=args.num_envs, **domain_of(args).record(args),
        config={a: dataclasses.asdict(c) for a, c in configs.items()},
        replay_bytes_estimate=estimates, module_names=list(env.module_names),
        versions=dict(jax=jax.__version__, python=platform.python_version()),
        device=str(jax.devices()[0]), date=datetime.datetime.now().isoformat(timespec="seconds"),
        summary=meta,
    ), default=str)


def write_outputs(args: argparse.Namespace, result: Result, started: str) -> None:
    """figures/, summary.md, and the summary in config.json (what `python -m experiments.run_folder` redraws)."""
    table = report.table_from_rows(result.rows)
    meta = summary_meta(args, started, result)
    meta["wall_s"] = sum(result.run_s.values())
    meta["figures"] = run_folder.draw_figures(args.out, table, meta["env"], run_folder.figure_title(meta))
    run_folder.write_summary(args.out, table, meta)
    path = os.path.join(args.out, "config.json")
    if os.path.isfile(path):
        with open(path) as f:
            record = json.load(f)
        run_folder.write_config(args.out, {**record, "summary": meta}, default=str)


def run_all(args: argparse.Namespace, env: Any, test_env: Any) -> Result:
    """Train every (agent, setting, seed) of `args` one after another on `env` (test games on `test_env`) and
    write the run folder; closes both envs. `args.config` holds the TrainConfig fields (without `agent`)."""
    from gracias_jax.checkpoint import CheckpointError
    from gracias_jax.config import make_config

    configs = {agent: make_config(**P.agent_config(agent, args.config)) for agent in args.agents}
    csv_path = os.path.join(args.out, "metrics.csv")
    session = Session(args, env, csv_path, Result(args.out, []))
    started = datetime.datetime.now().isoformat(timespec="seconds")
    try:
        estimates = replay_estimates(args, env, configs)
        if estimates is None:
            session.result.exit_code = 2
            return session.result
        if not args.resumed:  # the plan first, so that an interrupted run still says what it was
            write_config(args, env, configs, estimates, summary_meta(args, started, session.result))
            run_folder.write_summary(args.out, {}, summary_meta(args, started, session.result))
        previous = read_rows(csv_path) if args.resumed else []
        for agent, config in configs.items():
            programs = compile_programs(args, config, env, test_env)
            for setting in args.settings:
                for seed in range(args.seed, args.seed + args.seeds):
                    done = [r for r in previous if (r["agent"], r["setting"], r["seed"]) == (agent, setting, seed)]
                    start = time.perf_counter()
                    if train_one(session, programs, agent, setting, seed, done):
                        result = session.result
                        result.run_s[agent] = result.run_s.get(agent, 0.0) + time.perf_counter() - start
                        result.runs[agent] = result.runs.get(agent, 0) + 1
    except CheckpointError:
        raise  # a refused --resume writes nothing more
    except BaseException:
        write_outputs(args, session.result, started)  # what finished, even on Ctrl-C
        raise
    finally:
        env.close()
        test_env.close()
    write_outputs(args, session.result, started)
    problems = session.result.problems
    print(f"wrote {args.out}/ (metrics.csv, summary.md, config.json, figures/)"
          + (f"; {len(problems)} run(s) stopped by the NaN/Inf guard" if problems else ""), flush=True)
    return session.result

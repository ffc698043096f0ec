"""What limits the modular agents on Bunny World: their modules, their arbitrator, or the budget?

    python -m experiments.diagnostics.bunny_limits RUN_DIR [--episodes 256] [--distances 2,3,5]

Reads a finished Bunny World sweep folder (its config.json and the final checkpoints under
RUN_DIR/checkpoints/; nothing is trained) and plays greedy test episodes from the same start states
(and the same env noise) for every row, for each seed of each agent:

* each module acting alone (w = e_i: module i's own greedy policy);
* the modules under constant weights, w_avoid_predator / w_collect_food over log-spaced ratios
  (the larger weight is 1): the best any fixed weighting of these modules reaches;
* the modules under a hand-written state-dependent rule: w = e_predator while the predator is
  within d units, e_food otherwise (a lower bound on what a state-dependent arbitrator could reach);
* the agent's own learnt arbitrator (and DDQN, which has none), with how often GRACIAS's w sits at a
  corner of [0,1]^N (every w_i within 0.01 of 0 or 1).

Writes RUN_DIR/limits.md (one table, mean return over the episodes, mean +- std over seeds) and
RUN_DIR/figures/limits.png (return against the weight ratio, the learnt agents and DDQN as lines).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

CORNER = 0.01


def parse(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.diagnostics.bunny_limits", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("run_dir", help="a finished Bunny World sweep folder (with its checkpoints/)")
    parser.add_argument("--episodes", type=int, default=256, help="greedy episodes per row and seed (default 256)")
    parser.add_argument("--ratios", type=int, default=9, help="log-spaced ratios from 0.01 to 100 (default 9)")
    parser.add_argument("--distances", default="2,3,5", help="predator distances d of the hand-written rule")
    parser.add_argument("--seed", type=int, default=12345, help="the start states' key (the same for every row)")
    return parser.parse_args(argv)


def finished_agents(run_dir: str, num_epochs: int) -> list[str]:
    """The agents whose every run reached the last epoch (metrics.csv), in the folder's order."""
    from experiments import report

    table = report.read_csv(os.path.join(run_dir, "metrics.csv"))
    agents = report.agents_of(table)
    done = [a for a in agents if np.all(table["epoch"][table["agent"] == a].max() == num_epochs)]
    missing = sorted(set(agents) - set(done))
    if missing:
        print(
            f"note: {', '.join(missing)} did not finish all {num_epochs} epochs; left out "
            f"(python -m experiments.sweep --resume {run_dir} finishes them)",
            file=sys.stderr,
        )
    return done


def play(env: Any, params: Any, act: Any, keys: Any, horizon: int) -> dict[str, Any]:
    """Greedy episodes from reset(keys[i]) until each ends (or `horizon` steps): returns [E], lengths [E],
    and per episode the steps whose w sat at a corner. `act(obs, state, key) -> (w, action)`."""
    import jax
    import jax.numpy as jnp

    obs, state = jax.vmap(env.reset_env, (0, None))(keys, params)
    n = keys.shape[0]
    zeros = jnp.zeros((n,), jnp.float32)

    def body(carry):
        obs, state, alive, ret, length, corner, i = carry
        step_keys = jax.vmap(lambda k: jax.random.fold_in(k, i))(keys)  # the same noise for every policy
        w, action = jax.vmap(act)(obs, state, step_keys)
        obs, state, r, terminated, _ = jax.vmap(env.step_env, (0, 0, 0, None))(step_keys, state, action, params)
        live = alive.astype(jnp.float32)
        at_corner = jnp.all((w < CORNER) | (w > 1.0 - CORNER), -1)
        done = terminated | jax.vmap(env.is_truncated, (0, None))(state, params)
        return obs, state, alive & ~done, ret + r * live, length + live, corner + at_corner * live, i + 1

    carry = (obs, state, jnp.ones((n,), bool), zeros, zeros, zeros, jnp.int32(0))
    _, _, _, ret, length, corner, _ = jax.lax.while_loop(lambda c: jnp.any(c[2]) & (c[6] < horizon), body, carry)
    return dict(ret=ret, length=length, corner=corner)


def module_policies(ratios: np.ndarray, distances: Sequence[float]) -> tuple[list[str], np.ndarray]:
    """Rows (name, [w_far (2), w_near (2), d]): w = w_near while the predator is within d, else w_far."""
    rows = [("collect_food alone", [1, 0, 1, 0, -1.0]), ("avoid_predator alone", [0, 1, 0, 1, -1.0])]
    for r in ratios:  # constant w: the larger of the two weights is 1
        w = np.array([1.0, r]) / max(1.0, r)
        rows.append((f"constant w_pred/w_food = {r:g}", [*w, *w, -1.0]))
    for d in distances:
        rows.append((f"rule: avoid_predator within {d:g}, else collect_food", [1, 0, 0, 1, float(d)]))
    return [n for n, _ in rows], np.asarray([v for _, v in rows], np.float32)


def main(argv: Sequence[str] | None = None) -> int:
    a = parse(argv)
    from experiments import sweep

    flags = sweep.parse_flags(["--resume", a.run_dir, "--quiet"])
    if flags.resumed_spec.env != "bunny_world":
        flags._parser.error(
            f"{a.run_dir} is a {flags.resumed_spec.env} sweep; this diagnostic reads Bunny World's state"
        )
    from gracias_jax.grids.layout import use_host_devices

    use_host_devices(flags.devices)
    import jax
    import jax.numpy as jnp

    from experiments.sweep.plan import make_plan
    from experiments.sweep.train import GridRunner
    from gracias_jax.agent import joint_action
    from gracias_jax.agents import label_of

    args = sweep.build_spec(flags)
    plan = make_plan(args)
    agents = [x for x in finished_agents(a.run_dir, args.num_epochs) if x in plan.configs]
    env, params = plan.env, plan.setting_params[0]
    horizon = int(params.max_steps_in_episode)
    keys = jax.random.split(jax.random.PRNGKey(a.seed), a.episodes)
    ratios = np.logspace(-2, 2, a.ratios)
    names, rows = module_policies(ratios, [float(d) for d in a.distances.split(",")])
    grids = GridRunner(plan, [])
    results: dict[str, dict[str, np.ndarray]] = {}  # row label -> [seeds] mean return (and corner share)

    def add(label: str, seed_values: list[float]) -> None:
        results.setdefault(label, {})["return"] = np.asarray(seed_values)

    for name in agents:
        agent, result = grids.run(name, plan.configs[name], {})  # restored from its final checkpoint
        seeds = range(args.seeds)  # setting 1 of the folder: runs [0, seeds)
        learnt, corner = [], []
        own = jax.jit(
            lambda learners, agent=agent: play(
                env, params, lambda o, s, k: agent.act(learners, o, k, 0.0), keys, horizon
            )
        )
        modular = agent.arbitrator.learns or agent.num_modules > 1
        for r in seeds:
            learners = jax.tree.map(lambda x, r=r: x[r], result.learners)
            out = own(learners)
            learnt.append(float(out["ret"].mean()))
            corner.append(float(out["corner"].sum() / out["length"].sum()))
        add(f"{label_of(name)} (learnt)", learnt)
        if agent.arbitrator.learns and not agent.arbitrator.one_hot:
            results[f"{label_of(name)} (learnt)"]["corner"] = np.asarray(corner)
        if not modular:
            continue

        def fixed(learners, row, agent=agent):
            def act(obs, state, key):
                q = agent.modules.q_values(learners.modules.params, agent.module_obs(obs))
                near = jnp.linalg.norm(state.agent_pos - state.predator_pos) < row[4]
                w = jnp.where(near, row[2:4], row[0:2])
                return w, joint_action(w, q)

            return play(env, params, act, keys, horizon)["ret"].mean()

        table = jax.jit(jax.vmap(fixed, (None, 0)))
        per_seed = np.stack(
            [np.asarray(table(jax.tree.map(lambda x, r=r: x[r], result.learners), jnp.asarray(rows))) for r in seeds]
        )  # [seeds, rows]
        for i, row_name in enumerate(names):
            add(f"{label_of(name)} modules: {row_name}", list(per_seed[:, i]))
        print(f"{name}: done ({len(names) + 1} rows x {args.seeds} seeds x {a.episodes} episodes)", flush=True)

    write(a, args, results, ratios, names)
    return 0


def write(
    a: argparse.Namespace, args: Any, results: dict[str, dict[str, np.ndarray]], ratios: np.ndarray, names: list[str]
) -> None:
    lines = [
        f"# What limits the modular agents (Bunny World, setting {args.settings[0]})",
        "",
        f"`python -m experiments.diagnostics.bunny_limits {os.path.relpath(a.run_dir)}`: {a.episodes} greedy "
        f"episodes per row and seed from the same start states (key {a.seed}), each agent's final learners "
        f"after {args.episodes} training episodes, {args.seeds} seeds. Return: mean over the episodes, then "
        "mean +- std over seeds (per seed in brackets).",
        "",
        "| policy | return | per seed | w at a corner |",
        "|---|---|---|---|",
    ]
    for label, v in results.items():
        ret = v["return"]
        corner = " / ".join(f"{100 * c:.0f}%" for c in v["corner"]) if "corner" in v else ""
        lines.append(
            f"| {label} | {ret.mean():.0f} +- {ret.std(ddof=1) if ret.size > 1 else 0:.0f} | "
            f"{' / '.join(f'{x:.0f}' for x in ret)} | {corner} |"
        )
    path = os.path.join(a.run_dir, "limits.md")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")
    print(f"wrote {path}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.5), constrained_layout=True)
    colours = iter(plt.rcParams["axes.prop_cycle"].by_key()["color"] * 4)  # axhline does not advance the cycle
    for label in results:
        if label.endswith("(learnt)"):
            ax.axhline(results[label]["return"].mean(), ls="--", lw=1.2, label=label, color=next(colours))
    for prefix in dict.fromkeys(key.split(" modules: ")[0] for key in results if " modules: " in key):
        values = np.array([results[f"{prefix} modules: constant w_pred/w_food = {r:g}"]["return"] for r in ratios])
        ax.errorbar(
            ratios,
            values.mean(1),
            yerr=values.std(1, ddof=1),
            marker="o",
            capsize=3,
            color=next(colours),
            label=f"{prefix} modules, constant w",
        )
    ax.set_xscale("log")
    ax.set_xlabel("w_avoid_predator / w_collect_food (constant)")
    ax.set_ylabel("mean greedy test return")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("Bunny World: fixed weightings of the learnt modules vs the learnt agents", fontsize=10)
    os.makedirs(os.path.join(a.run_dir, "figures"), exist_ok=True)
    fig.savefig(os.path.join(a.run_dir, "figures", "limits.png"), dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())

"""Several finished sweep folders of one protocol as one folder: for runs too long for one sitting.

    python -m experiments.sweep.merge --out DIR MEMBER [MEMBER ...]

A sweep folder keeps its checkpoints only as long as the machine does; a run that takes hours (Qbert at 5M env
steps) is therefore done as several sweeps, each a whole run or a few, each finished and published on its own.
This command puts their metrics in one folder, as if one sweep had run them all: metrics.csv, config.json (with
every member's command, start, timing and versions under "members"), the members' rollout GIFs, and the figures
and summary.md redrawn from them (`experiments.sweep.write.redraw`). It trains nothing and reads nothing but
each member's metrics.csv, config.json and figures/rollout_*.gif.

Refused, naming the member and the field: a member that is unfinished or reports problems, members whose specs
differ in anything that changes the numbers besides the agents and the seeds (`experiments.sweep.spec.identity`),
an agent configured differently in two members, and two members holding the same run (agent, setting, base
seed and seed: the same PRNG key, so the same numbers twice).

Seeds are numbered again per agent, in the order of the members on the command line: an agent's first member's
seeds come first. A seed's key is what its member's command gave it (`jax.random.fold_in(PRNGKey(base_seed),
seed)`); config.json's "seeds" lists, per agent and merged seed, the member, base seed and seed it came from.
So seed 1 of a merged folder is in general not seed 1 of one sweep with `--seeds 3`: it is another key, as
independent of seed 0 as that one.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from experiments import mo_metrics, presets as P, report
from experiments.sweep import spec as S
from experiments.sweep.write import jsonable, redraw, write_config, write_metrics

# What every member must agree on besides the spec's identity: the domain's own record.
_SAME = ("env", "module_names", "protocol", "env_params", "pretrain")
# The spec fields a merge may combine: which agents ran, and from which seeds.
_COMBINED = ("agents", "seeds", "seed")


class MergeError(ValueError):
    """Members that cannot be one folder; the message names the member and what differs."""


def _read(folder: str) -> tuple[dict[str, Any], report.Table]:
    paths = [os.path.join(folder, name) for name in ("config.json", "metrics.csv")]
    missing = [p for p in paths if not os.path.isfile(p)]
    if missing:
        raise MergeError(f"{folder}: no {os.path.basename(missing[0])} (not a finished sweep folder).")
    try:
        with open(paths[0]) as f:
            record = json.load(f)
        table = report.read_csv(paths[1])
    except (OSError, ValueError) as e:
        raise MergeError(f"{folder}: its config.json or metrics.csv cannot be read ({e}).") from None
    if "members" in record:
        raise MergeError(f"{folder} is itself a merged folder: merge its members instead.")
    return record, table


def _check_finished(folder: str, record: dict[str, Any], table: report.Table) -> None:
    summary, spec = record["summary"], record["spec"]
    if summary.get("front") is not None:
        raise MergeError(f"{folder} holds a preference front (--preset front): fronts are not merged.")
    if record["preset"].get("pretrain", "none") != "none":
        raise MergeError(f"{folder} pre-trains modules (preset {spec['preset']}): pre-trained modules are not merged.")
    if summary.get("problems"):
        raise MergeError(f"{folder} reports problems ({summary['problems'][0]}): merge only clean runs.")
    epochs = summary["num_epochs"]
    for agent in spec["agents"]:
        rows = table["agent"] == agent
        if not rows.any():
            raise MergeError(f"{folder}: agent {agent} has no rows in metrics.csv (the sweep did not finish).")
        for seed in sorted(set(table["seed"][rows])):
            last = table["epoch"][rows & (table["seed"] == seed)].max()
            if last != epochs:
                raise MergeError(f"{folder}: {agent} seed {seed} ends at epoch {last} of {epochs} (unfinished).")


def _identity(folder: str, record: dict[str, Any]) -> dict[str, Any]:
    try:
        spec = S.from_record(record.get("spec"))
    except S.SpecError as e:
        raise MergeError(f"{folder}: its sweep record does not parse ({e}).") from None
    return {k: v for k, v in S.identity(spec).items() if k not in _COMBINED}


def _check_alike(first: str, a: dict[str, Any], folder: str, b: dict[str, Any]) -> None:
    there, here = _identity(first, a), _identity(folder, b)
    for name in there:
        if there[name] != here[name]:
            raise MergeError(f"{folder}: spec.{name} is {here[name]!r}, {first} has {there[name]!r}.")
    for name in _SAME:
        if a.get(name) != b.get(name):
            raise MergeError(f"{folder}: its {name} differs from {first}'s.")
    for agent in set(a["agents"]) & set(b["agents"]):
        if a["agents"][agent] != b["agents"][agent]:
            x, y = a["agents"][agent], b["agents"][agent]
            diff = sorted(k for k in set(x) | set(y) if x.get(k) != y.get(k))
            raise MergeError(f"{folder}: agent {agent}'s config differs from {first}'s ({', '.join(diff)}).")


def merge(out: str, members: Sequence[str]) -> str:
    """Write the merged folder `out` from the finished sweep folders `members`; returns summary.md's path."""
    if len(members) < 2:
        raise MergeError("give at least two member folders.")
    if os.path.exists(os.path.join(out, "metrics.csv")):
        raise MergeError(f"{out} already holds a metrics.csv: merge into a new folder.")
    read = [(m, *_read(m)) for m in members]
    for folder, record, table in read:
        _check_finished(folder, record, table)
        _check_alike(members[0], read[0][1], folder, record)

    first = read[0][1]
    ran = {a for _, r, _ in read for a in r["spec"]["agents"]}
    order = [a for a in dict.fromkeys([*first["preset"]["agents"], *S.SWEEP_AGENTS]) if a in ran]  # the preset's
    parts: dict[str, list[report.Table]] = {a: [] for a in order}
    origin: dict[str, list[dict[str, Any]]] = {a: [] for a in order}
    seen: dict[tuple[str, int, int], str] = {}
    for folder, record, table in read:
        base = record["spec"]["seed"]
        for agent in record["spec"]["agents"]:
            for seed in sorted(set(table["seed"][table["agent"] == agent])):
                key = (agent, base, int(seed))
                if key in seen:
                    raise MergeError(
                        f"{folder} and {seen[key]} both hold {agent} base seed {base} seed {seed}: the same run."
                    )
                seen[key] = folder
                rows = (table["agent"] == agent) & (table["seed"] == seed)
                part = {c: v[rows] for c, v in table.items()}
                part["seed"] = np.full(int(rows.sum()), len(origin[agent]), dtype=table["seed"].dtype)
                member = os.path.basename(os.path.normpath(folder))
                origin[agent].append(dict(member=member, base_seed=base, seed=int(seed)))
                parts[agent].append(part)
    merged = report.concat([p for a in order for p in parts[a]])  # rows by agent, in the preset's order

    os.makedirs(os.path.join(out, "figures"), exist_ok=True)
    rollouts, gif_members = [], set()
    for agent in order:  # the GIF of the agent's first member: merged seed 0, as a sweep's own
        i = next(i for i, (_, r, _) in enumerate(read) if agent in r["spec"]["agents"])
        src = os.path.join(read[i][0], "figures", f"rollout_{agent}.gif")
        if os.path.isfile(src):
            shutil.copyfile(src, os.path.join(out, "figures", f"rollout_{agent}.gif"))
            rollouts.append(f"figures/rollout_{agent}.gif")
            gif_members.add(i)

    seeds = {a: len(v) for a, v in origin.items()}
    steps_per_run = first["summary"]["num_epochs"] * first["summary"]["train_steps_per_epoch"]
    timing: dict[str, dict[str, float]] = {}
    for agent in order:
        times = [r["summary"]["timing"][agent] for _, r, _ in read if agent in r["summary"]["timing"]]
        total = dict(
            runs=sum(t["runs"] for t in times),
            compile_s=sum(t.get("compile_s") or 0.0 for t in times),
            run_s=sum(t["run_s"] for t in times),
        )
        total["steps_per_s"] = total["runs"] * steps_per_run / max(total["run_s"], 1e-9)
        timing[agent] = total
    wall_s = sum(r["summary"]["wall_s"] for _, r, _ in read)
    summary = dict(first["summary"])
    summary.update(
        command=f"python -m experiments.sweep.merge --out {out} " + " ".join(members),
        started=min(r["started"] for _, r, _ in read),
        devices=max(r["summary"]["devices"] for _, r, _ in read),
        seeds=max(seeds.values()),
        seeds_per_agent=seeds,
        timing=timing,
        rollouts=rollouts,
        rollout_s=sum(read[i][1]["summary"].get("rollout_s") or 0.0 for i in gif_members),
        wall_s=wall_s,
        wall_words=(
            f"Wall time of the {len(read)} merged sweeps' last processes, summed: {wall_s:.0f} s (a resumed "
            "sweep's covers only the process that finished it); the merge itself trains nothing."
        ),
        once_per_seed=sorted({a for _, r, _ in read for a in r["summary"].get("once_per_seed", [])}),
        figures=[],
        description=P.run_description(
            first["spec"]["preset"],
            first["env"],
            order,
            first["summary"]["settings"],
            seeds,
            first["summary"]["num_epochs"],
            first["summary"]["train_steps_per_epoch"],
        ),
    )
    if summary.get("optimum") or summary.get("optimum_discounted"):
        summary["against_optimum"] = mo_metrics.against_optimum(merged, summary)
    spec = dict(first["spec"], agents=order, seeds=max(seeds.values()), command=summary["command"], out=out)
    record = dict(
        first,
        command=summary["command"],
        started=summary["started"],
        spec=spec,
        seeds=dict(
            per_agent=seeds,
            keys="each merged seed is its member's: jax.random.fold_in(PRNGKey(base_seed), seed)",
            origin=origin,
        ),
        agents={a: next(r["agents"][a] for _, r, _ in read if a in r["agents"]) for a in order},
        devices=sorted({d for _, r, _ in read for d in r["devices"]}),
        versions=read[0][1]["versions"],
        members=[
            dict(
                folder=os.path.basename(os.path.normpath(f)),
                command=r["command"],
                started=r["started"],
                agents=r["spec"]["agents"],
                base_seed=r["spec"]["seed"],
                seeds=r["spec"]["seeds"],
                devices=r["devices"],
                timing=r["summary"]["timing"],
                wall_s=r["summary"]["wall_s"],
                versions=r["versions"],
            )
            for f, r, _ in read
        ],
        summary=summary,
    )
    write_metrics(out, merged)
    write_config(out, jsonable(record))
    return redraw(out)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.sweep.merge", description=__doc__.split("\n")[0])
    parser.add_argument("--out", required=True, help="the merged folder (new, or without a metrics.csv)")
    parser.add_argument("members", nargs="+", help="finished sweep folders of one protocol")
    args = parser.parse_args(argv)
    try:
        print(merge(args.out, args.members))
    except MergeError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

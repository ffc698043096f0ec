"""experiments.sweep.merge: finished sweep folders as one, checked on a published folder cut into members.

No JAX program runs: the members are the committed Qbert 1M folder's metrics and config, split by agent and by
seed the way separate sweeps would have written them, so the merged folder must give back the original rows.
"""

from __future__ import annotations

import copy
import json
import os

import numpy as np
import pytest

from experiments import report
from experiments.sweep.merge import MergeError, merge

SOURCE = os.path.join(os.path.dirname(__file__), "..", "docs", "results", "qbert-ram-comparable-1Mx3")


def _source() -> tuple[dict, report.Table]:
    with open(os.path.join(SOURCE, "config.json")) as f:
        record = json.load(f)
    return record, report.read_csv(os.path.join(SOURCE, "metrics.csv"))


def _member(tmp_path, name: str, agents: list[str], seeds: list[int], base_seed: int = 0, edit=None) -> str:
    """A sweep folder holding `agents` x `seeds` of the source, its seeds numbered from 0 as a sweep with
    `--seed base_seed --seeds len(seeds)` would write them."""
    record, table = _source()
    record = copy.deepcopy(record)
    rows = np.isin(table["agent"], agents) & np.isin(table["seed"], seeds)
    part = {c: v[rows] for c, v in table.items()}
    part["seed"] = np.searchsorted(np.asarray(seeds), part["seed"])
    record["spec"].update(agents=agents, seeds=len(seeds), seed=base_seed)
    record["agents"] = {a: record["agents"][a] for a in agents}
    per_run = {a: {k: t[k] / t["runs"] for k in ("compile_s", "run_s")} for a, t in record["summary"]["timing"].items()}
    record["summary"]["timing"] = {  # as a sweep of these runs would time them
        a: dict(runs=len(seeds), **{k: v * len(seeds) for k, v in per_run[a].items()}) for a in agents
    }
    steps = record["summary"]["num_epochs"] * record["summary"]["train_steps_per_epoch"]
    for t in record["summary"]["timing"].values():
        t["steps_per_s"] = t["runs"] * steps / t["run_s"]
    if edit:
        edit(record, part)
    folder = tmp_path / name
    os.makedirs(folder)
    report.write_csv(part, str(folder / "metrics.csv"))
    with open(folder / "config.json", "w") as f:
        json.dump(record, f)
    return str(folder)


def _sorted_rows(table: report.Table) -> report.Table:
    order = np.lexsort((table["epoch"], table["seed"], table["agent"]))
    return {c: v[order] for c, v in table.items()}


def test_merged_members_give_back_the_sweep_they_were_cut_from(tmp_path):
    members = [
        _member(tmp_path, "a", ["gracias", "ddqn"], [0]),
        _member(tmp_path, "b", ["gmq", "arbiq"], [0, 1, 2]),
        _member(tmp_path, "c", ["gracias", "ddqn"], [1, 2], base_seed=7),  # other keys: numbered after a's
    ]
    out = str(tmp_path / "merged")
    merge(out, members)
    rows = report.read_csv(os.path.join(out, "metrics.csv"))
    assert list(dict.fromkeys(rows["agent"])) == ["gracias", "gmq", "arbiq", "ddqn"]  # the preset's order
    merged = _sorted_rows(rows)
    original = _sorted_rows(_source()[1])
    assert set(merged) == set(original)
    for column in original:
        np.testing.assert_array_equal(merged[column], original[column], err_msg=column)
    with open(os.path.join(out, "config.json")) as f:
        record = json.load(f)
    assert record["spec"]["agents"] == ["gracias", "gmq", "arbiq", "ddqn"]
    assert record["seeds"]["origin"]["ddqn"] == [
        dict(member="a", base_seed=0, seed=0),
        dict(member="c", base_seed=7, seed=0),
        dict(member="c", base_seed=7, seed=1),
    ]
    source_timing = _source()[0]["summary"]["timing"]
    for agent, t in record["summary"]["timing"].items():  # three runs each, as in the sweep they were cut from
        assert t["runs"] == 3 and t["run_s"] == pytest.approx(source_timing[agent]["run_s"])
        assert t["steps_per_s"] == pytest.approx(source_timing[agent]["steps_per_s"])
    assert [m["folder"] for m in record["members"]] == ["a", "b", "c"]
    summary = open(os.path.join(out, "summary.md")).read()
    assert "GM-Q, Arbi-Q, DDQN on setting 1 of qbert_ram, 3 seeds," in summary
    assert os.path.isfile(os.path.join(out, "figures", "learning_curves.png"))


def test_agents_with_other_seed_counts_are_said_per_agent_and_the_merged_folder_is_not_resumed(tmp_path, capsys):
    from experiments.sweep import flags

    members = [
        _member(tmp_path, "a", ["gracias", "ddqn"], [0, 1]),
        _member(tmp_path, "b", ["gracias"], [2], base_seed=5),
    ]
    out = str(tmp_path / "merged")
    merge(out, members)
    summary = open(os.path.join(out, "summary.md")).read()
    assert "GRACIAS, DDQN on setting 1 of qbert_ram, GRACIAS 3 seeds, DDQN 2 seeds," in summary
    assert "; GRACIAS 3 seeds, DDQN 2 seeds; settings 1" in summary  # the budget line
    with pytest.raises(MergeError, match="already holds a metrics.csv"):
        merge(out, members)
    with pytest.raises(MergeError, match="is itself a merged folder"):
        merge(str(tmp_path / "again"), [out, members[0]])
    with pytest.raises(SystemExit) as exit_info:  # no checkpoints: it would train every run again from zero
        flags.parse_args(["--resume", out])
    assert exit_info.value.code == 2 and "is a merged folder" in capsys.readouterr().err


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda r, t: r["spec"].update(steps_per_epoch=20000), "spec.steps_per_epoch"),
        (lambda r, t: r["agents"]["ddqn"].update(module_lr=1.0), r"agent ddqn.s config differs from .*\(module_lr\)"),
        (lambda r, t: r["summary"].update(problems=["ddqn: failed"]), "reports problems"),
        (lambda r, t: t.update({c: v[t["epoch"] < 25] for c, v in t.items()}), "ends at epoch 24 of 25"),
    ],
    ids=["spec", "agent-config", "problems", "unfinished"],
)
def test_members_that_are_not_one_protocol_are_refused_by_name(tmp_path, edit, message):
    members = [_member(tmp_path, "a", ["ddqn"], [0]), _member(tmp_path, "b", ["ddqn"], [1], edit=edit)]
    with pytest.raises(MergeError, match=message):
        merge(str(tmp_path / "merged"), members)
    assert not os.path.exists(tmp_path / "merged" / "metrics.csv")  # nothing written


def test_the_same_run_twice_is_refused(tmp_path):
    members = [_member(tmp_path, "a", ["ddqn"], [0]), _member(tmp_path, "b", ["ddqn"], [0])]
    with pytest.raises(MergeError, match="both hold ddqn base seed 0 seed 0"):
        merge(str(tmp_path / "merged"), members)

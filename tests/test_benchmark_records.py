"""benchmarks/record.py's JSON record round-trips, and docs/benchmarks.md's table is computed from its raw rows."""

from __future__ import annotations

import argparse
import json
import subprocess

import pytest

from benchmarks import record
from experiments.published.sections import benchmark_records as br

COLUMNS = {"env": "", "method": "", "batch": "", "steps_per_call": "", "rates": ""}
ROWS = [  # two envs, each a loop baseline and two batch sizes; medians 2000, 5000, 30000 and 10000, 2e6, 3e6
    {"env": "a", "method": "python_loop", "batch": 1, "steps_per_call": 2000, "rates": [1000.0, 3000.0, 2000.0]},
    {"env": "a", "method": "jit_scan_vmap", "batch": 1, "steps_per_call": 1000, "rates": [4000.0, 6000.0, 5000.0]},
    {"env": "a", "method": "jit_scan_vmap", "batch": 16, "steps_per_call": 90, "rates": [4e4, 2e4, 3e4]},
    {"env": "b", "method": "python_loop", "batch": 1, "steps_per_call": 2000, "rates": [1e4, 1e4, 3e4]},
    {"env": "b", "method": "jit_scan_vmap", "batch": 1, "steps_per_call": 1000, "rates": [1.5e6, 2.5e6, 2e6]},
    {"env": "b", "method": "jit_scan_vmap", "batch": 16, "steps_per_call": 1000, "rates": [3e6, 3.1e6, 2.9e6]},
]


def test_write_round_trips(tmp_path):
    rows = [dict(r, rates=[r["rates"][0] / 3, *r["rates"][1:]]) for r in ROWS]  # unrounded floats survive
    path = tmp_path / "sub" / "bench.json"
    record.write(path, name="bench", command=["benchmarks/x.py", "--n", "3"], rows=rows, columns=COLUMNS, beside="x")
    rec = json.loads(path.read_text())
    assert rec["rows"] == rows
    assert rec["name"] == "bench" and rec["command"] == ["benchmarks/x.py", "--n", "3"] and rec["beside"] == "x"
    assert {"cpu_model", "cpu_count", "cpu_flags", "jax", "jaxlib", "python", "devices"} <= set(rec["machine"])
    assert len(rec["load_before"]) == len(rec["load_after"]) == 3 and rec["started_utc"] <= rec["ended_utc"]
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=record.ROOT, capture_output=True, text=True)
    if head.returncode == 0:
        assert rec["git"]["commit"] == head.stdout.strip() and isinstance(rec["git"]["dirty"], bool)


def test_a_record_without_jax_names_the_software_it_lists(tmp_path, monkeypatch):
    """A benchmark in another venv (benchmarks/morl_gpils_cost.py) writes no jax fields; the docs' machine phrase
    names what its `extra` lists instead, and refuses a record that lists nothing."""
    extra = {"software": {"morl-baselines": "1.3.0", "torch": "2.14.1", "torch_threads": 1}}
    record.write(
        tmp_path / "nojax.json", name="b", command=[], rows=[], columns={}, beside="x", extra=extra, with_jax=False
    )
    record.write(tmp_path / "bare.json", name="b", command=[], rows=[], columns={}, beside="x", with_jax=False)
    monkeypatch.setattr(br, "RECORDS", str(tmp_path))
    br.record.cache_clear()
    try:
        assert not {"jax", "jaxlib", "devices"} & set(br.record("nojax")["machine"])
        assert "morl-baselines 1.3.0, torch 2.14.1 on 1 thread, no JAX;" in br.bench_machine("nojax")
        with pytest.raises(KeyError, match="software"):
            br.bench_machine("bare")
    finally:
        br.record.cache_clear()


def test_refuses_an_empty_beside(tmp_path):
    with pytest.raises(ValueError, match="beside"):
        record.write(tmp_path / "r.json", name="b", command=[], rows=[], columns={}, beside="  ")
    with pytest.raises(ValueError, match="columns"):
        record.write(tmp_path / "r.json", name="b", command=[], rows=[{"x": 1}], columns={"y": ""}, beside="x")
    parser = argparse.ArgumentParser()
    record.add_flags(parser)
    for argv in (["--record", "r.json"], ["--record", "r.json", "--beside", ""], ["--beside", " "]):
        with pytest.raises(SystemExit):
            record.parse(parser, argv)
    assert record.parse(parser, ["--record", "r.json", "--beside", "nothing"]).beside == "nothing"
    assert record.parse(parser, []).record is None


def test_table_from_rows(tmp_path, monkeypatch):
    record.write(tmp_path / "hand.json", name="env_throughput", command=[], rows=ROWS, columns=COLUMNS, beside="x")
    monkeypatch.setattr(br, "RECORDS", str(tmp_path))
    br.record.cache_clear()
    try:
        assert br.bench_table("hand").split("\n")[2:] == [
            "| a | Python loop, 1 env | 2000 | 2.0k | 1.0k - 3.0k | 1.0x |",
            "| a | jit(scan(vmap)), B=1 | 1000 | 5.0k | 4.0k - 6.0k | 2.5x |",
            "| a | jit(scan(vmap)), B=16 | 90 | 30.0k | 20.0k - 40.0k | 15.0x |",
            "| b | Python loop, 1 env | 2000 | 10.0k | 10.0k - 30.0k | 1.0x |",
            "| b | jit(scan(vmap)), B=1 | 1000 | 2.00M | 1.50M - 2.50M | 200.0x |",
            "| b | jit(scan(vmap)), B=16 | 1000 | 3.00M | 2.90M - 3.10M | 300.0x |",
        ]
        assert br.bench_rate("hand", "b", 16) == "3.00M" and br.bench_rate("hand", "a") == "2.0k"
        assert br.bench_ratio("hand", "a", 16) == "15x" and br.bench_between("hand", "b", "a", 16) == "100x"
        assert br.bench_peak("hand", "a") == "16" and br.bench_peak("hand", "b", "ratio") == "300x"
        assert br.bench_us("hand", "b", 16, digits=2) == "0.33"
    finally:
        br.record.cache_clear()


def test_suite_time_reads_pytests_last_summary_line():
    from benchmarks import suite_time

    out = "....\n1 failed, 530 passed, 2 skipped, 3 warnings in 1577.21s (0:26:17)\n"
    assert suite_time.pytest_summary("== 9 passed in 1.00s ==\n" + out) == (
        {"failed": 1, "passed": 530, "skipped": 2, "warnings": 3},
        1577.21,
    )
    assert suite_time.pytest_summary("ERROR: no tests ran\n") == ({}, None)


def test_guard_verdicts_follow_the_repeats(tmp_path, monkeypatch):
    """The guard notes' verdict words are computed: a cost on one side in every repeat and beyond the spread is
    resolved; a median ratio inside the repeats' spread is not; the saves show only above every unguarded copy."""
    from experiments.published.sections import bench_profile as bp

    cols = {"variant": "", "guard": "", "checkpoint_every": "", "run_s": "", "loop_s": ""}

    def rows(guarded: list[float], saves: float) -> list[dict]:
        base = [10.0, 10.1, 9.9]
        return [
            {"variant": "unguarded", "guard": False, "checkpoint_every": None, "run_s": base, "loop_s": base},
            {"variant": "guarded", "guard": True, "checkpoint_every": None, "run_s": guarded, "loop_s": guarded},
            {
                "variant": "guarded, chunks of 1 + checkpoint",
                "guard": True,
                "checkpoint_every": 1,
                "run_s": base,
                "loop_s": [t + saves for t in base],
            },
        ]

    for stem, guarded, saves in (("clear", [15.0, 15.1, 14.9], 2.0), ("noisy", [8.0, 13.0, 10.5], 0.0)):
        record.write(
            tmp_path / f"{stem}.json",
            name="guard_overhead",
            command=[],
            rows=rows(guarded, saves),
            columns=cols,
            beside="x",
        )
    monkeypatch.setattr(br, "RECORDS", str(tmp_path))
    br.record.cache_clear()
    try:
        assert bp.guard_verdict("clear").startswith("This run resolves the guard's calls as longer")
        assert bp.guard_verdict("noisy").startswith("This run resolves no cost of the guard")
        assert bp.guard_saves_show("clear") == "The checkpoint saves show"
        assert bp.guard_saves_show("noisy") == "The checkpoint saves do not stand out from the noise"
    finally:
        br.record.cache_clear()


def test_order_and_overlap_verdicts_follow_the_repeats(tmp_path, monkeypatch):
    """Qbert's 'no cost stands out' and the RAM agents' order are computed from the repeats: separated ranges
    are an order, overlapping ones are not."""
    from experiments.published.sections import bench_hosts as bh, bench_qbert as bq

    def write(stem: str, name: str, rows: list[dict]) -> None:
        cols = {k: "" for k in rows[0]}
        record.write(tmp_path / f"{stem}.json", name=name, command=[], rows=rows, columns=cols, beside="x")

    jit_rows = [  # at 1 game the ranges overlap; at 4 every jitted repeat is faster than every raw one
        {"num_envs": 1, "raw_wall": [10.0, 12.0, 11.0], "jit_wall": [11.5, 9.0, 13.0]},
        {"num_envs": 4, "raw_wall": [10.0, 12.0, 11.0], "jit_wall": [13.0, 14.0, 12.5]},
    ]
    write("sep", "qbert_throughput", jit_rows)
    write("mixed", "qbert_throughput", jit_rows[:1])
    ale = [2000.0, 2000.0, 2000.0]
    write(
        "ram",
        "qbert_ram_throughput",
        [
            {"agent": "gracias", "train_rates": [900.0, 1100.0, 1000.0], "ale_rates": ale},
            {"agent": "gmq", "train_rates": [1500.0, 850.0, 800.0], "ale_rates": ale},
            {"agent": "ddqn", "train_rates": [1600.0, 1700.0, 1650.0], "ale_rates": ale},
        ],
    )
    monkeypatch.setattr(br, "RECORDS", str(tmp_path))
    br.record.cache_clear()
    try:
        assert bq.qbert_bench_verdict("mixed") == "No cost of the jitted path stands out"
        assert bq.qbert_bench_verdict("sep") == "The two sides' repeats separate at 4 (jitted faster in every repeat)"
        assert bh.qram_order("ram", "gracias", "gmq").startswith("its training repeats overlap GM-Q's")
        assert bh.qram_order("ram", "ddqn", "gracias") == "faster than GRACIAS in every repeat"
        assert bh.qram_order("ram", "gracias", "ddqn") == "slower than DDQN in every repeat"
        assert bh.qram_added_share("ram", "ddqn") == "18%"  # 1 - 1650 / 2000
    finally:
        br.record.cache_clear()

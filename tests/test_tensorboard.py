"""--tensorboard DIR (experiments/tensorboard_events.py): each run's rows of the metrics table as event files,
read back here record by record (TFRecord framing with its CRCs, tensorboardX's Event proto), as TensorBoard's
reader reads them. No training compiles: the tables are built from hand-written metrics."""

from __future__ import annotations

import glob
import os
import struct

import numpy as np
import pytest

from experiments import report, tensorboard_events as tb
from tests.optional import require

require("tensorboardX", 'pip install -e ".[test]"')


def read_scalars(folder: str) -> dict[str, list[tuple[int, float]]]:
    """tag -> [(step, value)] of the one event file in `folder`, each record's length and body CRC-checked."""
    from tensorboardX.proto.event_pb2 import Event
    from tensorboardX.record_writer import masked_crc32c

    (path,) = glob.glob(os.path.join(folder, "events.out.tfevents.*"))
    with open(path, "rb") as f:
        data = f.read()
    out: dict[str, list[tuple[int, float]]] = {}
    i = 0
    while i < len(data):
        header = data[i : i + 8]
        (length,) = struct.unpack("<Q", header)
        assert struct.unpack("<I", data[i + 8 : i + 12])[0] == masked_crc32c(header)
        body = data[i + 12 : i + 12 + length]
        assert struct.unpack("<I", data[i + 12 + length : i + 16 + length])[0] == masked_crc32c(body)
        i += 16 + length
        event = Event.FromString(body)
        for value in event.summary.value:  # the first record is the file's version, with no summary
            out.setdefault(value.tag, []).append((event.step, value.simple_value))
    return out


def metrics(num_settings: int, num_seeds: int, num_epochs: int, num_modules: int) -> dict[str, np.ndarray]:
    """A grid's metrics ([S, R, E, ...]) with values a float32 holds exactly: run (s, r)'s test return at
    epoch e is 100 s + 10 r + e, its module losses 0.5 and 0.25, its weights 0.75 and 0.125."""
    s, r, e = np.meshgrid(np.arange(num_settings), np.arange(num_seeds), np.arange(num_epochs), indexing="ij")
    shape = s.shape
    out = {name: np.full(shape, 1.0) for name in ("test_length", "train_return", "train_length", "epsilon")}
    out.update(
        test_return=100.0 * s + 10.0 * r + e,
        arbitrator_loss=np.full(shape, -2.5),
        env_steps=50.0 * (e + 1),
        train_episodes=np.full(shape, 3.0),
        module_loss=np.broadcast_to(np.array([0.5, 0.25][:num_modules]), shape + (num_modules,)),
        weights=np.broadcast_to(np.array([0.75, 0.125][:num_modules]), shape + (num_modules,)),
    )
    return out


def test_each_run_is_a_folder_of_its_per_epoch_scalars_at_its_env_steps(tmp_path):
    names = ("finish_race", "avoid_collision")
    gracias = report.metrics_table("gracias", [1, 5], metrics(2, 2, 3, 2), names, diverged={(1, 0)})
    gracias["test_return"][(gracias["setting"] == 5) & (gracias["seed"] == 0) & (gracias["epoch"] == 3)] = np.nan
    ddqn = report.metrics_table("ddqn", [1, 5], metrics(2, 2, 3, 1), names)
    folders = tb.write_table(str(tmp_path), report.concat([gracias, ddqn]), steps_per_s=1234.5)

    runs = [(a, k, r) for a in ("gracias", "ddqn") for k in (1, 5) for r in (0, 1)]
    assert folders == [str(tmp_path / a / f"setting{k}" / f"seed{r}") for a, k, r in runs]
    run = read_scalars(str(tmp_path / "gracias" / "setting5" / "seed1"))
    assert run["test/return"] == [(50, 110.0), (100, 111.0), (150, 112.0)]  # 100 s + 10 r + e at 50 (e + 1)
    assert run["loss/arbitrator"] == [(50, -2.5), (100, -2.5), (150, -2.5)]
    assert run["loss/finish_race"][0] == (50, 0.5) and run["loss/avoid_collision"][0] == (50, 0.25)
    assert run["w/finish_race"][0] == (50, 0.75) and run["w/avoid_collision"][0] == (50, 0.125)
    assert run["train/episodes_total"] == [(50, 3.0), (100, 6.0), (150, 9.0)]
    assert run[tb.THROUGHPUT_TAG] == [(150, 1234.5)]  # the grid's, once, at the run's last step
    assert not {"env/steps", "diverged", "setting", "seed", "epoch"} & set(run)  # which run and when

    stopped = read_scalars(str(tmp_path / "gracias" / "setting5" / "seed0"))
    assert stopped["test/return"] == [(50, 100.0), (100, 101.0)]  # the NaN of epoch 3 left out
    monolithic = read_scalars(str(tmp_path / "ddqn" / "setting1" / "seed0"))
    assert monolithic["loss/monolithic"][0] == (50, 0.5)
    assert not any(t.startswith("w/") for t in monolithic)  # no arbitrator: its w columns are all NaN


def test_host_stepped_columns_go_the_same_way_and_a_rewrite_replaces_the_run(tmp_path):
    """The MO domains' vector returns and Qbert's event counts are columns of the same table (the runs stepped
    on the host fill it as the compiled grids do); a resumed sweep writes each run again, not twice."""
    grid = metrics(1, 1, 2, 2)
    grid.update(
        test_vec=np.broadcast_to(np.array([4.0, -1.0]), (1, 1, 2, 2)),
        test_dvec=np.broadcast_to(np.array([2.0, -0.5]), (1, 1, 2, 2)),
        test_dreturn=np.full((1, 1, 2), 1.5),
    )
    table = report.metrics_table("gracias", [3], grid, ("treasure", "time"))
    table["events_cubes"] = np.array([7.0, 9.0])  # as the sweep adds Qbert's (train.Sweep._events)
    folder = str(tmp_path / "gracias" / "setting3" / "seed0")
    tb.write_table(str(tmp_path), table)
    tb.write_table(str(tmp_path), table)  # one event file left (read_scalars), its points once

    run = read_scalars(folder)
    assert run["test/vec_treasure"] == [(50, 4.0), (100, 4.0)] and run["test/dvec_time"][0] == (50, -0.5)
    assert run["test/dreturn"] == [(50, 1.5), (100, 1.5)]
    assert run["events/cubes"] == [(50, 7.0), (100, 9.0)]
    assert tb.THROUGHPUT_TAG not in run  # no timing given


@pytest.mark.parametrize(
    "column, tag",
    [
        ("test_return", "test/return"),
        ("w0_finish_race", "w0/finish_race"),
        ("epsilon", "epsilon"),
        ("events_bonus_ticks", "events/bonus_ticks"),
    ],
)
def test_a_column_is_tagged_by_its_name_with_the_first_underscore_as_tensorboards_group(column, tag):
    assert tb.tag(column) == tag


def test_the_flag_changes_no_number_so_resume_may_name_another_dir_and_older_records_have_none(
    tmp_path, capsys, monkeypatch
):
    import json

    from experiments.sweep.flags import parse_args
    from experiments.sweep.spec import identity

    run, logs = tmp_path / "run", str(tmp_path / "tb")
    spec = parse_args(["--env", "racetrack", "--tensorboard", logs, "--out", str(run)])
    assert spec.tensorboard == logs and "tensorboard" not in identity(spec)  # a RUNTIME field
    run.mkdir()
    older = {k: v for k, v in spec.record().items() if k != "tensorboard"}  # a folder written before the flag
    (run / "config.json").write_text(json.dumps({"spec": older}))
    assert parse_args(["--resume", str(run)]).tensorboard == ""
    assert parse_args(["--resume", str(run), "--tensorboard", logs + "2"]).tensorboard == logs + "2"
    monkeypatch.setattr(tb, "available", lambda: False)
    with pytest.raises(SystemExit) as refused:  # before anything trains
        parse_args(["--env", "racetrack", "--tensorboard", logs, "--out", str(tmp_path / "other")])
    assert refused.value.code == 2 and "tensorboardX is not installed" in capsys.readouterr().err

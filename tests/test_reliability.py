"""Reliability: kill-and-resume identity, rerun identity, the NaN guard, the memory check, sharding over devices.

The sweep-level tests run `python -m experiments.sweep` in subprocesses (a real
SIGKILL) sharing one persistent XLA cache, so only the first one compiles.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from experiments import report, sweep
from gracias_jax.config import make_config
from gracias_jax.grids.chunked import GridMemoryError, check_memory, flat_inputs, make_runs, run_grid, stack_settings
from tests.chain_env import Chain
from tests.helpers import fake_grid_result

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = [
    "--env",
    "racetrack",
    "--episodes",
    "30",
    "--steps-per-epoch",
    "50",
    "--test-episodes",
    "2",
    "--seeds",
    "2",
    "--settings",
    "1,5",
    "--agents",
    "gracias",
    "--map-episodes",
    "0",
    "--gif-frames",
    "0",
    "--set",
    "learning_starts=32",
    "--quiet",
    "--fast-compile",
    "--devices",
    "2",
    "--checkpoint-every",
    "1",
]


@pytest.fixture(autouse=True)
def _keep_xla_flags(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", os.environ.get("XLA_FLAGS", ""))


def _sweep(*flags: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, XLA_FLAGS="")
    return subprocess.run(
        [sys.executable, "-m", "experiments.sweep", *flags],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )


@pytest.mark.slow
def test_killed_sweep_resumes_to_the_same_metrics_as_an_uninterrupted_one(tmp_path):
    cache = ["--cache-dir", str(tmp_path / "xla-cache")]
    whole, killed = (str(tmp_path / name) for name in ("whole", "killed"))

    done = _sweep(*SMALL, *cache, "--out", whole)
    assert done.returncode == 0, done.stderr

    # The killed run repeats the same config and seed from scratch up to its kill, so matching it
    # also checks that a rerun is identical: a second uninterrupted sweep would add nothing.
    crash = _sweep(*SMALL, *cache, "--out", killed, "--debug-kill-after-checkpoints", "2")
    assert crash.returncode == -9, crash.stderr  # SIGKILL after the 2nd of 3 epochs was saved
    assert not os.path.exists(os.path.join(killed, "metrics.csv"))
    assert os.listdir(os.path.join(killed, "checkpoints", "gracias")) == ["2"]

    resumed = _sweep("--resume", killed, "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    assert "resuming at epoch 2/3" in resumed.stderr

    with open(os.path.join(whole, "metrics.csv")) as f:
        want = f.read()
    with open(os.path.join(killed, "metrics.csv")) as f:
        assert f.read() == want  # bit-identical: the CSV holds every metric to full float32 precision
    assert len(report.read_csv(os.path.join(whole, "metrics.csv"))["epoch"]) == 2 * 2 * 3  # settings x seeds x epochs

    finished = _sweep("--resume", killed, "--quiet")  # resuming a finished sweep reruns nothing
    assert finished.returncode == 0 and "resuming at epoch 3/3" in finished.stderr


def test_resume_refuses_other_flags_and_a_folder_without_a_sweep(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        sweep.main(["--resume", str(tmp_path), "--seeds", "3"])
    assert exit_info.value.code == 2 and "--seeds cannot change" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        sweep.main(["--resume", str(tmp_path)])
    assert exit_info.value.code == 2 and "no sweep record there" in capsys.readouterr().err


# --- the NaN guard and the memory check, on the tiny chain environment --------------------------------

# Learning starts in epoch 1, so that a run whose every update overflows diverges there, after a finite epoch 0.
CHAIN = dict(
    agent="gracias", num_epochs=4, train_steps_per_epoch=100, test_episodes=2, learning_starts=150, buffer_size=300
)


@pytest.fixture(scope="module")
def chain_runs():
    env = Chain()
    return env, make_runs(make_config(**CHAIN), env)


@pytest.mark.slow
def test_a_diverging_run_is_stopped_alone_and_the_others_finish(chain_runs, tmp_path):
    env, runs = chain_runs
    good, absurd = (
        env.default_params,
        env.default_params.replace(time_penalty=-1e20),
    )  # finite returns, but every squared TD error overflows
    result = run_grid(runs, flat_inputs(0, 2, stack_settings([good, absurd])), 2, 2, jax.devices()[:1])

    assert np.all(result.diverged_at[0] == -1)  # the sane setting: never
    assert np.all(result.diverged_at[1] == 1)  # the absurd one: both seeds, at its first update (epoch 1)
    for r in range(2):
        e = result.diverged_at[1, r]
        assert np.all(np.isnan(result.metrics["test_return"][1, r, e:]))  # stopped from that epoch on
        assert np.all(np.isfinite(result.metrics["test_return"][1, r, :e]))  # its earlier epochs kept
    assert np.all(np.isfinite(result.metrics["test_return"][0]))
    assert all(np.all(np.isfinite(x[:2])) for x in jax.tree.leaves(result.learners))  # last good state, not NaN

    alone = run_grid(runs, flat_inputs(0, 2, stack_settings([good])), 1, 2, jax.devices()[:1])
    for name, value in alone.metrics.items():  # the diverged runs did not disturb the others
        # to 1e-5: a grid of 2 runs and one of 4 are two compiled programs (bit-identical on the CPUs measured,
        # not guaranteed on every one); a disturbance (a NaN, a shifted key) is O(1)
        np.testing.assert_allclose(result.metrics[name][0], value[0], rtol=1e-5, atol=1e-6, err_msg=name)

    saved = []  # a grid whose every run has stopped runs no further chunk: epochs 3-4 are not played
    stopped = run_grid(
        runs,
        flat_inputs(0, 1, stack_settings([absurd])),
        1,
        1,
        jax.devices()[:1],
        checkpoint_dir=str(tmp_path / "absurd"),
        checkpoint_every=1,
        on_checkpoint=saved.append,
    )
    assert saved == [1, 4] and stopped.diverged_at[0, 0] == 1  # after epoch 2 (index 1) it saves as finished
    np.testing.assert_allclose(
        stopped.metrics["test_return"][0, 0], result.metrics["test_return"][1, 0], rtol=1e-5, atol=1e-6
    )  # NaN where NaN; a grid of 1 run vs one of 4: two programs


def test_the_sweep_names_the_diverged_run_and_epoch(tmp_path, monkeypatch):
    import gracias_jax.grids.chunked

    def one_run_diverges(runs, inputs, num_settings, num_seeds, *args, **kwargs):  # nothing compiles
        result = fake_grid_result(num_settings, num_seeds, runs.num_epochs, 2)
        result.diverged_at[1, 0] = 1  # setting 5, seed 0, from epoch 1 (as the guard would report it)
        result.metrics["test_return"][1, 0, 1:] = np.nan
        return result

    monkeypatch.setattr(gracias_jax.grids.chunked, "run_grid", one_run_diverges)
    out = tmp_path / "nan"
    assert sweep.main([*SMALL, "--devices", "1", "--checkpoint-every", "0", "--cache-dir", "", "--out", str(out)]) == 0
    summary = (out / "summary.md").read_text()
    assert "gracias, setting 5, seed 0: a loss, parameter or test metric became NaN/Inf in epoch 1" in summary
    table = report.read_csv(str(out / "metrics.csv"))
    bad = (table["setting"] == 5) & (table["seed"] == 0)
    assert np.all(table["diverged"][bad] == 1) and np.all(table["diverged"][~bad] == 0)


def test_an_impossible_grid_is_refused_before_allocating(chain_runs, monkeypatch):
    import jax.stages

    def compiled(*args, **kwargs):
        raise AssertionError("compiled an impossible grid")

    monkeypatch.setattr(jax.stages.Lowered, "compile", compiled)
    env, _ = chain_runs
    huge = make_runs(make_config(**{**CHAIN, "buffer_size": 2_000_000_000}), env)  # ~100 GB of replay per run
    with pytest.raises(GridMemoryError, match=r"replay buffers.*--set buffer_size"):
        run_grid(huge, flat_inputs(0, 4, stack_settings([env.default_params])), 1, 4, jax.devices()[:1])


@struct.dataclass
class _Runners:
    memory: dict


def test_memory_estimate_counts_the_replay_and_splits_over_accelerators():
    carry = dict(
        runners=_Runners({"obs": jax.ShapeDtypeStruct((8, 1000, 10), jnp.float32)}),
        diverged_at=jax.ShapeDtypeStruct((8,), jnp.int32),
    )
    metrics = {"test_return": jax.ShapeDtypeStruct((8, 5), jnp.float32)}
    with pytest.raises(GridMemoryError, match="8 runs need"):  # CPU devices share the host's RAM
        check_memory(carry, metrics, 4, temp_per_device=10**8, available=(10**8, "host RAM"))
    estimate = check_memory(carry, metrics, 4, temp_per_device=10**7, available=(10**8, "GPU 0"))  # per device
    assert estimate["replay"] == 8 * 1000 * 10 * 4 and estimate["total"] == 320_000 + 32 + 160 + 4 * 10**7


# --- sharding the run axis over devices --------------------------------------------------------------

GRID = textwrap.dedent("""
    import json, sys
    import jax, numpy as np
    from gracias_jax.grids.chunked import FAST_COMPILE, flat_inputs, make_runs, run_grid, stack_settings
    from gracias_jax.config import make_config
    from tests.chain_env import Chain

    def grid(devices):  # 2 settings x 3 seeds = 6 runs (padded to 8 on 4 devices)
        env = Chain()
        params = stack_settings([env.default_params, env.default_params.replace(finish_reward=4.0)])
        runs = make_runs(make_config(agent="gracias", num_epochs=3, train_steps_per_epoch=100, test_episodes=2,
                                     learning_starts=32, buffer_size=300), env)
        result = run_grid(runs, flat_inputs(0, 3, params), 2, 3, devices, compiler_options=FAST_COMPILE)
        return {k: v.tolist() for k, v in result.metrics.items()}
""")
ONE_HOST = GRID + textwrap.dedent("""
    json.dump({n: grid(jax.devices()[:n]) for n in (1, 2, 4)}, sys.stdout)
""")
TWO_HOSTS = (
    textwrap.dedent("""
    import sys
    import jax
    process, port = int(sys.argv[1]), sys.argv[2]
    jax.config.update("jax_cpu_collectives_implementation", "gloo")  # CPU collectives between processes
    jax.distributed.initialize(coordinator_address=f"localhost:{port}", num_processes=2, process_id=process)
""")
    + GRID
    + textwrap.dedent("""
    assert len(jax.devices()) == 4 and len(jax.local_devices()) == 2
    metrics = grid(jax.devices())
    print("RESULT" + json.dumps(metrics))
""")
)


def _python(code: str, *args: str, devices: int) -> subprocess.Popen:
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}")
    return subprocess.Popen(
        [sys.executable, "-c", code, *args],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _arrays(metrics: dict) -> dict[str, np.ndarray]:
    return {k: np.array(v, np.float64) for k, v in metrics.items()}


@pytest.fixture(scope="module")
def one_host():
    """{devices: metrics} of the same grid on 1, 2 and 4 host devices of one process."""
    out, err = _python(ONE_HOST, devices=4).communicate(timeout=900)
    assert out, err
    return {int(n): _arrays(m) for n, m in json.loads(out).items()}


@pytest.mark.slow
def test_the_run_axis_sharded_over_four_devices_gives_the_single_device_numbers(one_host):
    one, two, four = one_host[1], one_host[2], one_host[4]
    for name in one:
        # Any number of devices >= 2 gives the same numbers, whatever the runs per device (3, or 2 with padding):
        # bit-identical on the CPUs measured, but 3 and 2 runs per device are two compiled programs, so to 1e-5.
        np.testing.assert_allclose(two[name], four[name], rtol=1e-5, atol=1e-6, err_msg=name)
        # XLA compiles the single-device program differently, so its float32 rounding differs (a rounding error
        # after the first updates, growing with training; docs/reliability.md): epoch 1 agrees to 1e-4.
        np.testing.assert_allclose(one[name][:, :, 0], four[name][:, :, 0], rtol=1e-4, atol=1e-5, err_msg=name)


@pytest.mark.slow
def test_two_processes_with_two_devices_each_give_the_four_device_numbers(one_host):
    with socket.socket() as s:  # a free port for the coordinator
        s.bind(("localhost", 0))
        port = str(s.getsockname()[1])
    processes = [_python(TWO_HOSTS, str(i), port, devices=2) for i in range(2)]
    outputs = [p.communicate(timeout=900) for p in processes]
    for p, (_, err) in zip(processes, outputs):
        assert p.returncode == 0, err[-3000:]
    for out, _ in outputs:  # every process gathers every run's metrics
        metrics = _arrays(json.loads(out.split("RESULT", 1)[1]))
        for name, value in one_host[4].items():  # bit-identical on the CPUs measured; each process compiles its own
            np.testing.assert_allclose(metrics[name], value, rtol=1e-5, atol=1e-6, err_msg=name)

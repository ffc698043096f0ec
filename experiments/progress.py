"""A progress display fed by a host callback at the end of every epoch of every run.

`Progress.on_epoch(run_ids, epoch, test_returns)` is what the compiled grid
calls (through `jax.debug.callback`) at the end of every epoch, once per
device with that device's batch of runs, from the device threads (hence the
lock). It only stores a few numbers and printing is throttled, so the run is
not slowed measurably (`python -m experiments.diagnostics.overhead` measures it).
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Sequence
from typing import TextIO

import numpy as np


def _clock(seconds: float) -> str:
    seconds = int(max(seconds, 0))
    return f"{seconds // 60}:{seconds % 60:02d}" if seconds < 3600 else f"{seconds // 3600}h{seconds % 3600 // 60:02d}"


class Progress:
    """Epochs done, recent test return and env-steps/s of one agent's grid of runs."""

    def __init__(
        self,
        label: str,
        num_runs: int,
        num_epochs: int,
        steps_per_epoch: int,
        stream: TextIO | None = None,
        interval: float | None = None,
    ) -> None:
        self.label, self.num_runs, self.num_epochs, self.steps_per_epoch = label, num_runs, num_epochs, steps_per_epoch
        self.stream = stream or sys.stderr
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self.interval = interval if interval is not None else (0.5 if self.tty else 15.0)
        self.lock = threading.Lock()
        self.reset()

    def reset(self, first_epoch: int | Sequence[int] = 0) -> None:
        """Start the clock; `first_epoch` > 0 when a checkpoint resumes the runs there: one epoch for every run
        (a vmapped grid's runs resume together), or one per run (runs one after another: those before the
        resumed one finished, those after it not begun)."""
        if isinstance(first_epoch, int):
            self.done = np.full(self.num_runs, first_epoch, np.int64)  # epochs finished per run
        else:
            self.done = np.asarray(first_epoch, np.int64).copy()
            if self.done.shape != (self.num_runs,):
                raise ValueError(f"reset: {self.done.shape[0]} runs' epochs given for a grid of {self.num_runs}")
        self.first = int(self.done.sum())  # runs x epochs done before this clock started
        self.returns = np.full((self.num_runs, self.num_epochs), np.nan)
        self.start = time.perf_counter()
        self.last_print = self.start
        self.calls = 0

    def on_epoch(self, run_ids: np.ndarray, epoch: np.ndarray, test_returns: np.ndarray) -> None:
        """One epoch of a batch of runs finished (run id -1: a padding copy; ignored)."""
        run_ids, e = np.atleast_1d(np.asarray(run_ids)), int(epoch)
        test_returns = np.atleast_1d(np.asarray(test_returns, np.float64))
        keep = run_ids >= 0
        run_ids, test_returns = run_ids[keep], test_returns[keep]
        with self.lock:
            self.calls += 1
            self.done[run_ids] = np.maximum(self.done[run_ids], e + 1)
            self.returns[run_ids, e] = test_returns
            now = time.perf_counter()
            if now - self.last_print >= self.interval:
                self.last_print = now
                self._print(now, final=False)

    def line(self, now: float | None = None) -> str:
        now = time.perf_counter() if now is None else now
        elapsed = now - self.start
        epochs = int(self.done.sum())
        total = self.num_runs * self.num_epochs
        # Epochs every started run has finished: where runs go one after another (host-stepped games), the
        # run in progress, not the runs still waiting at epoch 0.
        started = self.done > 0
        complete = int(self.done[started].min()) if started.any() else 0
        recent = np.nan
        if complete:  # mean over the started runs of their last 5 complete epochs
            recent = float(np.nanmean(self.returns[started, max(0, complete - 5) : complete]))
        new = epochs - self.first
        rate = new * self.steps_per_epoch / max(elapsed, 1e-9)
        eta = elapsed / new * (total - epochs) if new else float("nan")
        parts = [
            f"[{self.label}] epoch {complete}/{self.num_epochs}",
            f"runs x epochs {epochs}/{total} ({100.0 * epochs / max(total, 1):.0f}%)",
            f"test return {recent:.1f}" if np.isfinite(recent) else "test return -",
            f"{rate:,.0f} env-steps/s",
            f"{_clock(elapsed)} elapsed" + (f", ETA {_clock(eta)}" if np.isfinite(eta) and epochs < total else ""),
        ]
        return " | ".join(parts)

    def _print(self, now: float, final: bool) -> None:
        text = self.line(now)
        if self.tty:
            self.stream.write("\r\033[K" + text + ("\n" if final else ""))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def finish(self) -> None:
        with self.lock:
            self._print(time.perf_counter(), final=True)

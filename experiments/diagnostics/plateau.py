"""Where each agent's learning curve goes flat, per sweep folder: the rule behind "until the curve is flat".

    python -m experiments.diagnostics.plateau RUN_DIR [RUN_DIR ...] [--band B]

Per agent and reward setting, on the seed-mean test-return curve (metrics.csv): the rolling mean over the
final window (15 epochs, as the final return), and

- `flat from`: the first epoch from which every later rolling mean stays within a band of the last one: 5% of
  the setting's optimum where the folder records one (Deep Sea Treasure), else `--band` (return units; "-"
  without one);
- `slope, last half`: the least-squares slope of each seed's curve over the run's second half, in return per
  100 epochs, mean ± standard error over seeds (ddof=1). A curve that still rises has a slope well above 0.
"""

from __future__ import annotations

import argparse
import json
import os
from collections.abc import Sequence

import numpy as np

from experiments import report
from gracias_jax.agents import label_of


def flat_from(curve: np.ndarray, band: float, window: int = report.FINAL_WINDOW) -> int:
    """The first epoch (1-based, the end of its window) from which the rolling mean stays within `band` of
    the final rolling mean."""
    window = min(window, len(curve))
    rolling = np.convolve(curve, np.ones(window) / window, mode="valid")  # rolling[i] ends at epoch i + window
    outside = np.nonzero(np.abs(rolling - rolling[-1]) > band)[0]
    return window + (int(outside[-1]) + 1 if len(outside) else 0)


def last_half_slope(curves: np.ndarray) -> tuple[float, float]:
    """Mean and standard error over seeds of each seed's slope over the second half, per 100 epochs."""
    half = curves[:, curves.shape[1] // 2 :]
    x = np.arange(half.shape[1])
    slopes = np.array([np.polyfit(x, y, 1)[0] * 100 for y in half])
    se = slopes.std(ddof=1) / np.sqrt(len(slopes)) if len(slopes) > 1 else float("nan")
    return float(slopes.mean()), float(se)


def bands(run_dir: str, settings: Sequence[int], band: float | None) -> dict[int, float]:
    """Per setting: 5% of the optimum config.json records (summary.optimum), else `band` (None: no band)."""
    with open(os.path.join(run_dir, "config.json")) as f:
        optimum = (json.load(f).get("summary") or {}).get("optimum") or {}
    return {k: 0.05 * abs(optimum[str(k)]) if str(k) in optimum else band for k in settings}


def markdown(run_dir: str, band: float | None) -> str:
    table = report.read_csv(os.path.join(run_dir, "metrics.csv"))
    band_of = bands(run_dir, report.settings_of(table), band)
    shown = ", ".join(f"setting {k}: {'none' if b is None else f'{b:.3g}'}" for k, b in band_of.items())
    lines = [
        f"{run_dir}: bands {shown}",
        "",
        "| agent | setting | epochs | final | flat from epoch | slope, last half (per 100 epochs) |",
        "|---|---|---|---|---|---|",
    ]
    for agent in report.agents_of(table):
        for k in report.settings_of(table):
            _, curves = report.curves(table, agent, k)  # [seeds, epochs]
            mean = np.nanmean(curves, axis=0)
            slope, se = last_half_slope(curves)
            lines.append(
                f"| {label_of(agent)} | {k} | {curves.shape[1]} | "
                f"{report.plus_minus(report.final_returns(table, agent, k))} | "
                f"{'-' if band_of[k] is None else flat_from(mean, band_of[k])} | {slope:+.2f} ± {se:.2f} |"
            )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="sweep folders (each with metrics.csv)")
    parser.add_argument("--band", type=float, help="return units, where the folder records no optimum")
    args = parser.parse_args(argv)
    print("\n\n".join(markdown(d, args.band) for d in args.runs))


if __name__ == "__main__":
    main()

"""The figure of docs/results.md's "One training for every preference": each agent's points against the true front.

    python -m experiments.diagnostics.preference_fronts pc-dst-convex-2200x3 front-dst-g099-200x3 \
        envelope-dst-convex-220k --out docs/img/pc-front-dst-convex.png

One panel at the training discount: the true front, every (preference, seed) point of the conditioned agents and
of GRACIAS-PC's modules weighed by w = omega (the conditioned folder), of the per-preference GRACIAS (the front
folder) and of MORL-Baselines' Envelope Q-learning (its folder of JSON files), all from the committed folders.
"""

from __future__ import annotations

import argparse
import os

import numpy as np


def points(per_setting: dict[str, list]) -> np.ndarray:
    return np.asarray([x for v in per_setting.values() for x in v if x is not None], np.float64).reshape(-1, 2)


def draw(conditioned: str, per_preference: str, envelope: str | None, out: str) -> str:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from experiments.published.sections.common import meta
    from experiments.published.sections.conditioned import ENVELOPE, envelope_record
    from gracias_jax.agents import label_of

    record = meta(conditioned)["front"]
    series = [(label_of(a), points(v)) for a, v in record["agents_discounted"].items()]
    series.append(
        (
            label_of("gracias") + " (per preference)",
            points(meta(per_preference)["front"]["agents_discounted"]["gracias"]),
        )
    )
    if envelope is not None:
        enveloped = envelope_record(envelope, conditioned)["agents_discounted"][ENVELOPE]
        series.append(("Envelope (MORL-Baselines)", points(enveloped)))
    true = np.asarray(sorted(record["true_front_discounted"]))
    names = record["objectives"]
    cols = 4
    rows = -(-len(series) // cols)
    fig = Figure(figsize=(3.2 * cols, 2.8 * rows), dpi=100)
    FigureCanvasAgg(fig)
    first = None
    for i, (label, xy) in enumerate(series):
        ax = fig.add_subplot(rows, cols, i + 1, sharex=first, sharey=first)  # one scale for every panel
        first = first or ax
        ax.plot(true[:, 0], true[:, 1], "k--", marker="*", markersize=8, zorder=1)
        ax.scatter(xy[:, 0], xy[:, 1], color=f"C{i}", alpha=0.5, zorder=2)
        on_front = sum(bool(np.any(np.all(np.abs(true - p) < 1e-3, axis=1))) for p in xy)
        ax.set_title(f"{label}\n{on_front} of {len(xy)} points on the true front", fontsize=8)
        ax.tick_params(labelsize=7)
        if i % cols == 0:
            ax.set_ylabel(f"{names[1]}, discounted", fontsize=7)
        if i >= len(series) - cols:
            ax.set_xlabel(f"{names[0]}, discounted (gamma {record['discount']:g})", fontsize=7)
    fig.suptitle(
        f"{conditioned}: every (preference, seed) point of the final learners; the true front dashed", fontsize=9
    )
    fig.tight_layout()
    os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
    fig.savefig(out)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("conditioned", help="a --preset conditioned folder under docs/results/")
    parser.add_argument("per_preference", help="a --preset front folder under docs/results/ (the same map)")
    parser.add_argument(
        "envelope", nargs="?", help="a folder of benchmarks/morl_envelope.py JSON files under docs/results/"
    )
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    print(draw(args.conditioned, args.per_preference, args.envelope, args.out))


if __name__ == "__main__":
    main()

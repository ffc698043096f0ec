"""The README's claims table and every published run's verdicts, recomputed from the committed metrics.

    python -m experiments.diagnostics.claims            # the README table, then each folder's claims
    python -m experiments.diagnostics.claims --readme   # the README table only (what README.md holds)
    python -m experiments.diagnostics.claims --write-summaries  # each summary.md's claims section, by the rule

Every verdict comes from `experiments.report.claims` (the rule: `report.RULE_WORDS`), the code that writes
each run's summary.md, so the README, docs/results.md and the summaries cannot disagree. tests/test_claims.py
checks that README.md holds this table.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence

from experiments import report
from experiments.presets import EPISODES_PER_EPOCH

RESULTS = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "docs", "results")
DOMAINS = ("Racetrack", "Bunny World")
# The README's rows: (the paper's claim, the claim key of `report.claims`, the folder that tests it per domain).
# The sensitivity grids test the claims across settings; DDQN against GRACIAS from scratch (GRACIAS-LFS in the
# pre-trained run, at Racetrack's full budget; the 4000-episode comparable run on Bunny World).
ROWS: tuple[tuple[str, str, tuple[str, str]], ...] = (
    ("GRACIAS is good in all five reward settings", "good", ("sensitivity-racetrack", "sensitivity-bunny_world-500x3")),
    (
        "GM-Q degrades when module rewards are incomparable",
        "gmq_degrades",
        ("sensitivity-racetrack", "sensitivity-bunny_world-500x3"),
    ),
    ("Arbi-Q is suboptimal", "arbiq_suboptimal", ("sensitivity-racetrack", "sensitivity-bunny_world-500x3")),
    ("Arbi-Q is slower", "arbiq_slower", ("sensitivity-racetrack", "sensitivity-bunny_world-500x3")),
    (
        "DDQN is slower (than GRACIAS from scratch)",
        "ddqn_slower",
        ("pretrained-one-racetrack", "comparable-bunny_world-4000x3"),
    ),
    ("DDQN is eventually comparable", "ddqn_comparable", ("pretrained-one-racetrack", "comparable-bunny_world-4000x3")),
    (
        "Pre-trained modules speed GRACIAS up",
        "pretrained_faster",
        ("pretrained-one-racetrack", "pretrained-one-bunny_world-500x3"),
    ),
)


def folder_meta(folder: str) -> dict:
    """The folder's summary meta (config.json's "summary"): env, episodes, seeds, comparable setting. Folders
    written before config.json kept it: env from summary.md's title, episodes and seeds from metrics.csv."""
    path = os.path.join(folder, "config.json")
    if os.path.isfile(path):
        with open(path) as f:
            return json.load(f)["summary"]
    with open(os.path.join(folder, "summary.md")) as f:
        title = f.readline()  # "# Sweep `sensitivity` on racetrack"
    table = report.read_csv(os.path.join(folder, "metrics.csv"))
    return dict(
        env=title.split(" on ")[-1].strip(),
        seeds=len(set(table["seed"])),
        episodes=int(table["epoch"].max()) * EPISODES_PER_EPOCH,
    )


def rewrite_claims(folder: str) -> bool:
    """Replace summary.md's claims section by the rule's (`report.claims_section`); True if it changed. A
    preference front's summary has none (the paper's claims compare agents on one reward)."""
    if folder_meta(folder).get("front"):
        return False
    path = os.path.join(folder, "summary.md")
    with open(path) as f:
        lines = f.read().split("\n")
    start = lines.index(report.CLAIMS_HEADING)
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
    table = report.read_csv(os.path.join(folder, "metrics.csv"))
    new = "\n".join(lines[:start] + report.claims_section(table, folder_meta(folder)) + lines[end:])
    if new == "\n".join(lines):
        return False
    with open(path, "w") as f:
        f.write(new)
    return True


def folder_claims(folder: str, env_steps: int | None = None) -> list[report.Claim]:
    """The claims of one run folder, as its summary.md states them (the same call); with `env_steps`, as a run of
    that budget would have stated them (each run's epochs up to there: `report.truncated`)."""
    meta = folder_meta(folder)
    table = report.read_csv(os.path.join(folder, "metrics.csv"))
    if env_steps is not None:
        table = report.truncated(table, env_steps)
    return report.claims(table, meta["env"], meta.get("comparable"))


def cell(claim: report.Claim) -> str:
    """'unclear in 2; confirmed in 3, 4, 5 (2: +1.5 SE, 3: +4.9 SE, ...)'."""
    margins = ", ".join(f"{k}: {m}" for k, m in zip(claim.settings, claim.margins))
    return f"{claim.verdict} (setting {margins})"


def readme_table(results: str = RESULTS) -> str:
    """The README's claims table: one row per claim, one column per domain, each cell the rule's verdict with
    the per-setting margins in standard errors, and the folders it was computed from."""
    cache: dict[str, list[report.Claim]] = {}
    lines = ["| the paper's claim | " + " | ".join(DOMAINS) + " |", "|---|" + "---|" * len(DOMAINS)]
    for words, key, folders in ROWS:
        cells = []
        for name in folders:
            if name not in cache:
                cache[name] = folder_claims(os.path.join(results, name))
            found = [c for c in cache[name] if c.key == key and c.agent in ("gracias", "gmq")]  # DDPG's GRACIAS
            cells.append(cell(found[0]) if found else "-")
        lines.append(f"| {words} | " + " | ".join(cells) + " |")
    used = dict.fromkeys(name for _, _, folders in ROWS for name in folders)
    sources = []
    for name in used:
        meta = folder_meta(os.path.join(results, name))
        sources.append(f"`{name}` ({meta['episodes']} episodes x {meta['seeds']} seeds)")
    lines += [
        "",
        "In brackets: per reward setting, the difference the verdict judged, in standard errors of the "
        "difference (ddof=1; positive: the claim's direction); for an 'as good as' claim also the bound it is "
        "judged by: the rival's lead plus two standard errors (the rival: the other agent of highest mean, the "
        "runner-up where GRACIAS's mean is the highest, so a lead within noise is judged as a tie), "
        "against the equivalence margin (a tenth of the setting's return range). "
        "Computed by `python -m experiments.diagnostics.claims --readme` from docs/results/: "
        + ", ".join(sources)
        + ".",
    ]
    return "\n".join(lines)


def all_folders(results: str = RESULTS) -> list[str]:
    return sorted(d for d in os.listdir(results) if os.path.isfile(os.path.join(results, d, "metrics.csv")))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.diagnostics.claims", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--readme", action="store_true", help="the README's claims table only")
    parser.add_argument("--results", default=RESULTS, help="the folder of run folders (default docs/results)")
    parser.add_argument(
        "--write-summaries",
        action="store_true",
        help="rewrite each folder's summary.md claims section by the rule (nothing else changes)",
    )
    args = parser.parse_args(argv)
    if args.write_summaries:
        for name in all_folders(args.results):
            if rewrite_claims(os.path.join(args.results, name)):
                print(f"rewrote {name}/summary.md's claims")
        return 0
    print(readme_table(args.results))
    if not args.readme:
        print("\n" + report.RULE_WORDS)
        for name in all_folders(args.results):
            folder = os.path.join(args.results, name)
            meta = folder_meta(folder)
            table = report.read_csv(os.path.join(folder, "metrics.csv"))
            print(f"\n## {name}\n\n" + report.claims_markdown(table, meta["env"], meta.get("comparable")))
    return 0


if __name__ == "__main__":
    sys.exit(main())

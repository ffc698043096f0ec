"""The claims rule: the paper's qualitative claims (its sections 5.2-5.4) that a run's agents and settings can
test, each judged per reward setting by the one rule behind every verdict, and summary.md's claims section.

The rule itself (the verdict words, `above`, `as_good_as`, the equivalence margin) is experiments/verdicts.py;
it is used for summary.md, docs/results.md and the README's claims table (via experiments/diagnostics/claims.py),
and stated in words in `RULE_WORDS` and in docs/results.md.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from experiments.report.table import Table, agents_of, curves, final_returns, mean_returns, settings_of
from experiments.verdicts import NOISE_SE, above, as_good_as, difference, equivalence_margin, same_number
from gracias_jax.agents import AGENTS, label_of

RULE_WORDS = (
    "Each claim is a comparison of per-seed numbers (final return: each run's mean test return over its last 15 "
    "epochs, or all of a shorter run's; "
    "speed: the mean test return over the whole run, the area under the learning curve per epoch) between two "
    "agents or settings, judged per reward setting. 'A above B' (A is better, B is slower or suboptimal, GM-Q "
    "degrades) is confirmed when the difference of the seed means exceeds two standard errors of the difference "
    "(sqrt(sd_a^2 / n_a + sd_b^2 / n_b), sample sd, ddof=1), not confirmed when A is below by more than two, "
    "unclear in between. 'A as good as B' (GRACIAS is good in every setting: as good as the best modular agent "
    "there, the other agent of highest mean, or the runner-up where GRACIAS's mean is the highest, so that a "
    "lead within noise is judged as a tie; DDQN eventually comparable) is a test of equivalence, not the absence "
    "of a difference: confirmed when "
    "B's lead over A plus two standard errors is below the margin, a tenth of the setting's return range (the "
    "span of every agent's seed-mean test-return curve in that setting), so the difference is shown to be small; "
    "not confirmed when A is below B by more than two standard errors; unclear otherwise (few seeds give wide "
    "errors, and then the verdict says so). A claim over several settings is confirmed when every setting "
    "confirms it; otherwise the verdict says which settings say what."
)


def in_ses(a: np.ndarray, b: np.ndarray) -> str:
    """'+1.3 SE': the difference a - b in standard errors, for the tables' text."""
    d, se = difference(a, b)
    if not np.isfinite(se):
        return "no SE"
    if se == 0:  # every seed alike on both sides: equal up to rounding, or apart by infinitely many SEs
        return "0.0 SE" if same_number(a, b) else ("+inf SE" if d > 0 else "-inf SE")
    return f"{d / se:+.1f} SE"


def equivalence_bound(a: np.ndarray, b: np.ndarray, margin: float) -> str:
    """' (bound 45.1 vs margin 30.2)': b's lead over a plus two standard errors, against the margin of
    `as_good_as` (the claim is confirmed when the bound is below the margin)."""
    d, se = difference(b, a)
    if not np.isfinite(se):
        return ""
    return f" (bound {d + NOISE_SE * se:.1f} vs margin {margin:.1f})"


def verdict(higher: np.ndarray, lower: np.ndarray) -> str:
    """Is `higher` above `lower`? The rule's verdict on that claim (`above`)."""
    if not higher.size or not lower.size:
        return "-"
    return above(higher, lower)


def _mean(values: np.ndarray) -> float:
    return float(np.mean(values)) if values.size else float("nan")


@dataclasses.dataclass(frozen=True)
class Claim:
    """One of the paper's claims as this run tests it, judged by the rule (`above` / `as_good_as`)."""

    key: str  # which claim: good, gmq_degrades, arbiq_suboptimal, arbiq_slower, ddqn_slower, ddqn_comparable, ...
    agent: str  # the GRACIAS it is about (gracias, gracias_td3, gracias_sac)
    claim: str  # the paper's words
    measured: str  # the numbers per setting, with the difference in standard errors
    verdict: str  # confirmed / not confirmed / unclear, or which settings say what
    settings: tuple[int, ...] = ()
    verdicts: tuple[str, ...] = ()  # per setting
    margins: tuple[str, ...] = ()  # per setting: the difference the verdict judged, in SE


# "good": as good as the best of the agents built from the env's modules (not GRACIAS-LFS, DDQN)
MODULAR_RIVALS = tuple(n for n, a in AGENTS.items() if a.takes_pretrained)
GRACIAS_VARIANTS = tuple(n for n in MODULAR_RIVALS if AGENTS[n].trains_as == "gracias")  # GRACIAS, each arbitrator


def _protocol(env: str) -> Any:
    from experiments.presets import protocol  # imports the domain (and JAX)

    return protocol(env)


def claims(table: Table, env: str, comparable: int | None = None) -> list[Claim]:
    """The paper's qualitative claims (its sections 5.2-5.4) that this run's agents and settings can test.

    `comparable`: the domain's setting of paper 5.3 (its PROTOCOL); None reads it from the domain (which
    imports it). GM-Q's degradation is tested on every other setting of the run."""
    agents, settings = set(agents_of(table)), settings_of(table)
    fin = lambda a, k: final_returns(table, a, k)
    auc = lambda a, k: mean_returns(table, a, k)
    margin = {
        k: equivalence_margin(
            [np.nanmean(curves(table, a, k)[1], axis=0) for a in agents if (table["agent"] == a).any()]
        )
        for k in settings
    }
    out: list[Claim] = []
    variants = [a for a in GRACIAS_VARIANTS if a in agents]  # each GRACIAS present is judged on its own
    for g in variants:  # GRACIAS is good in every setting: as good as the best modular agent there
        rivals = [a for a in MODULAR_RIVALS if a in agents and a != g]
        if not rivals:
            continue
        texts, verdicts, margins = [], [], []
        for k in settings:
            ranked = sorted([g] + rivals, key=lambda a: _mean(fin(a, k)), reverse=True)
            # Against the best of the others when GRACIAS has the highest mean: a lead within noise is a tie,
            # and a tie is judged like any other (as good as the runner-up within the margin, or unclear).
            on_top = ranked[0] == g
            ref = ranked[1] if on_top else ranked[0]
            margins.append(in_ses(fin(g, k), fin(ref, k)) + equivalence_bound(fin(g, k), fin(ref, k), margin[k]))
            top = ", the highest mean," if on_top else ""
            texts.append(
                f"{k}: {_mean(fin(g, k)):.1f}{top} vs {label_of(ref)} {_mean(fin(ref, k)):.1f} ({margins[-1]})"
            )
            verdicts.append(as_good_as(fin(g, k), fin(ref, k), margin[k]))
        out.append(
            Claim(
                "good",
                g,
                f"{label_of(g)} is good in every reward setting (final return as good as the best "
                f"of {', '.join(label_of(a) for a in [g] + rivals)} in each)",
                "setting: " + "; ".join(texts),
                tally(settings, verdicts),
                tuple(settings),
                tuple(verdicts),
                tuple(margins),
            )
        )
    comp = comparable
    if comp is None and "gmq" in agents:
        comp = _protocol(env).comparable
    others = [k for k in settings if k != comp]
    if "gmq" in agents and comp in settings and others:
        texts = [f"{comp}: {_mean(fin('gmq', comp)):.1f}"]
        texts += [f"{k}: {_mean(fin('gmq', k)):.1f} ({in_ses(fin('gmq', comp), fin('gmq', k))})" for k in others]
        verdicts = [above(fin("gmq", comp), fin("gmq", k)) for k in others]
        margins = [in_ses(fin("gmq", comp), fin("gmq", k)) for k in others]
        out.append(
            Claim(
                "gmq_degrades",
                "gmq",
                f"GM-Q degrades under incomparable scales (final return below its setting {comp}'s)",
                "final GM-Q, setting " + "; ".join(texts),
                tally(others, verdicts),
                tuple(others),
                tuple(verdicts),
                tuple(margins),
            )
        )
    # (key, rival, words, measure, kind): kind "above": GRACIAS above the rival; "as_good": the rival as good.
    pairs = [
        ("arbiq_suboptimal", "arbiq", "Arbi-Q is suboptimal (final return below {g}'s)", fin, "above"),
        ("arbiq_slower", "arbiq", "Arbi-Q is slower (mean return over the run below {g}'s)", auc, "above"),
        ("ddqn_slower", "ddqn", "DDQN is slower (mean return over the run below {g}'s)", auc, "above"),
        ("ddqn_comparable", "ddqn", "DDQN is eventually comparable (final return as good as {g}'s)", fin, "as_good"),
    ]
    if "gmq" in agents and variants and "gmq_qbert" in _protocol(env).paper_claims:  # the domain says it is Qbert
        pairs.append(
            (
                "gmq_qbert",
                "gmq",
                "GM-Q does not learn a good policy on Qbert, even with comparable rewards "
                "(final return below {g}'s; paper 5.3)",
                fin,
                "above",
            )
        )
    checks = [(key, g, other, words, measure, kind) for g in variants for key, other, words, measure, kind in pairs]
    checks.append(
        (
            "pretrained_faster",
            "gracias",
            "gracias_lfs",
            "Pre-trained modules speed GRACIAS up (mean return over the run above GRACIAS-LFS's)",
            auc,
            "above",
        )
    )
    for key, variant, other, words, measure, kind in checks:
        g = variant
        if key.startswith("ddqn") and g == "gracias" and "gracias_lfs" in agents:
            g = "gracias_lfs"  # DDQN learns from scratch: against GRACIAS from scratch, not a pre-trained one
        if not {g, other} <= agents:
            continue
        texts, verdicts, margins = [], [], []
        for k in settings:
            mine, theirs = measure(g, k), measure(other, k)
            if kind == "above":  # GRACIAS above the rival
                margins.append(in_ses(mine, theirs))
                verdicts.append(above(mine, theirs))
            else:  # the rival as good as GRACIAS
                margins.append(in_ses(theirs, mine) + equivalence_bound(theirs, mine, margin[k]))
                verdicts.append(as_good_as(theirs, mine, margin[k]))
            texts.append(f"{k}: {_mean(theirs):.1f} vs {_mean(mine):.1f} ({margins[-1]})")
        out.append(
            Claim(
                key,
                variant,
                words.format(g=label_of(g)),
                f"setting: {label_of(other)} vs {label_of(g)}: " + "; ".join(texts),
                tally(settings, verdicts),
                tuple(settings),
                tuple(verdicts),
                tuple(margins),
            )
        )
    return out


def claims_markdown(table: Table, env: str, comparable: int | None = None) -> str:
    """summary.md's table of `claims`: the paper's words, what this run measured, the rule's verdict."""
    rows = claims(table, env, comparable)
    if not rows:
        return "_No claim of the paper is testable with these agents and settings._"
    lines = ["| the paper's claim | measured here | verdict |", "|---|---|---|"]
    lines += [f"| {c.claim} | {c.measured} | {c.verdict} |" for c in rows]
    return "\n".join(lines)


def tally(settings: Sequence[int], verdicts: Sequence[str]) -> str:
    """One verdict when every setting agrees, else which settings say what ('confirmed in 2, 3; unclear in 1')."""
    if not verdicts:
        return "-"
    if len(set(verdicts)) == 1:
        return verdicts[0]
    return "; ".join(
        f"{w} in {', '.join(str(k) for k, x in zip(settings, verdicts) if x == w)}" for w in dict.fromkeys(verdicts)
    )


CLAIMS_HEADING = "## The paper's claims at this budget"


def claims_section(table: Table, meta: dict[str, Any]) -> list[str]:
    """summary.md's claims section (also rewritten into published folders by experiments.diagnostics.claims)."""
    return [
        CLAIMS_HEADING,
        "",
        RULE_WORDS + " At small budgets and few seeds these say little.",
        "",
        claims_markdown(table, meta["env"], meta.get("comparable")),
        "",
    ]

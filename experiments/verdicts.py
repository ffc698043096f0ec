"""The verdict words the docs use about runs, each one rule computed here (pure numpy, no JAX).

docs/results.md states these definitions once (generated from `WORDS`); a verdict word in the prose means
exactly what its function computes. Per-seed numbers throughout, standard errors with ddof=1.
"""

from __future__ import annotations

import numpy as np

NOISE_SE = 2.0  # a difference counts when it exceeds this many standard errors
# Two seed means closer than this, relative, are one number computed two ways in float32 (the same greedy path's
# discounted return summed by JAX and by PyTorch differs in its seventh digit): no difference, even at zero SE.
ROUNDING = 1e-5
EQUIVALENCE_SHARE = 0.1  # "as good as": shown to be smaller than a tenth of the setting's return range

CONFIRMED, NOT_CONFIRMED, UNCLEAR = "confirmed", "not confirmed", "unclear"

WORDS = {
    "above / below": "the difference of the seed means exceeds two standard errors of the difference "
    "(sqrt(sd_a^2 / n_a + sd_b^2 / n_b), sample sd); 'within noise' otherwise, and always where the means "
    "differ by less than float32 rounding (a relative 1e-5)",
    "as good as": "A is below B by less than the equivalence margin, shown: (mean B - mean A) plus two standard "
    "errors is below the margin, a tenth of the setting's return range (the span of every "
    "agent's seed-mean test-return curve in that setting); 'not as good' when A is below B by more "
    "than two standard errors; unclear otherwise (neither shown small nor shown large)",
    "the best": "the highest seed mean, above every other agent's by more than two standard errors; 'tied for "
    "the best' when within noise of another",
    "learns": "the final return is above the random policy's by more than two standard errors",
    "every seed": "tested per seed: each seed's mean over the final window is above the other number by more "
    "than two standard errors of that seed's window (its epochs' sd over sqrt of their count)",
    "still rising / flat / falling": "each seed's least-squares slope over the run's second half, mean over "
    "seeds: above 0 by more than two standard errors (rising), below (falling), "
    "within (flat)",
}


def difference(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(mean(a) - mean(b), its standard error from the seed spreads, ddof=1); SE NaN with fewer than 2 seeds."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.size < 2 or b.size < 2:
        return float(a.mean() - b.mean()) if a.size and b.size else float("nan"), float("nan")
    return float(a.mean() - b.mean()), float(np.sqrt(a.var(ddof=1) / a.size + b.var(ddof=1) / b.size))


def same_number(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the seed means of a and b differ by no more than float32 rounding (`ROUNDING`, relative)."""
    ma, mb = float(np.mean(a)), float(np.mean(b))
    return abs(ma - mb) <= ROUNDING * max(abs(ma), abs(mb))


def side(a: np.ndarray, b: np.ndarray) -> int | None:
    """+1: a above b by more than NOISE_SE standard errors; -1: below by more; 0: within (or the same number up
    to rounding); None: no SE."""
    d, se = difference(a, b)
    if not np.isfinite(se):
        return None
    if abs(d) <= NOISE_SE * se or same_number(a, b):
        return 0
    return 1 if d > 0 else -1


def above(a: np.ndarray, b: np.ndarray) -> str:
    """The verdict on 'a is above b'."""
    return {1: CONFIRMED, -1: NOT_CONFIRMED, 0: UNCLEAR, None: UNCLEAR}[side(a, b)]


def as_good_as(a: np.ndarray, b: np.ndarray, margin: float) -> str:
    """The verdict on 'a is as good as b' with an equivalence margin (non-inferiority): confirmed when b's
    lead over a, plus NOISE_SE standard errors, is below `margin`; not confirmed when a is below b by more
    than NOISE_SE standard errors; unclear otherwise. Every seed alike on both sides, at the same number up to
    rounding: confirmed, even at margin zero (every agent's curve one constant)."""
    d, se = difference(b, a)  # b's lead
    if not np.isfinite(se):
        return UNCLEAR
    if d + NOISE_SE * se < margin or (se == 0 and same_number(a, b)):  # the same number: as good at any margin
        return CONFIRMED
    return NOT_CONFIRMED if d > NOISE_SE * se else UNCLEAR


def equivalence_margin(seed_mean_curves: list[np.ndarray]) -> float:
    """A tenth of the span of the seed-mean test-return curves of every agent in one setting."""
    values = np.concatenate([np.ravel(c) for c in seed_mean_curves])
    values = values[np.isfinite(values)]
    return float(EQUIVALENCE_SHARE * (values.max() - values.min())) if values.size else 0.0


def learns(finals: np.ndarray, random: np.ndarray | float) -> bool:
    """The final return is above the random policy's by more than NOISE_SE standard errors (a scalar random
    return counts as known exactly)."""
    random = np.atleast_1d(np.asarray(random, float))
    if random.size == 1:
        finals = np.asarray(finals, float)
        se = finals.std(ddof=1) / np.sqrt(finals.size) if finals.size > 1 else float("nan")
        return bool(np.isfinite(se) and finals.mean() - random[0] > NOISE_SE * se)
    return side(finals, random) == 1


def every_seed_above(windows: np.ndarray, threshold: float) -> list[bool]:
    """Per seed (rows of [seeds, window epochs]): its window mean above `threshold` by more than NOISE_SE
    standard errors of the window's epochs."""
    out = []
    for row in np.asarray(windows, float):
        se = row.std(ddof=1) / np.sqrt(row.size) if row.size > 1 else float("nan")
        out.append(bool(np.isfinite(se) and row.mean() - threshold > NOISE_SE * se))
    return out


def last_half_slopes(curves: np.ndarray) -> np.ndarray:
    """Each seed's least-squares slope over the second half of its curve ([seeds, epochs]), per 100 epochs."""
    half = np.asarray(curves, float)[:, curves.shape[1] // 2 :]
    x = np.arange(half.shape[1])
    return np.array([np.polyfit(x, y, 1)[0] * 100 for y in half])


def trend(curves: np.ndarray) -> str:
    """'still rising', 'flat' or 'falling' by the last-half slopes (mean over seeds, NOISE_SE standard errors)."""
    slopes = last_half_slopes(curves)
    slopes = np.where(np.abs(slopes) < 1e-9, 0.0, slopes)  # a constant curve's float noise is no slope
    if slopes.size < 2:
        return UNCLEAR
    se = slopes.std(ddof=1) / np.sqrt(slopes.size)
    if slopes.mean() > NOISE_SE * se:
        return "still rising"
    if slopes.mean() < -NOISE_SE * se:
        return "falling"
    return "flat"


def best(samples: dict[str, np.ndarray]) -> tuple[str, str]:
    """(the agent with the highest mean, 'the best' or 'tied for the best')."""
    top = max(samples, key=lambda k: float(np.mean(samples[k])))
    alone = all(side(samples[top], v) == 1 for k, v in samples.items() if k != top)
    return top, "the best" if alone else "tied for the best"

"""The verdict words of experiments/verdicts.py on hand-worked numbers."""

from __future__ import annotations

import numpy as np
import pytest

from experiments import verdicts


def test_the_equivalence_margin_is_a_tenth_of_the_span_of_the_curves():
    assert verdicts.equivalence_margin([np.array([0.0, 50.0]), np.array([-50.0, np.nan])]) == pytest.approx(10.0)


def test_learns_needs_the_final_return_two_standard_errors_above_random():
    finals = np.array([10.0, 12.0, 14.0])  # mean 12, SE 2/sqrt(3) = 1.155
    assert verdicts.learns(finals, 9.0)  # 3.0 > 2.31
    assert not verdicts.learns(finals, 10.0)  # 2.0 < 2.31
    assert verdicts.learns(finals, np.array([0.0, 1.0, 2.0]))  # against a random sample: the two-sample rule


def test_every_seed_is_tested_per_seed_on_its_final_window():
    windows = np.array([[5.0, 5.0, 6.0, 6.0], [0.0, 10.0, 0.0, 10.0]])  # means 5.5 and 5; SEs 0.289 and 2.89
    assert verdicts.every_seed_above(windows, 4.0) == [True, False]


def test_the_trend_is_the_last_half_slope_against_its_standard_error():
    epochs = np.arange(20.0)
    rising = np.stack([epochs * s for s in (1.0, 1.1, 0.9)])
    assert verdicts.trend(rising) == "still rising" and verdicts.trend(-rising) == "falling"
    assert verdicts.trend(np.stack([epochs * 0.1, -epochs * 0.1, 0 * epochs])) == "flat"  # slopes +10, -10, 0
    assert verdicts.last_half_slopes(rising)[0] == pytest.approx(100.0)  # per 100 epochs


def test_the_best_must_be_above_every_other_beyond_noise():
    a, b, c = np.array([10.0, 11.0, 12.0]), np.array([9.0, 11.0, 13.0]), np.array([0.0, 1.0, 2.0])
    assert verdicts.best({"a": a, "c": c}) == ("a", "the best")
    assert verdicts.best({"a": a, "b": b, "c": c}) == ("a", "tied for the best")


def test_a_constant_curve_is_flat_not_its_float_noise():
    constant = np.full((3, 20), 5.2, dtype=np.float32).astype(float) + np.array([[0.0], [1e-12], [0.0]])
    assert verdicts.trend(constant) == "flat"


def test_means_apart_by_float32_rounding_alone_are_within_noise_even_at_zero_se():
    """The same greedy path's discounted EUM from JAX (3 seeds) and from PyTorch (2 seeds): every seed alike on
    each side, so the SE is 0, and the means differ in their seventh digit; a real gap at zero SE still counts."""
    from experiments.report.claims import in_ses

    ours, theirs = np.full(3, 44.24828105), np.full(2, 44.24827191)
    assert verdicts.side(ours, theirs) == 0 and in_ses(ours, theirs) == "0.0 SE"
    assert verdicts.side(ours, theirs - 0.01) == 1 and in_ses(ours, theirs - 0.01) == "+inf SE"

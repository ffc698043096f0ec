"""experiments.diagnostics.plateau on hand-worked curves (pure numpy, no JAX)."""

import numpy as np

from experiments.diagnostics.plateau import flat_from, last_half_slope


def test_flat_from_is_the_first_window_end_after_the_last_one_outside_the_band():
    curve = np.array([0.0] * 20 + [10.0] * 30)  # a step at epoch 21
    # windows of 15 ending at epoch 35 and later hold only 10s; the one ending at 34 still holds one 0 (mean 9.33)
    assert flat_from(curve, band=0.5) == 35
    assert flat_from(curve, band=0.7) == 34  # 10 - 9.33 = 0.67 is inside a 0.7 band
    assert flat_from(np.full(40, 3.0), band=0.1) == 15  # flat from the first full window
    assert flat_from(np.arange(5.0), band=0.1, window=15) == 5  # a run shorter than the window: its end


def test_last_half_slope_per_100_epochs_over_seeds():
    x = np.arange(40.0)
    mean, se = last_half_slope(np.stack([0.01 * x, 0.03 * x]))  # slopes 1 and 3 per 100 epochs
    assert np.isclose(mean, 2.0) and np.isclose(se, 1.0)

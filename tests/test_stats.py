"""Bootstrap intervals and the Wilcoxon signed-rank test on hand-computable cases."""
import math

import numpy as np
import pytest

from artuv_bench.publish.stats import bootstrap_ci, overlapping_neighbours, paired_test


def test_wilcoxon_ranks_effect_and_exact_p_by_hand():
    # differences 1, 2, -3, 4: ranks 1..4, W+ = 1 + 2 + 4 = 7, W- = 3, r = (7 - 3) / 10
    t = paired_test([1, 2, 0, 4], [0, 0, 3, 0])
    assert (t.n, t.w_plus, t.w_minus) == (4, 7.0, 3.0) and t.effect == pytest.approx(0.4)
    # exact null: of the 16 sign patterns, 5 have W- <= 3 ({}, {1}, {2}, {3}, {1, 2}); two-sided 10/16
    assert t.p_value == pytest.approx(10 / 16)


def test_wilcoxon_drops_zero_differences_and_handles_no_difference():
    t = paired_test([5, 6, 7], [5, 5, 5])               # differences 0, 1, 2
    assert (t.n, t.n_pairs, t.w_plus, t.w_minus, t.effect) == (2, 3, 3.0, 0.0, 1.0)
    assert t.p_value == pytest.approx(0.5)              # n = 2: P(W- <= 0) = 1/4, two-sided 1/2
    same = paired_test([1.0, 2.0], [1.0, 2.0])
    assert same.n == 0 and math.isnan(same.p_value) and same.effect == 0.0
    assert paired_test([1, np.nan, 3], [0, 1, 1]).n_pairs == 2


def test_bootstrap_interval_of_a_mean_matches_the_binomial_spread():
    v = np.r_[np.zeros(50), np.ones(50)]
    lo, hi = bootstrap_ci(v)
    # resampled means are Binomial(100, 1/2) / 100: 95% within 0.5 -+ 1.96 * 0.05
    assert lo == pytest.approx(0.402, abs=0.02) and hi == pytest.approx(0.598, abs=0.02)
    assert bootstrap_ci(v) == (lo, hi)                  # fixed seed: the same interval every time
    assert bootstrap_ci([3.0, 3.0, 3.0]) == (3.0, 3.0) and bootstrap_ci([7.0]) == (7.0, 7.0)
    assert all(math.isnan(x) for x in bootstrap_ci([np.nan]))
    lo_m, hi_m = bootstrap_ci(np.arange(101.0), statistic="median")
    assert lo_m < 50 < hi_m


def test_neighbours_overlap():
    assert overlapping_neighbours([(0, 1), (0.5, 2), (3, 4), (np.nan, np.nan)]) == [False, True, False, False]

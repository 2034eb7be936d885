"""Statistics of the leaderboards: bootstrap confidence intervals over meshes and paired tests.

* :func:`bootstrap_ci`: the 95% percentile interval of a statistic (mean or median) of one
  method's per-mesh values, from ``RESAMPLES`` resamples of the meshes with replacement
  (``scipy.stats.bootstrap``, seed ``SEED``): a fixed seed, so a table is reproducible.
* :func:`paired_test`: the Wilcoxon signed-rank test of two methods' per-mesh values over the
  meshes both completed (``scipy.stats.wilcoxon``, two-sided, zero differences dropped: the
  ``wilcox`` zero method), with its effect size, the matched-pairs rank-biserial correlation
  ``r = (W+ - W-) / (W+ + W-)`` (``+1``: every nonzero difference favours the first method).
* :func:`overlapping_neighbours`: which adjacent ranks have overlapping intervals, so a table
  can say that two methods are not separated by the data.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RESAMPLES = 2000
SEED = 0
LEVEL = 0.95


def bootstrap_ci(values, statistic: str = "mean", resamples: int = RESAMPLES, seed: int = SEED,
                 level: float = LEVEL) -> tuple[float, float]:
    """``(low, high)`` percentile interval of the ``statistic`` of ``values`` (finite values only).

    One value gives a zero-width interval at it; no value gives ``(nan, nan)``.
    """
    from scipy.stats import bootstrap

    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return float("nan"), float("nan")
    if len(v) == 1 or np.all(v == v[0]):
        return float(v[0]), float(v[0])
    fn = {"mean": np.mean, "median": np.median}[statistic]
    res = bootstrap((v,), lambda x, axis=-1: fn(x, axis=axis), n_resamples=resamples, confidence_level=level,
                    method="percentile", random_state=np.random.default_rng(seed), vectorized=True)
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


@dataclass
class PairedTest:
    n: int               # pairs with a nonzero difference (the test's sample)
    n_pairs: int         # pairs compared (zeros included)
    w_plus: float        # sum of the ranks of positive differences (a - b > 0)
    w_minus: float
    p_value: float
    effect: float        # matched-pairs rank-biserial correlation, in [-1, 1]

    def as_dict(self) -> dict:
        return vars(self).copy()


def paired_test(a, b) -> PairedTest:
    """Wilcoxon signed-rank test of ``a - b`` (equal-length per-mesh arrays; non-finite pairs dropped).

    ``effect > 0`` means ``a`` tends to be larger.  Fewer than one nonzero difference gives
    ``p = nan`` and ``effect = 0``.
    """
    from scipy.stats import rankdata, wilcoxon

    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = np.isfinite(a) & np.isfinite(b)
    d = a[ok] - b[ok]
    scale = np.maximum(np.abs(a[ok]), np.abs(b[ok])) + 1e-300
    nz = np.abs(d) > 1e-12 * scale                    # float noise is no difference
    d_nz = d[nz]
    if len(d_nz) == 0:
        return PairedTest(0, int(ok.sum()), 0.0, 0.0, float("nan"), 0.0)
    r = rankdata(np.abs(d_nz))
    w_plus, w_minus = float(r[d_nz > 0].sum()), float(r[d_nz < 0].sum())
    p = float(wilcoxon(d_nz, zero_method="wilcox", alternative="two-sided").pvalue)
    return PairedTest(int(len(d_nz)), int(ok.sum()), w_plus, w_minus, p, (w_plus - w_minus) / (w_plus + w_minus))


def overlapping_neighbours(intervals: list[tuple[float, float]]) -> list[bool]:
    """For intervals in rank order, ``out[i]``: does interval ``i`` overlap interval ``i - 1``
    (``out[0]`` is False)?  Missing intervals (NaN) overlap nothing."""
    out = [False]
    for (lo0, hi0), (lo1, hi1) in zip(intervals, intervals[1:]):
        vals = (lo0, hi0, lo1, hi1)
        out.append(all(np.isfinite(vals)) and lo1 <= hi0 and lo0 <= hi1)
    return out

"""Paired statistics (``zrob_imrl.stats``) on hand-computed examples."""

import numpy as np
import pytest

from zrob_imrl.stats import bootstrap_ci, holm, mcnemar, sign_test


def test_mcnemar_is_the_exact_binomial_test_on_the_discordant_pairs():
    # 7 pairs yes only in the first setting, 1 only in the second, 12 concordant:
    # p = 2 * P(X <= 1), X ~ Bin(8, 1/2) = 2 * 9 / 256
    x = [True] * 7 + [False] + [True] * 5 + [False] * 7
    y = [False] * 7 + [True] + [True] * 5 + [False] * 7
    r = mcnemar(x, y)
    assert (r.b, r.c) == (7, 1) and r.p == pytest.approx(0.0703125, abs=1e-12)
    assert mcnemar(y, x).p == pytest.approx(0.0703125, abs=1e-12)
    assert mcnemar([True, False], [True, False]).p == 1.0  # no discordant pair
    with pytest.raises(ValueError):
        mcnemar([True], [True, False])


def test_sign_test_drops_ties():
    # 9 positive, 1 negative, 3 ties: p = 2 * 11 / 1024
    d = [0.1] * 9 + [-0.3] + [0.0] * 3
    pos, neg, p = sign_test(d)
    assert (pos, neg) == (9, 1) and p == pytest.approx(22 / 1024, abs=1e-12)
    assert sign_test([0.0, 0.0])[2] == 1.0
    assert sign_test([1.0] * 5)[2] == pytest.approx(2 / 32)


def test_holm_adjustment():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5, 0.01]) == pytest.approx([0.5, 0.02])
    assert holm([0.9, 0.8]) == pytest.approx([1.0, 1.0])  # capped, and never below a smaller p's
    assert holm([]) == []


def test_bootstrap_ci_holds_the_mean_difference_and_repeats_for_a_seed():
    rng = np.random.default_rng(7)
    z = rng.normal(0.0, 0.2, size=50)
    d = 0.3 + z - z.mean()                         # 50 pairs whose mean difference is 0.3
    lo, hi = bootstrap_ci(d, seed=1)
    assert lo < 0.3 < hi
    assert (lo, hi) == bootstrap_ci(d, seed=1)
    assert (lo, hi) != bootstrap_ci(d, seed=2)
    # about the normal interval's width: 2 * 1.96 * SD / sqrt(n)
    assert hi - lo == pytest.approx(2 * 1.96 * d.std() / np.sqrt(len(d)), rel=0.15)
    assert bootstrap_ci([0.25] * 4) == (0.25, 0.25)
    assert all(np.isnan(bootstrap_ci([])))

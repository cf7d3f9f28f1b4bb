"""Day-block bootstrap intervals and paired tests: known answers, coverage, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from fxdelay.backtest.compare import compare_year, sweep_intervals
from fxdelay.backtest.uncertainty import (
    BootstrapConfig,
    block_sums,
    day_bootstrap,
    mean_std,
    paired_bootstrap,
)
from fxdelay.common.errors import ConfigError


def test_block_sums_cut_consecutive_days():
    d = np.arange(12, dtype=float)
    assert block_sums(d, 5).tolist() == [10.0, 35.0, 21.0]  # last block shorter
    assert block_sums(d, 1).tolist() == d.tolist()
    assert block_sums(d, 5).sum() == d.sum()


def test_interval_is_seeded_and_brackets_the_total():
    rng = np.random.default_rng(1)
    daily = rng.normal(0.02, 0.1, 250)
    cfg = BootstrapConfig(n_resamples=999)
    a, b = day_bootstrap(daily, cfg), day_bootstrap(daily, cfg)
    assert a.as_dict() == pytest.approx(b.as_dict(), nan_ok=True)  # reproducible
    assert a.estimate == pytest.approx(daily.sum())
    assert a.low < a.estimate < a.high
    other = day_bootstrap(daily, BootstrapConfig(n_resamples=999, seed=7))
    assert other.low != a.low
    # the width is about 2 * 1.96 * sd(total), sd(total) = sd(block sums) * sqrt(blocks)
    blocks = block_sums(daily, 5)
    sd_total = blocks.std(ddof=1) * np.sqrt(len(blocks))
    assert a.high - a.low == pytest.approx(2 * 1.96 * sd_total, rel=0.15)


def test_percentile_interval_covers_the_true_total_about_95_percent():
    rng = np.random.default_rng(0)
    cfg = BootstrapConfig(n_resamples=999, block_days=5)
    hits = 0
    reps = 150
    for r in range(reps):
        daily = rng.normal(0.01, 0.1, 240)
        iv = day_bootstrap(daily, BootstrapConfig(n_resamples=999, block_days=5, seed=r))
        hits += iv.low <= 0.01 * 240 <= iv.high
    assert 0.87 <= hits / reps <= 0.995, hits / reps
    assert cfg.block_days == 5


def test_paired_bootstrap_p_values():
    rng = np.random.default_rng(2)
    market = rng.normal(0, 0.5, 250)  # a big common noise
    a = market + rng.normal(0.03, 0.05, 250)  # a small but steady edge
    b = market
    iv = paired_bootstrap(a, b, BootstrapConfig(n_resamples=1999))
    assert iv.p_value < 0.01 and iv.excludes_zero
    # unpaired, the common noise would swamp the edge
    assert day_bootstrap(a).low < 0 < day_bootstrap(a).high
    same = paired_bootstrap(a, a)
    assert same.estimate == 0 and same.p_value == 1.0
    noise = paired_bootstrap(market + rng.normal(0, 0.05, 250), market)
    assert noise.p_value > 0.01


def test_bad_input_is_one_sentence():
    with pytest.raises(ConfigError, match="at least 20 trading days, got 19"):
        day_bootstrap(np.zeros(19))
    with pytest.raises(ConfigError, match="same days"):
        paired_bootstrap(np.zeros(30), np.zeros(31))
    with pytest.raises(ConfigError, match="NaN"):
        day_bootstrap(np.r_[np.zeros(30), np.nan])
    with pytest.raises(ConfigError):
        BootstrapConfig(block_days=0)


def test_decomposition_adds_up_and_seeds_are_summarised():
    rng = np.random.default_rng(3)
    days = 120
    daily = {}
    for s in (0, 1, 2):
        base = rng.normal(0, 0.2, days)
        daily[f"expert_seed{s}"] = base + 0.02
        daily[f"naive_seed{s}"] = base
        daily[f"imitator0_seed{s}"] = base + rng.normal(0.01, 0.05, days)
        daily[f"dida_seed{s}"] = daily[f"imitator0_seed{s}"] + rng.normal(0.0, 0.05, days)
    daily["flat"] = np.zeros(days)
    comp = compare_year(daily, (0, 1, 2), BootstrapConfig(n_resamples=499))
    for tag in ("seed0", "seed1", "seed2", "mean"):
        t = comp.terms
        assert t["imitation_effect"][tag].estimate + t["adaptation_effect"][tag].estimate == (
            pytest.approx(t["dida_minus_naive"][tag].estimate)
        )
        assert t["delay_cost"][tag].estimate == pytest.approx(0.02 * days)
    m, s = comp.seed_spread["dida"]
    est = [comp.returns[f"dida_seed{k}"].estimate for k in (0, 1, 2)]
    assert (m, s) == pytest.approx(mean_std(est)) and s == pytest.approx(np.std(est, ddof=1))
    assert comp.returns["flat"].low == comp.returns["flat"].high == 0.0
    assert comp.significant("delay_cost")  # a steady 0.02 a day is no noise
    table = comp.per_seed_table()
    assert list(table["seed"]) == ["0", "1", "2", "mean", "mean ± std"]
    words = " ".join(comp.sentences())
    assert "blocks of 5 trading days" in words and "(a) delay cost" in words
    d = comp.to_dict()
    assert d["bootstrap"]["block_days"] == 5 and "adaptation_effect" in d["terms"]


def test_sweep_rows_get_intervals_per_delay():
    rng = np.random.default_rng(4)
    rows = [
        {
            "delay_s": dl,
            "seed": s,
            "naive_daily": rng.normal(0, 0.1, 40),
            "dida_daily": rng.normal(0, 0.1, 40),
            "dida_iterations": 3,
            "dida_selected": 2,
        }
        for dl in (0.0, 10.0)
        for s in (0, 1)
    ]
    t = sweep_intervals(rows, BootstrapConfig(n_resamples=199))
    assert len(t) == 6 and set(t["seed"]) == {"0", "1", "mean"}
    assert (t["naive_ci_low"] <= t["naive_return_pct"]).all()
    assert (t["dida_minus_naive_p"].between(0, 1)).all()


def test_term_sentences_say_no_detectable_difference_and_set_recovery_beside_the_cost():
    from fxdelay.backtest.compare import term_sentence
    from fxdelay.backtest.uncertainty import Interval

    cost = Interval(0.84, 0.30, 1.43, 0.002)

    def one(name, est, lo, hi, p):
        return term_sentence(
            name, {"seed0": Interval(est, lo, hi, p), "mean": Interval(est, lo, hi, p)}, (0,), cost
        )

    wide = one("adaptation_effect", -0.89, -3.15, 1.48, 0.45)
    assert "no detectable difference (interval [-3.15, +1.48]" in wide
    assert "still includes the full delay cost (+0.84)" in wide and "does not" not in wide
    below = one("dida_minus_naive", -1.9, -3.5, 0.2, 0.08)
    assert "no detectable difference" in below
    assert "does not win back the full delay cost (+0.84): the interval lies below it" in below
    above = one("dfqi_minus_naive", 1.6, 1.0, 2.2, 0.001)
    assert "more than noise (p = 0.001)" in above and "lies above the full delay cost" in above
    # a term that does not measure recovery is not set beside the cost
    assert "delay cost (+0.84)" not in one("imitation_effect", 0.1, -1.0, 1.2, 0.8)

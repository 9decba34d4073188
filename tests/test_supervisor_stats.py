"""Percentile summaries are exact, and bad samples are counted rather than hidden."""
from __future__ import annotations

import math

import numpy as np

from common.stats import Recorder


def test_percentiles_are_exact_observed_values():
    rng = np.random.default_rng(7)
    values = rng.lognormal(mean=11.0, sigma=1.0, size=20_000).astype(np.int64)  # ~60 us median, long tail
    r = Recorder(capacity=16)  # forces several buffer growths
    for v in values:
        r.record_ns(int(v))
    s = r.summary()
    assert s.count == len(values)
    assert s.max_us == values.max() / 1000.0
    srt = np.sort(values)
    for q, got in ((50, s.p50_us), (90, s.p90_us), (99, s.p99_us), (99.9, s.p999_us)):
        assert got * 1000.0 in set(srt.tolist())
        rank = np.searchsorted(srt, got * 1000.0, side="right")
        assert rank / len(srt) >= q / 100.0 - 1e-9


def test_negative_values_are_counted_not_recorded():
    r = Recorder()
    r.record_ns(-5)
    r.record_ns(1000)
    assert r.negative == 1
    assert r.summary().count == 1
    assert r.summary().max_us == 1.0


def test_empty_summary_is_nan_with_zero_count():
    s = Recorder().summary()
    assert s.count == 0 and math.isnan(s.p50_us)

"""Burst detection: runs of spikes separated by gaps >= gap_s; incomplete and start-up bursts dropped."""
from __future__ import annotations

import numpy as np
import pytest

from controller.spiking.bursts import detect_bursts


def train(onsets, n=10, isi=0.01):
    return np.sort(np.concatenate([o + isi * np.arange(n) for o in onsets]))


def test_bursts_are_found_with_onset_end_and_count():
    b = detect_bursts(train([0.0, 1.0, 2.0]), gap_s=0.25, t_end_s=3.0)
    np.testing.assert_allclose(b.onset_s, [0.0, 1.0, 2.0])
    np.testing.assert_allclose(b.end_s, [0.09, 1.09, 2.09])
    assert b.n_spikes.tolist() == [10, 10, 10]
    np.testing.assert_allclose(b.width_s, 0.09)


def test_isi_just_below_the_gap_stays_in_one_burst():
    t = np.array([0.0, 0.1, 0.349, 0.6, 0.7])
    b = detect_bursts(t, gap_s=0.25, t_end_s=2.0, min_spikes=1)
    assert b.onset_s.tolist() == [0.0, 0.6]
    assert b.n_spikes.tolist() == [3, 2]


def test_last_burst_is_dropped_when_the_recording_ends_inside_its_gap():
    t = train([0.0, 1.0])
    assert len(detect_bursts(t, 0.25, t_end_s=1.2)) == 1   # 1.09 + 0.25 > 1.2: may still be running
    assert len(detect_bursts(t, 0.25, t_end_s=1.5)) == 2


def test_bursts_before_t_from_and_single_spikes_are_dropped():
    t = np.concatenate([train([0.0, 1.0]), [2.0]])
    b = detect_bursts(t, 0.25, t_from_s=0.5, t_end_s=3.0)
    assert b.onset_s.tolist() == [1.0]


def test_tonic_and_silent_trains_have_no_complete_bursts():
    tonic = np.arange(0, 5, 0.008)
    assert len(detect_bursts(tonic, 0.25, t_from_s=1.0, t_end_s=5.0)) == 0
    assert len(detect_bursts(np.array([]), 0.25)) == 0


def test_nan_padding_is_ignored_and_bad_gap_rejected():
    t = np.concatenate([train([0.0]), [np.nan, np.nan]])
    assert len(detect_bursts(t, 0.25, t_end_s=1.0)) == 1
    with pytest.raises(ValueError, match="gap_s"):
        detect_bursts(t, 0.0)

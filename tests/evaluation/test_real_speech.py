"""Real-speech scores: the shifted-onset baseline, per-clip summaries, the voice's distance to human speech, and
the shipped human clips."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from pipeline.evaluation import metrics as M
from pipeline.errors import UserError
from pipeline.evaluation import real_speech as RS

LJSPEECH = Path(__file__).resolve().parents[2] / "pipeline" / "assets" / "ljspeech"


def test_shifted_baseline_is_the_mean_over_every_circular_shift() -> None:
    rng = np.random.default_rng(0)
    n, fps = 300, 60.0
    onsets = np.sort(rng.uniform(0, n, 25))
    beats = np.sort(rng.uniform(0, n, 18))
    got = RS.shifted_beat_align(beats, onsets, n, fps, 3.0, 0.5)
    ref = np.mean([M.beat_align_score(beats, np.mod(onsets + s, n), 3.0) for s in range(30, n - 30 + 1)])
    assert got == pytest.approx(ref, rel=1e-12)
    assert RS.shift_frames(n, fps, 0.5)[[0, -1]].tolist() == [30, 270]


def test_shifted_baseline_in_blocks_is_the_same_number() -> None:
    """Blocks of shifts (what keeps a 144-s take in memory) give the one-array result to the bit."""
    rng = np.random.default_rng(2)
    n = 400
    onsets, beats = np.sort(rng.uniform(0, n, 31)), np.sort(rng.uniform(0, n, 17))
    whole = RS.shifted_beat_align(beats, onsets, n, 60.0, 3.0, 0.5, block_elems=10**9)
    assert RS.shifted_beat_align(beats, onsets, n, 60.0, 3.0, 0.5, block_elems=17 * 31 * 7) == whole
    assert RS.shifted_beat_align(beats, onsets, n, 60.0, 3.0, 0.5, block_elems=1) == whole


@pytest.mark.parametrize("seed", range(6))
def test_nearest_onset_by_sorting_is_the_brute_force_minimum_to_the_bit(seed: int) -> None:
    """Ties, repeated onsets, beats beyond the last onset, one onset: the minimum over every onset, exactly."""
    rng = np.random.default_rng(seed)
    n_on, n_beats = int(rng.integers(1, 40)), int(rng.integers(1, 30))
    if seed % 2:  # whole frames: beats that coincide with onsets, repeated onsets
        onsets = rng.integers(0, 200, size=(9, n_on)).astype(float)
        beats = rng.integers(-5, 210, size=n_beats).astype(float)
    else:
        onsets = rng.uniform(0, 200, size=(9, n_on)) * 0.6
        beats = rng.uniform(-5, 210, size=n_beats)
    brute = np.min((beats[None, :, None] - onsets[:, None, :]) ** 2, axis=2)
    assert np.array_equal(RS.nearest_d2(beats, onsets), brute)


def test_shift_breaks_timing_only() -> None:
    # Beats on irregular onsets: perfect when matched, far lower shifted; same number and spacing of onsets.
    rng = np.random.default_rng(1)
    onsets = np.cumsum(rng.uniform(8, 40, 20))
    n = int(onsets[-1]) + 20
    assert M.beat_align_score(onsets, onsets, 3.0) == 1.0
    assert RS.shifted_beat_align(onsets, onsets, n, 60.0, 3.0, 0.5) < 0.6
    # Too short for any admissible shift, no beat or no onset: undefined, not zero.
    assert np.isnan(RS.shifted_beat_align(onsets, onsets, 50, 60.0, 3.0, 0.5))
    assert np.isnan(RS.shifted_beat_align(np.array([]), onsets, n, 60.0, 3.0, 0.5))


def test_clip_pair_scores_motion_whose_pauses_sit_on_the_onsets() -> None:
    from pipeline.data.zeggs_skeleton import zeggs_skeleton

    skel = zeggs_skeleton()
    fps, n = 60.0, 480
    onsets = np.array([20, 47, 90, 118, 170, 200, 251, 300, 333, 390, 430], dtype=float)
    # Upper-body speed with minima on the onsets: positions integrate a speed that dips to 0 at each onset.
    t = np.arange(n)
    speed = 1.0 - np.exp(-np.min((t[:, None] - onsets[None]) ** 2, axis=1) / (2 * 6.0**2))
    x = np.cumsum(speed) * 0.5
    pos = np.broadcast_to(np.asarray(skel.offsets), (n, len(skel.names), 3)).copy()
    pos[..., 0] += x[:, None]
    matched, shifted = RS.clip_pair(pos, list(skel.names), np.asarray(skel.parents), 1 / fps, onsets,
                                    {"sigma": 3.0, "smooth": 2.0}, 0.5)
    assert matched > 0.9 and shifted < matched - 0.3


def test_summary_averages_per_clip_first() -> None:
    rows = [{"clip": "a", "matched": 0.8, "shifted": 0.5}, {"clip": "a", "matched": 0.6, "shifted": 0.5},
            {"clip": "b", "matched": 0.4, "shifted": 0.5}, {"clip": "c", "matched": float("nan"), "shifted": 0.1}]
    s, per = RS.summary(rows)
    assert s["n_clips"] == 2 and s["wins"] == 0.5
    assert s["beat_align"] == pytest.approx(0.55) and s["margin"] == pytest.approx(0.05)
    assert [r["clip"] for r in per] == ["a", "b"]


def test_fd_to_human_zero_for_the_same_distribution_and_grows_with_a_shift() -> None:
    rng = np.random.default_rng(2)
    a = rng.normal(size=(4000, 5))
    one, zero = np.ones(5), np.zeros(5)
    assert RS.fd_to_human(a, [a[:2000], a[2000:]], zero, one) == pytest.approx(0.0, abs=1e-9)
    assert RS.fd_to_human(a, [a + 1.0], zero, one) == pytest.approx(5.0, rel=1e-6)
    # In the model's input units: a shift of 0.1 in a bin whose std is 0.1 counts 1.
    assert RS.fd_to_human(a * 0.1, [a * 0.1 + 0.1], zero, np.full(5, 0.1)) == pytest.approx(5.0, rel=1e-6)


def test_missing_or_empty_clip_folder_is_refused(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="not found"):
        RS.list_clips(tmp_path / "none")
    with pytest.raises(UserError, match="no audio files"):
        RS.list_clips(tmp_path)


def test_shipped_clips_are_small_mono_16k_with_their_licence() -> None:
    clips = RS.list_clips(LJSPEECH)
    assert 10 <= len(clips) <= 12
    for c in clips:
        info = sf.info(c)
        assert info.samplerate == 16000 and info.channels == 1 and 4.0 < info.duration < 8.0, c.name
    readme = (LJSPEECH / "README.md").read_text()
    assert "public domain" in readme and "coqui-ai/TTS" in readme and "Keith Ito" in readme

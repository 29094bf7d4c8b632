"""Audio layer: loading every format variant, loudness normalisation, feature layout and frame alignment."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pyloudnorm
import pytest
import soundfile as sf
from omegaconf import OmegaConf

from pipeline import audio
from pipeline.errors import UserError

ROOT = Path(__file__).resolve().parents[2]
CFG = OmegaConf.load(ROOT / "conf" / "audio" / "zeggs.yaml")
SR = int(CFG.sample_rate)
NEPER = np.log(10.0) / 20.0  # the mel feature is the [0, 1] normalised dB value times ln(10)/20
N_MELS = int(CFG.n_mels)
REFERENCE_VARIANT = "sr_audio-mono-16-bit-44100Hz.flac"


def _variants(realdata_dir: Path) -> dict[str, Path]:
    folder = realdata_dir / "speech" / "format_variants"
    return {p.name: p for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def variant_features(realdata_dir: Path) -> dict[str, np.ndarray]:
    return {name: audio.file_features(p, CFG, fps=60) for name, p in _variants(realdata_dir).items()}


def test_every_format_variant_loads_as_the_same_mono_signal(realdata_dir: Path) -> None:
    variants = _variants(realdata_dir)
    assert {p.suffix for p in variants.values()} >= {".wav", ".flac", ".aiff"}
    ref = audio.load_audio(variants[REFERENCE_VARIANT], SR)
    assert ref.dtype == np.float32 and ref.ndim == 1
    assert abs(ref.size - round(sf.info(str(variants[REFERENCE_VARIANT])).duration * SR)) <= 1
    for name, path in variants.items():
        x = audio.load_audio(path, SR)
        assert x.shape == ref.shape, name
        # 8-bit audio carries quantisation noise near -48 dBFS; every other variant is (near) exact.
        tol = 1e-2 if "8-bit" in name else 2e-4
        assert np.sqrt(np.mean((x - ref) ** 2)) < tol, name


def test_format_variants_give_the_same_features(variant_features: dict[str, np.ndarray]) -> None:
    ref = variant_features[REFERENCE_VARIANT]
    s_ref = ref[:, :N_MELS] / NEPER
    loud = s_ref > np.quantile(s_ref, 0.75)
    for name, feats in variant_features.items():
        assert feats.shape == ref.shape, name
        s = feats[:, :N_MELS] / NEPER
        if "8-bit" in name:
            # 8-bit quantisation noise fills the digital silence, so only the loud bins must agree:
            # measured 0.004 mean (0.6 dB on the 158 dB scale).
            assert np.mean(np.abs(s - s_ref)[loud]) < 0.01, name
        else:
            assert np.max(np.abs(s - s_ref)) < 0.05, name  # measured <= 0.021 (quiet bins, dither)
            assert np.mean(np.abs(s - s_ref)) < 1e-3, name
            assert np.max(np.abs(feats[:, N_MELS] - ref[:, N_MELS])) < 5e-3, name


def test_feature_shape_dtype_and_range(realdata_dir: Path) -> None:
    path = realdata_dir / "speech" / "ljspeech" / "LJ001-0002.wav"
    seconds = sf.info(str(path)).duration
    feats = audio.file_features(path, CFG, fps=60)
    assert feats.dtype == np.float32
    assert feats.shape == (int(np.floor(seconds * 60)) + 1, N_MELS + 1)
    assert np.all(np.isfinite(feats))
    assert feats[:, :N_MELS].min() >= 0.0 and feats[:, :N_MELS].max() <= NEPER + 1e-6
    # energy = L2 norm over the mel bands of 10**(s/20), s in [0, 1]
    assert np.all(feats[:, N_MELS] >= np.sqrt(N_MELS) - 1e-4)
    assert np.all(feats[:, N_MELS] <= np.sqrt(N_MELS) * 10 ** (1 / 20) + 1e-4)
    # speech is well above the clipping floor in most bins
    assert np.median(feats[:, :N_MELS] / NEPER) > 0.3
    # an explicit frame count (the motion's) is honoured, padding by holding the last frame
    longer = audio.file_features(path, CFG, fps=60, n_frames=feats.shape[0] + 30)
    np.testing.assert_allclose(longer[: feats.shape[0]], feats, atol=1e-6)
    np.testing.assert_allclose(longer[-25:], np.repeat(longer[-1:], 25, axis=0), atol=1e-6)


@pytest.mark.parametrize("rel", ["ljspeech/LJ001-0001.wav", "format_variants/sr_audio-stereo-24-bit-44100Hz.flac",
                                 "espeak_ng/espeak_en_us_monologue_22k.wav"])
def test_loudness_after_normalisation_is_on_target(realdata_dir: Path, rel: str) -> None:
    x = audio.load_audio(realdata_dir / "speech" / rel, SR)
    for target in (float(CFG.loudness_lufs), -30.0):
        y = audio.loudness_normalize(x, SR, target)
        measured = pyloudnorm.Meter(SR).integrated_loudness(y.astype(np.float64))
        assert abs(measured - target) < 0.5


def test_loudness_of_a_clip_shorter_than_one_block() -> None:
    t = np.arange(int(0.2 * SR)) / SR
    tone = (0.05 * np.sin(2 * np.pi * 440 * t)).astype(np.float32)  # 200 ms, under the 400 ms block
    y = audio.loudness_normalize(tone, SR, -20.0)
    # a steady tone has the same loudness at any length: measure the tiled clip with the standard meter
    measured = pyloudnorm.Meter(SR).integrated_loudness(np.tile(y, 10).astype(np.float64))
    assert abs(measured + 20.0) < 0.5


def test_silence_is_left_alone_and_gives_floor_features() -> None:
    silence = np.zeros(SR, dtype=np.float32)
    np.testing.assert_array_equal(audio.loudness_normalize(silence, SR, -20.0), silence)
    feats = audio.speech_features(silence, SR, CFG, n_frames=60, fps=60)
    assert feats.shape == (60, N_MELS + 1)
    np.testing.assert_allclose(feats[:, :N_MELS], 0.0, atol=1e-7)
    np.testing.assert_allclose(feats[:, N_MELS], np.sqrt(N_MELS), rtol=1e-6)


@pytest.mark.parametrize("sr", [16000, 44100])
def test_click_train_energy_peaks_at_the_click_frames(sr: int) -> None:
    fps = 60
    click_frames = np.array([20, 47, 93, 121, 170])
    x = np.zeros(int(3.2 * sr), dtype=np.float32)
    x[np.round(click_frames / fps * sr).astype(int)] = 0.5  # a click exactly at frame i's time i/fps
    feats = audio.speech_features(x, sr, CFG, n_frames=int(3.2 * fps), fps=fps)
    energy = feats[:, N_MELS]
    peaks = np.flatnonzero((energy[1:-1] > energy[:-2]) & (energy[1:-1] > energy[2:])) + 1
    np.testing.assert_array_equal(peaks, click_frames)


def test_resample_frames_is_linear_in_time() -> None:
    src = np.stack([np.arange(100, dtype=np.float64), np.arange(100) ** 2.0], axis=1)
    out = audio.resample_frames(src, 80.0, 70, 60.0)
    pos = np.arange(70) * 80 / 60
    np.testing.assert_allclose(out[:, 0], pos)
    np.testing.assert_allclose(out[:, 1], np.interp(pos, np.arange(100), src[:, 1]))


def test_input_rate_does_not_change_the_features(realdata_dir: Path) -> None:
    import librosa

    path = realdata_dir / "speech" / "ljspeech" / "LJ001-0008.wav"
    native, native_sr = sf.read(str(path), dtype="float32")
    at_48k = librosa.resample(native, orig_sr=native_sr, target_sr=48000, res_type="soxr_hq")
    a = audio.speech_features(native, native_sr, CFG, n_frames=100, fps=60)
    b = audio.speech_features(at_48k, 48000, CFG, n_frames=100, fps=60)
    assert np.mean(np.abs(a - b)[:, :N_MELS] / NEPER) < 2e-3


def test_real_speech_resembles_the_authors_statistics(realdata_dir: Path, official_dir: Path) -> None:
    """Sanity check against the authors' audio_input_mean (ZEGGS speech, non-speaker parts silenced).

    LJSpeech is a different voice and microphone with no silenced regions, so only the scale can agree:
    per-bin means within a factor 2 (measured 0.77-1.6x), energy mean within 5 % (measured 1.6 %).
    A feature on another scale (the plain [0, 1] dB value: ~12x) or another energy fails this.
    """
    ref_mean = np.load(official_dir / "processed_v1__stats.npz")["audio_input_mean"]
    assert ref_mean.shape == (N_MELS + 1,)
    paths = sorted((realdata_dir / "speech" / "ljspeech").glob("LJ001-00*.wav"))[:12]
    feats = np.concatenate([audio.file_features(p, CFG, fps=60) for p in paths])
    ratio = feats[:, :N_MELS].mean(axis=0) / ref_mean[:N_MELS]
    assert np.all((ratio > 0.5) & (ratio < 2.0)), ratio
    assert abs(feats[:, N_MELS].mean() / ref_mean[N_MELS] - 1.0) < 0.05


def test_unreadable_audio_raises_a_user_error_naming_the_file(tmp_path: Path) -> None:
    missing = tmp_path / "missing.wav"
    not_audio = tmp_path / "text.wav"
    not_audio.write_text("this is not a RIFF file\n")
    empty = tmp_path / "empty.wav"
    sf.write(str(empty), np.zeros(0, dtype=np.float32), SR)
    nan = tmp_path / "nan.wav"
    sf.write(str(nan), np.array([0.0, np.nan, 0.1] * 1000, dtype=np.float32), SR, subtype="FLOAT")
    for path, words in [(missing, "not found"), (not_audio, "cannot read"), (empty, "no samples"),
                        (nan, "NaN")]:
        with pytest.raises(UserError, match=words) as info:
            audio.file_features(path, CFG)
        assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_features_match_a_plain_numpy_reference(realdata_dir: Path) -> None:
    """Independent reference: explicit framing + rfft, pyloudnorm's own normaliser, np.interp per band."""
    import librosa
    from scipy.signal import windows

    x = audio.load_audio(realdata_dir / "speech" / "ljspeech" / "LJ001-0013.wav", SR)
    y = pyloudnorm.normalize.loudness(x.astype(np.float64), pyloudnorm.Meter(SR).integrated_loudness(
        x.astype(np.float64)), float(CFG.loudness_lufs))
    n_fft, hop = int(CFG.n_fft), int(CFG.hop_length)
    padded = np.pad(y, n_fft // 2, mode="reflect")
    n_stft = 1 + (padded.size - n_fft) // hop
    frames = np.lib.stride_tricks.sliding_window_view(padded, n_fft)[::hop][:n_stft]
    mag = np.abs(np.fft.rfft(frames * windows.hann(n_fft, sym=True), axis=1)) / n_fft
    basis = librosa.filters.mel(sr=SR, n_fft=n_fft, n_mels=N_MELS, fmin=float(CFG.fmin), fmax=float(CFG.fmax),
                                htk=False, norm="slaney", dtype=np.float64)
    db = 20 * np.log10(np.maximum(mag @ basis.T, float(CFG.min_amplitude)))
    s = (db + float(CFG.db_range)) / float(CFG.db_range)
    ref80 = np.concatenate([s * NEPER, np.linalg.norm(10 ** (s / 20), axis=1, keepdims=True)], axis=1)
    n = int((n_stft - 1) * 60 / 80)  # motion frames inside the STFT frames' span
    pos = np.arange(n) * 80 / 60
    ref = np.stack([np.interp(pos, np.arange(n_stft), ref80[:, k]) for k in range(N_MELS + 1)], axis=1)
    ours = audio.speech_features(x, SR, CFG, n_frames=n, fps=60)
    np.testing.assert_allclose(ours, ref, atol=2e-5)

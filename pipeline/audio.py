"""Speech audio: loading any common file, loudness normalisation, and the 81 per-frame speech features.

The features follow the authors' released pipeline (docs/features.md), so that their trained speech
encoder and normalisation statistics apply to ours:

1. mono at ``cfg.sample_rate`` (soxr resampling), loudness normalised to ``cfg.loudness_lufs`` (BS.1770);
2. centred STFT (``n_fft``, symmetric Hann window, ``hop_length``, reflect padding), magnitude / n_fft;
3. Slaney mel filterbank (``n_mels`` bands, ``fmin``..``fmax``), clipped at ``min_amplitude``, to dB,
   range-normalised to [0, 1] over ``db_range`` dB: ``s = (dB + db_range) / db_range``;
4. the authors then feed ``ln(10 ** (s / 20)) = s * ln(10) / 20`` (the [0, 1] value in nepers) as the
   mel feature, and as energy the L2 norm over the mel bands of ``10 ** (s / 20)``. Both are read off
   their data pipeline and confirmed by their released statistics (mel means near 0.03, energy near 9.2);
   an energy over the raw STFT bins would not match their speech encoder's input;
5. linearly resampled from the STFT frame rate to the motion frame rate: motion frame ``i`` (time
   ``i / fps``) reads the STFT frames centred around that time; beyond the last STFT frame the value is held.
"""
from __future__ import annotations

import functools
import logging
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from pipeline.errors import UserError, reason
from pipeline.limits import check_audio_length, check_file

log = logging.getLogger(__name__)

# BS.1770 gating block: pyloudnorm refuses shorter input.
_BS1770_BLOCK_S = 0.4
# BS.1770 absolute gate: anything quieter is treated as silence and left as it is.
_ABSOLUTE_GATE_LUFS = -70.0
# Plausible file sample rates: a header outside them is corrupt (0 Hz once ended `generate` in a
# ZeroDivisionError inside librosa.resample), and resampling from it would invent or drop everything.
_MIN_RATE_HZ, _MAX_RATE_HZ = 1000, 768_000
# Float files may exceed full scale a little; beyond this the samples are garbage whose squares and STFT
# overflow float32 (a corrupt float header reads 1e38 "samples"), so the features would be inf or NaN.
_MAX_ABS_SAMPLE = 1000.0


def warm_librosa() -> None:
    """Import librosa's numba-compiled modules in this process, before any worker process starts."""
    # librosa compiles its guvectorize'd kernels at import and caches them on disk (numba cache=True).
    # Processes that compile on a cold cache at the same time can leave a cache that later segfaults when
    # loaded (seen in librosa.util.peak_pick after the features stage's two workers started together).
    import librosa.core  # noqa: F401
    import librosa.feature  # noqa: F401
    import librosa.onset  # noqa: F401
    import librosa.util  # noqa: F401


def _cfg(cfg: Mapping[str, Any] | Any, key: str) -> Any:
    """Read one audio config key (DictConfig or dict), naming the key when it is missing."""
    try:
        return cfg[key]
    except (KeyError, TypeError, AttributeError):
        raise UserError(f"audio config lacks the key {key!r}") from None


def _read(path: Path) -> tuple[np.ndarray, int]:
    """Read a file as (samples, channels) float32 with soundfile, falling back to librosa/audioread."""
    import soundfile as sf

    try:
        info = sf.info(str(path))
        check_audio_length(info.frames, info.samplerate, path)  # before decoding what the header claims
        data, sr = sf.read(str(path), dtype="float32", always_2d=True)
        return data, int(sr)
    except UserError:
        raise
    except Exception as sf_err:  # libsndfile knows WAV/FLAC/AIFF/OGG/MP3; others go through audioread
        try:
            import warnings

            import librosa

            with warnings.catch_warnings():  # librosa warns that it is falling back: that is the point
                warnings.simplefilter("ignore")
                data, sr = librosa.load(str(path), sr=None, mono=False)
        except Exception:
            raise UserError(f"cannot read audio ({reason(sf_err)})", path) from None
        data = np.asarray(data, dtype=np.float32)
        return (data[:, None] if data.ndim == 1 else data.T), int(sr)


def read_audio(path: str | Path) -> tuple[np.ndarray, int]:
    """Read an audio file at its own rate as mono float32 (UserError naming it if unreadable or bad)."""
    path = Path(path)
    if not path.exists():
        raise UserError("audio file not found", path)
    check_file(path, "audio")  # size-bounded, and never a FIFO or device
    data, sr = _read(path)
    if not _MIN_RATE_HZ <= sr <= _MAX_RATE_HZ:
        raise UserError(f"sample rate {sr} Hz is outside {_MIN_RATE_HZ}..{_MAX_RATE_HZ} Hz (corrupt header?)", path)
    if data.size == 0 or data.shape[0] == 0:
        raise UserError("audio file holds no samples", path)
    if not np.all(np.isfinite(data)):
        raise UserError("audio holds NaN or infinite samples", path)
    peak = float(np.abs(data).max())
    if peak > _MAX_ABS_SAMPLE:
        raise UserError(f"samples reach {peak:.3g}, beyond +-{_MAX_ABS_SAMPLE:g} full scale (corrupt file?)", path)
    return np.ascontiguousarray(data.mean(axis=1, dtype=np.float64), dtype=np.float32), sr


def load_audio(path: str | Path, sample_rate: int) -> np.ndarray:
    """Load WAV/FLAC/AIFF (any rate, bit depth, channel count) as mono float32 at `sample_rate`."""
    mono, sr = read_audio(path)
    if sr != sample_rate:
        import librosa

        mono = librosa.resample(mono.astype(np.float64), orig_sr=sr, target_sr=sample_rate, res_type="soxr_hq")
    return np.ascontiguousarray(mono, dtype=np.float32)


def measure_loudness(x: np.ndarray, sr: int) -> float:
    """Integrated BS.1770 loudness in LUFS; a clip shorter than one 400 ms block is measured as one block."""
    import pyloudnorm

    x = np.asarray(x, dtype=np.float64)
    if x.size == 0:
        return -math.inf
    # pyloudnorm needs at least one gating block; for a shorter clip the whole clip is the one block
    # (the K-weighted mean square, without gating), the natural limit of the standard's definition.
    block = _BS1770_BLOCK_S if x.size >= _BS1770_BLOCK_S * sr else np.nextafter(x.size / sr, 0.0)
    return float(pyloudnorm.Meter(sr, block_size=block).integrated_loudness(x))


def loudness_normalize(x: np.ndarray, sr: int, lufs: float) -> np.ndarray:
    """Scale `x` to integrated loudness `lufs`; silence (below the -70 LUFS gate) is returned unchanged."""
    loudness = measure_loudness(x, sr)
    if not np.isfinite(loudness) or loudness < _ABSOLUTE_GATE_LUFS:
        log.debug("audio is silent (%.1f LUFS): not loudness-normalised", loudness)
        return np.asarray(x, dtype=np.float32)
    gain = 10.0 ** ((lufs - loudness) / 20.0)
    # No clipping: the features are computed in floating point, so samples above 1 are harmless.
    return (np.asarray(x, dtype=np.float64) * gain).astype(np.float32)


@functools.lru_cache(maxsize=8)
def _window(n_fft: int) -> np.ndarray:
    """Symmetric Hann window (the authors' `scipy.signal.hann(n_fft)`, not librosa's periodic one)."""
    from scipy.signal import windows

    return windows.hann(n_fft, sym=True)


@functools.lru_cache(maxsize=8)
def _mel_basis(sr: int, n_fft: int, n_mels: int, fmin: float, fmax: float) -> np.ndarray:
    """Slaney-style mel filterbank (area-normalised triangles on the Slaney mel scale), float64."""
    # cached: building it costs more than a few STFT frames, and the streaming generator's features
    # (pipeline.generation.streaming) call log_mel every few frames
    import librosa

    return librosa.filters.mel(sr=sr, n_fft=n_fft, n_mels=n_mels, fmin=fmin, fmax=fmax, htk=False,
                               norm="slaney", dtype=np.float64)


def log_mel(x: np.ndarray, cfg: Mapping[str, Any]) -> np.ndarray:
    """Range-normalised log-mel spectrogram (T_stft, n_mels) in [0, 1] of mono audio at cfg.sample_rate."""
    import librosa

    n_fft, hop = int(_cfg(cfg, "n_fft")), int(_cfg(cfg, "hop_length"))
    x = np.asarray(x, dtype=np.float64)
    if x.size < n_fft:  # too short for one window: pad with silence, as the authors do
        x = np.pad(x, (0, n_fft - x.size))
    spec = librosa.stft(x, n_fft=n_fft, hop_length=hop, win_length=n_fft, window=_window(n_fft),
                        center=True, pad_mode="reflect")
    return _normalised_mel(np.abs(spec), cfg)


def _normalised_mel(mag: np.ndarray, cfg: Mapping[str, Any]) -> np.ndarray:
    """STFT magnitudes (n_fft // 2 + 1, T) -> range-normalised log-mel (T, n_mels) in [0, 1]."""
    sr, n_fft = int(_cfg(cfg, "sample_rate")), int(_cfg(cfg, "n_fft"))
    min_amp, db_range = float(_cfg(cfg, "min_amplitude")), float(_cfg(cfg, "db_range"))
    mag = mag / n_fft  # "real amplitude": a bin's value reflects the signal's amplitude
    mel = _mel_basis(sr, n_fft, int(_cfg(cfg, "n_mels")), float(_cfg(cfg, "fmin")), float(_cfg(cfg, "fmax"))) @ mag
    db = 20.0 * np.log10(np.maximum(mel, min_amp))
    return np.clip((db + db_range) / db_range, 0.0, 1.0).T


def _mel_features(s: np.ndarray) -> np.ndarray:
    """Normalised log-mel (T, n_mels) -> the 81 features: mel in nepers and the energy."""
    amp = 10.0 ** (s / 20.0)  # back from the normalised dB scale to an amplitude ratio in [1, 10**(1/20)]
    energy = np.linalg.norm(amp, axis=1, keepdims=True)
    return np.concatenate([np.log(amp), energy], axis=1)


def stft_frame_features(x: np.ndarray, cfg: Mapping[str, Any]) -> np.ndarray:
    """The 81 features (n_mels mel + energy) at the STFT frame rate, shape (T_stft, n_mels + 1)."""
    return _mel_features(log_mel(x, cfg))


def window_features(x: np.ndarray, first: int, count: int, cfg: Mapping[str, Any]) -> np.ndarray:
    """`stft_frame_features` of the STFT frames centred at samples first + k * hop (k < count) of `x`, each
    window wholly inside `x`: the same frames without the padding of the whole-clip transform (streaming)."""
    import scipy.fft

    n_fft, hop = int(_cfg(cfg, "n_fft")), int(_cfg(cfg, "hop_length"))
    x = np.asarray(x, dtype=np.float64)
    lo = first - n_fft // 2
    if lo < 0 or lo + (count - 1) * hop + n_fft > x.size:
        raise ValueError(f"frames centred at {first}..+{count} x {hop} reach outside the {x.size} samples given")
    frames = np.lib.stride_tricks.as_strided(x[lo:], shape=(count, n_fft), strides=(hop * x.strides[0], x.strides[0]))
    mag = np.abs(scipy.fft.rfft(frames * _window(n_fft), axis=1)).T  # as librosa.stft: scipy's pocketfft
    return _mel_features(_normalised_mel(mag, cfg))


def resample_frames(feats: np.ndarray, src_fps: float, n_frames: int, fps: float) -> np.ndarray:
    """Linearly resample (T, D) frames at `src_fps` (frame j at j/src_fps) to `n_frames` at `fps`."""
    if n_frames < 0:
        raise ValueError(f"n_frames must be >= 0, got {n_frames}")
    pos = np.arange(n_frames, dtype=np.float64) * (src_fps / fps)
    pos = np.clip(pos, 0.0, feats.shape[0] - 1)  # hold the last STFT frame past the end of the audio
    lo = np.floor(pos).astype(np.int64)
    hi = np.minimum(lo + 1, feats.shape[0] - 1)
    w = (pos - lo)[:, None]
    return (1.0 - w) * feats[lo] + w * feats[hi]


def n_frames_for(n_samples: int, sr: int, fps: float) -> int:
    """Number of motion frames (frame i at i/fps) whose time lies inside `n_samples` of audio."""
    return int(math.floor((n_samples - 1) / sr * fps + 1e-9)) + 1 if n_samples > 0 else 0


def speech_features(x: np.ndarray, sr: int, cfg: Mapping[str, Any], n_frames: int | None = None,
                    fps: float = 60.0) -> np.ndarray:
    """Speech features (n_frames, n_mels + 1) float32 of mono audio `x` at rate `sr`, aligned to `fps`.

    Resamples to cfg.sample_rate and loudness-normalises (cfg.loudness_lufs; null skips it) first.
    `n_frames` defaults to the motion frames that fit in the audio (see `n_frames_for`).
    """
    target_sr = int(_cfg(cfg, "sample_rate"))
    x = np.asarray(x, dtype=np.float32)
    if x.ndim != 1:
        raise ValueError(f"speech_features expects mono audio (T,), got shape {x.shape}")
    if x.size == 0:
        raise ValueError("speech_features got empty audio")
    if sr != target_sr:
        import librosa

        x = librosa.resample(x, orig_sr=sr, target_sr=target_sr, res_type="soxr_hq")
    lufs = _cfg(cfg, "loudness_lufs")
    if lufs is not None:
        x = loudness_normalize(x, target_sr, float(lufs))
    if n_frames is None:
        n_frames = n_frames_for(x.size, target_sr, fps)
    frames = stft_frame_features(x, cfg)
    src_fps = target_sr / int(_cfg(cfg, "hop_length"))
    return resample_frames(frames, src_fps, int(n_frames), fps).astype(np.float32)


def file_features(path: str | Path, cfg: Mapping[str, Any], fps: float = 60.0,
                  n_frames: int | None = None) -> np.ndarray:
    """Speech features (n_frames, 81) float32 of an audio file (UserError naming it if unreadable)."""
    sr = int(_cfg(cfg, "sample_rate"))
    x = load_audio(path, sr)
    return speech_features(x, sr, cfg, n_frames, fps)

"""What a microphone and a room add to a clean voice, drawn per take from the seed (`synth.room`).

In the order sound takes: the room (with probability `reverb_prob`, convolution with a synthetic impulse
response: a direct path plus exponentially decaying noise of a drawn RT60 at a drawn direct-to-reverberant
ratio), background noise (white noise coloured as 1/f^alpha, alpha drawn, at a drawn SNR against the speech's
active level), the microphone's band (a high-pass and a low-pass Butterworth at drawn corners), the source's
sample rate (the take is resampled down to a rate drawn from `source_rates` and back, so everything above that
Nyquist is gone, as in a recording made at that rate) and the level (active speech at a drawn dBFS, peaks
kept under 0.98).
All of it is numpy/scipy on whole arrays; one generator gives one result.
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np
from scipy import signal

# The settings (conf/synth/*.yaml, `room`) that apply_room reads (besides `enabled`).
ROOM_KEYS = ("source_rates", "highpass_hz", "lowpass_hz", "reverb_prob", "rt60_s", "drr_db", "snr_db",
             "noise_alpha", "level_dbfs")


def _uniform(rng: np.random.Generator, bounds: Sequence[float]) -> float:
    return float(rng.uniform(float(bounds[0]), float(bounds[1])))


def active_frames(x: np.ndarray, sr: int, frame_s: float = 0.02, floor_db: float = -30.0) -> np.ndarray:
    """Mask of the 20 ms frames within `floor_db` of the loudest one (the speech, not its pauses)."""
    n = max(1, int(frame_s * sr))
    energy = np.mean(np.asarray(x[: x.size // n * n], dtype=np.float64).reshape(-1, n) ** 2, axis=1)
    return energy >= energy.max() * 10.0 ** (floor_db / 10.0) if energy.size and energy.max() > 0 else energy > 0


def rms_over(x: np.ndarray, sr: int, frames: np.ndarray, frame_s: float = 0.02) -> float:
    """RMS over the frames marked in `frames` (see active_frames)."""
    n = max(1, int(frame_s * sr))
    blocks = np.asarray(x[: frames.size * n], dtype=np.float64).reshape(-1, n)[frames]
    return float(np.sqrt(np.mean(blocks**2))) if blocks.size else 0.0


def impulse_response(rng: np.random.Generator, sr: int, rt60: float, drr_db: float) -> np.ndarray:
    """A synthetic room impulse response: unit direct path, then noise decaying 60 dB in `rt60` s, its energy
    `drr_db` below the direct path's."""
    n = max(2, int(round(1.2 * rt60 * sr)))
    t = np.arange(1, n) / sr
    tail = rng.standard_normal(n - 1) * np.exp(-6.9078 * t / rt60)  # ln(1000): 60 dB in amplitude over rt60
    tail *= np.sqrt(10.0 ** (-drr_db / 10.0) / max(float(np.sum(tail**2)), 1e-12))
    return np.concatenate([[1.0], tail])


def coloured_noise(rng: np.random.Generator, n: int, alpha: float) -> np.ndarray:
    """Unit-RMS noise with power spectrum 1/f^alpha (0 white, 1 pink, 2 brown)."""
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.arange(spec.size, dtype=np.float64)
    f[0] = 1.0
    noise = np.fft.irfft(spec / f ** (alpha / 2.0), n)
    return noise / max(float(np.sqrt(np.mean(noise**2))), 1e-12)


def apply_room(x: np.ndarray, sr: int, rng: np.random.Generator, cfg: Mapping[str, Any]) -> tuple[np.ndarray,
                                                                                                  dict[str, Any]]:
    """The take as recorded: (float32 wave at `sr`, the drawn settings)."""
    import librosa

    y = np.asarray(x, dtype=np.float64)
    rates = [int(r) for r in cfg["source_rates"]]
    src = rates[int(rng.integers(len(rates)))]
    hp = _uniform(rng, cfg["highpass_hz"])
    lp = min(_uniform(rng, cfg["lowpass_hz"]), 0.45 * min(src, sr))
    drawn: dict[str, Any] = {"source_rate": src, "highpass_hz": hp, "lowpass_hz": lp, "rt60_s": 0.0}
    # The acoustic path: the room, then the background noise of the place.
    if rng.random() < float(cfg["reverb_prob"]):
        rt60, drr = _uniform(rng, cfg["rt60_s"]), _uniform(rng, cfg["drr_db"])
        y = signal.fftconvolve(y, impulse_response(rng, sr, rt60, drr))[: y.size]
        drawn.update(rt60_s=rt60, drr_db=drr)
    active = active_frames(y, sr)  # measured on the clean (reverberant) speech, before any noise
    speech = rms_over(y, sr, active)
    snr, alpha = _uniform(rng, cfg["snr_db"]), _uniform(rng, cfg["noise_alpha"])
    y = y + coloured_noise(rng, y.size, alpha) * speech * 10.0 ** (-snr / 20.0)
    # The microphone's band, then the recording's sample rate (everything above its Nyquist is gone).
    y = signal.sosfilt(signal.butter(2, [hp, lp], btype="bandpass", fs=sr, output="sos"), y)
    if src < sr:
        y = librosa.resample(librosa.resample(y, orig_sr=sr, target_sr=src, res_type="soxr_hq"), orig_sr=src,
                             target_sr=sr, res_type="soxr_hq")[: x.size]
        y = np.pad(y, (0, x.size - y.size))
    level = _uniform(rng, cfg["level_dbfs"])
    y *= 10.0 ** (level / 20.0) / max(rms_over(y, sr, active), 1e-12)
    peak = float(np.max(np.abs(y))) if y.size else 0.0
    if peak > 0.98:
        y *= 0.98 / peak
    drawn.update(snr_db=snr, noise_alpha=alpha, level_dbfs=level)
    return y.astype(np.float32), drawn

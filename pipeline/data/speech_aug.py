"""Channel augmentation of the speech features in training windows: a drawn level and spectral tilt/EQ per window.

A microphone, a room's colouring or another speaker's timbre shift every log-mel band of a take by a slowly
varying amount; the timing cues the beat relies on (energy rises across bands) do not change. Shifting the
training windows' bands by a random smooth curve in dB asks the speech encoder to read the cues, not the
corpus voice's spectral envelope (issue 12). The features are those of `pipeline.audio`: the range-normalised
log-mel `s` in nepers (`s ln(10) / 20`, s in [0, 1] over `db_range` dB) and the energy, the L2 norm over the
bands of `10 ** (s / 20)`, which moves with the shifted bands.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from pipeline.errors import UserError


def channel_curves(n: int, bands: int, rng: np.random.Generator, gain_db: float, tilt_db: float,
                   eq_db: float, eq_terms: int) -> np.ndarray:
    """(n, bands) dB offsets: a level in [-gain_db, gain_db], a linear tilt of [-tilt_db, tilt_db] from the lowest
    to the highest band, and `eq_terms` cosine ripples (1 .. eq_terms half-periods over the bands) each of
    amplitude in [-eq_db, eq_db]."""
    x = np.linspace(0.0, 1.0, bands)
    curve = rng.uniform(-gain_db, gain_db, (n, 1)) + rng.uniform(-tilt_db, tilt_db, (n, 1)) * (x - 0.5)
    if eq_terms > 0:
        ripples = np.cos(np.pi * np.arange(1, eq_terms + 1)[:, None] * x[None])      # (K, bands)
        curve = curve + rng.uniform(-eq_db, eq_db, (n, eq_terms)) @ ripples
    return curve


def shift_channel(audio: np.ndarray, curves_db: np.ndarray, db_range: float) -> np.ndarray:
    """Speech features (B, T, bands + 1) with window b's bands shifted by curves_db[b] (dB), kept above the floor
    (0, `db_range` below full scale) as the extraction keeps them, and the energy scaled with the bands' amplitude norm.
    No top clip: loudness-normalised speech stays tens of dB below a full-scale band (48 dB in the corpus)."""
    bands = audio.shape[-1] - 1
    shift = (np.asarray(curves_db) * (math.log(10.0) / 20.0) / db_range).astype(np.float32)[:, None, :]
    return _with_bands(audio, np.maximum(audio[..., :bands] + shift, 0.0))


def _with_bands(audio: np.ndarray, mel: np.ndarray) -> np.ndarray:
    """`audio` with its bands replaced by `mel`. The energy is the bands' amplitude norm: it changes by the factor
    that norm changes (which keeps what the time resampling of a speed-augmented window did to it)."""
    bands = audio.shape[-1] - 1
    old = audio[..., :bands]
    ratio = np.linalg.norm(np.exp(mel), axis=-1, keepdims=True) / np.linalg.norm(np.exp(old), axis=-1, keepdims=True)
    return np.concatenate([mel, audio[..., bands:] * ratio], axis=-1).astype(np.float32)


def band_masks(n: int, bands: int, rng: np.random.Generator, masks: int, max_bands: int) -> np.ndarray:
    """(n, bands) bool: per window, `masks` spans of 0 .. max_bands adjacent bands each, placed uniformly
    (SpecAugment's frequency masks: Park et al. 2019)."""
    out = np.zeros((n, bands), bool)
    if masks <= 0 or max_bands <= 0:
        return out
    width = rng.integers(0, max_bands + 1, (n, masks))
    start = rng.integers(0, bands - width + 1)
    idx = np.arange(bands)
    for k in range(masks):
        out |= (idx >= start[:, k:k + 1]) & (idx < (start + width)[:, k:k + 1])
    return out


def mask_bands(audio: np.ndarray, masked: np.ndarray) -> np.ndarray:
    """Speech features (B, T, bands + 1) with window b's masked bands held at their mean over the window's frames,
    so that they carry its level but no timing; the energy scaled with the bands' amplitude norm."""
    old = audio[..., :-1]
    return _with_bands(audio, np.where(masked[:, None, :], old.mean(axis=1, keepdims=True), old))


def augment_channel(audio: np.ndarray, rng: np.random.Generator, cfg: Mapping[str, float],
                    db_range: float) -> np.ndarray:
    """Speech features (B, T, bands + 1), each window shifted by its own `channel_curves` (`shift_channel`), then,
    where `masks` > 0, its `band_masks` held at their window means (`mask_bands`)."""
    n, bands = audio.shape[0], audio.shape[-1] - 1
    curves = channel_curves(n, bands, rng, float(cfg["gain_db"]), float(cfg["tilt_db"]), float(cfg["eq_db"]),
                            int(cfg["eq_terms"]))
    out = shift_channel(audio, curves, db_range)
    masks, width = int(cfg.get("masks", 0)), int(cfg.get("mask_bands", 0))
    if masks > 0 and width > 0:  # drawn after the curves: without masks, the draws are those of before
        out = mask_bands(out, band_masks(n, bands, rng, masks, width))
    return out


KEYS = ("gain_db", "tilt_db", "eq_db", "eq_terms")
OPTIONAL = ("masks", "mask_bands")  # 0 when absent
WHOLE = ("eq_terms", "masks", "mask_bands")


def check_settings(cfg: Mapping[str, float] | None) -> dict[str, float] | None:
    """The `train.speech_aug` settings as numbers (None: off); UserError on a missing, unknown or negative one."""
    if not cfg:
        return None
    keys = set(cfg)
    missing, unknown = sorted(set(KEYS) - keys), sorted(keys - set(KEYS) - set(OPTIONAL))
    if missing or unknown:
        raise UserError(f"train.speech_aug needs {', '.join(KEYS)} (optional: {', '.join(OPTIONAL)})"
                        + (f"; missing {', '.join(missing)}" if missing else "")
                        + (f"; unknown {', '.join(unknown)}" if unknown else ""))
    out = {}
    for key in KEYS + tuple(k for k in OPTIONAL if k in keys):
        value = cfg[key]
        whole = key in WHOLE
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0 or \
                (whole and int(value) != value):
            raise UserError(f"train.speech_aug.{key} must be a number >= 0"
                            + (" (a whole number)" if whole else "") + f", not {value!r}")
        out[key] = int(value) if whole else float(value)
    return out

"""Speech-like audio for the synthetic corpus: a source-filter voice reading phrases of words of syllables.

Each syllable is an optional consonant (a burst of band-passed noise) followed by a voiced vowel: a glottal
pulse train (Rosenberg pulse shape) at a pitch that falls over the phrase and rises on stressed syllables,
filtered through three formant resonances of one of a few vowels. Stressed syllables are louder and longer.
Words are separated by short gaps, phrases by pauses. `plan_speech` draws the timing (the event list the
gesture generator is timed to); `render_speech` turns it into a waveform. Everything is drawn from the
numpy Generator passed in, so one seed gives one waveform.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
from scipy import signal


# The settings (conf/synth/*.yaml, `speech`) that planning and rendering read.
SPEECH_KEYS = (
    "attack_s", "breath", "consonant_band_hz", "consonant_level", "consonant_prob", "consonant_s", "f0_declination",
    "f0_hz", "f0_jitter", "f0_stress_rise", "formant_bandwidth_hz", "lead_in_s", "lead_out_s", "level_dbfs",
    "level_sd_db", "noise_floor_db", "pause_s", "release_s", "stress_gain_db", "stress_lengthening", "stress_prob",
    "syllable_s", "syllables_per_word", "tract_scale", "vowels", "word_gap_s", "words_per_phrase",
)


@dataclass(frozen=True)
class SpeechEvents:
    """Timing of one utterance, in seconds: syllables (S,) with their stress, words, phrases; pauses (P, 2)."""

    duration: float
    onset: np.ndarray  # (S,) syllable start
    length: np.ndarray  # (S,) syllable duration
    consonant: np.ndarray  # (S,) duration of the consonant at the syllable's start (0: none)
    stress: np.ndarray  # (S,) bool
    word: np.ndarray  # (S,) index of the word
    phrase: np.ndarray  # (S,) index of the phrase
    vowel: np.ndarray  # (S,) index into the vowel table
    phrases: np.ndarray  # (Q, 2) start, end of each phrase
    pauses: np.ndarray  # (P, 2) start, duration of the silences between phrases (and at the ends)
    voice: Mapping[str, Any] = field(default_factory=dict)  # the speaker drawn (espeak: voice, prosody, text)
    heard: np.ndarray = field(default_factory=lambda: np.zeros(0))  # onsets heard in the audio (acoustic timing)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (rounded to the millisecond) for style_params.json."""
        r = lambda a: np.round(np.asarray(a, dtype=np.float64), 3).tolist()  # noqa: E731
        return {
            "duration": round(float(self.duration), 3),
            "syllable_onset": r(self.onset),
            "syllable_length": r(self.length),
            "syllable_stress": self.stress.astype(int).tolist(),
            "phrases": r(self.phrases),
            "pauses": r(self.pauses),
            **({"voice": dict(self.voice)} if self.voice else {}),
            **({"heard_onsets": r(self.heard)} if self.heard.size else {}),
        }


def _uniform(rng: np.random.Generator, bounds: Any) -> float:
    lo, hi = float(bounds[0]), float(bounds[1])
    return float(rng.uniform(lo, hi))


def pauses_between(phrases: Any, duration: float) -> np.ndarray:
    """Silences (start, length) before the first phrase, between phrases and after the last one."""
    ph = np.asarray(phrases, dtype=np.float64).reshape(-1, 2)
    gaps_start = np.concatenate([[0.0], ph[:, 1]])
    gaps_end = np.concatenate([ph[:, 0], [duration]])
    return np.stack([gaps_start, gaps_end - gaps_start], axis=1)


def events_from_rows(rows: Sequence[tuple], phrases: Any, duration: float) -> SpeechEvents:
    """SpeechEvents from syllable rows (onset, length, consonant, stress, word, phrase, vowel) and phrase spans."""
    cols = list(zip(*rows)) if rows else [[] for _ in range(7)]
    ph = np.asarray(phrases, dtype=np.float64).reshape(-1, 2)
    pauses = pauses_between(ph, duration)
    return SpeechEvents(
        duration=float(duration),
        onset=np.asarray(cols[0], dtype=np.float64),
        length=np.asarray(cols[1], dtype=np.float64),
        consonant=np.asarray(cols[2], dtype=np.float64),
        stress=np.asarray(cols[3], dtype=bool),
        word=np.asarray(cols[4], dtype=np.int64),
        phrase=np.asarray(cols[5], dtype=np.int64),
        vowel=np.asarray(cols[6], dtype=np.int64),
        phrases=ph,
        pauses=pauses[pauses[:, 1] > 0],
    )


def plan_speech(duration: float, rng: np.random.Generator, cfg: Mapping[str, Any]) -> SpeechEvents:
    """Draw phrases, words and syllables that fill `duration` seconds, with a pause at either end."""
    n_vowels = len(cfg["vowels"])
    rows: list[tuple[float, float, float, bool, int, int, int]] = []
    phrases: list[tuple[float, float]] = []
    t = _uniform(rng, cfg["lead_in_s"])
    end_limit = duration - _uniform(rng, cfg["lead_out_s"])
    word = 0
    while True:
        n_words = int(rng.integers(cfg["words_per_phrase"][0], cfg["words_per_phrase"][1] + 1))
        start = t
        phrase = len(phrases)
        phrase_rows: list[tuple[float, float, float, bool, int, int, int]] = []
        for _ in range(n_words):
            n_syl = int(rng.integers(cfg["syllables_per_word"][0], cfg["syllables_per_word"][1] + 1))
            stressed = int(rng.integers(n_syl)) if rng.random() < cfg["stress_prob"] else -1
            for k in range(n_syl):
                is_stressed = k == stressed
                length = _uniform(rng, cfg["syllable_s"]) * (cfg["stress_lengthening"] if is_stressed else 1.0)
                cons = _uniform(rng, cfg["consonant_s"]) if rng.random() < cfg["consonant_prob"] else 0.0
                phrase_rows.append((t, length, cons, is_stressed, word, phrase, int(rng.integers(n_vowels))))
                t += length
            word += 1
            t += _uniform(rng, cfg["word_gap_s"])
        if t > end_limit:
            # Keep the phrase's words that fit; stop filling the utterance.
            phrase_rows = [row for row in phrase_rows if row[0] + row[1] <= end_limit]
            if phrase_rows:
                rows.extend(phrase_rows)
                phrases.append((start, phrase_rows[-1][0] + phrase_rows[-1][1]))
            break
        rows.extend(phrase_rows)
        phrases.append((start, phrase_rows[-1][0] + phrase_rows[-1][1]))
        t = phrases[-1][1] + _uniform(rng, cfg["pause_s"])
    return events_from_rows(rows, phrases, duration)


def glottal_source(f0: np.ndarray, sr: int, open_quotient: float = 0.4, closing_quotient: float = 0.16) -> np.ndarray:
    """Derivative of a Rosenberg glottal flow pulse train following the pitch track f0 (Hz per sample)."""
    phase = np.cumsum(f0 / sr)
    frac = phase - np.floor(phase)
    tp, tn = open_quotient, closing_quotient
    flow = np.where(
        frac < tp,
        0.5 * (1.0 - np.cos(np.pi * frac / tp)),
        np.where(frac < tp + tn, np.cos(0.5 * np.pi * (frac - tp) / tn), 0.0),
    )
    return np.diff(flow, prepend=flow[:1])


def resonate(x: np.ndarray, freqs: np.ndarray, bandwidths: np.ndarray, sr: int) -> np.ndarray:
    """Pass x through a cascade of two-pole resonators (formants) at `freqs` with `bandwidths` (Hz)."""
    y = x
    for f, b in zip(freqs, bandwidths):
        r = np.exp(-np.pi * b / sr)
        theta = 2.0 * np.pi * f / sr
        a = [1.0, -2.0 * r * np.cos(theta), r * r]
        y = signal.lfilter([1.0 - r], a, y)
    return y


def _envelope(n: int, attack: int, release: int) -> np.ndarray:
    """Raised-cosine attack and release over n samples."""
    env = np.ones(n)
    attack, release = min(attack, n // 2), min(release, n // 2)
    if attack > 0:
        env[:attack] = 0.5 * (1.0 - np.cos(np.pi * np.arange(attack) / attack))
    if release > 0:
        env[n - release:] = 0.5 * (1.0 + np.cos(np.pi * np.arange(1, release + 1) / release))
    return env


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x))) if x.size else 0.0


def render_speech(events: SpeechEvents, rng: np.random.Generator, sr: int, cfg: Mapping[str, Any]) -> np.ndarray:
    """Waveform (float32, mono, `sr` Hz) of the planned utterance; one speaker (pitch, vocal tract) per call."""
    n_total = int(round(events.duration * sr))
    out = np.zeros(n_total, dtype=np.float64)
    base_f0 = _uniform(rng, cfg["f0_hz"])
    tract = _uniform(rng, cfg["tract_scale"])  # shorter tract: higher formants
    vowels = np.asarray(cfg["vowels"], dtype=np.float64) * tract
    bandwidths = np.asarray(cfg["formant_bandwidth_hz"], dtype=np.float64)
    fric = signal.butter(2, cfg["consonant_band_hz"], btype="bandpass", fs=sr, output="sos")
    attack = int(cfg["attack_s"] * sr)
    release = int(cfg["release_s"] * sr)
    stress_gain = 10.0 ** (cfg["stress_gain_db"] / 20.0)
    phrase_of = events.phrase
    for i in range(events.onset.size):
        start = int(round(events.onset[i] * sr))
        n = min(int(round(events.length[i] * sr)), n_total - start)
        if n <= 8:
            continue
        c = min(int(round(events.consonant[i] * sr)), n // 2)
        gain = (stress_gain if events.stress[i] else 1.0) * 10.0 ** (rng.normal(0.0, cfg["level_sd_db"]) / 20.0)
        seg = np.zeros(n)
        if c > 0:
            burst = signal.sosfilt(fric, rng.standard_normal(c))
            seg[:c] = burst / max(_rms(burst), 1e-9) * cfg["consonant_level"] * gain * _envelope(c, c // 4, c // 3)
        # Pitch: declines over the phrase, rises and falls on a stressed syllable, with slow jitter.
        p_start, p_end = events.phrases[phrase_of[i]]
        nv = n - c
        tt = events.onset[i] + (c + np.arange(nv)) / sr
        position = np.clip((tt - p_start) / max(p_end - p_start, 1e-3), 0.0, 1.0)
        f0 = base_f0 * (1.0 - cfg["f0_declination"] * position)
        if events.stress[i]:
            f0 = f0 * (1.0 + cfg["f0_stress_rise"] * np.sin(np.pi * np.arange(nv) / max(nv, 1)))
        f0 = f0 * (1.0 + cfg["f0_jitter"] * rng.standard_normal() + 0.5 * cfg["f0_jitter"] * np.sin(
            2 * np.pi * rng.uniform(3, 7) * np.arange(nv) / sr + rng.uniform(0, 2 * np.pi)))
        source = glottal_source(f0, sr) + cfg["breath"] * rng.standard_normal(nv) * 0.05
        vowel = resonate(source, vowels[events.vowel[i]], bandwidths, sr)
        vowel = vowel / max(_rms(vowel), 1e-9) * gain * _envelope(nv, attack, release)
        seg[c:] += vowel
        out[start:start + n] += seg
    voiced = out[np.abs(out) > 0]
    level = 10.0 ** (cfg["level_dbfs"] / 20.0)
    out *= level / max(_rms(voiced), 1e-9)
    out += 10.0 ** (cfg["noise_floor_db"] / 20.0) * rng.standard_normal(n_total)
    peak = np.max(np.abs(out)) if n_total else 0.0
    if peak > 0.98:
        out *= 0.98 / peak
    return out.astype(np.float32)


def synthesize_speech(
    duration: float, rng: np.random.Generator, sr: int, cfg: Mapping[str, Any]
) -> tuple[np.ndarray, SpeechEvents]:
    """Plan and render `duration` seconds of speech: (waveform float32 at `sr`, event list)."""
    events = plan_speech(duration, rng, cfg)
    return render_speech(events, rng, sr, cfg), events

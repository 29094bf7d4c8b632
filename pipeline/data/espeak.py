"""A real speech engine for the synthetic corpus: espeak-ng read through its C API (ctypes), timed by its own events.

The library and its voice data come from the PyPI wheel `espeakng-loader`; pipeline/data/espeak_engine.py
drives it in a worker process of its own per take (why: see there). Its events: WORD events open a word,
PHONEME events carry the phoneme's name (primary stress as a leading `'`, secondary as `,`; pauses are named
`_`, `_:`, ...) and its start in ms. From them `utterance_events` builds the same `SpeechEvents` the formant voice
plans: one syllable per vowel phoneme (its onset at the consonant before the vowel, or the word's first phoneme),
stressed when the vowel carries `'`, words from WORD events, phrases split where the gap between two words reaches
`phrase_gap_s`, and pauses between phrases, so that the gesture generator times strokes, holds and rests to
the engine's speech exactly as to its own plan.

Per take the seed draws the voice (a language with a word list shipped in pipeline/assets/words, an espeak
variant), its pitch, pitch range, rate and word gap, and the text: sentences of words from the language's
list, with commas. Sentences are spoken one `espeak_Synth` call each, separated by drawn pauses, until the
next would not fit before the drawn lead-out; the rest is silence. In a fresh process espeak is
deterministic for the variants listed in conf/synth (the breathy f2, f3 and f5 are not: they differ between
processes), so one seed gives one waveform.
"""
from __future__ import annotations

import base64
import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from pipeline.data.speech_synth import SpeechEvents, events_from_rows
from pipeline.errors import UserError

WORDS_DIR = Path(__file__).resolve().parents[1] / "assets" / "words"
# The settings (conf/synth/*.yaml, `espeak`) that the engine reads.
ESPEAK_KEYS = ("voices", "variants", "rate_wpm", "pitch", "pitch_range", "word_gap_10ms", "words_per_sentence",
               "comma_prob", "lead_in_s", "lead_out_s", "pause_s", "phrase_gap_s", "level_dbfs")

# First character of a vowel phoneme name in espeak's ASCII phoneme mnemonics (after stress marks).
_VOWEL_START = set("aeiouyAEIOUVY@03269&{")
_STRESS_MARKS = "'," + "%="


@dataclass(frozen=True)
class Spoken:
    """One espeak_Synth call: samples (int16) at `sample_rate`, and its events (kind, ms, phoneme name)."""

    samples: np.ndarray
    sample_rate: int
    events: list[tuple[str, float, str]]


class Session:
    """A fresh espeak-ng worker process (pipeline/data/espeak_engine.py): one per take, so that a take's audio
    depends only on its own sentences. Use as a context manager."""

    def __init__(self) -> None:
        try:
            import espeakng_loader  # noqa: F401
        except ImportError:  # pragma: no cover - a declared dependency
            raise UserError("synth.voice=espeak needs the espeakng-loader package (pip install espeakng-loader)") \
                from None
        root = str(Path(__file__).resolve().parents[2])
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([root] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
        self.proc = subprocess.Popen([sys.executable, "-m", "pipeline.data.espeak_engine"], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, env=env)

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """End the worker."""
        if self.proc.poll() is None:
            self.proc.stdin.close()
            self.proc.wait(timeout=30)

    def speak(self, text: str, voice: str, rate: int, pitch: int, pitch_range: int, word_gap: int) -> Spoken:
        """Synthesise `text` with `voice` (e.g. 'en-us+m3') and prosody settings in espeak's units."""
        req = {"text": text, "voice": voice, "rate": int(rate), "pitch": int(pitch), "range": int(pitch_range),
               "wordgap": int(word_gap)}
        self.proc.stdin.write(json.dumps(req) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise UserError(f"the espeak-ng worker ended (exit code {self.proc.wait()})")
        out = json.loads(line)
        if "error" in out:
            raise UserError(f"{out['error']} (synth.espeak.voices / variants)")
        samples = np.frombuffer(base64.b64decode(out["samples"]), dtype="<i2").astype(np.int16)
        return Spoken(samples, int(out["sample_rate"]), [(str(k), float(ms), str(n)) for k, ms, n in out["events"]])


# ------------------------------------------------------------------------------------------ events -> plan

def is_vowel(name: str) -> bool:
    """A vowel phoneme (a syllable nucleus) in espeak's mnemonics, stress marks stripped."""
    core = name.lstrip(_STRESS_MARKS)
    return bool(core) and core[0] in _VOWEL_START


def is_pause(name: str) -> bool:
    """A pause phoneme (`_`, `_:`, `_!`, ...) or a zero-length marker such as `;`."""
    return not name or name.startswith("_") or name in (";", "|", "||")


def words_of(events: Sequence[tuple[str, float, str]], end_ms: float) -> list[list[tuple[str, float, float]]]:
    """Per word (WORD event), its speech phonemes (name, start ms, end ms); pauses and markers dropped.

    A phoneme's end is the next phoneme event's start (the last one ends at `end_ms`)."""
    starts = [(i, ms) for i, (kind, ms, _) in enumerate(events) if kind == "phoneme"]
    end_of = {i: (starts[k + 1][1] if k + 1 < len(starts) else end_ms) for k, (i, _) in enumerate(starts)}
    words: list[list[tuple[str, float, float]]] = []
    current: list[tuple[str, float, float]] | None = None
    for i, (kind, ms, name) in enumerate(events):
        if kind == "word":
            current = []
            words.append(current)
        elif kind == "phoneme" and current is not None and not is_pause(name) and end_of[i] > ms:
            current.append((name, ms, end_of[i]))
    return [w for w in words if w]


def utterance_events(words: Sequence[Sequence[tuple[str, float, float]]], duration: float,
                     phrase_gap_s: float) -> SpeechEvents:
    """SpeechEvents (seconds) of words given as phonemes (name, start, end in s): one syllable per vowel."""
    rows: list[tuple[float, float, float, bool, int, int]] = []
    phrases: list[list[float]] = []
    prev_end = -np.inf
    for w, phones in enumerate(words):
        names = [p[0] for p in phones]
        nuclei = [k for k, n in enumerate(names) if is_vowel(n)]
        if not nuclei:
            continue
        word_start, word_end = phones[0][1], phones[-1][2]
        if word_start - prev_end >= phrase_gap_s or not phrases:
            phrases.append([word_start, word_end])
        phrases[-1][1] = word_end
        prev_end = word_end
        # Onset: the word's first phoneme for its first syllable, else the consonant before the vowel.
        onsets = [phones[0][1]] + [phones[k - 1][1] if k > 0 and not is_vowel(names[k - 1]) else phones[k][1]
                                   for k in nuclei[1:]]
        ends = onsets[1:] + [word_end]
        for k, on, end in zip(nuclei, onsets, ends):
            rows.append((on, end - on, phones[k][1] - on, names[k].startswith("'"), w, len(phrases) - 1))
    # Renumber words 0.. in order (words without a vowel were skipped); espeak marks no vowel classes.
    words = np.asarray([r[4] for r in rows], dtype=np.int64)
    words = np.unique(words, return_inverse=True)[1] if words.size else words
    return events_from_rows([(*r[:4], int(w), r[5], 0) for r, w in zip(rows, words)], phrases, duration)


# ------------------------------------------------------------------------------------------ text and voice

def word_list(language: str) -> list[str]:
    """The shipped words of `language` (pipeline/assets/words/<language>.txt)."""
    path = WORDS_DIR / f"{language}.txt"
    if not path.is_file():
        raise UserError(f"no word list for language {language!r} (synth.espeak.voices)", path)
    words = [w.strip() for w in path.read_text(encoding="utf-8").splitlines() if w.strip()]
    if not words:
        raise UserError("word list is empty", path)
    return words


def sentence(rng: np.random.Generator, words: Sequence[str], n_range: Sequence[int], comma_prob: float) -> str:
    """A sentence of words drawn from `words`, commas between some, capitalised, ending . ? or !."""
    n = int(rng.integers(int(n_range[0]), int(n_range[1]) + 1))
    picks = [words[i] for i in rng.integers(len(words), size=n)]
    commas = rng.random(n) < comma_prob
    text = " ".join(w + ("," if c and k < n - 1 else "") for k, (w, c) in enumerate(zip(picks, commas)))
    return text[0].upper() + text[1:] + str(rng.choice([".", ".", ".", "?", "!"]))


def _uniform(rng: np.random.Generator, bounds: Sequence[float]) -> float:
    return float(rng.uniform(float(bounds[0]), float(bounds[1])))


def draw_voice(rng: np.random.Generator, cfg: Mapping[str, Any]) -> dict[str, Any]:
    """A take's speaker: voice+variant, pitch, pitch range, rate and word gap (espeak's units)."""
    voices, variants = list(cfg["voices"]), list(cfg["variants"])
    voice = str(voices[int(rng.integers(len(voices)))])
    variant = str(variants[int(rng.integers(len(variants)))]) if variants else ""
    return {"voice": voice + (f"+{variant}" if variant else ""), "language": voice.split("-")[0],
            "rate": int(round(_uniform(rng, cfg["rate_wpm"]))), "pitch": int(round(_uniform(rng, cfg["pitch"]))),
            "pitch_range": int(round(_uniform(rng, cfg["pitch_range"]))),
            "word_gap": int(rng.integers(int(cfg["word_gap_10ms"][0]), int(cfg["word_gap_10ms"][1]) + 1))}


def speech_end_ms(events: Sequence[tuple[str, float, str]], total_ms: float) -> float:
    """Where the last speech phoneme of an utterance ends (espeak pads each utterance with a pause)."""
    phon = [(ms, name) for kind, ms, name in events if kind == "phoneme"]
    for k in range(len(phon) - 1, -1, -1):
        if not is_pause(phon[k][1]):
            return phon[k + 1][0] if k + 1 < len(phon) else total_ms
    return 0.0


def _sentences(engine: Session, speaker: Mapping[str, Any], words: Sequence[str], duration: float,
               rng: np.random.Generator, cfg: Mapping[str, Any]) -> list[tuple[Spoken, float, float, str]]:
    """Sentences spoken one after another, separated by drawn pauses, while they fit before the drawn lead-out:
    (spoken, start s, speech end ms, text) each."""
    t = _uniform(rng, cfg["lead_in_s"])
    end_limit = duration - _uniform(rng, cfg["lead_out_s"])
    out = []
    while True:
        text = sentence(rng, words, cfg["words_per_sentence"], float(cfg["comma_prob"]))
        spoken = engine.speak(text, speaker["voice"], speaker["rate"], speaker["pitch"], speaker["pitch_range"],
                              speaker["word_gap"])
        end_ms = speech_end_ms(spoken.events, 1000.0 * spoken.samples.size / spoken.sample_rate)
        if end_ms <= 0 or t + end_ms / 1000.0 > end_limit:
            return out
        out.append((spoken, t, end_ms, text))
        t += end_ms / 1000.0 + _uniform(rng, cfg["pause_s"])


def espeak_speech(duration: float, rng: np.random.Generator, sr: int, cfg: Mapping[str, Any]
                  ) -> tuple[np.ndarray, SpeechEvents]:
    """`duration` seconds of espeak speech at `sr` Hz (float32 mono) with its event list; one speaker per call."""
    import librosa

    speaker = draw_voice(rng, cfg)
    words = word_list(speaker["language"])
    with Session() as engine:
        chunks = _sentences(engine, speaker, words, duration, rng, cfg)
    src = chunks[0][0].sample_rate if chunks else 22050
    n_total = int(round(duration * src))
    out = np.zeros(n_total, dtype=np.float64)
    all_words: list[list[tuple[str, float, float]]] = []
    texts = []
    for spoken, t, end_ms, text in chunks:
        total_ms = 1000.0 * spoken.samples.size / src
        start = int(round(t * src))
        n = int(round(end_ms / 1000.0 * src))
        out[start:start + n] += spoken.samples[:n].astype(np.float64) / 32768.0
        all_words += [[(name, t + a / 1000.0, t + b / 1000.0) for name, a, b in w]
                      for w in words_of(spoken.events, total_ms) if w[0][1] < end_ms]
        texts.append(text)
    events = utterance_events(all_words, duration, float(cfg["phrase_gap_s"]))
    active = np.abs(out) > 1e-4
    level = 10.0 ** (float(cfg["level_dbfs"]) / 20.0)
    out *= level / max(float(np.sqrt(np.mean(out[active] ** 2))) if active.any() else 0.0, 1e-9)
    wave = librosa.resample(out, orig_sr=src, target_sr=sr, res_type="soxr_hq") if sr != src else out
    n_out = int(round(duration * sr))
    wave = np.pad(wave[:n_out], (0, max(0, n_out - wave.size)))
    peak = float(np.max(np.abs(wave))) if wave.size else 0.0
    if peak > 0.98:
        wave *= 0.98 / peak
    speaker["text"] = " ".join(texts)
    return wave.astype(np.float32), SpeechEvents(**{**events.__dict__, "voice": speaker})

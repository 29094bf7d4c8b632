"""The espeak-ng voice of the synthetic corpus: the engine's events, the plan built from them, determinism,
strokes timed to its stressed syllables, a real WAV read back through librosa, and the microphone/room model."""
from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf
from omegaconf import OmegaConf
from scipy import signal

from pipeline import audio as audio_mod
from pipeline.evaluation import metrics as M
from pipeline.config import compose
from pipeline.data import espeak as ES
from pipeline.data import room as R
from pipeline.data import synthetic as syn
from pipeline.data.zeggs_skeleton import standing_hips_height, zeggs_skeleton
from pipeline.errors import UserError
from pipeline.motion.kinematics import fk

FPS = 60.0


@pytest.fixture(scope="module")
def synth_cfg():
    return OmegaConf.to_container(compose(["synth=ci", "synth.voice=espeak"]).synth, resolve=True)


@pytest.fixture(scope="module")
def spoken() -> ES.Spoken:
    with ES.Session() as engine:
        return engine.speak("Printing, in the only sense with which we are at present concerned.", "en-us",
                            175, 50, 50, 0)


def test_engine_events_are_monotone_inside_the_audio_and_mark_stress(spoken):
    total_ms = 1000.0 * spoken.samples.size / spoken.sample_rate
    assert spoken.sample_rate == 22050 and spoken.samples.dtype == np.int16 and total_ms > 2000
    ms = np.array([e[1] for e in spoken.events])
    assert (np.diff(ms) >= 0).all() and ms.min() >= 0 and ms.max() <= total_ms
    words = [e for e in spoken.events if e[0] == "word"]
    names = [e[2] for e in spoken.events if e[0] == "phoneme"]
    assert len(words) == 11  # "Printing, in the only sense with which we are at present concerned."
    assert "'I" in names and sum(n.startswith("'") for n in names) >= 5  # primary stress as a leading '
    # The audio is speech where the phonemes are and near-silent in the pause at the comma.
    x = spoken.samples.astype(np.float64) / 32768
    phon = [(ms, n) for k, ms, n in spoken.events if k == "phoneme"]
    k = next(i for i, (_, n) in enumerate(phon) if n == "_:")
    a, b = (int(ms / 1000 * spoken.sample_rate) for ms in (phon[k][0], phon[k + 1][0]))
    assert b - a > 0.1 * spoken.sample_rate
    speech = x[int(0.1 * spoken.sample_rate): a]
    assert np.sqrt(np.mean(speech**2)) > 30 * np.sqrt(np.mean(x[a + 300: b] ** 2) + 1e-12)


def test_plan_from_events_one_syllable_per_vowel_stress_from_the_name(spoken):
    total_ms = 1000.0 * spoken.samples.size / spoken.sample_rate
    words = ES.words_of(spoken.events, total_ms)
    assert len(words) == 11
    secs = [[(n, a / 1000, b / 1000) for n, a, b in w] for w in words]
    ev = ES.utterance_events(secs, total_ms / 1000, 0.12)
    n_vowels = sum(ES.is_vowel(n) for w in words for n, _, _ in w)
    assert ev.onset.size == n_vowels and (np.diff(ev.onset) > 0).all()
    assert ev.stress.sum() == sum(n.startswith("'") for w in words for n, _, _ in w if ES.is_vowel(n))
    assert ((ev.onset + ev.length) <= total_ms / 1000 + 1e-9).all() and (ev.consonant >= 0).all()
    # "Printing," is its own phrase: espeak pauses at the comma.
    assert len(ev.phrases) >= 2 and ev.phrases[0, 1] < ev.phrases[1, 0] - 0.1
    assert ev.word.max() == 10 and ev.word[0] == 0
    assert ES.is_vowel("'oU") and ES.is_vowel("@") and not ES.is_vowel("tS") and not ES.is_vowel("_:")


def test_same_seed_same_bytes_and_the_voice_is_drawn(synth_cfg):
    a, ea = ES.espeak_speech(8.0, np.random.default_rng(3), 48000, synth_cfg["espeak"])
    b, eb = ES.espeak_speech(8.0, np.random.default_rng(3), 48000, synth_cfg["espeak"])
    c, ec = ES.espeak_speech(8.0, np.random.default_rng(4), 48000, synth_cfg["espeak"])
    assert a.tobytes() == b.tobytes() and ea.to_dict() == eb.to_dict()
    assert a.size == c.size == 8 * 48000 and a.tobytes() != c.tobytes()
    assert ea.voice["voice"].split("+")[0] in synth_cfg["espeak"]["voices"] and ea.voice["text"]
    for ev in (ea, ec):
        assert ev.onset.size > 5 and ev.onset.min() > 0 and (ev.onset + ev.length).max() <= 8.0
        assert (ev.pauses[:, 1] > 0).all()


def test_a_real_wav_through_librosa_has_onsets_at_the_syllables(synth_cfg, tmp_path):
    sr = 48000
    wave, ev = ES.espeak_speech(15.0, np.random.default_rng(11), sr, synth_cfg["espeak"])
    path = tmp_path / "take.wav"
    sf.write(path, wave, sr, subtype="PCM_16")
    x = audio_mod.load_audio(path, 16000)  # librosa, resampled like the features stage
    assert x.size == 15 * 16000
    onsets = M.audio_onset_frames(x, 16000, FPS) / FPS
    # Most syllables start within 60 ms of an audio onset (consonant-vowel transitions are detected).
    near = np.min(np.abs(ev.onset[:, None] - onsets[None]), axis=1) < 0.06
    assert near.mean() > 0.5, near.mean()
    # ... and far more than onsets placed at random would (the same number, uniform in the speech).
    rng = np.random.default_rng(0)
    fake = rng.uniform(ev.onset.min(), ev.onset.max(), ev.onset.size)
    assert near.mean() > np.mean(np.min(np.abs(fake[:, None] - onsets[None]), axis=1) < 0.06) + 0.1


def test_a_stressed_syllable_yields_a_stroke_at_its_time(synth_cfg):
    skel = zeggs_skeleton(standing_hips_height(zeggs_skeleton(), synth_cfg["motion"]["knee_reach"]))
    params = syn.style_table(synth_cfg, ["Neutral"])["Neutral"]
    params.update(stroke_prob=1.0, sway_amp=0.0, sway_yaw=0.0, idle_amp=0.3)
    seconds = 15.0
    wave, events = ES.espeak_speech(seconds, np.random.default_rng(5), 48000, synth_cfg["espeak"])
    lag = synth_cfg["motion"]["stroke_lag_s"]
    take = syn.generate_motion(skel, params, events, int(seconds * FPS), FPS, synth_cfg["motion"],
                               np.random.default_rng(9))
    stressed = np.round(events.onset[events.stress], 6)
    assert np.isin(np.round(take.strokes[:, 0] - lag, 6), stressed).all()
    assert len(take.strokes) >= 0.5 * stressed.size
    # The hands nearly stop at the hits: the hand speed there is a local minimum.
    _, gp = fk(take.quats, take.positions, skel.parents)
    hands = [skel.names.index("RightHand"), skel.names.index("LeftHand")]
    speed = np.linalg.norm(np.gradient(gp[:, hands], axis=0), axis=-1).sum(axis=1)
    hits = np.round(take.strokes[:, 0] * FPS).astype(int)
    hits = hits[(hits >= 10) & (hits < speed.size - 10)]
    dipped = [speed[h - 2:h + 3].min() < 0.5 * min(speed[h - 10:h - 3].max(), speed[h + 4:h + 11].max())
              for h in hits]
    assert np.mean(dipped) > 0.7


def test_synthesize_take_with_espeak_and_room_is_deterministic_and_formant_unchanged(synth_cfg):
    skel = zeggs_skeleton(standing_hips_height(zeggs_skeleton(), synth_cfg["motion"]["knee_reach"]))
    cfg = dict(synth_cfg, take_seconds=[4.0, 4.0], room=dict(synth_cfg["room"], enabled=True))
    params = syn.style_table(cfg, ["Neutral"])["Neutral"]
    a = syn.synthesize_take(skel, params, cfg, 7, 1, FPS)
    b = syn.synthesize_take(skel, params, cfg, 7, 1, FPS)
    assert a[1].tobytes() == b[1].tobytes() and a[3].quats.tobytes() == b[3].quats.tobytes()
    assert "room" in a[2].voice and a[2].voice["room"]["source_rate"] in cfg["room"]["source_rates"]
    # The formant voice without the room: no voice record, so style_params.json keeps its old form.
    f = syn.synthesize_take(skel, params, dict(cfg, voice="formant", room=synth_cfg["room"]), 7, 1, FPS)
    assert "voice" not in f[2].to_dict()


def test_unknown_voice_and_missing_espeak_settings_are_user_errors(synth_cfg):
    with pytest.raises(UserError, match="synth.voice must be one of"):
        syn.check_settings(dict(synth_cfg, voice="festival"))
    with pytest.raises(UserError, match="synth.espeak lacks rate_wpm"):
        syn.check_settings(dict(synth_cfg, espeak={k: v for k, v in synth_cfg["espeak"].items() if k != "rate_wpm"}))
    with pytest.raises(UserError, match="no word list"):
        ES.word_list("xx")
    with pytest.raises(UserError, match="no voice"), ES.Session() as engine:
        engine.speak("hello", "no-such-voice", 175, 50, 50, 0)


def test_a_take_does_not_depend_on_what_was_spoken_before(synth_cfg):
    a, _ = ES.espeak_speech(5.0, np.random.default_rng(8), 48000, synth_cfg["espeak"])
    ES.espeak_speech(5.0, np.random.default_rng(9), 48000, synth_cfg["espeak"])
    b, _ = ES.espeak_speech(5.0, np.random.default_rng(8), 48000, synth_cfg["espeak"])
    assert a.tobytes() == b.tobytes()


# ------------------------------------------------------------------------------------------ room

def _band_energy(x: np.ndarray, sr: int, lo: float, hi: float) -> float:
    f, p = signal.welch(x, sr, nperseg=2048)
    return float(p[(f >= lo) & (f < hi)].sum())


def test_room_source_rate_band_limits_and_noise_at_the_drawn_snr():
    sr = 48000
    rng = np.random.default_rng(0)
    x = np.zeros(3 * sr)
    x[sr // 2: 2 * sr] = rng.standard_normal(3 * sr // 2) * 0.1  # broadband "speech", silence around it
    cfg = {"source_rates": [8000], "highpass_hz": [50, 50], "lowpass_hz": [20000, 20000], "reverb_prob": 0.0,
           "rt60_s": [0.3, 0.3], "drr_db": [5, 5], "snr_db": [20.0, 20.0], "noise_alpha": [0.0, 0.0],
           "level_dbfs": [-20.0, -20.0]}
    y, drawn = R.apply_room(x, sr, np.random.default_rng(1), cfg)
    assert drawn["source_rate"] == 8000 and drawn["lowpass_hz"] <= 0.45 * 8000
    speech = y[sr // 2 + 4800: 2 * sr - 4800]
    assert _band_energy(speech, sr, 5000, 20000) < 1e-3 * _band_energy(speech, sr, 300, 3000)
    # Noise in the silence is 20 dB under the speech (within 1 dB); the speech is at the drawn level.
    def rms(z):
        return np.sqrt(np.mean(z.astype(np.float64) ** 2))

    assert abs(20 * np.log10(rms(speech) / rms(y[: sr // 2 - 4800])) - 20.0) < 1.0
    assert abs(20 * np.log10(rms(speech)) + 20.0) < 0.5
    y2, _ = R.apply_room(x, sr, np.random.default_rng(1), cfg)
    assert y.tobytes() == y2.tobytes()


def test_impulse_response_decays_at_the_drawn_rt60():
    sr = 16000
    h = R.impulse_response(np.random.default_rng(2), sr, 0.5, 6.0)
    assert h[0] == 1.0 and abs(10 * np.log10(1.0 / np.sum(h[1:] ** 2)) - 6.0) < 1e-6
    # Schroeder backward integration: -5 to -25 dB of the tail's decay extrapolated to 60 dB.
    edc = np.cumsum(h[1:][::-1] ** 2)[::-1]
    db = 10 * np.log10(edc / edc[0])
    t = np.arange(db.size) / sr
    sel = (db < -5) & (db > -25)
    slope = np.polyfit(t[sel], db[sel], 1)[0]
    assert abs(-60.0 / slope - 0.5) < 0.05


def test_coloured_noise_has_the_drawn_slope():
    n = 1 << 16
    for alpha in (0.0, 1.0, 2.0):
        x = R.coloured_noise(np.random.default_rng(3), n, alpha)
        f, p = signal.welch(x, 1.0, nperseg=4096)
        sel = (f > 0.005) & (f < 0.2)
        slope = np.polyfit(np.log(f[sel]), np.log(p[sel]), 1)[0]
        assert abs(slope + alpha) < 0.15, (alpha, slope)

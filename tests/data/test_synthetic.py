"""The synthetic corpus: layout, file formats, determinism, natural motion, style structure, speech timing,
and calibration of its feature statistics against the real dataset's."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import soundfile as sf
from omegaconf import OmegaConf
from scipy.ndimage import gaussian_filter1d

from pipeline.config import compose
from pipeline.data import synthetic as syn
from pipeline.data.speech_synth import plan_speech, synthesize_speech
from pipeline.data.zeggs_skeleton import standing_hips_height, zeggs_skeleton
from pipeline.errors import UserError
from pipeline.motion.bvh import bvh_to_local, read_bvh
from pipeline.motion.kinematics import fk

STYLES = ["Neutral", "Sad", "Speech"]
SECONDS = 5.0
FPS = 60.0


def _cfg(out: Path, styles=STYLES, takes: int = 2, seconds: float = SECONDS, extra=()):
    cfg = compose(["synth=ci"])
    cfg = OmegaConf.merge(cfg, OmegaConf.from_dotlist([
        f"paths.synthetic={out}", f"synth.takes_per_style={takes}", f"synth.take_seconds=[{seconds},{seconds}]",
        *extra]))
    cfg.data.styles = list(styles)
    return cfg


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "synthetic"
    syn.run(_cfg(out))
    return out


@pytest.fixture(scope="module")
def synth_cfg():
    return OmegaConf.to_container(compose(["synth=ci"]).synth, resolve=True)


def _world(path: Path):
    bvh = read_bvh(path)
    q, p = bvh_to_local(bvh)
    _, gp = fk(q, p, bvh.parents)
    return bvh, gp


def test_skeleton_names_and_parents_equal_the_official_definition(official_dir):
    spec = json.loads((official_dir / "processed_v1__data_definition.json").read_text())
    skel = zeggs_skeleton()
    assert list(skel.names) == spec["bone_names"]
    assert skel.parents.tolist() == spec["parents"]


def test_skeleton_has_human_proportions():
    skel = zeggs_skeleton(standing_hips_height(zeggs_skeleton(), 0.98))
    gq, gp = fk(np.tile([1.0, 0, 0, 0], (1, 75, 1)), skel.offsets[None], skel.parents)
    names = list(skel.names)
    y = lambda n: gp[0, names.index(n), 1]  # noqa: E731
    assert 165 < y("HeadEnd") < 180 and 135 < y("RightArm") < 150 and 85 < y("Hips") < 100
    assert gp[0, names.index("LeftHand"), 0] > 60 > -60 > gp[0, names.index("RightHand"), 0]  # T-pose, left = +x
    assert np.linalg.norm(skel.offsets[names.index("LeftForeArm")]) != np.linalg.norm(
        skel.offsets[names.index("RightForeArm")])  # slight asymmetry, as in captured skeletons


def test_layout_names_and_info_csv(corpus):
    info = pd.read_csv(corpus / "info.csv", dtype=str, keep_default_na=False)
    assert {"audio_filename", "anim_bvh", "style", "validation", "audio_duration", "anim_duration"} <= set(info.columns)
    assert len(info) == len(STYLES) * 2
    pattern = re.compile(r"^(\d{3})_([A-Za-z]+)_(\d+)_x_1_0$")
    for i, row in enumerate(info.itertuples(), start=1):
        stem = row.anim_bvh[:-4]
        m = pattern.match(stem)
        assert m and int(m.group(1)) == i and m.group(2) == row.style and row.audio_filename == stem + ".wav"
        assert (corpus / row.anim_bvh).is_file() and (corpus / row.audio_filename).is_file()
        assert row.anim_duration == "00:00:05:00"
    assert set(info.validation) == {"TRUE", "FALSE"}
    held = info[info.validation == "TRUE"]
    assert sorted(held["style"]) == sorted(STYLES)  # one held-out take in every style
    assert sorted(p.name for p in corpus.iterdir()) == sorted(
        [*info.anim_bvh, *info.audio_filename, "info.csv", "style_params.json"])


def test_bvh_reads_back_with_the_zeggs_layout(corpus):
    for path in sorted(corpus.glob("*.bvh")):
        bvh = read_bvh(path)
        assert len(bvh.names) == 75 and list(bvh.names) == list(zeggs_skeleton().names)
        assert abs(bvh.frame_time - 1 / 60) < 1e-6
        assert bvh.motion.shape == (int(SECONDS * FPS), 6 + 3 * 74)
        assert bvh.channels[0] == ["Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"]
        assert all(c == ["Zrotation", "Yrotation", "Xrotation"] for c in bvh.channels[1:])
        assert np.isfinite(bvh.motion).all()


def test_wav_is_48k_mono_16bit_and_as_long_as_the_motion(corpus):
    for path in sorted(corpus.glob("*.wav")):
        info = sf.info(path)
        assert (info.samplerate, info.channels, info.subtype) == (48000, 1, "PCM_16")
        assert abs(info.duration - SECONDS) < 1e-3
        x, _ = sf.read(path)
        assert 0.02 < np.sqrt(np.mean(x**2)) < 0.3 and np.abs(x).max() < 1.0


def test_same_params_give_byte_identical_files_and_another_seed_differs(corpus, tmp_path):
    """Also with the takes written by one process instead of the configured two (`synth.workers`)."""
    again = tmp_path / "again"
    syn.run(_cfg(again, extra=["synth.workers=1"]))
    assert sorted(p.name for p in corpus.iterdir()) == sorted(p.name for p in again.iterdir())
    for path in sorted(corpus.iterdir()):
        assert path.read_bytes() == (again / path.name).read_bytes(), path.name
    other = tmp_path / "other"
    cfg = _cfg(other, styles=["Neutral"], takes=2)
    cfg.seed = int(cfg.seed) + 1
    syn.run(cfg)
    name = "001_Neutral_0_x_1_0"
    assert (other / f"{name}.bvh").read_bytes() != (corpus / f"{name}.bvh").read_bytes()
    assert (other / f"{name}.wav").read_bytes() != (corpus / f"{name}.wav").read_bytes()


def test_motion_is_smooth_feet_planted_and_fingers_move(corpus):
    for path in sorted(corpus.glob("*.bvh")):
        bvh, gp = _world(path)
        step = np.linalg.norm(np.diff(gp, axis=0), axis=-1)         # cm per frame
        accel = np.linalg.norm(np.diff(gp, 2, axis=0), axis=-1)      # cm per frame^2
        assert step.max() < 6.0, (path.name, step.max())             # < 3.6 m/s even at a fingertip
        assert accel.max() < 3.0, (path.name, accel.max())
        feet = [bvh.names.index(n) for n in ("RightFoot", "LeftFoot", "RightToeBase", "LeftToeBase")]
        assert np.abs(gp[:, feet] - gp[:1, feet]).max() < 1e-3       # planted
        assert gp[:, feet, 1].min() > 1.0
        q, _ = bvh_to_local(bvh)
        fingers = [bvh.names.index(f"{s}Hand{f}2") for s in ("Right", "Left") for f in ("Index", "Pinky", "Thumb")]
        angle = 2 * np.degrees(np.arccos(np.clip(np.abs(np.sum(q[:, fingers] * q[:1, fingers], -1)), 0, 1)))
        assert (angle.max(axis=0) > 2.0).all(), path.name              # every finger moves


def test_oration_hands_are_above_the_shoulders_and_every_other_style(corpus):
    heights, shoulders = {}, {}
    for path in sorted(corpus.glob("*.bvh")):
        bvh, gp = _world(path)
        hands = [bvh.names.index("RightHand"), bvh.names.index("LeftHand")]
        style = path.stem.split("_")[1]
        heights.setdefault(style, []).append(gp[:, hands, 1].mean())
        shoulders.setdefault(style, []).append(
            gp[:, [bvh.names.index("RightArm"), bvh.names.index("LeftArm")], 1].mean())
    speech = min(heights.pop("Speech"))
    assert speech > max(shoulders["Speech"]) + 10.0
    assert speech > max(max(v) for v in heights.values()) + 30.0


def test_two_takes_of_a_style_differ(corpus):
    meta = json.loads((corpus / "style_params.json").read_text())
    a, b = meta["takes"]["001_Neutral_0_x_1_0"], meta["takes"]["002_Neutral_1_x_1_0"]
    assert a["params"] != b["params"]
    assert abs(a["params"]["hand_height"] - b["params"]["hand_height"]) < 15.0  # but stay the same style
    _, ga = _world(corpus / "001_Neutral_0_x_1_0.bvh")
    _, gb = _world(corpus / "002_Neutral_1_x_1_0.bvh")
    assert np.abs(ga - gb).mean() > 1.0


def test_style_params_json_holds_every_parameter_and_matches_the_motion(corpus):
    meta = json.loads((corpus / "style_params.json").read_text())
    assert set(meta["styles"]) == set(STYLES)
    for style in STYLES:
        assert set(syn.STYLE_KEYS) <= set(meta["styles"][style])
    info = pd.read_csv(corpus / "info.csv", dtype=str, keep_default_na=False)
    for row in info.itertuples():
        take = meta["takes"][row.anim_bvh[:-4]]
        assert take["style"] == row.style and take["validation"] == (row.validation == "TRUE")
        assert set(syn.STYLE_KEYS) <= set(take["params"])
        bvh, gp = _world(corpus / row.anim_bvh)
        hands = [bvh.names.index("RightHand"), bvh.names.index("LeftHand")]
        assert abs(gp[:, hands, 1].mean() - take["measured"]["hand_height"]) < 0.05
        # Hold height while speaking is what the parameter says (the hands drop in pauses, rise on strokes).
        assert abs(take["measured"]["hand_height"] - take["params"]["hand_height"]) < 12.0


def test_style_parameters_show_in_the_motion(tmp_path):
    """Across the 19 styles the measured hand height, spread and sway follow the generator's parameters."""
    cfg = _cfg(tmp_path / "all", styles=list(compose([]).data.styles), takes=2, seconds=8.0)
    synth = OmegaConf.to_container(cfg.synth, resolve=True)
    table = syn.style_table(synth, list(cfg.data.styles))
    skel = zeggs_skeleton(standing_hips_height(zeggs_skeleton(), synth["motion"]["knee_reach"]))
    rows = []
    for i, (style, params) in enumerate(table.items()):
        _, events = synthesize_speech(8.0, np.random.default_rng(i), 48000, synth["speech"])
        take = syn.generate_motion(skel, params, events, 480, FPS, synth["motion"], np.random.default_rng(100 + i))
        sway_speed = params["sway_amp"] * 2 * np.pi / params["sway_period"]
        rows.append((params["hand_height"], take.measured["hand_height"], params["hand_spread"],
                     take.measured["hand_spread"], sway_speed, take.measured["sway"]))
    r = np.array(rows)
    assert np.corrcoef(r[:, 0], r[:, 1])[0, 1] > 0.97
    assert np.corrcoef(r[:, 2], r[:, 3])[0, 1] > 0.9
    assert np.corrcoef(r[:, 4], r[:, 5])[0, 1] > 0.9


def _xcorr_peak(a: np.ndarray, b: np.ndarray, max_lag: int) -> int:
    """Lag (frames, either sign) at which b best follows a (normalised cross-correlation)."""
    a = (a - a.mean()) / a.std()
    b = (b - b.mean()) / b.std()
    lags = np.arange(-max_lag, max_lag + 1)
    scores = [np.mean(a[max(0, -k): a.size - max(0, k)] * b[max(0, k): b.size - max(0, -k)]) for k in lags]
    return int(lags[np.argmax(scores)])


def test_strokes_follow_stressed_syllables_by_the_configured_lag(synth_cfg):
    """Hits sit a fixed lag after stressed syllables, where the hands stop: the cross-correlation of the
    audio's onset envelope (rises of log energy) with the dips of the hand speed peaks at that lag."""
    skel = zeggs_skeleton(standing_hips_height(zeggs_skeleton(), synth_cfg["motion"]["knee_reach"]))
    params = syn.style_table(synth_cfg, ["Neutral"])["Neutral"]
    params.update(stroke_prob=1.0, sway_amp=0.0, sway_yaw=0.0, idle_amp=0.3)
    seconds, sr = 30.0, 48000
    wave, events = synthesize_speech(seconds, np.random.default_rng(5), sr, synth_cfg["speech"])
    hop = sr // 60
    frames = int(seconds * FPS)
    energy = np.log(np.sqrt(np.mean(wave[: frames * hop].reshape(frames, hop).astype(np.float64) ** 2, axis=1)) + 1e-4)
    onset_envelope = np.clip(np.diff(energy, prepend=energy[0]), 0.0, None)
    hands = [skel.names.index("RightHand"), skel.names.index("LeftHand")]
    for lag in (0.05, 0.25):
        motion = dict(synth_cfg["motion"], stroke_lag_s=lag)
        take = syn.generate_motion(skel, params, events, frames, FPS, motion, np.random.default_rng(9))
        _, gp = fk(take.quats, take.positions, skel.parents)
        speed = np.linalg.norm(np.gradient(gp[:, hands], axis=0), axis=-1).sum(axis=1)
        dips = np.clip(gaussian_filter1d(speed, 6.0) - speed, 0.0, None)
        assert abs(_xcorr_peak(onset_envelope, dips, 30) - lag * FPS) <= 1.0
        # Strokes only on stressed syllables, most of them; the hands (nearly) stop at every hit.
        stressed = np.round(events.onset[events.stress], 6)
        assert np.isin(np.round(take.strokes[:, 0] - lag, 6), stressed).all()
        assert len(take.strokes) >= 0.6 * stressed.size
        hit_frames = np.round(take.strokes[:, 0] * FPS).astype(int)
        dipped = []
        for h in hit_frames:
            others = np.abs(hit_frames[hit_frames != h] - h)
            w = int(min(12, 0.5 * others.min() if others.size else 12))
            if w >= 4 and w <= h < frames - w:
                before, after = speed[h - w:h - 2].max(), speed[h + 3:h + w + 1].max()
                dipped.append(speed[h - 2:h + 3].min() < 0.5 * min(before, after))
        assert np.mean(dipped) > 0.8, np.mean(dipped)


def test_speech_events_are_consistent(synth_cfg):
    ev = plan_speech(20.0, np.random.default_rng(3), synth_cfg["speech"])
    ends = ev.onset + ev.length
    assert (np.diff(ev.onset) > 0).all() and ends.max() <= 20.0 and ev.onset.min() > 0
    assert 0.2 < ev.stress.mean() < 0.6
    assert (ev.pauses[:, 1] > 0).all() and len(ev.phrases) >= 3
    # Nothing is spoken during a pause.
    for start, dur in ev.pauses:
        assert not ((ev.onset < start + dur) & (ends > start + 1e-9)).any()


def test_stressed_syllables_are_louder(synth_cfg):
    sr = 48000
    wave, ev = synthesize_speech(20.0, np.random.default_rng(4), sr, synth_cfg["speech"])
    rms = np.array([np.sqrt(np.mean(wave[int(o * sr):int((o + n) * sr)].astype(np.float64) ** 2))
                    for o, n in zip(ev.onset, ev.length)])
    db = 20 * np.log10(np.median(rms[ev.stress]) / np.median(rms[~ev.stress]))
    assert db > 0.6 * synth_cfg["speech"]["stress_gain_db"]
    # Voiced: energy mostly below 4 kHz with a fundamental in the configured range.
    spec = np.abs(np.fft.rfft(wave[int(ev.onset[0] * sr):int((ev.onset[0] + ev.length[0]) * sr)]))
    freqs = np.fft.rfftfreq(int(ev.length[0] * sr), 1 / sr)[: spec.size]
    assert spec[freqs < 4000].sum() > spec[freqs >= 4000].sum()


def test_unknown_style_and_missing_settings_are_user_errors(tmp_path):
    cfg = _cfg(tmp_path / "x", styles=["Neutral", "Jazzy"])
    with pytest.raises(UserError, match="Jazzy"):
        syn.run(cfg)
    assert not (tmp_path / "x").exists()  # nothing partial left behind
    stale = _cfg(tmp_path / "z")
    OmegaConf.set_struct(stale, False)
    del stale.synth.motion["loop_width"]
    with pytest.raises(UserError, match="loop_width"):
        syn.run(stale)
    empty = OmegaConf.create({"seed": 1, "synth": {}, "paths": {"synthetic": str(tmp_path / "y")},
                            "data": {"styles": ["Neutral"]}})
    with pytest.raises(UserError, match="synth"):
        syn.run(empty)


def test_block_standard_deviations_within_a_factor_two_of_the_real_data(official_dir, synth_cfg):
    """Per-block feature std (docs/features.md) of a corpus of all 19 styles against the real statistics."""
    from pipeline.motion.features import block_slices, extract

    real = np.load(official_dir / "processed_v1__stats.npz")["anim_input_std"]
    styles = list(compose([]).data.styles)
    table = syn.style_table(synth_cfg, styles)
    skel = zeggs_skeleton(standing_hips_height(zeggs_skeleton(), synth_cfg["motion"]["knee_reach"]))
    anims = []
    for i, style in enumerate(styles):
        params = syn.take_params(table[style], synth_cfg["jitter"], np.random.default_rng(i))
        _, events = synthesize_speech(8.0, np.random.default_rng(50 + i), 48000, synth_cfg["speech"])
        take = syn.generate_motion(skel, params, events, 480, FPS, synth_cfg["motion"], np.random.default_rng(i))
        anims.append(extract(take.quats, take.positions, skel.parents, skel.names, 1 / FPS).anim[2:-2])
    anim = np.concatenate(anims)
    for block, sl in block_slices(75).items():
        ratio = anim[:, sl].std() / real[sl][0]
        assert 0.5 < ratio < 2.0, (block, ratio)


def test_full_setting_is_the_size_of_the_real_dataset():
    """conf/synth/full.yaml: about 135 minutes over the 19 styles (docs/authors.md, "Data": 134.65 min)."""
    cfg = compose(["synth=full"])
    n_takes = len(cfg.data.styles) * cfg.synth.takes_per_style
    minutes = n_takes * float(np.mean(cfg.synth.take_seconds)) / 60.0
    assert abs(minutes - 135.0) < 5.0
    ci = compose([])
    ci_minutes = len(ci.data.styles) * ci.synth.takes_per_style * float(np.mean(ci.synth.take_seconds)) / 60.0
    assert ci_minutes < 30.0 and ci.synth.heldout_per_style >= 1


def _events(onset, consonant, length, stress):
    from pipeline.data.speech_synth import events_from_rows

    rows = [(o, n, c, s, i, 0, 0) for i, (o, c, n, s) in enumerate(zip(onset, consonant, length, stress))]
    return events_from_rows(rows, [[onset[0], onset[-1] + length[-1]]], 10.0)


def test_time_to_acoustic_moves_onsets_to_the_heard_onset_nearest_the_vowel():
    ev = _events([1.0, 2.0, 3.0, 4.0], [0.05, 0.05, 0.0, 0.05], [0.2, 0.2, 0.2, 0.2], [True, True, False, True])
    # Syllable 0: two heard onsets in its window, 1.06 is nearer its vowel (1.05) than 0.97;
    # syllable 1: the only onset is past its window (vowel + 0.1 s); syllable 2: unstressed, heard at 3.02;
    # syllable 3: heard before its start, inside window[0] = -0.05 s.
    found = np.array([0.97, 1.06, 2.2, 3.02, 3.96])
    out = syn.time_to_acoustic(ev, found, [-0.05, 0.1])
    np.testing.assert_allclose(out.onset, [1.06, 2.0, 3.02, 3.96])
    assert out.stress.tolist() == [True, False, False, True]
    np.testing.assert_allclose(out.heard, found)
    none = syn.time_to_acoustic(ev, np.array([]), [-0.05, 0.1])
    np.testing.assert_allclose(none.onset, ev.onset)
    assert not none.stress.any()


def test_acoustic_timing_puts_every_stroke_on_an_onset_the_detector_hears(synth_cfg):
    """With synth.timing=acoustic the hits sit (after the acoustic lag) exactly on onsets that librosa's
    detector finds in the take's own audio; with events timing most do not."""
    skel = zeggs_skeleton(standing_hips_height(zeggs_skeleton(), synth_cfg["motion"]["knee_reach"]))
    params = syn.style_table(synth_cfg, ["Neutral"])["Neutral"]
    formant = {**synth_cfg, "voice": "formant", "room": {**synth_cfg["room"], "enabled": True}}
    acoustic = {**formant, "timing": "acoustic", "take_seconds": [20.0, 20.0]}
    _, wave, events, take = syn.synthesize_take(skel, params, acoustic, 3, 1, FPS)
    found = syn.acoustic_onsets(wave, acoustic["sample_rate"], acoustic["acoustic_onset"])
    lag = acoustic["acoustic_onset"]["stroke_lag_s"]
    hits = take.strokes[:, 0] - lag
    assert hits.size >= 5
    assert np.min(np.abs(hits[:, None] - found[None]), axis=1).max() < 1e-9
    planned = {**formant, "timing": "events", "take_seconds": [20.0, 20.0]}
    _, wave0, events0, take0 = syn.synthesize_take(skel, params, planned, 3, 1, FPS)
    assert np.array_equal(wave, wave0)  # the timing changes the motion only
    off = np.min(np.abs(take0.strokes[:, 0, None] - planned["motion"]["stroke_lag_s"] - found[None]), axis=1)
    assert np.mean(off < 1e-6) < 0.5
    # The hands rest (between runs of strokes) on heard onsets too, where one lies between the two hits.
    t = np.arange(take.quats.shape[0]) / FPS
    rests = syn.beat_track(take.strokes, events, t, params, syn.motion_timing(acoustic)).rests[:, 0] - lag
    rests0 = syn.beat_track(take0.strokes, events0, t, params, planned["motion"]).rests[:, 0]
    rests0 = rests0 - planned["motion"]["stroke_lag_s"]
    on_heard = [np.mean(np.min(np.abs(r[:, None] - found[None]), axis=1) < 1e-6) for r in (rests, rests0)]
    assert rests.size >= 3 and on_heard[0] >= 0.7 and on_heard[0] > on_heard[1] + 0.3

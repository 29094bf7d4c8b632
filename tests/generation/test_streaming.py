"""Streaming generation (pipeline.generation.streaming): streamed poses equal the offline generator's for the
same audio, style and seed, for any chunk size, style changes mid-stream, resampled input and a calibrated
gain; the stated lookahead holds; the state stays bounded over a long stream."""
from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf

from pipeline import audio as audio_mod
from pipeline.errors import UserError
from pipeline.generation.streaming import StreamingGenerator, file_gain, loudness_gain, stream_styles

from tests.generation.conftest import write_speech

FIELDS = ("pose", "root_pos", "root_rot", "quats", "positions")
SEED, TEMP = 7, 1.0


def make_stream(gen, posteriors, sample_rate, gain, transitions=None, blend_seconds=1.0, calibrate=None):
    sched, rng = stream_styles(gen, posteriors, TEMP, SEED, None, transitions, blend_seconds, None, None, 0.0)
    return StreamingGenerator(gen, sched, gen.first_pose("example", posteriors), sample_rate, gain, calibrate,
                              float(gen.cfg.generate.blend_in_seconds), rng, TEMP)


def run_stream(sg, x, chunk, on_push=None):
    """Feed `x` in chunks of `chunk` samples; returns the concatenated fields."""
    outs = []
    for k, i in enumerate(range(0, len(x), chunk)):
        outs.append(sg.push(x[i: i + chunk]))
        if on_push is not None:
            on_push(k, sg)
    outs.append(sg.finish())
    assert [o.start for o in outs] == list(np.cumsum([0] + [o.n for o in outs[:-1]]))
    return {f: np.concatenate([getattr(o, f) for o in outs]) for f in FIELDS + ("style",)}


def assert_same(streamed, offline):
    """Equal to 1e-5 (relative to the value beyond 1: float32 rounding of matmuls over different row counts).

    The root position is a running sum of per-frame velocities (and world positions hang from it), so their
    rounding difference grows like a random walk: their tolerance grows with the square root of the length
    in seconds (1e-5 at 1 s, 7.7e-5 at 60 s)."""
    for f in FIELDS:
        ref = getattr(offline, f)
        assert streamed[f].shape == ref.shape, f
        tol = 1e-5 * max(1.0, np.sqrt(len(ref) / 60.0)) if f in ("root_pos", "positions") else 1e-5
        np.testing.assert_allclose(streamed[f], ref, rtol=1e-5, atol=tol, err_msg=f)


@pytest.fixture(params=["plain", "posture_anchor"])
def any_gen(request, gen, anchored_gen):
    """The tiny model, and the same with `generator.posture_anchor` (its stream adds the offset as offline)."""
    return gen if request.param == "plain" else anchored_gen


@pytest.mark.parametrize("chunk_ms,int16", [(10, True), (20, False), (45, True), (250, False), (1000, True)])
def test_stream_equals_offline_for_any_chunk_size(gen, ws, chunk_ms, int16):
    [offline] = gen.generate(ws.talk, ws.happy, temperature=TEMP, seed=SEED)
    x, sr = sf.read(str(ws.talk), dtype="int16" if int16 else "float32")
    post = [gen.posterior(ws.happy)]
    sg = make_stream(gen, post, sr, file_gain(str(ws.talk), gen.cfg.audio))
    out = run_stream(sg, x, int(sr * chunk_ms / 1000))
    assert_same(out, offline)
    assert np.abs(np.diff(offline.pose, axis=0)).max() > 1e-3  # the poses move: the check is not vacuous
    np.testing.assert_array_equal(out["style"], np.broadcast_to(offline.embedding, out["style"].shape))


def test_stream_resampled_and_stereo_input_equals_offline(any_gen, ws, tmp_path):
    gen = any_gen
    path = write_speech(tmp_path / "talk44.wav", 2.0, 5, sr=44100)
    x, sr = sf.read(str(path), dtype="float32")
    stereo = np.stack([x, x], axis=1)
    [offline] = gen.generate(path, ws.happy, temperature=TEMP, seed=SEED)
    sg = make_stream(gen, [gen.posterior(ws.happy)], sr, file_gain(str(path), gen.cfg.audio))
    assert sg.lookahead_ms > 287.5  # the streaming resampler's delay adds to the 16 kHz lookahead
    assert_same(run_stream(sg, stereo, 441 * 2), offline)


def test_scheduled_transition_equals_offline(any_gen, ws):
    gen = any_gen
    styles = [ws.happy, ws.sad]
    [offline] = gen.generate(ws.talk, styles, temperature=TEMP, seed=SEED, transitions=[0, 1.5], blend_seconds=0.5)
    x, sr = audio_mod.read_audio(ws.talk)
    sg = make_stream(gen, [gen.posterior(s) for s in styles], sr, file_gain(str(ws.talk), gen.cfg.audio),
                     transitions=[0, 1.5], blend_seconds=0.5)
    out = run_stream(sg, x, 320)
    assert_same(out, offline)
    np.testing.assert_allclose(out["style"], offline.embedding, atol=1e-6)


def test_live_style_change_equals_offline_transition(any_gen, ws):
    gen = any_gen
    x, sr = audio_mod.read_audio(ws.talk)
    sg = make_stream(gen, [gen.posterior(ws.happy)], sr, file_gain(str(ws.talk), gen.cfg.audio), blend_seconds=0.5)
    at = {}

    def change(k, s):
        if k == 60:  # 1.2 s into the audio: a live request, the earliest frame it can still reach
            at["frame"] = s.change_style(gen.posterior(ws.sad))
            with pytest.raises(UserError, match="too late"):
                s.change_style(np.zeros(s.style.dim, np.float32), at_frame=s.decoder.i)

    out = run_stream(sg, x, 320, change)
    frame = at["frame"]
    assert 0 < frame < len(out["pose"]) - 30
    [offline] = gen.generate(ws.talk, [ws.happy, ws.sad], temperature=TEMP, seed=SEED,
                             transitions=[0, frame / gen.fps], blend_seconds=0.5)
    assert_same(out, offline)


def test_calibrated_gain_equals_offline_with_that_gain(gen, ws):
    cfg = gen.cfg.audio
    sr = int(cfg.sample_rate)
    x = audio_mod.load_audio(ws.talk, sr)
    gain = loudness_gain(x[:sr], sr, float(cfg.loudness_lufs))
    assert abs(gain - file_gain(str(ws.talk), cfg)) > 1e-4  # a prefix measures another gain than the file
    sg = make_stream(gen, [gen.posterior(ws.happy)], sr, None, calibrate=1.0)
    out = run_stream(sg, x, 160)
    assert sg.audio.gain == pytest.approx(gain, rel=1e-12)
    plain = {**{k: cfg[k] for k in cfg}, "loudness_lufs": None}
    feats = audio_mod.speech_features((x.astype(np.float64) * gain).astype(np.float32), sr, plain, fps=gen.fps)
    [offline] = gen.generate(feats, ws.happy, temperature=TEMP, seed=SEED)
    assert_same(out, offline)


def test_lookahead_is_stated_and_holds(gen, ws):
    x, sr = audio_mod.read_audio(ws.talk)
    sg = make_stream(gen, [gen.posterior(ws.happy)], sr, 1.0)
    parts = sg.latency_parts_ms()
    # 16 kHz features: half an 800-sample window, one 200-sample hop, 15 frames of encoder context at 60 fps
    assert parts == pytest.approx({"stft_half_window": 25.0, "stft_hop": 12.5, "speech_encoder": 250.0,
                                   "resampler": 0.0})
    assert sg.lookahead_ms == pytest.approx(sum(parts.values()))
    late = []

    def check(k, s):
        t = s.samples_in / sr
        # every frame whose time is at least the lookahead before the audio's end is out, and no later one
        due = int(np.floor((t - s.lookahead_ms / 1e3) * gen.fps + 1e-9)) + 1
        late.append(s.frames_out - max(due, 0))

    run_stream(sg, x, 80, check)
    assert min(late) >= 0
    assert max(late) <= 1  # tight: frames come out no earlier than one frame before the bound


def test_long_stream_has_bounded_state_and_equals_offline(gen, ws, tmp_path):
    path = write_speech(tmp_path / "long.wav", 60.0, 9)
    x, sr = sf.read(str(path), dtype="int16")
    styles = [ws.happy, ws.sad, ws.happy]
    transitions = [0, 15, 40]
    [offline] = gen.generate(path, styles, temperature=TEMP, seed=SEED, transitions=transitions, blend_seconds=1.0)
    sg = make_stream(gen, [gen.posterior(s) for s in styles], sr, file_gain(str(path), gen.cfg.audio),
                     transitions=transitions, blend_seconds=1.0)
    sizes = {}

    def record(k, s):
        if k in (100, 550):  # 10 s in (before any change) and 55 s in (after both)
            sizes[k] = s.buffer_sizes()

    out = run_stream(sg, x, 1600, record)
    assert_same(out, offline)
    assert sizes[100]["styles"] == 3 and sizes[550]["styles"] == 1  # completed changes are dropped
    # samples: one chunk plus one STFT window; features: the encoder's context each side plus one chunk
    for at in (100, 550):
        assert sizes[at]["samples"] <= 1600 + 800 and sizes[at]["speech_features"] <= 2 * 15 + 7
        assert sizes[at]["stft_frames"] <= 2 and sizes[at]["blend_prefix"] <= 19


def test_long_stream_buffers_do_not_grow(gen, ws):
    """30 minutes of 20 ms chunks would be 90,000 pushes: over pushes 800-1,200 no buffer is larger than over
    pushes 100-500 (sizes vary with the frame/hop phase, so the maxima are compared)."""
    sr = 16000
    rng = np.random.default_rng(0)
    sg = make_stream(gen, [gen.posterior(ws.happy)], sr, 1.0, blend_seconds=0.5)
    early, late = {}, {}
    for k in range(1200):
        sg.push((0.1 * rng.standard_normal(320)).astype(np.float32))
        if k == 600:
            sg.change_style(gen.posterior(ws.sad))  # a live change leaves nothing behind once complete
        for lo, hi, acc in ((100, 500, early), (800, 1200, late)):
            if lo <= k < hi:
                for key, v in sg.buffer_sizes().items():
                    acc[key] = max(acc.get(key, 0), v)
    assert set(early) == set(late)
    assert all(late[key] <= early[key] for key in early), (early, late)
    assert late["samples"] <= 320 + 800 and late["speech_features"] <= 2 * 15 + 2
    assert sg.frames_out == pytest.approx(1200 * 0.02 * gen.fps - sg.lookahead_ms * gen.fps / 1e3, abs=2)


def test_misuse_is_a_user_error(gen, ws):
    sg = make_stream(gen, [gen.posterior(ws.happy)], 16000, 1.0)
    with pytest.raises(UserError, match="NaN"):
        sg.push(np.array([0.0, np.nan], np.float32))
    with pytest.raises(UserError, match="unsigned"):
        sg.push(np.zeros(16, np.uint8))
    with pytest.raises(UserError, match="shape"):
        sg.push(np.zeros((2, 2, 2), np.float32))
    sg.push(np.zeros(1600, np.float32))
    sg.finish()
    with pytest.raises(UserError, match="finished"):
        sg.push(np.zeros(16, np.float32))


def test_window_features_are_the_offline_stft_frames(gen):
    cfg = gen.cfg.audio
    x = np.random.default_rng(3).standard_normal(8000)
    full = audio_mod.stft_frame_features(x, cfg)
    # frames 2.. are the first whose 800-sample window lies inside the clip (centre 400 + 200 k)
    np.testing.assert_array_equal(audio_mod.window_features(x, 400, 35, cfg), full[2:37])
    with pytest.raises(ValueError, match="outside"):
        audio_mod.window_features(x, 200, 2, cfg)

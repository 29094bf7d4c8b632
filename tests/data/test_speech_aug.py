"""Channel augmentation of the speech features: a bounded smooth curve in dB per window, applied to the bands in
nepers of `pipeline.audio`'s scale with the energy recomputed as the features define it, drawn after every other
draw of the sampler, and the features of a real recording shifted as a real EQ would shift them."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.audio import speech_features
from pipeline.data.speech_aug import augment_channel, channel_curves, shift_channel
from pipeline.data.windows import WindowSampler, select_clips
from tests.model.test_windows import _indexed_store

CFG = {"gain_db": 3.0, "tilt_db": 12.0, "eq_db": 4.0, "eq_terms": 3}
AUDIO = {"sample_rate": 16000, "loudness_lufs": -20.0, "n_fft": 800, "hop_length": 200, "n_mels": 80,
         "fmin": 20.0, "fmax": 7600.0, "min_amplitude": 1.25e-8, "db_range": 158.06}
NEPER_PER_DB = math.log(10.0) / 20.0 / AUDIO["db_range"]


def test_curves_are_bounded_smooth_and_seeded():
    curves = channel_curves(500, 80, np.random.default_rng(3), **CFG)
    assert curves.shape == (500, 80)
    bound = CFG["gain_db"] + CFG["tilt_db"] / 2 + CFG["eq_db"] * CFG["eq_terms"]
    assert np.abs(curves).max() <= bound
    assert np.abs(curves).max() > 0.5 * bound  # the range is used, not a token shift
    # smooth: neighbouring bands differ by far less than the curve's span
    assert np.abs(np.diff(curves, axis=1)).max() < 0.1 * bound
    np.testing.assert_array_equal(curves, channel_curves(500, 80, np.random.default_rng(3), **CFG))
    flat = channel_curves(4, 80, np.random.default_rng(3), 0.0, 0.0, 0.0, 0)
    np.testing.assert_array_equal(flat, 0.0)


def test_shift_is_the_curve_in_feature_units_and_energy_follows():
    rng = np.random.default_rng(0)
    top = math.log(10.0) / 20.0
    mel = rng.uniform(0.3 * top, 0.7 * top, (5, 40, 80)).astype(np.float32)  # far from the floor at 0
    audio = np.concatenate([mel, np.linalg.norm(np.exp(mel), axis=-1, keepdims=True)], -1)
    out = augment_channel(audio, np.random.default_rng(7), CFG, AUDIO["db_range"])
    curves = channel_curves(5, 80, np.random.default_rng(7), **CFG)
    np.testing.assert_allclose(out[..., :80] - mel, np.broadcast_to(curves[:, None] * NEPER_PER_DB, mel.shape),
                               atol=1e-6)
    np.testing.assert_allclose(out[..., 80], np.linalg.norm(np.exp(out[..., :80].astype(np.float64)), axis=-1),
                               rtol=1e-6)  # the energy is still the bands' amplitude norm
    odd = audio.copy()
    odd[..., 80] *= 0.5  # an energy that is not the norm (time-resampled features): scaled by the same factor
    np.testing.assert_allclose(augment_channel(odd, np.random.default_rng(7), CFG, AUDIO["db_range"])[..., 80],
                               0.5 * out[..., 80], rtol=1e-6)
    assert out.dtype == np.float32
    floor = augment_channel(np.zeros((2, 3, 81), np.float32), np.random.default_rng(7), CFG, AUDIO["db_range"])
    assert floor[..., :80].min() == 0.0  # a band at the floor stays at or above it


def test_a_real_gain_change_is_what_the_shift_models():
    """A recording played 6 dB louder (no loudness normalisation) gives the features of the quiet one shifted by a
    flat 6.02 dB curve, energy included: the units and the energy rule are those of `pipeline.audio`."""
    sr = AUDIO["sample_rate"]
    t = np.arange(sr) / sr
    x = (0.05 * np.sin(2 * np.pi * 220 * t) * (1 + np.sin(2 * np.pi * 3 * t)) + 0.01 *
         np.random.default_rng(1).standard_normal(sr)).astype(np.float32)
    cfg = dict(AUDIO, loudness_lufs=None)
    fps = sr / AUDIO["hop_length"]  # the STFT frame rate: no resampling between the bands and the energy
    quiet, loud = speech_features(x, sr, cfg, fps=fps), speech_features(2 * x, sr, cfg, fps=fps)
    assert quiet[:, :80].min() > 0  # above the floor in every band: nothing clipped
    gain = np.full((1, 80), 20 * math.log10(2.0))
    np.testing.assert_allclose(shift_channel(quiet[None], gain, AUDIO["db_range"])[0], loud, atol=1e-5)


def test_sampler_draws_it_last():
    store = _indexed_store()
    clips = select_clips(store.clips, "train")
    store.audio = np.full((len(store.anim), 81), 0.05, np.float32)
    plain = WindowSampler(store, clips, 16, 32, 48, 0.1, 0.5).sample(8, np.random.default_rng(5))
    aug = WindowSampler(store, clips, 16, 32, 48, 0.1, 0.5, CFG, AUDIO["db_range"]).sample(8, np.random.default_rng(5))
    for key in ("pose", "root_pos", "root_rot", "style", "first_pose", "gaze_target"):
        np.testing.assert_array_equal(getattr(aug, key), getattr(plain, key))
    delta = aug.audio[..., :80] - plain.audio[..., :80]
    assert np.abs(delta).max() > 0
    # one curve per window, the same on every frame
    np.testing.assert_allclose(delta, np.broadcast_to(delta[:, :1], delta.shape), atol=1e-7)
    assert not np.allclose(delta[0], delta[1])  # each window its own


@pytest.mark.parametrize("bad", [{"gain_db": 3.0}, {"gain_db": -1.0, "tilt_db": 0, "eq_db": 0, "eq_terms": 0}])
def test_bad_settings_are_refused(bad):
    from pipeline.errors import UserError

    with pytest.raises(UserError, match="train.speech_aug"):
        WindowSampler(_indexed_store(), select_clips(_indexed_store().clips, "train"), 16, 32, 48, 0.0, 0.0, bad)


def test_the_augmentation_needs_the_features_db_range():
    store = _indexed_store()
    with pytest.raises(ValueError, match="db_range"):
        WindowSampler(store, select_clips(store.clips, "train"), 16, 32, 48, 0.0, 0.0, CFG)
    WindowSampler(store, select_clips(store.clips, "train"), 16, 32, 48, 0.0, 0.0)  # off: not needed


MASKED = dict(CFG, masks=2, mask_bands=12)


def test_band_masks_are_at_most_m_spans_of_at_most_f_bands_and_seeded():
    from pipeline.data.speech_aug import band_masks

    m = band_masks(2000, 80, np.random.default_rng(4), 2, 12)
    assert m.shape == (2000, 80) and m.dtype == bool
    assert m.sum(axis=1).max() <= 24
    assert m.sum(axis=1).max() >= 20  # wide spans are drawn, not only narrow ones
    assert (m.sum(axis=1) == 0).any()  # a width of 0 is drawn too (SpecAugment's f in [0, F])
    runs = np.diff(np.pad(m.astype(np.int8), ((0, 0), (1, 1))), axis=1).clip(min=0).sum(axis=1)
    assert runs.max() <= 2  # two spans at most (one where they overlap or touch)
    assert m[:, 0].any() and m[:, -1].any()  # every band can be masked, the edges included
    np.testing.assert_array_equal(m, band_masks(2000, 80, np.random.default_rng(4), 2, 12))
    assert not band_masks(5, 80, np.random.default_rng(4), 0, 12).any()


def test_masked_bands_hold_their_window_mean_and_energy_follows():
    from pipeline.data.speech_aug import band_masks, mask_bands

    rng = np.random.default_rng(2)
    mel = rng.uniform(0.0, 0.1, (6, 50, 80)).astype(np.float32)
    audio = np.concatenate([mel, np.linalg.norm(np.exp(mel), axis=-1, keepdims=True)], -1)
    masked = band_masks(6, 80, np.random.default_rng(9), 2, 12)
    assert masked.any()
    out = mask_bands(audio, masked)
    for b in range(6):
        keep = ~masked[b]
        np.testing.assert_array_equal(out[b, :, :80][:, keep], mel[b][:, keep])
        held = np.broadcast_to(mel[b][:, ~keep].mean(0), (50, (~keep).sum()))
        np.testing.assert_allclose(out[b, :, :80][:, ~keep], held, atol=1e-7)  # constant in time: no timing left
    np.testing.assert_allclose(out[..., 80], np.linalg.norm(np.exp(out[..., :80].astype(np.float64)), axis=-1),
                               rtol=1e-6)


def test_masks_are_drawn_after_the_curves_and_off_by_default():
    rng = np.random.default_rng(0)
    audio = rng.uniform(0.1, 0.5, (8, 40, 81)).astype(np.float32)
    plain = augment_channel(audio, np.random.default_rng(3), CFG, AUDIO["db_range"])
    zero = augment_channel(audio, np.random.default_rng(3), dict(CFG, masks=0, mask_bands=12), AUDIO["db_range"])
    np.testing.assert_array_equal(zero, plain)  # absent and 0 are the same run
    out = augment_channel(audio, np.random.default_rng(3), MASKED, AUDIO["db_range"])
    const = np.ptp(out[..., :80], axis=1) == 0
    changed = (out[..., :80] != plain[..., :80]).any(axis=1)
    np.testing.assert_array_equal(changed, const & changed)  # what changed is what the masks hold constant
    assert changed.any()


@pytest.mark.parametrize("bad, match", [(dict(CFG, mask=2), "unknown mask"),
                                        (dict(CFG, masks=1.5, mask_bands=8), "masks must be .* whole"),
                                        (dict(CFG, masks=2, mask_bands=-1), "mask_bands must be")])
def test_bad_mask_settings_are_refused(bad, match):
    from pipeline.data.speech_aug import check_settings
    from pipeline.errors import UserError

    with pytest.raises(UserError, match=match):
        check_settings(bad)

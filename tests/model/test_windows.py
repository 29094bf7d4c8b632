"""Window sampler: windows and style examples stay inside one clip, the example contains the window,
speed augmentation resamples time and scales velocities, foreign first poses come from other takes,
and the same seed gives the same batch."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.data.windows import FeatureStore, WindowSampler, select_clips
from pipeline.errors import UserError
from pipeline.motion.features import block_slices, input_dim

J = 2


def _indexed_store() -> FeatureStore:
    """Column lpos[0] holds the global frame index, lvel is all ones: positions are readable."""
    lengths = [300, 520, 410, 200]
    n = sum(lengths)
    anim = np.zeros((n, input_dim(J)), np.float32)
    sl = block_slices(J)
    anim[:, sl["lpos"].start] = np.arange(n)
    anim[:, sl["lvel"]] = 1.0
    starts = np.cumsum([0] + lengths)
    clips = pd.DataFrame({"clip": list("abcd"), "take": ["t0", "t1", "t2", "t2m"], "style": ["A", "B", "Speech", "A"],
                          "mirror": False, "speed": 1.0, "start": starts[:-1], "stop": starts[1:],
                          "split": ["train", "train", "train", "heldout"]})
    rot = np.tile(np.array([1.0, 0, 0, 0], np.float32), (n, 1))
    return FeatureStore(anim=anim, audio=np.arange(n, dtype=np.float32)[:, None].repeat(3, 1),
                        root_pos=np.zeros((n, 3), np.float32),
                        root_rot=rot, clips=clips, skeleton={"parents": [-1, 0]}, stats={})


def _check(batch, store, clips, window, speed):
    col = block_slices(J)["lpos"].start
    frames = batch.pose[..., col]
    steps = np.diff(frames, axis=1)
    assert np.allclose(steps, speed, atol=1e-3)
    assert np.allclose(batch.audio[..., 0], frames, atol=1e-2)
    for b in range(len(frames)):
        first, last = frames[b, 0], frames[b, -1]
        clip = clips[(clips.start <= first) & (first < clips.stop)].iloc[0]
        assert last <= clip.stop - 1
        m = batch.style_lengths[b]
        ex = batch.style[b, :m, col]
        assert ex.min() >= clip.start and ex.max() <= clip.stop - 1  # never crosses into another clip
        assert ex.min() <= first + 1e-3 and ex.max() >= last - 1e-3  # contains the target window
        assert (batch.style[b, m:] == 0).all()
    assert np.allclose(batch.pose[..., block_slices(J)["lvel"]], speed)


def test_windows_and_examples_follow_the_rules():
    store = _indexed_store()
    clips = select_clips(store.clips, "train")
    assert list(clips["clip"]) == ["a", "b", "c"]
    sampler = WindowSampler(store, clips, window=64, style_min=128, style_max=256)
    rng = np.random.default_rng(0)
    lengths = set()
    for _ in range(20):
        batch = sampler.sample(8, rng)
        assert batch.speed == 1.0 and batch.pose.shape == (8, 64, store.anim.shape[1] - 3)
        _check(batch, store, clips, 64, 1.0)
        lengths.add(int(batch.style_lengths.max()))
        assert all(x % 2 == 0 for x in batch.style_lengths)
        assert np.array_equal(batch.first_pose, batch.pose[:, 0])
    assert min(lengths) >= 128 and max(lengths) <= 256 and len(lengths) > 3


def test_speed_augmentation_and_foreign_first_pose():
    store = _indexed_store()
    clips = select_clips(store.clips, "train", exclude_styles=["Speech"])
    assert list(clips["clip"]) == ["a", "b"]
    sampler = WindowSampler(store, clips, window=64, style_min=128, style_max=128, speed_aug=0.1, other_start_prob=1.0)
    rng = np.random.default_rng(1)
    speeds = []
    col = block_slices(J)["lpos"].start
    for _ in range(10):
        batch = sampler.sample(6, rng)
        speeds.append(batch.speed)
        _check(batch, store, clips, 64, batch.speed)
        for b in range(6):
            f = batch.first_pose[b, col]
            mine = clips[(clips.start <= batch.pose[b, 0, col]) & (batch.pose[b, 0, col] < clips.stop)]["take"].iloc[0]
            theirs = clips[(clips.start <= f) & (f < clips.stop)]["take"].iloc[0]
            assert mine != theirs
    assert 0.9 <= min(speeds) < max(speeds) <= 1.1


def test_same_seed_same_batch_and_short_clips_are_a_user_error():
    store = _indexed_store()
    clips = select_clips(store.clips, "train")
    sampler = WindowSampler(store, clips, 64, 128, 256, speed_aug=0.1, other_start_prob=0.5)
    a = sampler.sample(4, np.random.default_rng(7))
    b = sampler.sample(4, np.random.default_rng(7))
    assert all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("pose", "style", "first_pose", "audio"))
    with pytest.raises(UserError, match="long enough"):
        WindowSampler(store, clips, 600, 600, 600)

"""Training windows from the features stage: target windows, style examples and speed augmentation.

Sampling rules (paper section 4, docs/authors.md, "Training"): a target window of `window` frames from one clip
(a take, mirrored or not), uniformly over all valid positions; a style example from the same clip, of
even length drawn in [style_min, style_max] (once per batch), containing the target window and never
crossing the clip's ends; one speed factor per batch, uniform in [1 - speed_aug, 1 + speed_aug], applied
by resampling motion and audio features in time (velocities scaled with it); and, with probability
`other_start_prob`, a first pose taken from another take (docs/findings.md, against the posture
shortcut). All draws come from the numpy Generator passed in.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from pipeline.data.speech_aug import augment_channel, check_settings
from pipeline.errors import UserError
from pipeline.motion import rotations as rot
from pipeline.motion.features import block_slices, output_dim

FILES = ("anim.npy", "audio.npy", "root_pos.npy", "root_rot.npy", "clips.csv", "skeleton.json", "stats.npz")


@dataclass
class FeatureStore:
    """The features stage's arrays (memory-mapped), clip table, skeleton and statistics."""

    anim: np.ndarray
    audio: np.ndarray
    root_pos: np.ndarray
    root_rot: np.ndarray
    clips: pd.DataFrame
    skeleton: dict
    stats: dict[str, np.ndarray]

    @property
    def n_joints(self) -> int:
        """Joints of the skeleton."""
        return len(self.skeleton["parents"])


def load_features(folder: str | Path) -> FeatureStore:
    """Open `data/processed/features/` (UserError naming the first missing or inconsistent file)."""
    folder = Path(folder)
    for name in FILES:
        if not (folder / name).exists():
            raise UserError("missing (run the features stage first)", folder / name)
    arrays = {k: np.load(folder / f"{k}.npy", mmap_mode="r") for k in ("anim", "audio", "root_pos", "root_rot")}
    frames = {k: len(v) for k, v in arrays.items()}
    if len(set(frames.values())) != 1:
        raise UserError(f"feature arrays disagree on the frame count: {frames}", folder)
    clips = pd.read_csv(folder / "clips.csv")
    missing = {"clip", "take", "style", "start", "stop", "split"} - set(clips.columns)
    if missing:
        raise UserError(f"missing columns {sorted(missing)}", folder / "clips.csv")
    if len(clips) and (clips["stop"].max() > frames["anim"] or (clips["start"] >= clips["stop"]).any()):
        raise UserError("clip frame ranges fall outside anim.npy", folder / "clips.csv")
    skeleton = json.loads((folder / "skeleton.json").read_text())
    with np.load(folder / "stats.npz") as z:
        stats = {k: np.asarray(z[k]) for k in z.files}
    store = FeatureStore(clips=clips, skeleton=skeleton, stats=stats, **arrays)
    if arrays["anim"].shape[1] != output_dim(store.n_joints) + 3:
        raise UserError(f"anim has {arrays['anim'].shape[1]} columns, {output_dim(store.n_joints) + 3} expected "
                        f"for {store.n_joints} joints", folder / "anim.npy")
    return store


def select_clips(clips: pd.DataFrame, split: str, exclude_styles: Sequence[str] = ()) -> pd.DataFrame:
    """Clips of one split (`train` / `heldout`) without the excluded styles."""
    keep = (clips["split"] == split) & ~clips["style"].isin(list(exclude_styles))
    return clips[keep].reset_index(drop=True)


@dataclass
class Batch:
    """One training batch (numpy, float32): targets, conditioning and the (possibly foreign) first pose."""

    audio: np.ndarray         # (B, T, 81)
    pose: np.ndarray          # (B, T, 15J+6) target pose states
    root_pos: np.ndarray      # (B, T, 3)
    root_rot: np.ndarray      # (B, T, 4)
    gaze_target: np.ndarray   # (B, 3) world target facing point
    style: np.ndarray         # (B, M, 15J+9) style example (gaze block still present; the model zeroes it)
    style_lengths: np.ndarray  # (B,)
    first_pose: np.ndarray    # (B, 15J+6)
    speed: float


class WindowSampler:
    """Draws batches of windows from a set of clips."""

    def __init__(self, store: FeatureStore, clips: pd.DataFrame, window: int, style_min: int, style_max: int,
                 speed_aug: float = 0.0, other_start_prob: float = 0.0,
                 speech_aug: Mapping[str, float] | None = None, db_range: float | None = None) -> None:
        if style_min > style_max or style_min < window:
            raise UserError(f"need window <= style_min <= style_max, got {window}, {style_min}, {style_max}")
        self.store, self.window = store, window
        self.style_min, self.style_max = style_min, style_max
        self.speed_aug, self.other_start_prob = speed_aug, other_start_prob
        self.speech_aug, self.db_range = check_settings(speech_aug), db_range
        if self.speech_aug and db_range is None:
            raise ValueError("speech_aug needs the speech features' db_range (audio.db_range)")
        # Longest source span a window may need (fastest playback).
        need = math.ceil((window - 1) * (1 + speed_aug)) + 2
        lengths = (clips["stop"] - clips["start"]).to_numpy()
        self.clips = clips[lengths >= need].reset_index(drop=True)
        if self.clips.empty:
            raise UserError(f"no clip is long enough for a {window}-frame window ({need} frames with speed "
                            f"augmentation); longest is {int(lengths.max()) if len(lengths) else 0}")
        self.starts = self.clips["start"].to_numpy()
        self.stops = self.clips["stop"].to_numpy()
        self.takes = self.clips["take"].to_numpy()
        slices = block_slices(store.n_joints)
        self.vel_cols = np.concatenate([np.arange(sl.start, sl.stop) for k, sl in slices.items()
                                        if k in ("root_vel", "root_vrt", "lvel", "lvrt")])
        self.out_dim = output_dim(store.n_joints)

    def _gather(self, src: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """Linear interpolation of rows of `src` at fractional frame positions `pos` (any shape)."""
        lo = np.floor(pos).astype(np.int64)
        frac = (pos - lo).astype(np.float32)[..., None]
        a = np.asarray(src[lo.ravel()]).reshape(pos.shape + (-1,))  # fancy indexing: a fresh array
        if not frac.any():
            return a.astype(np.float32, copy=False)
        b = np.asarray(src[np.minimum(lo + 1, len(src) - 1).ravel()]).reshape(pos.shape + (-1,))
        if a.dtype != np.float32 or b.dtype != np.float32:
            return ((1 - frac) * a + frac * b).astype(np.float32)
        # (1 - frac) a + frac b in place: the same products and sum, without three temporaries of the
        # (B, M, 1134) style example
        a *= 1 - frac
        b *= frac
        a += b
        return a

    def _anim(self, pos: np.ndarray, speed: float) -> np.ndarray:
        anim = self._gather(self.store.anim, pos)
        if speed != 1.0:
            anim[..., self.vel_cols] *= speed  # played faster: velocities grow by the same factor
        return anim

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        """Draw one batch (all random choices from `rng`)."""
        w = self.window
        speed = float(rng.uniform(1 - self.speed_aug, 1 + self.speed_aug)) if self.speed_aug > 0 else 1.0
        style_len = 2 * int(rng.integers(self.style_min // 2, self.style_max // 2 + 1))
        span = lambda n: (n - 1) * speed  # noqa: E731  source frames covered by n output frames

        # Clip choice proportional to its number of window positions (uniform over positions).
        room = np.floor((self.stops - 1 - self.starts) - span(w)) + 1  # integer first frames per clip
        ci = rng.choice(len(room), size=batch_size, p=room / room.sum())
        start, stop = self.starts[ci], self.stops[ci]
        t0 = start + np.floor(rng.uniform(0, 1, batch_size) * room[ci])
        steps = np.arange(w) * speed
        pos = t0[:, None] + steps[None]

        # Style example: as long as the clip allows, containing [t0, t0 + span(w)], inside the clip.
        m = np.minimum(style_len, np.floor((stop - 1 - start) / speed).astype(np.int64) + 1)
        m = np.maximum(m, w)
        lo = np.maximum(start, t0 + span(w) - span(m))
        hi = np.minimum(t0, stop - 1 - span(m))
        a, b = np.ceil(lo), np.floor(hi)
        s0 = np.where(b >= a, a + np.floor(rng.uniform(0, 1, batch_size) * (b - a + 1)), lo)
        mmax = int(m.max())
        spos = s0[:, None] + np.arange(mmax)[None] * speed
        spos = np.minimum(spos, (stop - 1)[:, None])  # padded tail (masked by style_lengths)
        style = self._anim(spos, speed)
        style[np.arange(mmax)[None] >= m[:, None]] = 0.0

        anim = self._anim(pos, speed)
        root_pos = self._gather(self.store.root_pos, pos)
        root_rot = rot.quat_normalize(self._gather(self.store.root_rot, pos)).astype(np.float32)
        gaze_target = root_pos[:, 0] + rot.quat_rotate(root_rot[:, 0], anim[:, 0, self.out_dim:])
        first = anim[:, 0, : self.out_dim].copy()
        swap = rng.uniform(0, 1, batch_size) < self.other_start_prob
        for b in np.flatnonzero(swap):
            others = np.flatnonzero(self.takes != self.takes[ci[b]])
            if len(others):
                k = int(rng.choice(others))
                first[b] = self.store.anim[int(rng.integers(self.starts[k], self.stops[k])), : self.out_dim]
        audio = self._gather(self.store.audio, pos)
        if self.speech_aug:  # drawn last: the other draws are those of a run without it
            audio = augment_channel(audio, rng, self.speech_aug, self.db_range)
        return Batch(audio=audio, pose=anim[..., : self.out_dim], root_pos=root_pos,
                     root_rot=root_rot, gaze_target=gaze_target.astype(np.float32), style=style,
                     style_lengths=m.astype(np.int64), first_pose=first, speed=speed)

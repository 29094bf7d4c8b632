"""Procedural takes through the real feature extraction, shared by the model tests."""
from __future__ import annotations

import numpy as np

from pipeline.motion import features
from pipeline.motion import rotations as rot

NAMES = ["Hips", "Spine", "Spine1", "Spine2", "Neck", "Head"]
PARENTS = [-1, 0, 1, 2, 3, 4]
SMALL = {"n_joints": 6, "audio_dim": 5,
         "speech": {"hidden_dim": 8, "output_dim": 8, "kernel_size": 5, "dropout": 0.1},
         "style": {"hidden_dim": 16, "embedding_dim": 4, "heads": 2, "conv_dropout": 0.1, "attn_dropout": 0.1},
         "generator": {"hidden_dim": 16, "layers": 2, "init_hidden_dim": 16}}


def walking_take(frames: int = 90, seed: int = 0) -> features.Features:
    """A hips track that walks and turns, with wobbling joints, through the real feature extraction."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / 60.0
    yaw = 0.8 * np.sin(1.3 * t) + 0.5 * t
    quats = rot.quat_from_angle_axis(0.1 * rng.standard_normal((frames, 6, 3)).cumsum(0) / 10)
    quats[:, 0] = rot.quat_from_yaw(yaw)
    pos = np.tile(np.array([[0, 95, 0], [0, 10, 0], [0, 10, 0], [0, 10, 0], [0, 15, 0], [0, 10, 0]], float),
                  (frames, 1, 1))
    pos[:, 0] = np.stack([30 * np.sin(0.7 * t), 95 + np.sin(t), 40 * t], -1)
    return features.extract(quats, pos, PARENTS, NAMES, 1 / 60)


def styled_take(frames: int, style: int, seed: int) -> tuple[features.Features, np.ndarray]:
    """A take whose spine sway amplitude and speed depend on the style, with speech-like audio features."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / 60.0
    amp = 0.1 + 0.15 * style
    euler = np.zeros((frames, 6, 3))
    euler[:, 1:4, 2] = amp * np.sin((1.0 + style) * t + rng.uniform(0, 6))[:, None]
    euler[:, 4, 0] = 0.2 * np.sin(3.0 * t + rng.uniform(0, 6))
    quats = rot.quat_from_angle_axis(euler)
    quats[:, 0] = rot.quat_from_yaw(0.1 * np.sin(0.5 * t))
    pos = np.tile(np.array([[0, 95, 0], [0, 10, 0], [0, 10, 0], [0, 10, 0], [0, 15, 0], [0, 10, 0]], float),
                  (frames, 1, 1))
    pos[:, 0, 0] = 3 * np.sin(0.4 * t)
    feats = features.extract(quats, pos, PARENTS, NAMES, 1 / 60)
    audio = rng.uniform(0, 1, (frames, 81)).astype(np.float32) * 0.1
    audio[:, :40] += (np.sin(3.0 * t) > 0)[:, None] * 0.5
    return feats, audio


def make_features_dir(folder, styles=("Happy", "Sad", "Speech"), takes_per_style=2, frames=360, heldout_per_style=1):
    """A features-stage output folder (the ARCHITECTURE.md contract) for the 6-joint skeleton."""
    import json

    import pandas as pd

    from pipeline.data.featurize import CLIP_COLUMNS, compute_stats, frame_mask

    folder.mkdir(parents=True, exist_ok=True)
    anims, audios, rpos, rrot, rows = [], [], [], [], []
    start, seed = 0, 0
    for si, style in enumerate(styles):
        for k in range(takes_per_style + heldout_per_style):
            f, a = styled_take(frames, si, seed)
            seed += 1
            take = f"{seed:03d}_{style}_{k}_x_1_0"
            rows.append({"clip": take, "take": take, "style": style, "mirror": False, "speed": 1.0, "start": start,
                         "stop": start + frames, "split": "train" if k < takes_per_style else "heldout"})
            start += frames
            anims.append(f.anim.astype(np.float32))
            audios.append(a)
            rpos.append(f.root_pos.astype(np.float32))
            rrot.append(f.root_rot.astype(np.float32))
    table = pd.DataFrame(rows)[CLIP_COLUMNS]
    anim, audio = np.concatenate(anims), np.concatenate(audios)
    stats = compute_stats(anim, audio, frame_mask(table, len(anim), 2, (table["split"] == "train").to_numpy()), 6)
    np.save(folder / "anim.npy", anim)
    np.save(folder / "audio.npy", audio)
    np.save(folder / "root_pos.npy", np.concatenate(rpos))
    np.save(folder / "root_rot.npy", np.concatenate(rrot))
    table.to_csv(folder / "clips.csv", index=False)
    (folder / "skeleton.json").write_text(json.dumps({"names": NAMES, "parents": PARENTS,
                                                      "offsets": [[0, 95, 0]] + [[0, 10, 0]] * 5, "fps": 60.0}))
    np.savez(folder / "stats.npz", **stats)
    return folder

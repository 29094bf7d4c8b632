"""Fixtures for the generation tests: a tiny random-weight checkpoint, style clips and speech on a
10-joint skeleton that has the joints the feature layer needs (Spine2, Head)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import soundfile as sf
import torch
from omegaconf import OmegaConf

from pipeline import audio as audio_mod
from pipeline.config import compose
from pipeline.data.featurize import compute_stats
from pipeline.generation.style import build_label_table
from pipeline.model.zeggs import build_model
from pipeline.motion import bvh as bvh_mod
from pipeline.motion import rotations as R
from pipeline.motion.features import extract

NAMES = ["Hips", "Spine", "Spine1", "Spine2", "Neck", "Head", "LeftArm", "LeftHand", "RightArm", "RightHand"]
PARENTS = np.array([-1, 0, 1, 2, 3, 4, 3, 6, 3, 8])
OFFSETS = np.array([[0, 100, 0], [0, 10, 0], [0, 10, 0], [0, 10, 0], [0, 15, 0], [0, 10, 2],
                    [15, 5, 0], [25, 0, 0], [-15, 5, 0], [-25, 0, 0]], dtype=float)
END_SITES = {5: np.array([0.0, 8.0, 0.0]), 7: np.array([10.0, 0, 0]), 9: np.array([-10.0, 0, 0])}
TINY = {"speech": {"hidden_dim": 16, "output_dim": 16, "kernel_size": 31, "dropout": 0.1},
        "style": {"hidden_dim": 32, "embedding_dim": 8, "heads": 2, "conv_dropout": 0.1, "attn_dropout": 0.1,
                  "kernel_size": 3},
        "generator": {"hidden_dim": 48, "layers": 2, "init_hidden_dim": 32}}
STYLES = {"Happy": (35.0, 1.2), "Sad": (8.0, 0.4), "Speech": (20.0, 0.8)}


def take(frames: int, seed: int, amp: float = 25.0, freq: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Smooth random joint rotations with a slowly wandering, turning root."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / 60.0
    f = freq * rng.uniform(0.5, 1.5, size=(len(NAMES), 3))
    phase = rng.uniform(0, 2 * np.pi, size=(len(NAMES), 3))
    euler = amp * np.sin(2 * np.pi * f[None] * t[:, None, None] + phase[None])
    euler[:, 0, 1] += 30.0 * np.sin(0.5 * t) + rng.uniform(-90, 90)
    quats = R.quat_from_euler(euler, "ZYX")
    pos = np.broadcast_to(OFFSETS, (frames, len(NAMES), 3)).copy()
    pos[:, 0] += np.stack([20 * np.sin(0.3 * t) + 50, 2 * np.sin(3 * t), 10 * t - 30], axis=-1)
    return quats, pos


def write_take(path: Path, frames: int, seed: int, amp: float = 25.0, freq: float = 1.0,
               names: list[str] | None = None, fps: float = 60.0) -> Path:
    """Write a take as a ZEGGS-layout BVH."""
    q, p = take(frames, seed, amp, freq)
    bvh_mod.write_bvh(path, bvh_mod.local_to_bvh(names or NAMES, PARENTS, OFFSETS, q, p, 1.0 / fps,
                                                 end_sites=END_SITES))
    return path


def write_speech(path: Path, seconds: float, seed: int, sr: int = 16000) -> Path:
    """Syllable-like noise bursts at a few Hz (a stand-in for speech)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * sr)) / sr
    env = np.clip(np.sin(2 * np.pi * rng.uniform(2, 5) * t), 0, None) ** 2
    x = 0.3 * env * (np.sin(2 * np.pi * 180 * t) + 0.3 * rng.standard_normal(t.size))
    sf.write(str(path), x.astype(np.float32), sr, subtype="PCM_16")
    return path


def settings() -> dict:
    """The `audio` and `features` settings a checkpoint carries: those of conf/ (as training stores them)."""
    cfg = compose()
    return {"audio": OmegaConf.to_container(cfg.audio), "features": OmegaConf.to_container(cfg.features)}


def save_checkpoint(path: Path, model, layout: str = "architecture") -> Path:
    """A checkpoint as docs/ARCHITECTURE.md describes it, or as pipeline.model.training writes it ("train")."""
    path.parent.mkdir(parents=True, exist_ok=True)
    skeleton = {"names": list(NAMES), "parents": PARENTS.tolist(), "offsets": OFFSETS.tolist()}
    if layout == "architecture":
        ckpt = {"model": model.state_dict(), "skeleton": skeleton, "iteration": 0,
                "model_cfg": {**TINY, "n_joints": len(NAMES), "audio_dim": 81, "dt": 1.0 / 60.0}}
    else:
        ckpt = {"model": model.state_dict(), "iteration": 0, "model_config": dict(TINY), "n_joints": len(NAMES),
                "audio_dim": 81, "dt": 1.0 / 60.0, "skeleton": {**skeleton, "fps": 60.0}}
    torch.save({**ckpt, **settings()}, path)
    return path


@pytest.fixture(scope="session", autouse=True)
def one_thread():
    """The tiny model is latency bound: one thread is fastest and immune to a busy machine."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@dataclass
class Workspace:
    root: Path
    checkpoint: Path
    model: object
    happy: Path
    sad: Path
    short: Path
    alien: Path
    talk: Path
    garbage_bvh: Path
    garbage_wav: Path
    labels: Path
    anim: np.ndarray
    clips: pd.DataFrame


@pytest.fixture(scope="session")
def ws(tmp_path_factory) -> Workspace:
    """A tiny trained-looking model (random weights, real statistics) with inputs around it."""
    root = tmp_path_factory.mktemp("gen")
    cfg = compose()
    torch.manual_seed(0)
    model = build_model(TINY, n_joints=len(NAMES), audio_dim=81).eval()
    talk = write_speech(root / "talk.wav", 3.0, 0)
    # "training" takes: features and statistics of the corpus the tiny model pretends to know
    anims, rows, start = [], [], 0
    for k, (style, (amp, freq)) in enumerate(sorted(STYLES.items())):
        for j in range(2):
            q, p = take(300, 10 * k + j, amp, freq)
            a = extract(q, p, PARENTS, NAMES, 1 / 60).anim.astype(np.float32)
            anims.append(a)
            rows.append({"clip": f"{style}_{j}", "take": f"{style}_{j}", "style": style, "mirror": False,
                         "speed": 1.0, "start": start, "stop": start + len(a), "split": "train"})
            start += len(a)
    anim = np.concatenate(anims)
    speech = audio_mod.file_features(talk, cfg.audio, fps=60.0)
    speech = np.resize(speech, (len(anim), speech.shape[1]))
    stats = compute_stats(anim, speech, np.ones(len(anim), bool), len(NAMES))
    model.set_stats(stats)
    ckpt = save_checkpoint(root / "models" / "all" / "checkpoint.pt", model)
    clips = pd.DataFrame(rows)
    labels = root / "models" / "all" / "style_labels.npz"
    build_label_table(model, anim, clips, window=150).save(labels)
    garbage_bvh = root / "garbage.bvh"
    garbage_bvh.write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0\n")
    garbage_wav = root / "garbage.wav"
    garbage_wav.write_bytes(b"RIFF\x00\x00not really a wave file at all")
    alien_names = NAMES[:6] + ["LArm", "LHand", "RArm", "RHand"]
    return Workspace(
        root=root, checkpoint=ckpt, model=model,
        happy=write_take(root / "happy.bvh", 200, 1, *STYLES["Happy"]),
        sad=write_take(root / "sad.bvh", 180, 2, *STYLES["Sad"]),
        short=write_take(root / "short.bvh", 60, 3),
        alien=write_take(root / "alien.bvh", 200, 4, names=alien_names),
        talk=talk, garbage_bvh=garbage_bvh, garbage_wav=garbage_wav, labels=labels, anim=anim, clips=clips)


@pytest.fixture(scope="session")
def gen(ws):
    """A Generator on the tiny checkpoint."""
    from pipeline.generation.generator import Generator, generate_options

    return Generator(None, generate_options([f"checkpoint={ws.checkpoint}"]))


def anchored_generator(folder: Path, ws: Workspace, anchor: bool = True, first_pose: str = "example"):
    """A Generator on the tiny model with `generator.posture_anchor` set (weights jittered off zero-init)."""
    from pipeline.generation.generator import Generator, generate_options

    torch.manual_seed(0)
    model = build_model({**TINY, "generator": {**TINY["generator"], "posture_anchor": anchor}},
                        n_joints=len(NAMES), audio_dim=81).eval()
    model.load_state_dict(ws.model.state_dict())
    with torch.no_grad():
        for p in model.generator.parameters():
            p.add_(0.05 * torch.randn_like(p))
    ckpt = save_checkpoint(folder / "checkpoint.pt", model)
    blob = torch.load(ckpt, weights_only=True)  # save_checkpoint writes TINY: add the anchor to the model config
    blob["model_cfg"]["generator"] = {**blob["model_cfg"]["generator"], "posture_anchor": anchor}
    torch.save(blob, ckpt)
    return Generator(None, generate_options([f"checkpoint={ckpt}", f"first_pose={first_pose}"]))


@pytest.fixture(scope="session")
def anchored_gen(ws, tmp_path_factory):
    """A Generator on a posture_anchor tiny checkpoint (first pose: the example's, as `gen`)."""
    return anchored_generator(tmp_path_factory.mktemp("anchored"), ws)


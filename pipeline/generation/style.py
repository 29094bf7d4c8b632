"""Style control: example clips -> features -> posterior, embedding draws, weighted blends, transitions
over time, PCA directions, and the style-label table (label -> mean posterior over training clips).

Temperature scales the posterior's sigma (0 = the mean embedding mu; larger = more random), the
opposite of the authors' code, which divides by it (docs/authors.md, "Network").
"""
from __future__ import annotations

import contextlib
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import torch

from pipeline.errors import UserError
from pipeline.io import atomic_path
from pipeline.model.zeggs import ZeroEGGS
from pipeline.motion import bvh as bvh_mod
from pipeline.motion.features import extract
from pipeline.motion.resample import resample
from pipeline.motion.skeleton import Skeleton
from pipeline.numerics import smoothstep

log = logging.getLogger(__name__)


@dataclass
class StyleExample:
    """One style example clip: its features, its first pose and the BVH it came from."""

    path: Path
    anim: np.ndarray             # (M, 15J+9) raw features of the frames used
    bvh: bvh_mod.BVH             # the whole file (skeleton, end sites) as read
    frames: tuple[int, int]      # [start, stop) at the model's frame rate


@dataclass
class Posterior:
    """A style posterior N(mu, sigma^2) (or a fixed embedding: logvar None) and where it came from."""

    mu: np.ndarray
    logvar: np.ndarray | None
    source: str
    example: StyleExample | None = field(default=None, repr=False)
    offset: np.ndarray | None = field(default=None, repr=False)  # raw posture offset (posture_anchor models)

    def draw(self, temperature: float, rng: np.random.Generator) -> np.ndarray:
        """e = mu + temperature * sigma * eps (eps from `rng`); a fixed embedding is returned as it is."""
        eps = rng.standard_normal(self.mu.shape)  # drawn even at temperature 0, so later draws do not shift
        if self.logvar is None or temperature == 0:
            return self.mu.astype(np.float32)
        return (self.mu + temperature * np.exp(0.5 * self.logvar) * eps).astype(np.float32)


def parse_frames(frames: object, path: str | Path | None = None) -> tuple[int, int] | None:
    """A frame range "250 850" / [250, 850] / None -> (start, stop) with 0 <= start < stop."""
    if frames is None or (isinstance(frames, str) and not frames.strip()):
        return None
    if isinstance(frames, float) and np.isnan(frames):  # an empty CSV cell read by pandas
        return None
    parts = frames.replace(",", " ").replace(":", " ").split() if isinstance(frames, str) else list(frames)
    try:
        start, stop = (int(float(p)) for p in parts)
    except (TypeError, ValueError):
        raise UserError(f"bad frame range {frames!r}: expected two frame numbers 'START STOP'", path) from None
    if not 0 <= start < stop:
        raise UserError(f"bad frame range {frames!r}: need 0 <= START < STOP", path)
    return start, stop


def check_skeleton(bvh: bvh_mod.BVH, skeleton: Skeleton, path: str | Path) -> None:
    """UserError unless the BVH has the model's joints (same names, same hierarchy)."""
    if len(bvh.names) != skeleton.num_joints:
        raise UserError(f"different skeleton: {len(bvh.names)} joints, the model has {skeleton.num_joints}", path)
    if list(bvh.names) != list(skeleton.names):
        bad = next(i for i, (a, b) in enumerate(zip(bvh.names, skeleton.names)) if a != b)
        raise UserError(f"different skeleton: joint {bad} is '{bvh.names[bad]}', the model's is "
                        f"'{skeleton.names[bad]}'", path)
    if not np.array_equal(np.asarray(bvh.parents), skeleton.parents):
        raise UserError("different skeleton: same joint names but a different hierarchy", path)


def read_motion(path: str | Path, skeleton: Skeleton, fps: float) -> bvh_mod.BVH:
    """Read a BVH on the model's skeleton, resampled to `fps` if it was captured at another rate."""
    bvh = bvh_mod.read_bvh(path)
    check_skeleton(bvh, skeleton, path)
    if abs(bvh.fps - fps) > 1e-3 * fps:
        log.info("%s: resampling %.3f fps -> %g fps", path, bvh.fps, fps)
        bvh = resample(bvh, fps)
    return bvh


def load_example(path: str | Path, skeleton: Skeleton, features_cfg: Mapping, fps: float, min_frames: int,
                 frames: object = None) -> StyleExample:
    """Features of a style example clip (optionally frames [start, stop)); UserError if unusable."""
    path = Path(path)
    bvh = read_motion(path, skeleton, fps)
    rng = parse_frames(frames, path)
    start, stop = rng if rng is not None else (0, bvh.n_frames)
    if start >= bvh.n_frames:
        raise UserError(f"frame range {start}-{stop} starts after the clip's {bvh.n_frames} frames", path)
    stop = min(stop, bvh.n_frames)
    n = stop - start
    if n < max(int(min_frames), 4):
        raise UserError(f"style example too short: {n} frames, the minimum is {max(int(min_frames), 4)} "
                        f"(generate.min_style_frames)", path)
    quats, positions = bvh_mod.bvh_to_local(bvh)
    feats = extract(quats[start:stop], positions[start:stop], bvh.parents, bvh.names, 1.0 / fps,
                    spine_joint=features_cfg["spine_joint"], head_joint=features_cfg["head_joint"],
                    gaze_distance=float(features_cfg["gaze_distance"]))
    return StyleExample(path, feats.anim.astype(np.float32), bvh, (start, stop))


def native_bf16() -> bool:
    """Whether this CPU has bf16 dot-product instructions (AVX512-BF16 or AMX), where oneDNN's bf16 matmuls beat
    fp32 (4.6x for a 64-row product on one core of an AVX-512 EPYC); elsewhere bf16 is emulated and slower."""
    checks = ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
    return any(bool(getattr(torch.cpu, name, lambda: False)()) for name in checks)


def style_autocast(model: ZeroEGGS, precision: str):
    """The context the style encoder runs in for generation at `precision`: bf16 autocast where the decoder's
    precision is reduced anyway (bf16, int8), the model is on the CPU and the CPU has native bf16; else none."""
    cpu = model.anim_input_mean.device.type == "cpu"
    if precision != "fp32" and cpu and native_bf16():
        return torch.autocast("cpu", dtype=torch.bfloat16)
    return contextlib.nullcontext()


@torch.inference_mode()
def encode_examples(model: ZeroEGGS, anims: Sequence[np.ndarray], batch: int = 16,
                    precision: str = "fp32") -> tuple[np.ndarray, np.ndarray]:
    """Posterior (mu, logvar), each (N, D_e), of style example feature arrays (M_i, 15J+9), padded in batches;
    `precision` is generation's (`style_autocast`: the encoder in bf16 where that is fast and asked for)."""
    mus, logvars = [], []
    for lo in range(0, len(anims), batch):
        group = anims[lo: lo + batch]
        lengths = torch.tensor([len(a) for a in group])
        x = torch.zeros(len(group), int(lengths.max()), group[0].shape[1])
        for k, a in enumerate(group):
            x[k, : len(a)] = torch.as_tensor(np.array(a, dtype=np.float32))
        with style_autocast(model, precision):
            mu, logvar = model.encode_style(x, lengths)
        mus.append(mu.float().numpy())
        logvars.append(logvar.float().numpy())
    return np.concatenate(mus).astype(np.float64), np.concatenate(logvars).astype(np.float64)


def blend(embeddings: np.ndarray, weights: Sequence[float] | None = None) -> np.ndarray:
    """Weighted mean of embeddings (K, ..., D_e); weights are normalised to sum to 1 (default equal)."""
    embeddings = np.asarray(embeddings, dtype=np.float64)
    w = np.ones(len(embeddings)) if weights is None else np.asarray(list(weights), dtype=np.float64)
    if w.shape != (len(embeddings),):
        raise UserError(f"{len(w)} blend weights for {len(embeddings)} styles")
    if np.any(w < 0) or w.sum() <= 0:
        raise UserError(f"blend weights must be non-negative and not all zero, got {w.tolist()}")
    w = w / w.sum()
    return np.tensordot(w, embeddings, axes=1).astype(np.float32)


def transition_schedule(embeddings: np.ndarray, starts: Sequence[int], n_frames: int, blend_frames: int,
                        first_frame: int = 0) -> np.ndarray:
    """Per-frame style (n_frames, D_e) of frames first_frame.. : embedding k from frame starts[k] on, each change
    blended smoothly (`first_frame` lets a stream compute its rows a chunk at a time, pipeline.generation.streaming).

    The change to style k is a smoothstep crossfade over `blend_frames` frames centred on starts[k]
    (a hard switch only when blend_frames is 0). starts[0] must be 0 and starts must increase.
    """
    embeddings = np.asarray(embeddings, dtype=np.float64)
    starts = [int(s) for s in starts]
    if len(starts) != len(embeddings):
        raise UserError(f"{len(starts)} transition times for {len(embeddings)} styles")
    if starts[0] != 0 or any(b <= a for a, b in zip(starts, starts[1:])):
        raise UserError(f"transition times must start at 0 and increase, got frames {starts}")
    t = np.arange(first_frame, first_frame + n_frames, dtype=np.float64)[:, None]
    out = np.broadcast_to(embeddings[0], (n_frames, embeddings.shape[-1])).copy()
    for k in range(1, len(embeddings)):
        if blend_frames > 0:
            w = smoothstep((t - (starts[k] - blend_frames / 2.0)) / blend_frames)
        else:
            w = (t >= starts[k]).astype(np.float64)
        out += w * (embeddings[k] - embeddings[k - 1])
    return out.astype(np.float32)


# ----------------------------------------------------------------------------------------- style labels

LABELS_FILE = "style_labels.npz"


@dataclass
class LabelTable:
    """Style label -> mean posterior over the training clips of that style, plus the embedding bank."""

    labels: list[str]
    mu: np.ndarray          # (L, D)
    logvar: np.ndarray      # (L, D): log of the mean posterior variance
    bank_mu: np.ndarray     # (N, D): posterior means of every encoded training window
    bank_label: np.ndarray  # (N,) label of each window
    offset: np.ndarray | None = None  # (L, Y): mean posture offset of each label (posture_anchor models)

    def posterior(self, label: str) -> Posterior:
        """The label's posterior; UserError naming the known labels if it is not one."""
        if label not in self.labels:
            raise UserError(f"unknown style label '{label}' (known: {', '.join(self.labels)})")
        k = self.labels.index(label)
        return Posterior(self.mu[k], self.logvar[k], f"label:{label}",
                         offset=None if self.offset is None else self.offset[k])

    def save(self, path: str | Path) -> None:
        """Write as .npz (plain arrays, no pickles), atomically."""
        extra = {} if self.offset is None else {"offset": self.offset}
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, labels=np.array(self.labels), mu=self.mu, logvar=self.logvar,
                         bank_mu=self.bank_mu, bank_label=np.asarray(self.bank_label).astype(str), **extra)


def load_labels(path: str | Path) -> LabelTable:
    """Read a label table written by `LabelTable.save`; UserError if missing or malformed."""
    path = Path(path)
    if not path.is_file():
        raise UserError("no style-label table (build it with `python -m pipeline.stages.labels`)", path)
    try:
        with np.load(path, allow_pickle=False) as z:
            return LabelTable([str(s) for s in z["labels"]], z["mu"], z["logvar"], z["bank_mu"],
                              z["bank_label"].astype(str), z["offset"] if "offset" in z.files else None)
    except (OSError, KeyError, ValueError) as err:
        raise UserError(f"cannot read style-label table ({err})", path) from None


def clip_windows(anim: np.ndarray, clips, window: int) -> tuple[list[np.ndarray], list[str]]:
    """Non-overlapping `window`-frame slices of `anim` (float32) over the rows of `clips` (style, start,
    stop), each with its row's style."""
    windows, labels = [], []
    for style, start, stop in clips[["style", "start", "stop"]].itertuples(index=False):
        for lo in range(int(start), int(stop) - window + 1, window):
            windows.append(np.asarray(anim[lo: lo + window], dtype=np.float32))
            labels.append(str(style))
    return windows, labels


def build_label_table(model: ZeroEGGS, anim: np.ndarray, clips, window: int, batch: int = 32) -> LabelTable:
    """Encode every training clip in windows of `window` frames; average each style's posteriors.

    `clips` is the features stage's clips.csv table (columns style, start, stop, split); only the
    `train` split is used, so a label means what the model saw in training.
    """
    windows, labels = clip_windows(anim, clips[clips["split"] == "train"], window)
    if not windows:
        raise UserError(f"no training clip is {window} frames long: cannot build style labels")
    mu, logvar = encode_examples(model, windows, batch)
    labels_arr = np.array(labels)
    names = sorted(set(labels))  # sorted, not set order: stable across runs (docs/authors.md, "Defects we keep out")
    mean_mu = np.stack([mu[labels_arr == n].mean(axis=0) for n in names])
    mean_lv = np.stack([np.log(np.exp(logvar[labels_arr == n]).mean(axis=0)) for n in names])
    offset = None
    if model.posture_anchor:
        with torch.inference_mode():
            each = np.concatenate([model.posture_offset(torch.as_tensor(np.stack(windows[lo: lo + batch]))).numpy()
                                   for lo in range(0, len(windows), batch)])
        offset = np.stack([each[labels_arr == n].mean(axis=0) for n in names]).astype(np.float32)
    return LabelTable(names, mean_mu, mean_lv, mu, labels_arr, offset)

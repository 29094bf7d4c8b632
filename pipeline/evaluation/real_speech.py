"""Speech sync on recorded human speech, and the shifted-onset baseline it is read against.

The model is trained on the corpus's own voice; what a user brings is a human recording. The evaluate stage
generates motion for the shipped LJ Speech clips (pipeline/assets/ljspeech, public domain) with several style
examples and seeds, and scores beat alignment (upper-body speed minima against audio onsets, Li et al. 2021)
twice: against the clip's own onsets, and against the same onsets shifted circularly by every whole frame from
`min_shift_s` to T - `min_shift_s` (the mean over shifts). The shift keeps the onsets' number and spacing and
breaks only their timing, so matched - shifted measures what the motion's timing owes to this audio, and neither
the beat rate nor the speech rate can raise it. The same baseline is scored for the synthetic held-out takes.

`voice.fd_to_human` is the Fréchet distance between the per-frame speech features (log-mel + energy, the
features stage's audio.npy, normalised with its audio statistics as the model's input is) of the corpus and
of the shipped clips: how far the training voice's feature distribution lies from a human one.
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from pipeline.evaluation import metrics as M
from pipeline.motion.skeleton import upper_body_joints
from pipeline.errors import UserError
from pipeline.generation.sets import central_window
from pipeline.motion.kinematics import fk

log = logging.getLogger(__name__)

AUDIO_SUFFIXES = (".wav", ".flac", ".ogg", ".aiff", ".aif", ".mp3")


def motion_beats(positions: np.ndarray, names: Sequence[str], parents: np.ndarray, dt: float,
                 smooth: float) -> np.ndarray:
    """Motion beats as the evaluate stage finds them: minima of the smoothed mean upper-body joint speed."""
    return M.motion_beat_frames(positions, upper_body_joints(names, parents), dt, smooth)


def shift_frames(n_frames: int, fps: float, min_shift_s: float) -> np.ndarray:
    """Every whole-frame circular shift from min_shift_s to T - min_shift_s (empty when the clip is too short)."""
    lo = int(np.ceil(min_shift_s * fps))
    return np.arange(lo, n_frames - lo + 1, dtype=np.float64)


def shifted_beat_align(beats: np.ndarray, onsets: np.ndarray, n_frames: int, fps: float, sigma: float,
                       min_shift_s: float, block_elems: int = 8_000_000) -> float:
    """Mean over circular shifts of the onsets (number and spacing kept) of the beat alignment score.

    NaN when there is no beat, no onset or no admissible shift (undefined, not zero).
    """
    m = np.asarray(beats, dtype=np.float64)
    a = np.asarray(onsets, dtype=np.float64)
    shifts = shift_frames(n_frames, fps, min_shift_s)
    if m.size == 0 or a.size == 0 or shifts.size == 0:
        return float("nan")
    moved = np.mod(a[None, :] + shifts[:, None], float(n_frames))             # (S, A)
    # Shifts in blocks of about `block_elems` sorted entries, so that memory stays flat for long takes.
    d2 = np.empty((shifts.size, m.size))                                      # (S, B)
    block = max(1, block_elems // (m.size + a.size))
    for i in range(0, shifts.size, block):
        d2[i:i + block] = nearest_d2(m, moved[i:i + block])
    return float(np.mean(np.exp(-d2 / (2.0 * sigma**2))))


def nearest_d2(beats: np.ndarray, onsets: np.ndarray) -> np.ndarray:
    """(S, B) squared distance from each beat to the nearest onset of each row of `onsets` (S, A).

    Only each beat's two neighbours in the row's sorted onsets are compared, found by one stable sort of onsets
    and beats together: the same value as the minimum over every onset (subtraction and squaring are monotone),
    in O(S (A + B) log(A + B)) instead of O(S A B), which took most of the evaluation of 144-s takes.
    """
    s, n_on = onsets.shape
    n_beats = beats.size
    both = np.concatenate([onsets, np.broadcast_to(beats, (s, n_beats))], axis=1)
    order = np.argsort(both, axis=1, kind="stable")                  # equal values: onsets before beats
    onsets_before = np.cumsum(order < n_on, axis=1)                  # onsets at or before each sorted place
    place = np.empty_like(order)
    np.put_along_axis(place, order, np.broadcast_to(np.arange(n_on + n_beats), order.shape), axis=1)
    k = np.take_along_axis(onsets_before, place[:, n_on:], axis=1)  # (S, B) onsets sorted before each beat
    ranked = np.sort(onsets, axis=1)
    below = np.take_along_axis(ranked, np.clip(k - 1, 0, n_on - 1), axis=1)
    above = np.take_along_axis(ranked, np.minimum(k, n_on - 1), axis=1)
    return np.minimum((beats[None, :] - below) ** 2, (beats[None, :] - above) ** 2)


def clip_pair(positions: np.ndarray, names: Sequence[str], parents: np.ndarray, dt: float, onsets: np.ndarray,
              beat_cfg: Mapping[str, Any], min_shift_s: float) -> tuple[float, float]:
    """(matched, shifted) beat alignment of one clip's motion with its audio's onsets."""
    beats = motion_beats(positions, names, parents, dt, float(beat_cfg["smooth"]))
    onsets = np.asarray(onsets, dtype=np.float64)
    n = int(positions.shape[0])
    onsets = onsets[onsets < n]
    sigma = float(beat_cfg["sigma"])
    return (M.beat_align_score(beats, onsets, sigma),
            shifted_beat_align(beats, onsets, n, 1.0 / dt, sigma, min_shift_s))


def summary(rows: Sequence[Mapping[str, Any]], key: str = "clip") -> tuple[dict[str, float], list[dict[str, Any]]]:
    """Per-clip means (over styles and seeds) of matched and shifted, and their summary: beat_align,
    beat_align_shifted, margin (their difference) and wins (fraction of clips where matched > shifted)."""
    table = pd.DataFrame(list(rows), columns=[key, "matched", "shifted"]).dropna()
    if table.empty:
        nan = float("nan")
        return {"n_clips": 0, "beat_align": nan, "beat_align_shifted": nan, "margin": nan, "wins": nan}, []
    per = table.groupby(key, sort=True)[["matched", "shifted"]].mean().reset_index()
    matched, shifted = float(per["matched"].mean()), float(per["shifted"].mean())
    out = {"n_clips": int(len(per)), "beat_align": matched, "beat_align_shifted": shifted,
           "margin": matched - shifted, "wins": float(np.mean(per["matched"] > per["shifted"]))}
    return out, per.rename(columns={key: "clip"}).to_dict("records")


def list_clips(folder: Path) -> list[Path]:
    """The audio files of the real-speech folder, sorted (UserError naming it if missing or empty)."""
    if not folder.is_dir():
        raise UserError("real-speech folder not found (evaluate.real_speech.clips_dir)", folder)
    clips = sorted(p for p in folder.iterdir() if p.suffix.lower() in AUDIO_SUFFIXES)
    if not clips:
        raise UserError("no audio files in the real-speech folder (evaluate.real_speech.clips_dir)", folder)
    return clips


def style_examples(gt: pd.DataFrame, styles: Sequence[str], split: str, path: Path) -> list[dict[str, Any]]:
    """The first take of `split` (else of any split) of each style: the examples the clips are generated with."""
    out = []
    for style in styles:
        rows = gt[(gt["style"] == style) & (gt["split"] == split)]
        if rows.empty:
            rows = gt[gt["style"] == style]
        if rows.empty:
            raise UserError(f"no take of evaluate.real_speech style {style!r} in the corpus", path)
        out.append(rows.sort_values("take").iloc[0].to_dict())
    return out


def generate_positions(gen: Any, speech: np.ndarray, example: Mapping[str, Any], seed: int, samples: int,
                       style_max_frames: int) -> list[tuple[int, np.ndarray]]:
    """(seed, global joint positions (F, J, 3)) of `samples` takes generated from speech features with a style
    example (its central `style_max_frames`), from the training mean pose; seeds seed, seed + 1, ..."""
    start, stop = central_window(int(example["frames"]), style_max_frames)
    results = gen.generate(speech, [example["bvh"]], frames=f"{start} {stop}", seed=seed, samples=samples,
                           first_pose="mean", weights=[1.0], transitions=[])
    parents = np.asarray(gen.skeleton.parents)
    return [(res.seed, fk(res.quats, res.positions, parents)[1]) for res in results]


def generate_scores(gen: Any, clips: Sequence[Path], examples: Sequence[Mapping[str, Any]],
                    onsets: Any, rcfg: Mapping[str, Any], beat_cfg: Mapping[str, Any],
                    style_max_frames: int) -> tuple[list[dict[str, Any]], list[np.ndarray]]:
    """Generate every clip x style example x seed from the training mean pose; one (matched, shifted) row each,
    and the clips' speech features."""
    rows, feats = [], []
    names, parents = list(gen.skeleton.names), np.asarray(gen.skeleton.parents)
    dt = 1.0 / gen.fps
    for clip in clips:
        speech = gen.speech(clip)
        feats.append(speech)
        clip_onsets = onsets(clip)
        for ex in examples:
            for seed, gpos in generate_positions(gen, speech, ex, int(rcfg["seed"]), int(rcfg["seeds"]),
                                                 style_max_frames):
                matched, shifted = clip_pair(gpos, names, parents, dt, clip_onsets, beat_cfg,
                                             float(rcfg["min_shift_s"]))
                rows.append({"clip": clip.stem, "style": ex["style"], "seed": seed, "matched": matched,
                             "shifted": shifted})
        log.info("real speech %s: %s", clip.name, ", ".join(f"{r['matched']:.3f}/{r['shifted']:.3f}"
                                                           for r in rows if r["clip"] == clip.stem))
    return rows, feats


def corpus_speech_features(features_dir: Path) -> np.ndarray:
    """The corpus's per-frame speech features (audio.npy rows of the un-mirrored, un-resampled clips)."""
    path = features_dir / "audio.npy"
    if not path.exists():
        raise UserError("speech features not found (run the features stage first)", path)
    audio = np.load(path, mmap_mode="r")
    clips = pd.read_csv(features_dir / "clips.csv")
    if "mirror" in clips:
        clips = clips[~clips["mirror"].astype(str).str.lower().isin(["true", "1"])]
    if "speed" in clips:
        clips = clips[np.isclose(clips["speed"].astype(float), 1.0)]
    return np.concatenate([np.asarray(audio[int(a):int(b)], dtype=np.float64)
                           for a, b in zip(clips["start"], clips["stop"])])


def fd_to_human(corpus: np.ndarray, human: Sequence[np.ndarray], mean: np.ndarray, std: np.ndarray) -> float:
    """Fréchet distance between the corpus's and the human clips' per-frame speech-feature distributions, both
    normalised as the model's input is (`mean`, `std`: the features stage's audio statistics); the raw
    log-mel bins vary by about 0.01, so unnormalised the distance would be set by the energy bin alone."""
    human_all = np.concatenate([np.asarray(h, dtype=np.float64) for h in human])
    return M.frechet_distance(M.normalise(corpus, mean, std), M.normalise(human_all, mean, std))

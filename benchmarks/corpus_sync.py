"""Probe of a synthetic-corpus variant's speech sync, in minutes instead of a whole `dvc repro` (not a speed benchmark).

For every `--every`-th take of the corpus that the overrides describe (e.g. `synth.voice=formant
synth.timing=events`), without writing it: the ground-truth motion's beat alignment with its own audio's
onsets, matched and circularly shifted (the evaluate stage's scores, pipeline/evaluation/real_speech.py);
`fd_to_human`, the Fréchet distance of its speech features to the shipped LJ Speech clips' (as
`voice.fd_to_human`, normalised by these takes' own statistics); and a linear probe of what a model can learn
about timing from the audio: a ridge regression from a window of speech features to the (smoothed, per-take
standardised) upper-body speed, fitted on the even takes; its speed minima are scored like motion beats on
the odd takes (`probe_own_margin`) and, fitted on all takes, on the human clips (`probe_human_margin`,
`probe_human_wins`). The probe says how much of the corpus's timing a simple map from the audio can carry to
human speech, not how much of it the model learns in 600 iterations: with `espeak` + room and events
timing it scored above `formant` while the trained model scored below (README, "Speech sync on human voices").

Prints key=value lines. Usage: python benchmarks/corpus_sync.py [--every 3] [key=value ...]
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import OmegaConf
from scipy.ndimage import gaussian_filter1d
from scipy.signal import argrelextrema

from pipeline import audio as A
from pipeline.evaluation import metrics as M
from pipeline.config import full_config
from pipeline.data import synthetic as syn
from pipeline.data.zeggs_skeleton import standing_hips_height, zeggs_skeleton
from pipeline.evaluation import real_speech as RS
from pipeline.motion.kinematics import fk


def corpus_takes(cfg: Any, every: int) -> list[dict[str, Any]]:
    """Every `every`-th take of the corpus `cfg` describes: its 16 kHz audio's onsets (motion frames), speech
    features, ground-truth upper-body speed, GT beat alignment matched / shifted, and stroke count."""
    import librosa

    synth = OmegaConf.to_container(cfg.synth, resolve=True)
    acfg = OmegaConf.to_container(cfg.audio, resolve=True)
    ecfg = cfg.evaluate
    fps, rate = float(cfg.data.get("fps", 60)), int(acfg["sample_rate"])
    styles = list(cfg.data.styles)
    skel = zeggs_skeleton(standing_hips_height(zeggs_skeleton(), float(synth["motion"]["knee_reach"])))
    names, parents = list(skel.names), np.asarray(skel.parents)
    upper = M.upper_body_joints(names, parents)
    table = syn.style_table(synth, styles)
    plan = [s for s in styles for _ in range(int(synth["takes_per_style"]))]
    out = []
    for number in range(1, len(plan) + 1, every):
        _, wave, _, take = syn.synthesize_take(skel, table[plan[number - 1]], synth, int(cfg.seed), number, fps)
        x = librosa.resample(wave.astype(np.float64), orig_sr=int(synth["sample_rate"]), target_sr=rate,
                             res_type="soxr_hq").astype(np.float32)
        onsets = M.audio_onset_frames(x, rate, fps, float(ecfg.beat.onset_hop_s))
        _, gp = fk(take.quats, take.positions, parents)
        matched, shifted = RS.clip_pair(gp, names, parents, 1.0 / fps, onsets, ecfg.beat,
                                        float(ecfg.real_speech.min_shift_s))
        speed = np.linalg.norm(np.gradient(gp[:, upper], 1.0 / fps, axis=0), axis=-1).mean(axis=1)
        speed = gaussian_filter1d(speed, float(ecfg.beat.smooth), mode="nearest")
        out.append({"onsets": onsets, "features": A.speech_features(x, rate, acfg, gp.shape[0], fps),
                    "speed": (speed - speed.mean()) / max(float(speed.std()), 1e-9), "matched": matched,
                    "shifted": shifted, "strokes": len(take.strokes), "seconds": gp.shape[0] / fps})
    return out


def windows(features: np.ndarray, mean: np.ndarray, std: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Normalised features of the frames at `offsets` around every frame (edges held), flattened, plus a bias."""
    z = M.normalise(features, mean, std)
    idx = np.clip(np.arange(z.shape[0])[:, None] + offsets[None, :], 0, z.shape[0] - 1)
    return np.hstack([z[idx].reshape(z.shape[0], -1), np.ones((z.shape[0], 1))])


def ridge(xs: list[np.ndarray], ys: list[np.ndarray], alpha: float) -> np.ndarray:
    """Ridge weights, the penalty `alpha` times the mean diagonal of X^T X."""
    x, y = np.concatenate(xs), np.concatenate(ys)
    g = x.T @ x
    g[np.diag_indices_from(g)] += alpha * np.trace(g) / g.shape[0]
    return np.linalg.solve(g, x.T @ y)


def probe_pair(w: np.ndarray, x: np.ndarray, onsets: np.ndarray, smooth: float, sigma: float, fps: float,
               min_shift_s: float) -> tuple[float, float]:
    """(matched, shifted) beat alignment of the minima of the probe's predicted speed with `onsets`."""
    beats = argrelextrema(gaussian_filter1d(x @ w, smooth), np.less)[0].astype(np.float64)
    onsets = onsets[onsets < x.shape[0]]
    return (M.beat_align_score(beats, onsets, sigma),
            RS.shifted_beat_align(beats, onsets, x.shape[0], fps, sigma, min_shift_s))


def main() -> None:
    """Probe one corpus variant; print its figures."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--every", type=int, default=3, help="probe every N-th take (3: one per style)")
    parser.add_argument("--context-s", type=float, default=0.5, help="probe window: this many s either side")
    parser.add_argument("--stride", type=int, default=3, help="frames between the probe window's samples")
    parser.add_argument("--alpha", type=float, default=0.01, help="ridge penalty, relative")
    parser.add_argument("--smooth", type=float, default=2.0, help="smoothing of the predicted speed, frames")
    parser.add_argument("overrides", nargs="*", help="params overrides, e.g. synth.voice=formant")
    args = parser.parse_args()
    cfg = full_config(list(args.overrides))
    fps, rate = float(cfg.data.get("fps", 60)), int(cfg.audio.sample_rate)
    beat, min_shift = cfg.evaluate.beat, float(cfg.evaluate.real_speech.min_shift_s)
    takes = corpus_takes(cfg, args.every)
    human = []
    for clip in RS.list_clips(Path(str(cfg.evaluate.real_speech.clips_dir))):
        x = A.load_audio(clip, rate)
        human.append((A.speech_features(x, rate, cfg.audio, fps=fps),
                      M.audio_onset_frames(x, rate, fps, float(beat.onset_hop_s))))
    feats = np.concatenate([t["features"] for t in takes]).astype(np.float64)
    mean, std = feats.mean(axis=0), feats.std(axis=0)
    half = int(round(args.context_s * fps))
    offsets = np.arange(-half, half + 1, args.stride)
    xs = [windows(t["features"], mean, std, offsets) for t in takes]
    ys = [t["speed"] for t in takes]
    score = dict(smooth=args.smooth, sigma=float(beat.sigma), fps=fps, min_shift_s=min_shift)
    w_even = ridge(xs[::2], ys[::2], args.alpha)
    own = np.array([probe_pair(w_even, xs[i], takes[i]["onsets"], **score) for i in range(1, len(takes), 2)])
    w_all = ridge(xs, ys, args.alpha)
    hum = np.array([probe_pair(w_all, windows(f, mean, std, offsets), o, **score) for f, o in human])
    gt = np.array([[t["matched"], t["shifted"]] for t in takes])
    figures = {
        "takes": len(takes),
        "gt_beat_align": gt[:, 0].mean(), "gt_beat_align_shifted": gt[:, 1].mean(),
        "gt_margin": (gt[:, 0] - gt[:, 1]).mean(), "gt_wins": np.mean(gt[:, 0] > gt[:, 1]),
        "fd_to_human": M.frechet_distance(M.normalise(feats, mean, std),
                                          M.normalise(np.concatenate([f for f, _ in human]), mean, std)),
        "probe_own_margin": np.nanmean(own[:, 0] - own[:, 1]) if own.size else float("nan"),
        "probe_human_margin": np.nanmean(hum[:, 0] - hum[:, 1]), "probe_human_wins": np.mean(hum[:, 0] > hum[:, 1]),
        "strokes_per_s": sum(t["strokes"] for t in takes) / sum(t["seconds"] for t in takes),
        "onsets_per_s": sum(t["onsets"].size for t in takes) / sum(t["seconds"] for t in takes),
    }
    for key, value in figures.items():
        print(f"{key}={value:.4f}" if isinstance(value, float) else f"{key}={value}")


if __name__ == "__main__":
    main()

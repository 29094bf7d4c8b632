"""Zero-shot example-based gesture generation: speech audio + a style (example clips, embeddings or
labels) -> BVH motion on the model's skeleton, with the WAV and the style embedding used beside it.

Python API::

    gen = Generator("models/all/checkpoint.pt")          # options: conf/generate/default.yaml (generate_options())
    [res] = gen.generate("talk.wav", "happy.bvh", temperature=1.0, seed=1)
    res.quats, res.positions     # (T, J, 4), (T, J, 3) local joint transforms, root at the origin facing +z
    gen.write([res], "talk_happy.bvh", "talk.wav")

The model, its audio features (`audio`) and pose features (`features`) come from the checkpoint, so that a
model always hears and poses as it was trained; `options` are generation options only (conf/generate/).
The command is `python -m pipeline.commands.generate`. Temperature scales the style posterior's sigma
(0 = the mean embedding); sample k uses seed + k.
"""
from __future__ import annotations

import contextlib
import logging
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from pipeline import audio as audio_mod
from pipeline.config import CONF_DIR, compose, plain
from pipeline.errors import UserError
from pipeline.generation.checkpoint import load_checkpoint
from pipeline.generation.blend_in import blend_in
from pipeline.generation.decoder import PRECISIONS, FusedDecoder
from pipeline.io import staged_files
from pipeline.numerics import PCA, fit_pca
from pipeline.generation.options import check_options
from pipeline.generation.foot_lock import find_legs, foot_lock, remove_root_drift
from pipeline.model.gesture_latent import n_chunks
from pipeline.generation.style import (LABELS_FILE, LabelTable, Posterior, StyleExample, blend,
                                       encode_examples, load_example, load_labels, read_motion,
                                       transition_schedule)
from pipeline.motion import bvh as bvh_mod
from pipeline.motion.features import decode, extract

log = logging.getLogger(__name__)

# generate.gaze_target: a point straight ahead of the start, or the first-pose clip's own target (the authors')
GAZE_TARGETS = ("ahead", "first_pose")
# A gesture latent's draws come from their own numpy stream beside the style draw's (Generator(seed + k)), so
# a latent model draws the same style embeddings as the same seed without one.
LATENT_STREAM = 1


@dataclass
class Result:
    """One generated take: pose-state track, world root track, local joint transforms and its style."""

    pose: np.ndarray          # (T, 15J+6) raw pose state y (the network's output, before the blend-in)
    root_pos: np.ndarray      # (T, 3) character root, starting at the origin
    root_rot: np.ndarray      # (T, 4) starting at identity (facing +z)
    quats: np.ndarray         # (T, J, 4) local joint rotations (BVH order)
    positions: np.ndarray     # (T, J, 3) local joint positions
    embedding: np.ndarray     # (D_e,) or per frame (T, D_e): the style used
    seed: int
    template: bvh_mod.BVH | None  # the style example whose skeleton (offsets, End Sites) the output uses


def generate_options(overrides: Sequence[str] = (), preset: str = "default") -> DictConfig:
    """Generation options: conf/generate/<preset>.yaml composed with Hydra overrides (`seed=2`, `+x=1`)."""
    # conf/generate/ as the search path: its files are then primary configs, their keys at the top
    options = compose(overrides, config_name=preset, config_dir=CONF_DIR / "generate")
    check_options(options)
    return options


def _as_list(value: Any) -> list:
    value = plain(value)
    if value is None:
        return []
    return list(value) if isinstance(value, (list, tuple)) else [value]


def style_frame_ranges(ranges: object, n_styles: int) -> list:
    """The frame range of each style: one range ('START STOP', [START, STOP] or None) for all, or one per style."""
    ranges = plain(ranges)
    if isinstance(ranges, (list, tuple)) and ranges and isinstance(ranges[0], (list, tuple, str, type(None))):
        if len(ranges) != n_styles:
            raise UserError(f"{len(ranges)} frame ranges for {n_styles} styles")
        return list(ranges)
    return [ranges] * n_styles


class Generator:
    """A loaded model, the audio and pose feature settings it was trained with, and the generation options.

    `self.cfg` holds `generate` (the options), `audio` and `features` (the checkpoint's).
    """

    def __init__(self, checkpoint: str | Path | None, options: DictConfig | Mapping[str, Any] | None = None) -> None:
        if options is None:
            options = generate_options()
        # unresolved: the options of the generate stage (`stage`) refer to `data`, which a command has not
        g = OmegaConf.create(OmegaConf.to_container(options) if isinstance(options, DictConfig) else dict(options))
        check_options(g)
        loaded = load_checkpoint(checkpoint if checkpoint is not None else g.checkpoint, g.device)
        self.cfg = OmegaConf.create({"generate": g, "audio": loaded.audio, "features": loaded.features})
        self.checkpoint = loaded.path
        self.model, self.skeleton = loaded.model, loaded.skeleton
        self.fps = 1.0 / self.model.dt
        precision = str(g.precision)
        if precision not in PRECISIONS:
            raise UserError(f"precision must be one of {sorted(PRECISIONS)}, got {precision!r}")
        loop, streams = g.get("loop_threads"), g.get("streams")
        self.decoder = FusedDecoder(self.model, precision, int(g.chunk_frames), None if loop is None else int(loop),
                                    streams)
        self._labels: LabelTable | None = None

    # ------------------------------------------------------------------------------------------ inputs

    def speech(self, audio_path: str | Path) -> np.ndarray:
        """Speech features (T, 81) of an audio file at the model's frame rate."""
        feats = audio_mod.file_features(audio_path, self.cfg.audio, fps=self.fps)
        if len(feats) < 2:
            raise UserError("audio too short: less than two motion frames", audio_path)
        return feats

    def example(self, path: str | Path, frames: object = None) -> StyleExample:
        """A style example clip (optionally frames 'START STOP') as features on the model's skeleton."""
        return load_example(path, self.skeleton, self.cfg.features, self.fps, int(self.cfg.generate.min_style_frames),
                            frames)

    def labels(self) -> LabelTable:
        """The style-label table (generate.labels, or style_labels.npz beside the checkpoint)."""
        if self._labels is None:
            path = self.cfg.generate.labels or self.checkpoint.parent / LABELS_FILE
            self._labels = load_labels(path)
        return self._labels

    def posterior(self, item: str | Path | np.ndarray, frames: object = None) -> Posterior:
        """A style by example clip (.bvh), saved embedding (.npy) or label name."""
        if isinstance(item, np.ndarray):
            return self._fixed(item, "array")
        text = str(item)
        path = Path(text)
        if path.suffix.lower() == ".bvh":
            ex = self.example(path, frames)
            mu, logvar = encode_examples(self.model, [ex.anim], precision=self.decoder.precision)
            rng = "" if ex.frames == (0, ex.bvh.n_frames) else f"[{ex.frames[0]}:{ex.frames[1]}]"
            offset = None
            if self.model.posture_anchor:
                with torch.inference_mode():
                    frames_in = torch.as_tensor(np.asarray(ex.anim, np.float32))[None]
                    offset = self.model.posture_offset(frames_in)[0].numpy()
            return Posterior(mu[0], logvar[0], f"{path}{rng}", ex, offset)
        if path.suffix.lower() == ".npy":
            if not path.is_file():
                raise UserError("style embedding file not found", path)
            try:
                value = np.load(path, allow_pickle=False)
            except (OSError, ValueError) as err:
                raise UserError(f"cannot read style embedding ({err})", path) from None
            return self._fixed(value, str(path), path)
        if path.suffix or os.sep in text or "/" in text:
            raise UserError("style must be a .bvh clip, a .npy embedding or a style label", path)
        return self.labels().posterior(text)

    def _fixed(self, value: np.ndarray, source: str, path: Path | None = None) -> Posterior:
        value = np.asarray(value, dtype=np.float64)
        if value.shape[-1:] != (self.model.style_dim,) or value.ndim > 2:
            raise UserError(f"style embedding has shape {value.shape}, the model needs ({self.model.style_dim},) "
                            f"or (frames, {self.model.style_dim})", path)
        return Posterior(value, None, source)

    def first_pose(self, spec: str, posteriors: Sequence[Posterior]) -> np.ndarray:
        """Raw first pose y: 'example' (first style clip's first frame), 'mean' (training mean) or a BVH."""
        return self.start_state(spec, posteriors)[0]

    def start_state(self, spec: str, posteriors: Sequence[Posterior]) -> tuple[np.ndarray, np.ndarray | None]:
        """Raw first pose y and the gaze of the clip it comes from (None for the mean pose).

        The gaze is that clip's target facing point (the median look-at point over its frames,
        docs/features.md) in the root space of the first pose's frame, which is where generation starts.
        """
        spec = str(spec)
        y = self.model.layout.output_dim
        if spec == "mean":
            return self.model.anim_output_mean.numpy().astype(np.float32), None
        if spec == "example":
            ex = next((p.example for p in posteriors if p.example is not None), None)
            if ex is None:
                log.info("no example clip among the styles: starting from the training mean pose")
                return self.model.anim_output_mean.numpy().astype(np.float32), None
            return ex.anim[0, :y], ex.anim[0, y:].astype(np.float64)
        bvh = read_motion(spec, self.skeleton, self.fps)
        if bvh.n_frames < 4:
            raise UserError("first-pose clip needs at least 4 frames", spec)
        quats, positions = bvh_mod.bvh_to_local(bvh)
        f = self.cfg.features
        feats = extract(quats, positions, bvh.parents, bvh.names, 1.0 / self.fps,
                        spine_joint=f.spine_joint, head_joint=f.head_joint, gaze_distance=float(f.gaze_distance))
        return feats.anim[0, :y].astype(np.float32), feats.anim[0, y:].astype(np.float64)

    def gaze_target(self, clip_gaze: np.ndarray | None) -> np.ndarray | None:
        """The gaze target generation uses (start root space), per `generate.gaze_target`; None: straight ahead.

        `ahead`: a point `features.gaze_distance` ahead of the start; `first_pose`: the first-pose clip's own
        target (the authors' generation), straight ahead when the first pose is the mean pose.
        """
        mode = str(self.cfg.generate.gaze_target)
        if mode not in GAZE_TARGETS:
            raise UserError(f"generate.gaze_target must be one of {', '.join(GAZE_TARGETS)}, got {mode!r}")
        return clip_gaze if mode == "first_pose" else None

    def pca(self, bank: object = None) -> PCA:
        """PCA of style embeddings: of a label table's bank (default: the checkpoint's) or of BVH clips."""
        items = _as_list(bank)
        if not items:
            return fit_pca(self.labels().bank_mu)
        if len(items) == 1 and str(items[0]).endswith(".npz"):
            return fit_pca(load_labels(items[0]).bank_mu)
        mus = np.stack([self.posterior(p).mu for p in items])
        return fit_pca(mus)

    # ---------------------------------------------------------------------------------------- the style

    def style_track(self, posteriors: Sequence[Posterior], n_frames: int, temperature: float, seed: int,
                    weights: Sequence[float] | None = None, transitions: Sequence[float] | None = None,
                    blend_seconds: float = 1.0, pca: PCA | None = None, pca_component: int | None = None,
                    pca_amount: float = 0.0) -> np.ndarray:
        """Draw every style's embedding (numpy Generator(seed)), then blend, sequence and/or PCA-move them."""
        rng = np.random.default_rng(seed)
        draws = []
        for p in posteriors:
            e = p.draw(temperature, rng)
            if e.ndim == 2:  # a saved per-frame embedding: fit it to this take's length
                e = e[np.minimum(np.arange(n_frames), len(e) - 1)]
            draws.append(e)
        if transitions:
            starts = [int(round(float(s) * self.fps)) for s in transitions]
            if any(d.ndim == 2 for d in draws):
                raise UserError("transitions need one embedding per style, not per-frame embeddings")
            track = transition_schedule(np.stack(draws), starts, n_frames, int(round(blend_seconds * self.fps)))
        elif len(draws) == 1:
            track = draws[0]
        else:
            if len({d.shape for d in draws}) > 1:
                draws = [d if d.ndim == 2 else np.broadcast_to(d, (n_frames, d.shape[-1])) for d in draws]
            track = blend(np.stack(draws), weights)
        if pca_component is not None:
            track = (pca or self.pca()).move(track, int(pca_component), float(pca_amount))
        return np.asarray(track, dtype=np.float32)

    # ------------------------------------------------------------------------------------------ generate

    def offset_track(self, posteriors: Sequence[Posterior], n_frames: int, weights: Sequence[float] | None = None,
                     transitions: Sequence[float] | None = None, blend_seconds: float = 1.0) -> np.ndarray | None:
        """The posture offset of a posture_anchor model, blended and sequenced as `style_track` does the
        embeddings: (Y,) or (T, Y); None for other models. A style without an example clip offsets by 0."""
        if not self.model.posture_anchor:
            return None
        y = self.model.layout.output_dim
        offsets = np.stack([np.zeros(y, np.float32) if p.offset is None else p.offset for p in posteriors])
        if transitions:
            starts = [int(round(float(s) * self.fps)) for s in transitions]
            track = transition_schedule(offsets, starts, n_frames, int(round(blend_seconds * self.fps)))
            return track.astype(np.float32)
        return offsets[0] if len(offsets) == 1 else blend(offsets, weights)

    def latent_tracks(self, n_frames: int, seed: int, samples: int) -> np.ndarray | None:
        """What a gesture-latent model's prior draws add to the style input: (samples, T, D_e), sample k's z from
        numpy Generator((seed + k, LATENT_STREAM)) scaled by `generate.latent_temperature`; None without a latent."""
        lat = self.model.gesture_latent
        if lat is None:
            return None
        scale = float(self.cfg.generate.get("latent_temperature", 1.0))
        chunks = n_chunks(n_frames, lat.chunk)
        z = np.stack([np.random.default_rng((seed + k, LATENT_STREAM)).standard_normal((chunks, lat.dim))
                      for k in range(samples)]) * scale
        with torch.inference_mode():
            return lat.frames(torch.as_tensor(z, dtype=torch.float32), n_frames).numpy()

    def run(self, speech: np.ndarray, style: np.ndarray, first_pose: np.ndarray,
            gaze_target: np.ndarray | None = None, offset: np.ndarray | None = None) -> list[dict[str, np.ndarray]]:
        """The network on a batch: speech (B, T, 81), style (B, D) or (B, T, D), first pose (B, Y), raw;
        `offset` (posture_anchor models): the posture offset (Y,) or per frame (T, Y), none if None.

        Every take starts at the origin facing +z, gazing at `gaze_target` ((3,) or (B, 3), world = start
        root space), or at a point `features.gaze_distance` straight ahead (global +z) when it is None.
        """
        batch = speech.shape[0]
        root_pos = torch.zeros(batch, 3)
        root_rot = torch.zeros(batch, 4)
        root_rot[:, 0] = 1.0
        if gaze_target is None:
            gaze = torch.zeros(batch, 3)
            gaze[:, 2] = float(self.cfg.features.gaze_distance)
        else:
            gaze = torch.tensor(np.broadcast_to(gaze_target, (batch, 3)), dtype=torch.float32)
        start = torch.tensor(first_pose, dtype=torch.float32)
        if offset is not None:
            offset = torch.as_tensor(np.asarray(offset, np.float32))
            per_frame = offset if offset.dim() == 2 else offset[None]
            start = start - per_frame[0]
        out = self.decoder.run(torch.tensor(speech, dtype=torch.float32), torch.tensor(style, dtype=torch.float32),
                               start, root_pos, root_rot, gaze)
        if offset is not None:
            out["pose"] = out["pose"] + per_frame
        return [{k: v[b].numpy() for k, v in out.items()} for b in range(batch)]

    def generate(self, audio: str | Path | np.ndarray, style: object, *, frames: object = None,
                 weights: Sequence[float] | None = None, transitions: Sequence[float] | None = None,
                 blend_seconds: float | None = None, temperature: float | None = None, seed: int | None = None,
                 samples: int | None = None, first_pose: str | None = None, pca_component: int | None = None,
                 pca_amount: float | None = None, pca_bank: object = None) -> list[Result]:
        """Generate `samples` takes for one audio (path or speech features (T, 81)) and style spec.

        `style` is one item or a list (BVH clip, .npy embedding, label, or array); `frames` a range
        for every clip or a list of ranges (one per style). Unset keywords come from conf generate.
        """
        g = self.cfg.generate
        temperature = float(g.temperature if temperature is None else temperature)
        seed = int(g.seed if seed is None else seed)
        samples = int(g.samples if samples is None else samples)
        if samples < 1:
            raise UserError(f"samples must be at least 1, got {samples}")
        blend = int(round(float(g.blend_in_seconds) * self.fps))
        if blend < 0:
            raise UserError(f"generate.blend_in_seconds must be 0 or more, got {g.blend_in_seconds}")
        items = style if isinstance(style, (list, tuple)) else [style]
        if not items or any(i is None for i in items):
            raise UserError("no style given (style=clip.bvh, an embedding .npy or a label)")
        ranges = style_frame_ranges(g.frames if frames is None else frames, len(items))
        posteriors = [self.posterior(item, r) for item, r in zip(items, ranges)]
        speech = self.speech(audio) if not isinstance(audio, np.ndarray) else np.asarray(audio, np.float32)
        n_frames = len(speech)
        pose0, clip_gaze = self.start_state(g.first_pose if first_pose is None else first_pose, posteriors)
        gaze = self.gaze_target(clip_gaze)
        comp = g.pca.component if pca_component is None else pca_component
        pca = self.pca(g.pca.bank if pca_bank is None else pca_bank) if comp is not None else None
        tracks = [self.style_track(posteriors, n_frames, temperature, seed + k, plain(weights if weights is not None
                                   else g.weights), plain(transitions if transitions is not None else g.transitions),
                                   float(g.blend_seconds if blend_seconds is None else blend_seconds), pca, comp,
                                   float(g.pca.amount if pca_amount is None else pca_amount))
                  for k in range(samples)]
        latents = self.latent_tracks(n_frames, seed, samples)
        per_frame = latents is not None or any(t.ndim == 2 for t in tracks)
        style_batch = np.stack([np.broadcast_to(t, (n_frames, t.shape[-1])) if per_frame else t for t in tracks])
        if latents is not None:
            style_batch = style_batch + latents
        offset = self.offset_track(posteriors, n_frames, plain(weights if weights is not None else g.weights),
                                   plain(transitions if transitions is not None else g.transitions),
                                   float(g.blend_seconds if blend_seconds is None else blend_seconds))
        outs = self.run(np.broadcast_to(speech, (samples,) + speech.shape), style_batch,
                        np.broadcast_to(pose0, (samples, len(pose0))), gaze, offset)
        template = next((p.example.bvh for p in posteriors if p.example is not None), None)
        lock = g.get("foot_lock")  # absent from configs written before it existed: off
        results = []
        for k, (out, track) in enumerate(zip(outs, tracks)):
            quats, positions = decode(out["pose"], self.skeleton.num_joints, out["root_pos"].astype(np.float64),
                                      out["root_rot"].astype(np.float64), self.hips)
            quats, positions = blend_in(quats, positions, blend)
            if lock is not None and lock.enabled and self.legs:
                drift_s = float(lock.get("root_drift_s", 0.0))  # absent from configs written before it: off
                if drift_s > 0:  # only for the lock: a skeleton without legs keeps the network's root
                    positions = remove_root_drift(positions, self.hips, 1.0 / self.fps, drift_s)
                quats = self.lock_feet(quats, positions, template, lock)
            results.append(Result(out["pose"], out["root_pos"], out["root_rot"], quats, positions, track, seed + k,
                                  template))
        log.info("generated %d x %d frames (%s)", samples, n_frames, ", ".join(p.source for p in posteriors))
        return results

    def lock_feet(self, quats: np.ndarray, positions: np.ndarray, template: bvh_mod.BVH | None,
                  cfg: Any) -> np.ndarray:
        """`generate.foot_lock` on one take, with the bone offsets its BVH will be written with."""
        offsets = template.offsets if template is not None else self.skeleton.offsets
        bones = np.broadcast_to(offsets, positions.shape).copy()
        bones[:, self.hips] = positions[:, self.hips]  # only the hips carry a position channel
        return foot_lock(quats, bones, list(self.skeleton.names), self.skeleton.parents, 1.0 / self.fps, cfg)

    @property
    def legs(self) -> bool:
        """Whether the skeleton has legs that foot locking can pin (hip, knee, ankle and toe joints)."""
        return bool(find_legs(list(self.skeleton.names), self.skeleton.parents))

    @property
    def hips(self) -> int:
        """Index of the skeleton's root joint."""
        return int(np.flatnonzero(self.skeleton.parents < 0)[0])

    # -------------------------------------------------------------------------------------------- output

    def to_bvh(self, result: Result) -> bvh_mod.BVH:
        """The result as a BVH at the model's frame rate on the style example's skeleton (else the model's)."""
        t = result.template
        offsets = t.offsets if t is not None else self.skeleton.offsets
        end_sites = t.end_sites if t is not None else None
        return bvh_mod.local_to_bvh(list(self.skeleton.names), self.skeleton.parents, offsets, result.quats,
                                    result.positions, 1.0 / self.fps, position_joints=(self.hips,),
                                    end_sites=end_sites)

    def write(self, results: Sequence[Result], out: str | Path, audio: str | Path | None,
              into: Path | None = None) -> list[Path]:
        """Write OUT.bvh (OUT_k.bvh for several samples) with the WAV and the embedding .npy beside each.

        All files appear together or not at all; `into` is a staging folder of the caller's (batch mode).
        """
        out = Path(out)
        if out.suffix.lower() != ".bvh":
            raise UserError("output must be a .bvh path", out)
        paths = [out] if len(results) == 1 else [out.with_name(f"{out.stem}_{r.seed - results[0].seed}.bvh")
                                                 for r in results]
        with contextlib.ExitStack() as stack:
            tmp = into if into is not None else stack.enter_context(staged_files(out.parent, ".generate."))
            for res, path in zip(results, paths):
                bvh_mod.write_bvh(tmp / path.name, self.to_bvh(res), int(self.cfg.generate.precision_digits))
                np.save(tmp / f"{path.stem}.npy", res.embedding)
                if audio is not None:
                    write_wav_copy(audio, tmp / f"{path.stem}.wav")
        return paths


def write_wav_copy(audio: str | Path, target: Path) -> None:
    """The input speech beside the output: a byte copy of a .wav, else the decoded audio as 16-bit WAV."""
    audio = Path(audio)
    if audio.suffix.lower() == ".wav":
        shutil.copyfile(audio, target)
        return
    import soundfile as sf

    samples, sr = audio_mod.read_audio(audio)
    sf.write(str(target), samples, sr, subtype="PCM_16", format="WAV")


def set_threads(threads: int | None) -> None:
    """Set torch's intra-op threads and flush denormals (entry points only: both are process-wide).

    Denormal floats (below 1e-38) make some elementwise kernels ~10x slower and change nothing visible.
    """
    torch.set_flush_denormal(True)
    if threads is not None:
        if int(threads) < 1:
            raise UserError(f"threads must be at least 1, got {threads}")
        torch.set_num_threads(int(threads))
